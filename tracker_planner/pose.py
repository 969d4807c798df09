"""Small core value types shared by the simulator, estimators and planners."""

from __future__ import annotations

from dataclasses import dataclass
import math


@dataclass(frozen=True)
class Pose2D:
    """A planar pose in a REP 103 frame: x, y in metres, yaw in rad (CCW from +x)."""

    x_m: float
    y_m: float
    yaw_rad: float = 0.0


@dataclass(frozen=True)
class Twist2D:
    """A planar body-frame velocity: forward speed and yaw rate."""

    v_mps: float = 0.0
    omega_radps: float = 0.0


def wrap_angle(angle_rad: float) -> float:
    """Wrap an angle to [-pi, pi)."""
    return (angle_rad + math.pi) % (2 * math.pi) - math.pi
