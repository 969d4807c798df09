"""Small helpers for running the world on a schedule (used by sim_node and the benchmarks)."""

from __future__ import annotations

import math


class Periodic:
    """
    Say when a periodic event is due in sim time, without drift.

    Events fall at t = k * period_s (k = 0, 1, ...); ``due(t)`` returns True once
    for the latest k with k * period_s <= t (missed ones are skipped, not queued).
    """

    def __init__(self, period_s: float) -> None:
        if not period_s > 0.0:
            raise ValueError(f'period_s must be > 0, got {period_s}')
        self.period_s = float(period_s)
        self._next_k = 0

    def due(self, t_s: float) -> bool:
        """Return True when an event time was reached since the last True."""
        k = math.floor(t_s / self.period_s + 1e-9)
        if k >= self._next_k:
            self._next_k = k + 1
            return True
        return False


class HeldCommand:
    """
    A robot's latest drive and turret commands, held until they are ``timeout_s`` old.

    The simulator's safety net behind the drivers' own watchdogs: ``current(t)`` returns
    (speed, steer rate, turret rate) with a part older than ``timeout_s`` (or never
    received) replaced by 0.
    """

    def __init__(self, timeout_s: float) -> None:
        self.timeout_s = float(timeout_s)
        self._drive = ((0.0, 0.0), -math.inf)
        self._turret = (0.0, -math.inf)

    def drive(self, t_s: float, speed_mps: float, steer_rate_radps: float) -> None:
        """Store a drive command received at t_s."""
        self._drive = ((float(speed_mps), float(steer_rate_radps)), float(t_s))

    def turret(self, t_s: float, rate_radps: float) -> None:
        """Store a turret rate received at t_s."""
        self._turret = (float(rate_radps), float(t_s))

    def current(self, t_s: float) -> tuple[float, float, float]:
        """Return the (speed, steer rate, turret rate) to apply at t_s."""
        (speed, steer), at = self._drive
        if t_s - at > self.timeout_s:
            speed, steer = 0.0, 0.0
        turret, at = self._turret
        if t_s - at > self.timeout_s:
            turret = 0.0
        return speed, steer, turret
