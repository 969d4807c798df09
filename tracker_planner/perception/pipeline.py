"""
Glue shared by the perception nodes and the benchmark: the map and frame pairing.

``PerceptionMap`` holds what perception may know from the scenario (landmark
positions in file order = colour code index, radii, walls and obstacles, the
observer's start pose and the target's radius); ``FramePairer`` pairs each
image with the scan of the same stamp (or gives it alone when none comes).
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any, Optional

import numpy as np
from tracker_planner import geometry
from tracker_planner.perception.detection import TARGET
from tracker_planner.scenario import Scenario


def map_segments(scenario: Scenario) -> np.ndarray:
    """Return the obstacle and wall edges (the ray caster's) as an (N, 4) x0, y0, x1, y1 array."""
    obs = geometry.obstacles(scenario)
    return np.hstack([obs.seg_a, obs.seg_b])


@dataclass(frozen=True)
class PerceptionMap:
    """The scenario's static knowledge perception may use (never ground truth)."""

    landmarks_xy: np.ndarray
    landmark_radii_m: np.ndarray
    segments: np.ndarray            # (N, 4) x0, y0, x1, y1: obstacle edges, then the walls
    start_xyyaw: tuple[float, float, float]
    target_radius_m: float
    max_range_m: float

    @classmethod
    def from_scenario(cls, scenario: Scenario) -> 'PerceptionMap':
        """Build it from a loaded scenario."""
        lms = scenario.landmarks
        ws = scenario.workspace
        start = scenario.observer.start or (ws.width / 2, ws.height / 2)
        return cls(np.array([lk.position for lk in lms], dtype=float).reshape(-1, 2),
                   np.array([lk.radius for lk in lms], dtype=float),
                   map_segments(scenario),
                   (float(start[0]), float(start[1]), float(scenario.observer.heading)),
                   float(max(scenario.target.radius, 1e-3)), float(scenario.sensor.max_range))

    def radii_by_label(self) -> dict[int, float]:
        """Radius of every detectable label (landmark code indices and TARGET)."""
        out = {i: float(r) for i, r in enumerate(self.landmark_radii_m)}
        out[TARGET] = self.target_radius_m
        return out


class FramePairer:
    """
    Pair images with scans by stamp.

    ``add_image`` / ``add_scan`` return a list of ready (t_s, image, ranges or None)
    tuples: an image is ready when a scan with a stamp within ``tolerance_s``
    arrived (either order), or alone once a newer image replaces it.
    """

    def __init__(self, tolerance_s: float = 0.005) -> None:
        self.tolerance_s = tolerance_s
        self._image: Optional[tuple[float, Any]] = None
        self._scan: Optional[tuple[float, Any]] = None

    def add_image(self, t_s: float, image: np.ndarray) -> list[tuple]:
        """Offer an image; return the frames now ready."""
        out = []
        if self._image is not None:
            out.append((self._image[0], self._image[1], None))
            self._image = None
        if self._scan is not None and abs(self._scan[0] - t_s) <= self.tolerance_s:
            out.append((t_s, image, self._scan[1]))
            self._scan = None
        else:
            self._image = (t_s, image)
        return out

    def add_scan(self, t_s: float, ranges: np.ndarray) -> list[tuple]:
        """Offer a scan; return the frames now ready."""
        if self._image is not None and abs(self._image[0] - t_s) <= self.tolerance_s:
            frame = (self._image[0], self._image[1], ranges)
            self._image = None
            return [frame]
        self._scan = (t_s, ranges)
        return []


def finite_range(value: float) -> bool:
    """Return True for a usable positive finite number."""
    return isinstance(value, float) and math.isfinite(value) and value > 0
