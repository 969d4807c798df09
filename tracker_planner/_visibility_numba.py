"""
Compiled (numba) form of ``visibility._Edges.blocked``: same rule, same formulas.

Per segment: blocked iff it properly crosses an edge, or the midpoint of a
sub-segment between consecutive vertex contacts lies strictly inside (even-odd
over all rings, farther than ``tol`` from every edge).  Edges whose bounding
box misses the segment's (grown by ``tol``) are skipped: they can neither
cross it nor touch it.  Compiled on first use and cached on disk
(``__pycache__``), so only the first run on a machine pays the compile time.
"""

import math

import numba
import numpy as np


@numba.njit(cache=True, nogil=True)
def _sign(o, t):
    if o > t:
        return 1
    if o < -t:
        return -1
    return 0


# ------------------------------------------------------------------ uniform-grid edge index
# Edges are listed in every cell their bounding box (grown by a margin > tol)
# overlaps.  A segment visits the cells of its bounding box when few, else per
# column the rows it crosses there (grown by tol, so touching edges are seen); the
# even-odd test walks one cell row to the right and counts an edge's crossing
# only in the cell that holds the crossing point, so no edge counts twice.
# The decisions equal those of the numpy blocks in ``visibility`` (tested).

MAX_CELLS = 16      # beyond this many bounding-box cells, visit only the crossed cells


@numba.njit(cache=True, nogil=True)
def _cell(x, x0, cw, g):
    f = math.floor((x - x0) / cw)          # clamp as a float: no int overflow
    if f <= 0.0:
        return 0
    if f >= g - 1:
        return g - 1
    return int(f)


@numba.njit(cache=True, nogil=True)
def _inside_indexed(mx, my, u, v, tol, x0, y0, cw, ch, gx, gy, start, items):
    tol2 = tol * tol
    cx = _cell(mx, x0, cw, gx)
    cy = _cell(my, y0, ch, gy)
    c = cy * gx + cx
    for k in range(start[c], start[c + 1]):
        j = items[k]
        ux, uy, vx, vy = u[j, 0], u[j, 1], v[j, 0], v[j, 1]
        if not (mx < min(ux, vx) - tol or mx > max(ux, vx) + tol
                or my < min(uy, vy) - tol or my > max(uy, vy) + tol):
            ex, ey = vx - ux, vy - uy
            t = ((mx - ux) * ex + (my - uy) * ey) / (ex * ex + ey * ey)
            t = min(max(t, 0.0), 1.0)
            dx, dy = ux + t * ex - mx, uy + t * ey - my
            if dx * dx + dy * dy <= tol2:
                return False
    odd = False
    for cxx in range(cx, gx):
        c = cy * gx + cxx
        for k in range(start[c], start[c + 1]):
            j = items[k]
            ux, uy, vx, vy = u[j, 0], u[j, 1], v[j, 0], v[j, 1]
            if (uy > my) != (vy > my):
                xc = ux + (my - uy) * (vx - ux) / (vy - uy)
                if mx < xc and _cell(xc, x0, cw, gx) == cxx:
                    odd = not odd
    return odd


@numba.njit(cache=True, nogil=True)
def blocked_indexed(a, b, u, v, tol, x0, y0, cw, ch, gx, gy, start, items, out):
    """Fill out[i] = segment a_i-b_i meets the interior bounded by edges u_j-v_j."""
    ts = np.empty(items.shape[0] + 1)
    for i in range(a.shape[0]):
        ax, ay, bx, by = a[i, 0], a[i, 1], b[i, 0], b[i, 1]
        dx, dy = bx - ax, by - ay
        len_d = math.hypot(dx, dy)
        if len_d <= tol:
            out[i] = _inside_indexed(ax, ay, u, v, tol, x0, y0, cw, ch, gx, gy, start, items)
            continue
        lo_x, hi_x = min(ax, bx) - tol, max(ax, bx) + tol
        lo_y, hi_y = min(ay, by) - tol, max(ay, by) + tol
        ix0, ix1 = _cell(lo_x, x0, cw, gx), _cell(hi_x, x0, cw, gx)
        iy0, iy1 = _cell(lo_y, y0, ch, gy), _cell(hi_y, y0, ch, gy)
        t_ab = tol * len_d
        t_tol = tol / len_d
        n_t = 0
        hit = False
        small = (ix1 - ix0 + 1) * (iy1 - iy0 + 1) <= MAX_CELLS
        for col in range(ix0, ix1 + 1):
            if small or dx == 0.0:
                r0, r1 = iy0, iy1
            else:
                # the rows the segment (grown by tol) crosses within this column
                xl = max(lo_x, x0 + col * cw - tol)
                xr = min(hi_x, x0 + (col + 1) * cw + tol)
                ya = ay + (xl - ax) * dy / dx
                yb = ay + (xr - ax) * dy / dx
                if ya != ya or yb != yb:               # NaN: cannot happen, be safe
                    r0, r1 = iy0, iy1
                else:
                    r0 = _cell(max(lo_y, min(ya, yb) - 2.0 * tol), y0, ch, gy)
                    r1 = _cell(min(hi_y, max(ya, yb) + 2.0 * tol), y0, ch, gy)
            for row in range(r0, r1 + 1):
                c = row * gx + col
                for k in range(start[c], start[c + 1]):
                    j = items[k]
                    ux, uy, vx, vy = u[j, 0], u[j, 1], v[j, 0], v[j, 1]
                    if (max(ux, vx) < lo_x or min(ux, vx) > hi_x or max(uy, vy) < lo_y
                            or min(uy, vy) > hi_y):
                        continue
                    ex, ey = vx - ux, vy - uy
                    o1 = dx * (uy - ay) - dy * (ux - ax)
                    o2 = dx * (vy - ay) - dy * (vx - ax)
                    o3 = ex * (ay - uy) - ey * (ax - ux)
                    o4 = ex * (by - uy) - ey * (bx - ux)
                    t_e = tol * math.hypot(ex, ey)
                    s1 = _sign(o1, t_ab)
                    s2 = _sign(o2, t_ab)
                    if s1 * s2 < 0 and _sign(o3, t_e) * _sign(o4, t_e) < 0:
                        hit = True
                        break
                    if s1 == 0:
                        t_u = ((ux - ax) * dx + (uy - ay) * dy) / (len_d * len_d)
                        if t_u > t_tol and t_u < 1.0 - t_tol and n_t < ts.shape[0]:
                            ts[n_t] = t_u
                            n_t += 1
                if hit:
                    break
            if hit:
                break
        if not hit:
            for k in range(1, n_t):                   # insertion sort: few contacts
                x = ts[k]
                m = k - 1
                while m >= 0 and ts[m] > x:
                    ts[m + 1] = ts[m]
                    m -= 1
                ts[m + 1] = x
            prev = 0.0
            for k in range(n_t + 1):
                nxt = ts[k] if k < n_t else 1.0
                if nxt - prev > 0.0:
                    tm = 0.5 * (prev + nxt)
                    if n_t == 0:                      # the same midpoint as the numpy path
                        mx, my = 0.5 * (ax + bx), 0.5 * (ay + by)
                    else:
                        mx, my = ax + tm * dx, ay + tm * dy
                    if _inside_indexed(mx, my, u, v, tol, x0, y0, cw, ch, gx, gy, start, items):
                        hit = True
                        break
                prev = nxt
        out[i] = hit
