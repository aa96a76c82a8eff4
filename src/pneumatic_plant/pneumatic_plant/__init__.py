"""Servo-pneumatic cylinder axis: the model of Weist and Arteaga, eqs. (2)-(7), the simulated plant node and the hardware driver."""
