"""
Actions u_k: straight moves held for one stage, singly (``Action``) or as a set (``ActionSet``).

The on-line strategies score an ``ActionSet`` of candidates from the observer's
position; the offline DP applies the displacements of one everywhere on its grid,
with their motion costs.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np
from tracker_planner.state import Point


@dataclass(frozen=True)
class Action:
    """
    One candidate action u_k: move along ``heading_rad`` at ``speed_mps`` for ``duration_s``.

    ``speed_mps == 0`` is "stay".  ``end`` is the point reached (straight segment).
    """

    heading_rad: float
    speed_mps: float
    duration_s: float
    start: Point
    end: Point

    @property
    def is_stay(self) -> bool:
        """Return True for the stay action."""
        return self.speed_mps == 0.0


@dataclass(frozen=True)
class ActionSet:
    """
    Candidate actions as arrays: stay first, then moves (Sec. 2, u_k; eq. (4)).

    ``start`` (2,) is where every move begins, ``ends`` (N, 2) where each ends after
    ``duration_s``; ``headings_rad`` / ``speeds_mps`` are (N,). ``costs`` (N,) are
    the motion costs of the offline DP (None where unused). The on-line
    strategies' sets keep only collision-free candidates (stay always).
    """

    start: np.ndarray
    ends: np.ndarray
    headings_rad: np.ndarray
    speeds_mps: np.ndarray
    duration_s: float
    costs: Optional[np.ndarray] = None

    def __len__(self) -> int:
        """Return the number of candidates."""
        return len(self.ends)

    @property
    def count(self) -> int:
        """Return the number of candidates A."""
        return len(self.ends)

    @property
    def displacements(self) -> np.ndarray:
        """Return the moves as (N, 2) displacements ``ends - start``."""
        return self.ends - self.start

    def action(self, i: int) -> Action:
        """Return candidate ``i`` as an :class:`Action`."""
        return Action(float(self.headings_rad[i]), float(self.speeds_mps[i]), self.duration_s,
                      (float(self.start[0]), float(self.start[1])),
                      (float(self.ends[i, 0]), float(self.ends[i, 1])))
