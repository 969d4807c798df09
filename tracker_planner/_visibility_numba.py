"""
Compiled (numba) form of ``visibility._Edges.blocked``: same rule, same formulas.

Per segment: blocked iff it properly crosses an edge, or the midpoint of a
sub-segment between consecutive vertex contacts lies strictly inside (even-odd
over all rings, farther than ``tol`` from every edge).  Edges whose bounding
box misses the segment's (grown by ``tol``) are skipped: they can neither
cross it nor touch it.  Compiled on first use and cached on disk.
"""

import math

import numba
import numpy as np


@numba.njit(cache=True, nogil=True)
def _strictly_inside(mx, my, u, v, tol):
    odd = False
    tol2 = tol * tol
    for j in range(u.shape[0]):
        ux, uy, vx, vy = u[j, 0], u[j, 1], v[j, 0], v[j, 1]
        if not (mx < min(ux, vx) - tol or mx > max(ux, vx) + tol
                or my < min(uy, vy) - tol or my > max(uy, vy) + tol):
            ex, ey = vx - ux, vy - uy
            t = ((mx - ux) * ex + (my - uy) * ey) / (ex * ex + ey * ey)
            t = min(max(t, 0.0), 1.0)
            dx, dy = ux + t * ex - mx, uy + t * ey - my
            if dx * dx + dy * dy <= tol2:
                return False
        if (uy > my) != (vy > my):
            if mx < ux + (my - uy) * (vx - ux) / (vy - uy):
                odd = not odd
    return odd


@numba.njit(cache=True, nogil=True)
def _sign(o, t):
    if o > t:
        return 1
    if o < -t:
        return -1
    return 0


@numba.njit(cache=True, nogil=True)
def blocked(a, b, u, v, tol, out):
    """Fill out[i] = segment a_i-b_i meets the interior bounded by edges u_j-v_j."""
    n_edges = u.shape[0]
    ts = np.empty(n_edges + 1)
    for i in range(a.shape[0]):
        ax, ay, bx, by = a[i, 0], a[i, 1], b[i, 0], b[i, 1]
        dx, dy = bx - ax, by - ay
        len_d = math.hypot(dx, dy)
        if len_d <= tol:
            out[i] = _strictly_inside(ax, ay, u, v, tol)
            continue
        lo_x, hi_x = min(ax, bx) - tol, max(ax, bx) + tol
        lo_y, hi_y = min(ay, by) - tol, max(ay, by) + tol
        t_ab = tol * len_d
        t_tol = tol / len_d
        n_t = 0
        hit = False
        for j in range(n_edges):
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
                if t_u > t_tol and t_u < 1.0 - t_tol:
                    ts[n_t] = t_u
                    n_t += 1
        if not hit:
            if n_t == 0:
                hit = _strictly_inside(0.5 * (ax + bx), 0.5 * (ay + by), u, v, tol)
            else:
                for k in range(1, n_t):               # insertion sort: few contacts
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
                        if _strictly_inside(ax + tm * dx, ay + tm * dy, u, v, tol):
                            hit = True
                            break
                    prev = nxt
        out[i] = hit
