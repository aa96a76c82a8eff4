"""PID, exact linearization and sliding mode controllers for the pneumatic axis, with the reference generator."""
