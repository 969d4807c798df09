"""
Colour segmentation of the panoramic camera image (contract in HELPERS.md / colours.py).

Column c of a W-column image looks along the camera-frame bearing
``theta_c = pi - (c + 0.5) * 2*pi/W``; scan beam i is image column ``W-1-i``.
Objects fill whole columns; landmark posts show a two-band colour code.  The
detector averages each half column (rows [0, H/2) and [H/2, H)), classifies the
means by chromaticity (depth shading scales brightness only), groups runs of
equal class into blobs and measures each blob's bearing, angular width and range.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Optional, Sequence

import numpy as np
from tracker_planner import colours

#: Class labels of a half column.
NONE = -1
OBSTACLE = -2
TARGET = -3


@dataclass(frozen=True)
class DetectorConfig:
    """
    Thresholds of the colour classifier.

    ``chroma_tol`` is the largest distance in rg-chromaticity to a reference
    colour; ``min_brightness`` the least max-channel mean a half column needs
    (darker is background).  ``max_gap_cols`` bridges noisy single-column gaps.
    """

    chroma_tol: float = 0.07
    min_brightness: float = 30.0
    max_gap_cols: int = 1
    min_partial_fraction: float = 0.6


@dataclass(frozen=True)
class Detection:
    """
    One blob of the image.

    ``label`` is TARGET or a landmark code index (>= 0).  ``bearing_rad`` is in the
    camera frame (calibration not applied), ``width_rad`` the blob's angular width,
    ``range_m`` the raw scan range at its centre columns (+inf if none, calibration
    not applied: it is the distance to the object's surface times the range scale).
    ``partial`` is True when the blob is much narrower than its range implies
    (clipped by occluders) and no single clean silhouette edge fixes its bearing;
    a blob clipped on one side only gets its bearing from the clean edge and
    its range from the nearest column (``partial`` False).
    """

    label: int
    bearing_rad: float
    width_rad: float
    range_m: float
    first_col: int
    n_cols: int
    partial: bool = False


def column_bearings(width: int) -> np.ndarray:
    """Camera-frame bearing of every image column, shape (W,), in (-pi, pi)."""
    c = np.arange(width, dtype=float)
    return math.pi - (c + 0.5) * 2.0 * math.pi / width


def column_of_bearing(bearing_rad: float, width: int) -> float:
    """Fractional column index (continuous, 0..W) whose centre looks along a bearing."""
    b = (bearing_rad + math.pi) % (2 * math.pi) - math.pi
    return (math.pi - b) * width / (2.0 * math.pi) - 0.5


def _chroma(rgb: np.ndarray) -> np.ndarray:
    s = rgb.sum(axis=-1, keepdims=True)
    return rgb[..., :2] / np.maximum(s, 1e-9)


def _code_table() -> dict[tuple[int, int], int]:
    table = {}
    palette = list(colours.LANDMARK_PALETTE)
    for i in range(colours.landmark_code_count()):
        top, bottom = colours.landmark_code(i)
        table[(palette.index(top), palette.index(bottom))] = i
    return table


_CODE_TABLE = _code_table()
#: _CODE_TABLE as an array indexed [top palette index, bottom palette index] (NONE: no code).
_CODE_LUT = np.full((len(colours.LANDMARK_PALETTE),) * 2, NONE, dtype=int)
for (_top, _bottom), _code in _CODE_TABLE.items():
    _CODE_LUT[_top, _bottom] = _code
_REFERENCES = np.array(list(colours.LANDMARK_PALETTE)
                       + [colours.TARGET_RGB, colours.OBSTACLE_RGB], dtype=float)
_REF_LABELS = np.array(list(range(len(colours.LANDMARK_PALETTE))) + [TARGET, OBSTACLE])
_REF_CHROMA = _chroma(_REFERENCES)


def classify(mean_rgb: np.ndarray, config: DetectorConfig) -> np.ndarray:
    """
    Label each mean colour (N, 3): palette index >= 0, TARGET, OBSTACLE or NONE.

    Nearest reference in chromaticity within ``chroma_tol``; too dark is NONE.
    """
    r, g, b = mean_rgb[:, 0], mean_rgb[:, 1], mean_rgb[:, 2]
    total = np.maximum(r + g + b, 1e-9)
    d2 = (r[:, None] / total[:, None] - _REF_CHROMA[:, 0]) ** 2 \
        + (g[:, None] / total[:, None] - _REF_CHROMA[:, 1]) ** 2
    best = np.argmin(d2, axis=1)
    labels = _REF_LABELS[best]
    labels[d2[np.arange(len(best)), best] > config.chroma_tol ** 2] = NONE
    labels[np.maximum(np.maximum(r, g), b) < config.min_brightness] = NONE
    return labels


def column_labels(image: np.ndarray, config: DetectorConfig) -> np.ndarray:
    """
    Label each column (W,): TARGET, a landmark code index (>= 0), OBSTACLE or NONE.

    A target column has both halves target-coloured; a landmark column has two
    different palette colours forming a known code.
    """
    h = image.shape[0]
    top = classify(image[:h // 2].mean(axis=0, dtype=np.float64), config)
    bottom = classify(image[h // 2:].mean(axis=0, dtype=np.float64), config)
    out = np.full(image.shape[1], NONE, dtype=int)
    out[(top == TARGET) & (bottom == TARGET)] = TARGET
    out[(top == OBSTACLE) & (bottom == OBSTACLE)] = OBSTACLE
    both = (top >= 0) & (bottom >= 0) & (top != bottom)
    out[both] = _CODE_LUT[top[both], bottom[both]]
    return out


def _runs(labels: np.ndarray, max_gap: int) -> list[tuple[int, int, int]]:
    """
    Return (label, first column, length) runs of labels != NONE/OBSTACLE, wrapping.

    Consecutive wanted columns of one label separated by at most ``max_gap`` other
    columns form one run; a different label in between ends it.
    """
    w = len(labels)
    wanted = (labels == TARGET) | (labels >= 0)
    if not wanted.any():
        return []
    # Start the scan at a column that is not part of any blob, so wrap-around runs stay whole.
    free = np.flatnonzero(~wanted)
    start = int(free[0]) if len(free) else 0
    order = (np.arange(w) + start) % w
    ks = np.flatnonzero(wanted[order])
    labs = labels[order[ks]]
    new = np.ones(len(ks), dtype=bool)
    new[1:] = (labs[1:] != labs[:-1]) | (np.diff(ks) - 1 > max_gap)
    firsts = np.flatnonzero(new)
    lasts = np.append(firsts[1:], len(ks)) - 1
    return [(int(labs[i]), int(order[ks[i]]), int(ks[j] - ks[i] + 1))
            for i, j in zip(firsts, lasts)]


def _edge_bearing(col_ranges: np.ndarray, first: int, n: int, radius_m: float,
                  step: float) -> tuple[float, float, bool]:
    """
    Bearing of a clipped blob from its one clean silhouette edge.

    A side is occluded when the column beyond it is nearer than the blob.  With
    exactly one occluded side, the centre lies half the expected angular width
    (from the nearest range over the blob) inside the clean edge.  Returns
    (bearing, surface range, still_partial).
    """
    w = len(col_ranges)
    cols = (first + np.arange(n)) % w
    vals = col_ranges[cols]
    vals = vals[np.isfinite(vals)]
    centre_b = math.pi - (first + n / 2.0) * step
    if not len(vals):
        return wrap_check(centre_b), math.inf, True
    near = float(vals.min())
    left, right = col_ranges[(first - 1) % w], col_ranges[(first + n) % w]
    left_occ = bool(np.isfinite(left) and left < near - 0.05)
    right_occ = bool(np.isfinite(right) and right < near - 0.05)
    half = math.asin(min(1.0, radius_m / (near + radius_m)))
    if left_occ and not right_occ:
        return wrap_check(math.pi - (first + n) * step + half), near, False
    if right_occ and not left_occ:
        return wrap_check(math.pi - first * step - half), near, False
    return wrap_check(centre_b), near, True


def detect(image: np.ndarray, ranges_m: Optional[Sequence[float]],
           config: DetectorConfig = DetectorConfig(),
           radii_m: Optional[dict[int, float]] = None) -> list[Detection]:
    """
    Detect the target and the landmark posts in a panoramic image.

    ``ranges_m`` is the scan (beam i = column W-1-i) or None.  ``radii_m`` maps a
    label to the object's known radius, used to flag partially occluded blobs.
    Guarantees: bearings in (-pi, pi], widths > 0, one Detection per blob.
    """
    if image.ndim != 3 or image.shape[2] != 3 or image.shape[0] < 2 or image.shape[1] < 8:
        raise ValueError(f'image must be H x W x 3 with H >= 2, W >= 8, got {image.shape}')
    w = image.shape[1]
    labels = column_labels(image, config)
    col_ranges = None
    if ranges_m is not None:
        r = np.asarray(ranges_m, dtype=float)
        if r.shape != (w,):
            raise ValueError(f'scan has {r.shape} beams, image {w} columns')
        col_ranges = r[::-1]  # column c <-> beam W-1-c
    step = 2.0 * math.pi / w
    out = []
    for lab, first, n in _runs(labels, config.max_gap_cols):
        centre = first + (n - 1) / 2.0
        bearing = math.pi - (centre + 0.5) * step
        bearing = (bearing + math.pi) % (2 * math.pi) - math.pi
        rng = math.inf
        if col_ranges is not None:
            half = max(0, int(round(n * 0.2)))
            mid = int(round(centre))
            cols = np.arange(mid - half, mid + half + 1) % w
            vals = col_ranges[cols]
            vals = vals[np.isfinite(vals) & (vals > 0)]
            if len(vals):
                rng = float(np.median(vals))
        partial = False
        if radii_m is not None and lab in radii_m and math.isfinite(rng):
            radius = radii_m[lab]
            expected = 2.0 * math.asin(min(1.0, radius / max(rng + radius, 1e-9)))
            if n * step < config.min_partial_fraction * expected - step:
                bearing, rng, partial = _edge_bearing(col_ranges, first, n, radius, step)
        out.append(Detection(lab, bearing, n * step, rng, first, n, partial))
    return out


def wrap_check(angle_rad: float) -> float:
    """Wrap an angle difference to [-pi, pi) (for comparisons)."""
    return (angle_rad + math.pi) % (2 * math.pi) - math.pi


def range_from_width(width_rad: float, radius_m: float) -> float:
    """Centre distance of a circle of known radius seen under an angular width."""
    return radius_m / max(math.sin(width_rad / 2.0), 1e-9)
