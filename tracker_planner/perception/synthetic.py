"""
A small panoramic camera model written from the camera contract (sim_world/camera.py).

It renders images with known answers for the perception tests and for a
cross-check of ``sim_world.camera``; it is not the simulator.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Optional, Sequence

import numpy as np
from tracker_planner import colours, geometry
from tracker_planner.perception.detection import column_bearings


@dataclass(frozen=True)
class SyntheticCamera:
    """Image size, range limits, noise and the calibration errors to inject."""

    width: int = 720
    height: int = 32
    max_range_m: float = 6.0
    min_range_m: float = 0.0
    pixel_noise_sigma: float = 4.0
    range_noise_sigma_m: float = 0.01
    camera_yaw_offset_rad: float = 0.0
    range_scale: float = 1.0
    landmarks_in_scan: bool = True


def render(camera: SyntheticCamera, pose_xyyaw: Sequence[float],
           landmarks_xy: np.ndarray, landmark_radii_m: np.ndarray,
           target_xy: Optional[Sequence[float]] = None, target_radius_m: float = 0.25,
           segments: Optional[np.ndarray] = None,
           rng: Optional[np.random.Generator] = None) -> tuple[np.ndarray, np.ndarray]:
    """
    Render (image H x W x 3 uint8, scan ranges (W,)) from a base_link pose in the map.

    Landmark i is painted with ``landmark_code(i)``; walls/obstacles (``segments``
    (N, 4) x0, y0, x1, y1, see ``PerceptionMap``) in OBSTACLE_RGB; depth shading 1
    near -> 0.35 at max range.  Rays are cast with ``geometry.cast``.
    """
    rng = rng if rng is not None else np.random.default_rng(0)
    w, h = camera.width, camera.height
    x, y, yaw = (float(v) for v in pose_xyyaw)
    angles = yaw + camera.camera_yaw_offset_rad + column_bearings(w)
    lm_xy = np.asarray(landmarks_xy, dtype=float).reshape(-1, 2)
    lm_r = np.asarray(landmark_radii_m, dtype=float).reshape(-1)
    segs = np.zeros((0, 4)) if segments is None else np.asarray(segments, dtype=float)
    tgt = np.zeros((0, 2)) if target_xy is None else np.asarray([target_xy], dtype=float)
    tgt_r = np.full(len(tgt), float(target_radius_m))
    dirs = geometry.unit(angles)

    def cast(centres, radii):
        return geometry.cast((x, y), dirs, math.inf, segs[:, :2], segs[:, 2:], centres, radii)
    dist, hit = cast(np.vstack([lm_xy, tgt]), np.concatenate([lm_r, tgt_r]))
    n_seg, n_lm = len(segs), len(lm_xy)
    i_lm = hit - n_seg
    kind = np.where((i_lm >= 0) & (i_lm < n_lm), 2, np.where(i_lm == n_lm, 1, 0))
    valid = (dist >= camera.min_range_m) & (dist <= camera.max_range_m)
    shade = 1.0 - 0.65 * np.minimum(dist / camera.max_range_m, 1.0)
    top = np.zeros((w, 3))
    bottom = np.zeros((w, 3))
    top[kind == 0] = bottom[kind == 0] = colours.OBSTACLE_RGB
    top[kind == 1] = bottom[kind == 1] = colours.TARGET_RGB
    for c in np.flatnonzero(kind == 2):
        top[c], bottom[c] = colours.landmark_code(int(i_lm[c]))
    keep = valid[:, None]
    top = np.where(keep, top * shade[:, None], 0.0)
    bottom = np.where(keep, bottom * shade[:, None], 0.0)
    image = np.empty((h, w, 3))
    image[:h // 2] = top[None]
    image[h // 2:] = bottom[None]
    scan_dist = dist.copy()
    if not camera.landmarks_in_scan:
        scan_dist = np.where(kind == 2, cast(tgt, tgt_r)[0], dist)
    scan_ok = valid & (scan_dist >= camera.min_range_m) & (scan_dist <= camera.max_range_m)
    noisy = scan_dist * camera.range_scale + rng.normal(0.0, camera.range_noise_sigma_m, w)
    ranges = np.where(scan_ok, noisy, np.inf)[::-1].copy()   # beam i = column W-1-i
    image += rng.normal(0.0, camera.pixel_noise_sigma, image.shape)
    return np.clip(np.rint(image), 0, 255).astype(np.uint8), ranges
