"""
Compiled (numba) ray caster for the camera: same rule as geometry.ray_segments/ray_circles.

Compiled on first use and cached on disk (``cache=True``).
"""

import math

import numba


@numba.njit(cache=True, nogil=True)
def cast(ox, oy, dirs, seg_a, seg_b, centres, radii, out_t, out_kind):
    """
    Fill out_t (R,) with the nearest hit distance of each unit ray and out_kind with what.

    out_kind: -1 nothing, 0 a segment, 1 + j circle j. Rays start at (ox, oy).
    """
    n_seg = seg_a.shape[0]
    n_circ = centres.shape[0]
    for i in range(dirs.shape[0]):
        dx = dirs[i, 0]
        dy = dirs[i, 1]
        best = math.inf
        kind = -1
        for j in range(n_seg):
            ex = seg_b[j, 0] - seg_a[j, 0]
            ey = seg_b[j, 1] - seg_a[j, 1]
            denom = dx * ey - dy * ex
            if denom == 0.0:
                continue
            wx = seg_a[j, 0] - ox
            wy = seg_a[j, 1] - oy
            t = (wx * ey - wy * ex) / denom
            if t < 0.0 or t >= best:
                continue
            u = (wx * dy - wy * dx) / denom
            if u >= -1e-12 and u <= 1.0 + 1e-12:
                best = t
                kind = 0
        for j in range(n_circ):
            mx = ox - centres[j, 0]
            my = oy - centres[j, 1]
            b = dx * mx + dy * my
            c = mx * mx + my * my - radii[j] * radii[j]
            if c <= 0.0:
                t = 0.0
            else:
                disc = b * b - c
                if disc < 0.0:
                    continue
                t = -b - math.sqrt(disc)
                if t < 0.0:
                    continue
            if t < best:
                best = t
                kind = 1 + j
        out_t[i] = best
        out_kind[i] = kind
