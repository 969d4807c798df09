"""
The low-level drive limiter behind ``driver_node`` (the paper's control driver).

It turns requested (speed, steer rate) commands into limited ones: speed within
+-max_speed, changing by at most max_accel per second, steer rate within
+-max_steer_rate. A watchdog replaces a command older than ``timeout_s`` by a
stop request and brakes at ``watchdog_decel_mps2`` (an emergency stop, allowed to
exceed the normal ramp limit; the World brakes at up to
``WorldConfig.default_max_decel_mps2``).

Commanded slow-downs keep the normal ``max_accel`` ramp on purpose: the
controller (``tracker_planner.control``) plans its stops with max_accel, and a
live controller that wants to stop sooner can say so; only a silent one needs the
emergency brake. The defaults (timeout 0.2 s, 4 m/s^2) stop a robot from the
0.6 m/s top speed 0.2 + 0.6 / 4 = 0.35 s after its last command, plus up to one
driver period (0.05 s) until the timeout is noticed and a few ms of transport:
inside the 0.5 s a stop may take. (With 3 m/s^2 the worst case, 0.45 s + transport, measured
0.46 s through sim_node, left no margin.)
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Optional

from tracker_planner.settings import setting


@dataclass(frozen=True)
class DriveLimits:
    """
    Limits of one robot's drive (+inf means unlimited).

    ``timeout_s`` defaults to 0.2 s, two periods of the 10 Hz controller, short
    enough that a robot whose commands stop is at rest within 0.5 s in all.
    ``watchdog_decel_mps2`` is the braking deceleration after a timeout; the
    effective value is never below ``max_accel_mps2``.
    """

    max_speed_mps: float
    max_accel_mps2: float = setting(math.inf, 'Acceleration limit (m/s^2).')
    max_steer_rate_radps: float = setting(math.inf, 'Steering-rate limit (rad/s).')
    timeout_s: float = setting(
        0.2, 'Watchdog: brake to a stop when no command came within this (s).')
    watchdog_decel_mps2: float = setting(
        4.0, 'Watchdog braking deceleration (m/s^2), may exceed the normal ramp limit; never '
        'below max_accel_mps2.')


class DriveLimiter:
    """
    Rate and magnitude limiter with a command watchdog.

    ``update(t_s)`` is called periodically with the current time; ``request``
    stores a new command. Guarantees: |speed| <= max_speed,
    |speed change| <= max_accel * (t - t_prev) while a fresh command is followed,
    |steer rate| <= max_steer_rate, and once no request arrived for more than
    ``timeout_s`` a target of (0, 0) reached at
    max(watchdog_decel, max_accel) * (t - t_prev) per update, never past zero.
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
        if self.timed_out(t_s):
            # Emergency stop: brake toward zero, possibly harder than the ramp limit.
            step = max(lim.watchdog_decel_mps2, lim.max_accel_mps2) * dt if dt > 0 else 0.0
            self.speed_mps -= min(max(self.speed_mps, -step), step)
            self.steer_rate_radps = 0.0
            return self.speed_mps, self.steer_rate_radps
        v_req, w_req = self._cmd
        v_req = min(max(v_req, -lim.max_speed_mps), lim.max_speed_mps)
        step = lim.max_accel_mps2 * dt if dt > 0 else 0.0
        self.speed_mps += min(max(v_req - self.speed_mps, -step), step)
        self.steer_rate_radps = min(max(w_req, -lim.max_steer_rate_radps),
                                    lim.max_steer_rate_radps)
        return self.speed_mps, self.steer_rate_radps
