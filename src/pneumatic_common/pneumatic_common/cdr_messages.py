"""The contract's messages as the decoders of :mod:`pneumatic_common.cdr` return them:
plain frozen dataclasses, stamps in integer nanoseconds, SI units."""
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class JointState:
    """sensor_msgs/JointState (stamp in ns; arrays as tuples, possibly empty)."""

    stamp_ns: int
    frame_id: str
    name: list
    position: tuple
    velocity: tuple
    effort: tuple

    def index(self, field: str, joint: str) -> int | None:
        """Index of ``joint``'s value in ``field`` ('position', 'velocity', 'effort'), or None.

        The one rule every node of ours applies (docs/interfaces.md): the index of
        ``joint`` in ``name``; when ``name`` does not list it, a field holding a single value
        is taken as that joint's (index 0); anything else is missing.
        """
        values = getattr(self, field)
        if joint in self.name:
            index = self.name.index(joint)
        elif len(values) == 1:
            index = 0
        else:
            return None
        return index if index < len(values) else None

    def value(self, field: str, joint: str) -> float:
        """``field`` of ``joint`` by :meth:`index`; NaN when missing."""
        index = self.index(field, joint)
        return float('nan') if index is None else float(getattr(self, field)[index])


@dataclass(frozen=True)
class FluidPressure:
    """sensor_msgs/FluidPressure: fluid_pressure in Pa, variance in Pa^2."""

    stamp_ns: int
    frame_id: str
    fluid_pressure: float
    variance: float


@dataclass(frozen=True)
class JointTrajectory:
    """trajectory_msgs/JointTrajectory as arrays of shape (points, joints).

    ``times_ns`` is each point's absolute time, header stamp + time_from_start. A field
    a point leaves empty is NaN (the contract sends all four, effort = jerk).
    """

    stamp_ns: int
    frame_id: str
    joint_names: list
    times_ns: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray
    effort: np.ndarray

    def joint(self, name: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                                        np.ndarray]:
        """(times_ns, y, dy, ddy, dddy) of joint ``name``; KeyError when it is absent."""
        if name not in self.joint_names:
            raise KeyError(name)
        j = self.joint_names.index(name)
        return (self.times_ns, self.positions[:, j], self.velocities[:, j],
                self.accelerations[:, j], self.effort[:, j])
