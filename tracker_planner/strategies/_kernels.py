"""
Numba kernels of ``strategies.geometry`` and ``strategies.max_escape_time`` (compiled, cached).

Imported only through ``geometry.kernels()``: importing numba and loading the
cached machine code costs ~1.2 s of CPU, so a (re)starting planner node decides
with the numpy paths of the same predicates first and loads this module in the
background (tracking must resume within 2 s of a restart).  Each kernel
makes exactly the decisions of its numpy twin in geometry.py / max_escape_time.py.
"""

import math

import numba
import numpy as np

_EPS = 1e-9


@numba.njit(cache=True, nogil=True)
def blocked_kernel(p, q, a, b, out):  # pragma: no cover - compiled
    """Set out[i]: segment p_i-q_i properly crosses an edge a_j-b_j."""
    m = p.shape[0]
    e = a.shape[0]
    for i in range(m):
        px, py = p[i, 0], p[i, 1]
        dx, dy = q[i, 0] - px, q[i, 1] - py
        hit = False
        for j in range(e):
            ax, ay = a[j, 0], a[j, 1]
            ex, ey = b[j, 0] - ax, b[j, 1] - ay
            o1 = dx * (ay - py) - dy * (ax - px)
            o2 = dx * (ay + ey - py) - dy * (ax + ex - px)
            tol = _EPS * (abs(dx) + abs(dy) + 1.0) * (abs(ex) + abs(ey) + 1.0)
            tol2 = tol * tol
            if o1 * o2 < -tol2:
                o3 = ex * (py - ay) - ey * (px - ax)
                o4 = ex * (py + dy - ay) - ey * (px + dx - ax)
                if o3 * o4 < -tol2:
                    hit = True
                    break
        out[i] = hit


@numba.njit(cache=True, nogil=True)
def inside_kernel(pts, a, b, counts, out):  # pragma: no cover - compiled
    """Set out[i]: point i is inside some polygon (even-odd; polygons as edge runs)."""
    for i in range(pts.shape[0]):
        x, y = pts[i, 0], pts[i, 1]
        start = 0
        for n in counts:
            crossings = 0
            for j in range(start, start + n):
                ay, by = a[j, 1], b[j, 1]
                if (ay > y) != (by > y):
                    xint = a[j, 0] + (y - ay) * (b[j, 0] - a[j, 0]) / (by - ay)
                    if x < xint:
                        crossings += 1
            start += n
            if crossings % 2 == 1:
                out[i] = True
                break


@numba.njit(cache=True, nogil=True)
def pseg(px, py, ax, ay, bx, by):  # pragma: no cover - compiled
    """Return the distance from point p to segment a-b."""
    dx, dy = bx - ax, by - ay
    L2 = dx * dx + dy * dy
    t = 0.0 if L2 <= 0 else ((px - ax) * dx + (py - ay) * dy) / L2
    t = min(max(t, 0.0), 1.0)
    cx, cy = ax + t * dx - px, ay + t * dy - py
    return np.sqrt(cx * cx + cy * cy)


@numba.njit(cache=True, nogil=True)
def free_kernel(a, b, ea, eb, r, out):  # pragma: no cover - compiled
    """Clear out[i] where the disk of radius r swept along a_i-b_i meets an edge."""
    for i in range(a.shape[0]):
        if not out[i]:
            continue
        px, py, qx, qy = a[i, 0], a[i, 1], b[i, 0], b[i, 1]
        dx, dy = qx - px, qy - py
        for j in range(ea.shape[0]):
            ax, ay, bx, by = ea[j, 0], ea[j, 1], eb[j, 0], eb[j, 1]
            ex, ey = bx - ax, by - ay
            o1 = dx * (ay - py) - dy * (ax - px)
            o2 = dx * (by - py) - dy * (bx - px)
            o3 = ex * (py - ay) - ey * (px - ax)
            o4 = ex * (qy - ay) - ey * (qx - ax)
            tol = 1e-9 * (abs(dx) + abs(dy) + 1.0) * (abs(ex) + abs(ey) + 1.0)
            if o1 * o2 < -tol * tol and o3 * o4 < -tol * tol:
                out[i] = False
                break
            if r > 0:
                d = min(min(pseg(px, py, ax, ay, bx, by), pseg(qx, qy, ax, ay, bx, by)),
                        min(pseg(ax, ay, px, py, qx, qy), pseg(bx, by, px, py, qx, qy)))
                if d < r - 1e-9:
                    out[i] = False
                    break


@numba.njit(cache=True, nogil=True)
def ray_kernel(o, u, cap, a, b, width, height, out):  # pragma: no cover - compiled
    """Set out[i]: distance along ray o_i + s u_i to the first edge or wall (<= cap_i)."""
    for i in range(o.shape[0]):
        out[i] = ray(o[i, 0], o[i, 1], u[i, 0], u[i, 1], cap[i], a, b, width, height)


@numba.njit(cache=True, nogil=True)
def seg_blocked(px, py, qx, qy, a, b):  # pragma: no cover - compiled
    """Return True when segment p-q properly crosses an edge a_j-b_j."""
    dx, dy = qx - px, qy - py
    for j in range(a.shape[0]):
        ax, ay = a[j, 0], a[j, 1]
        ex, ey = b[j, 0] - ax, b[j, 1] - ay
        o1 = dx * (ay - py) - dy * (ax - px)
        o2 = dx * (ay + ey - py) - dy * (ax + ex - px)
        tol = 1e-9 * (abs(dx) + abs(dy) + 1.0) * (abs(ex) + abs(ey) + 1.0)
        if o1 * o2 < -tol * tol:
            o3 = ex * (py - ay) - ey * (px - ax)
            o4 = ex * (py + dy - ay) - ey * (px + dx - ax)
            if o3 * o4 < -tol * tol:
                return True
    return False


@numba.njit(cache=True, nogil=True)
def visible_pairs_kernel(views, pts, a, b, rmin, rmax, out):  # pragma: no cover - compiled
    """Set out[i, j]: pts_j within [rmin, rmax] of views_i and not occluded (guard._visible)."""
    for i in range(views.shape[0]):
        vx, vy = views[i, 0], views[i, 1]
        for j in range(pts.shape[0]):
            qx, qy = pts[j, 0], pts[j, 1]
            d = math.hypot(qx - vx, qy - vy)
            out[i, j] = rmin <= d <= rmax and not seg_blocked(vx, vy, qx, qy, a, b)


@numba.njit(cache=True, nogil=True)
def reach_max_kernel(ends, grid, value, reach, out):  # pragma: no cover - compiled
    """Set out[n, p] = max(0, max of value[g, p] over grid_g within reach of ends_n)."""
    for n in range(ends.shape[0]):
        for p in range(value.shape[1]):
            out[n, p] = 0.0
        for g in range(grid.shape[0]):
            if math.hypot(ends[n, 0] - grid[g, 0], ends[n, 1] - grid[g, 1]) <= reach:
                for p in range(value.shape[1]):
                    if value[g, p] > out[n, p]:
                        out[n, p] = value[g, p]


@numba.njit(cache=True, nogil=True)
def ray(ox, oy, ux, uy, cap, a, b, width, height):  # pragma: no cover - compiled
    """Return the distance along one ray to the first edge or wall (<= cap, >= 0)."""
    best = cap
    if ux > 1e-12:
        best = min(best, (width - ox) / ux)
    elif ux < -1e-12:
        best = min(best, -ox / ux)
    if uy > 1e-12:
        best = min(best, (height - oy) / uy)
    elif uy < -1e-12:
        best = min(best, -oy / uy)
    for j in range(a.shape[0]):
        ax, ay = a[j, 0], a[j, 1]
        ex, ey = b[j, 0] - ax, b[j, 1] - ay
        den = ux * ey - uy * ex
        if abs(den) <= 1e-12:
            continue
        wx, wy = ax - ox, ay - oy
        s = (wx * ey - wy * ex) / den
        t = (wx * uy - wy * ux) / den
        if s > 1e-7 and s < best and t >= -1e-9 and t <= 1.0 + 1e-9:
            best = s
    return max(best, 0.0)


@numba.njit(cache=True, nogil=True)
def gaps_kernel(q, vert, prev, nxt, a, b, width, height, rmin, rmax,
                u_out, length, delta, valid):  # pragma: no cover - compiled
    """Fill the occlusion gaps of each viewpoint (see escape.occlusion_gaps)."""
    for i in range(q.shape[0]):
        qx, qy = q[i, 0], q[i, 1]
        for k in range(vert.shape[0]):
            vx, vy = vert[k, 0], vert[k, 1]
            rx, ry = vx - qx, vy - qy
            dl = np.sqrt(rx * rx + ry * ry)
            delta[i, k] = dl
            valid[i, k] = False
            length[i, k] = 0.0
            if dl <= 1e-9 or dl > rmax or dl < rmin:
                continue
            ux, uy = rx / dl, ry / dl
            u_out[i, k, 0] = ux
            u_out[i, k, 1] = uy
            pvx, pvy = prev[k, 0] - vx, prev[k, 1] - vy
            nvx, nvy = nxt[k, 0] - vx, nxt[k, 1] - vy
            s1 = ux * pvy - uy * pvx
            s2 = ux * nvy - uy * nvx
            tol = 1e-9 * (1.0 + dl)
            z1 = abs(s1) <= tol
            z2 = abs(s2) <= tol
            tangent = False
            if not z1 and not z2:
                tangent = s1 * s2 > 0
            elif z1 and not z2:
                tangent = pvx * ux + pvy * uy < 0
            elif z2 and not z1:
                tangent = nvx * ux + nvy * uy < 0
            if not tangent or seg_blocked(qx, qy, vx, vy, a, b):
                continue
            L = ray(vx, vy, ux, uy, rmax - dl, a, b, width, height)
            if L > 1e-9:
                length[i, k] = L
                valid[i, k] = True


@numba.njit(cache=True, nogil=True)
def escape_kernel(q, t, vert, u, length, delta, valid, a, b, width, height, rmin, rmax,
                  rt, n_circle, vis, gap_m, lever, outer,
                  circ_ok):  # pragma: no cover - compiled
    """Fill visibility and escape distances per (viewpoint, target point)."""
    two_pi = 2.0 * np.pi
    finite = rmax < 1e300
    for i in range(q.shape[0]):
        qx, qy = q[i, 0], q[i, 1]
        if finite:
            for c in range(n_circle):
                ang = two_pi * (c + 0.5) / n_circle
                cx, cy = qx + rmax * np.cos(ang), qy + rmax * np.sin(ang)
                circ_ok[i, c] = (cx >= rt and cy >= rt and cx <= width - rt
                                 and cy <= height - rt and not seg_blocked(qx, qy, cx, cy, a, b))
        for j in range(t.shape[0]):
            tx, ty = t[j, 0], t[j, 1]
            rx, ry = tx - qx, ty - qy
            dist = np.sqrt(rx * rx + ry * ry)
            vis[i, j] = dist >= rmin and dist <= rmax and not seg_blocked(qx, qy, tx, ty, a, b)
            best, blev = np.inf, 0.0
            for k in range(vert.shape[0]):
                if not valid[i, k]:
                    continue
                vx, vy = vert[k, 0], vert[k, 1]
                ux, uy = u[i, k, 0], u[i, k, 1]
                rho = (tx - vx) * ux + (ty - vy) * uy
                rho = min(max(rho, 0.0), length[i, k])
                nx_, ny_ = vx + rho * ux - tx, vy + rho * uy - ty
                dg = np.sqrt(nx_ * nx_ + ny_ * ny_)
                if dg < best:
                    best = dg
                    blev = rho / max(delta[i, k], 1e-9)
            gap_m[i, j] = best
            lever[i, j] = blev
            ob = np.inf
            if finite:
                for c in range(n_circle):
                    if circ_ok[i, c]:
                        ang = two_pi * (c + 0.5) / n_circle
                        cx, cy = qx + rmax * np.cos(ang) - tx, qy + rmax * np.sin(ang) - ty
                        ob = min(ob, np.sqrt(cx * cx + cy * cy))
                if dist > 1e-12:
                    px, py = qx + rmax * rx / dist, qy + rmax * ry / dist
                    if (px >= rt and py >= rt and px <= width - rt and py <= height - rt
                            and not seg_blocked(tx, ty, px, py, a, b)):
                        ob = min(ob, rmax - dist)
            outer[i, j] = max(ob, 0.0)
