"""
The low-level drive limiter behind ``driver_node`` (the paper's control driver).

It turns requested (speed, steer rate) commands into limited ones: speed within
+-max_speed, changing by at most max_accel per second, steer rate within
+-max_steer_rate. A watchdog replaces a command older than ``timeout_s`` by a
stop request, so the speed ramps down to zero at the acceleration limit.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Optional


@dataclass(frozen=True)
class DriveLimits:
    """Limits of one robot's drive (+inf means unlimited)."""

    max_speed_mps: float
    max_accel_mps2: float = math.inf
    max_steer_rate_radps: float = math.inf
    timeout_s: float = 0.5


class DriveLimiter:
    """
    Rate and magnitude limiter with a command watchdog.

    ``update(t_s)`` is called periodically with the current time; ``request``
    stores a new command. Guarantees: |speed| <= max_speed,
    |speed change| <= max_accel * (t - t_prev), |steer rate| <= max_steer_rate,
    and a target of (0, 0) once no request arrived for more than ``timeout_s``.
    """

    def __init__(self, limits: DriveLimits) -> None:
        self.limits = limits
        self.speed_mps = 0.0
        self.steer_rate_radps = 0.0
        self._cmd = (0.0, 0.0)
        self._cmd_t: Optional[float] = None
        self._t: Optional[float] = None

    def request(self, t_s: float, speed_mps: float, steer_rate_radps: float) -> None:
        """Store a requested command received at t_s."""
        self._cmd = (float(speed_mps), float(steer_rate_radps))
        self._cmd_t = float(t_s)

    def timed_out(self, t_s: float) -> bool:
        """Return True when no request arrived within timeout_s before t_s."""
        return self._cmd_t is None or t_s - self._cmd_t > self.limits.timeout_s

    def update(self, t_s: float) -> tuple[float, float]:
        """Advance to t_s and return the limited (speed_mps, steer_rate_radps)."""
        lim = self.limits
        dt = 0.0 if self._t is None else max(0.0, t_s - self._t)
        if self._t is not None and t_s < self._t:
            dt = 0.0  # time jumped back (sim restarted): hold, then continue
        self._t = t_s
        v_req, w_req = (0.0, 0.0) if self.timed_out(t_s) else self._cmd
        v_req = min(max(v_req, -lim.max_speed_mps), lim.max_speed_mps)
        step = lim.max_accel_mps2 * dt
        self.speed_mps += min(max(v_req - self.speed_mps, -step), step)
        self.steer_rate_radps = min(max(w_req, -lim.max_steer_rate_radps),
                                    lim.max_steer_rate_radps)
        return self.speed_mps, self.steer_rate_radps
