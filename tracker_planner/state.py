"""
The shared state types: the target belief and the observer state (map frame, SI units).

Perception produces them, the strategies plan from them, the controller and the
evaluator drive with them; msg_adapters converts them to and from ROS messages.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
from typing import Any

import numpy as np

Point = tuple[float, float]


def _as_cov(value: Any, name: str) -> np.ndarray:
    cov = np.zeros((2, 2)) if value is None else np.array(value, dtype=float)
    if cov.shape != (2, 2):
        raise ValueError(f'{name} must be 2x2, got shape {cov.shape}')
    cov.setflags(write=False)
    return cov


@dataclass(frozen=True, eq=False)
class TargetBelief:
    """
    The target estimate a strategy plans from (map frame, SI units).

    ``position`` / ``velocity`` are means; ``position_cov`` / ``velocity_cov`` are
    2x2 covariances (read-only arrays, zero when unknown); ``stamp_s`` is the time
    of the estimate; ``visible`` says whether the target is currently detected.
    """

    position: Point
    velocity: Point = (0.0, 0.0)
    position_cov: np.ndarray = field(default=None)
    velocity_cov: np.ndarray = field(default=None)
    stamp_s: float = 0.0
    visible: bool = True

    def __post_init__(self) -> None:
        object.__setattr__(self, 'position', (float(self.position[0]), float(self.position[1])))
        object.__setattr__(self, 'velocity', (float(self.velocity[0]), float(self.velocity[1])))
        object.__setattr__(self, 'position_cov', _as_cov(self.position_cov, 'position_cov'))
        object.__setattr__(self, 'velocity_cov', _as_cov(self.velocity_cov, 'velocity_cov'))

    @property
    def xy(self) -> np.ndarray:
        """Return the mean position as a (2,) array."""
        return np.array(self.position)

    @property
    def speed_mps(self) -> float:
        """Return the norm of the mean velocity."""
        return math.hypot(*self.velocity)

    def predicted(self, time_s: float, max_dt_s: float = math.inf) -> 'TargetBelief':
        """
        Return the belief propagated at constant velocity to ``time_s`` (covariance grows).

        The extrapolation stops ``max_dt_s`` after the stamp (a lost target's last
        velocity says little about where it is much later).
        """
        dt = min(max(0.0, time_s - self.stamp_s), max_dt_s)
        pos = (self.position[0] + dt * self.velocity[0], self.position[1] + dt * self.velocity[1])
        return TargetBelief(pos, self.velocity, self.position_cov + dt * dt * self.velocity_cov,
                            self.velocity_cov, time_s, self.visible)


@dataclass(frozen=True)
class ObserverState:
    """The observer's pose and motion (map frame): position, steering yaw, speed."""

    position: Point
    yaw_rad: float = 0.0
    speed_mps: float = 0.0
    stamp_s: float = 0.0

    @property
    def xy(self) -> np.ndarray:
        """Return the position as a (2,) array."""
        return np.array(self.position, dtype=float)
