"""
Least-squares camera calibration: yaw offset of the camera and scale bias of the scan.

During a spin on the spot at a known start pose, odometry gives the robot's yaw
relative to the start and the map gives every landmark's position.  A landmark
seen at camera bearing b while the robot's yaw is psi satisfies
``b = atan2(l - p) - psi - delta``, so the least-squares offset delta is the
mean of the bearing residuals (iterated with a 3-sigma outlier cut).  The scan
measures ``range_scale * true range``: true ranges to landmark surfaces and,
where the map predicts a wall or obstacle along a beam, to that surface, give a
one-parameter linear least-squares fit through the origin (robust: a median
start, then inliers within 5 %).
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Optional, Sequence

import numpy as np
from tracker_planner import geometry
from tracker_planner.perception.detection import column_bearings, Detection, TARGET
from tracker_planner.pose import wrap_angle


@dataclass(frozen=True)
class CalibrationSample:
    """One image's worth of data: the robot's map pose (start + odometry) and what it saw."""

    pose_xyyaw: tuple[float, float, float]
    detections: tuple[Detection, ...]
    ranges_m: Optional[tuple[float, ...]] = None


@dataclass(frozen=True)
class CalibrationResult:
    """The estimate, its standard errors and the data behind it."""

    camera_yaw_offset_rad: float
    range_scale: float
    yaw_offset_sigma_rad: float
    range_scale_sigma: float
    n_bearings: int
    n_ranges: int
    bearing_rms_rad: float
    range_rms_frac: float


def estimate_yaw_offset(samples: Sequence[CalibrationSample],
                        landmarks_xy: np.ndarray) -> tuple[float, float, int, float]:
    """Return (offset, its sigma, bearings used, residual RMS) by robust least squares."""
    from tracker_planner.colours import landmark_code_count
    n_codes = landmark_code_count()
    res = []
    for s in samples:
        x, y, yaw = s.pose_xyyaw
        for d in s.detections:
            if d.label < 0 or d.partial:
                continue
            preds = [wrap_angle(math.atan2(landmarks_xy[i][1] - y, landmarks_xy[i][0] - x) - yaw)
                     for i in range(d.label, len(landmarks_xy), n_codes)]
            if preds:
                res.append(min((wrap_angle(p - d.bearing_rad) for p in preds), key=abs))
    if not res:
        return 0.0, math.inf, 0, math.nan
    r = np.asarray(res)
    keep = np.ones(len(r), bool)
    est = float(np.median(r))
    for _ in range(5):
        dev = np.abs(np.vectorize(wrap_angle)(r - est))
        scale = max(1.4826 * float(np.median(dev)), 1e-4)
        keep = dev <= 3.0 * scale
        est = wrap_angle(est + float(np.mean(np.vectorize(wrap_angle)(r[keep] - est))))
    dev = np.vectorize(wrap_angle)(r[keep] - est)
    rms = float(np.sqrt(np.mean(dev ** 2)))
    return est, rms / math.sqrt(max(1, keep.sum())), int(keep.sum()), rms


def range_pairs(samples: Sequence[CalibrationSample], yaw_offset_rad: float,
                landmarks_xy: np.ndarray, landmark_radii_m: np.ndarray,
                segments: Optional[np.ndarray], max_range_m: float) -> tuple[np.ndarray, ...]:
    """
    Return (predicted true ranges, measured ranges) over all usable beams.

    A beam is usable when it hits the map within max_range_m and no target blob
    covers it; the prediction is the nearest of landmark posts and map segments.
    """
    pred_all, meas_all = [], []
    for s in samples:
        if s.ranges_m is None:
            continue
        meas = np.asarray(s.ranges_m, dtype=float)[::-1]   # per column
        w = len(meas)
        x, y, yaw = s.pose_xyyaw
        angles = yaw + yaw_offset_rad + column_bearings(w)
        segs = np.zeros((0, 4)) if segments is None else np.asarray(segments, dtype=float)
        pred, _ = geometry.cast((x, y), geometry.unit(angles), np.inf, segs[:, :2], segs[:, 2:],
                                landmarks_xy, landmark_radii_m)
        ok = np.isfinite(pred) & np.isfinite(meas) & (pred < 0.95 * max_range_m) & (meas > 0)
        for d in s.detections:
            if d.label == TARGET:
                cols = (d.first_col + np.arange(-2, d.n_cols + 2)) % w
                ok[cols] = False
        # Beams near depth edges are sensitive to the offset error: keep smooth ones only.
        smooth = np.ones(w, bool)
        for k in (-1, 1):
            nb = np.roll(pred, k)
            with np.errstate(invalid='ignore'):
                smooth &= np.isfinite(nb) & (np.abs(nb - pred) < 0.05 * pred + 0.02)
        ok &= smooth
        pred_all.append(pred[ok])
        meas_all.append(meas[ok])
    if not pred_all:
        return np.zeros(0), np.zeros(0)
    return np.concatenate(pred_all), np.concatenate(meas_all)


def estimate_range_scale(pred_m: np.ndarray,
                         meas_m: np.ndarray) -> tuple[float, float, int, float]:
    """Fit meas = scale * pred by least squares on inliers; (scale, sigma, n, rel. RMS)."""
    if len(pred_m) < 3:
        return 1.0, math.inf, 0, math.nan
    scale = float(np.median(meas_m / pred_m))
    keep = np.ones(len(pred_m), bool)
    for _ in range(3):
        keep = np.abs(meas_m - scale * pred_m) <= 0.05 * scale * pred_m
        if keep.sum() < 3:
            break
        p, m = pred_m[keep], meas_m[keep]
        scale = float(p @ m / (p @ p))
    p, m = pred_m[keep], meas_m[keep]
    resid = m - scale * p
    sigma = float(np.sqrt(resid @ resid / max(1, len(p) - 1) / (p @ p)))
    return scale, sigma, int(keep.sum()), float(np.sqrt(np.mean((resid / p) ** 2)))


def calibrate(samples: Sequence[CalibrationSample], landmarks_xy: np.ndarray,
              landmark_radii_m: np.ndarray, segments: Optional[np.ndarray] = None,
              max_range_m: float = math.inf) -> CalibrationResult:
    """
    Estimate camera yaw offset and range scale from samples at known poses.

    Guarantees: a finite offset in [-pi, pi) and a positive scale; with no usable
    data the identity calibration (0, 1) with infinite sigmas.
    """
    lm = np.asarray(landmarks_xy, dtype=float).reshape(-1, 2)
    radii = np.asarray(landmark_radii_m, dtype=float).reshape(-1)
    offset, off_sigma, n_b, b_rms = estimate_yaw_offset(samples, lm)
    pred, meas = range_pairs(samples, offset, lm, radii, segments, max_range_m)
    scale, sc_sigma, n_r, r_rms = estimate_range_scale(pred, meas)
    if not (scale > 0 and math.isfinite(scale)):
        scale, sc_sigma = 1.0, math.inf
    return CalibrationResult(offset, scale, off_sigma, sc_sigma, n_b, n_r, b_rms, r_rms)


def params_yaml(result: CalibrationResult,
                node_names: Sequence[str] = ('tracker_node', 'localizer_node')) -> str:
    """Return a ROS 2 params file (``--ros-args --params-file``) carrying the result."""
    lines = [f'# Camera calibration: {result.n_bearings} bearings, {result.n_ranges} ranges;',
             f'# yaw offset sigma {result.yaw_offset_sigma_rad:.2e} rad, '
             f'range scale sigma {result.range_scale_sigma:.2e}.']
    for name in node_names:
        lines += [f'{name}:', '  ros__parameters:',
                  f'    camera_yaw_offset_rad: {result.camera_yaw_offset_rad!r}',
                  f'    range_scale: {result.range_scale!r}']
    return '\n'.join(lines) + '\n'
