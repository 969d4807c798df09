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
