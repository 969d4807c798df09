"""
Compiled (numba) twins of the geometry predicates, the ray caster and the escape kernels.

Loaded only through :mod:`tracker_planner.geometry.kernels` (importing numba and
loading the cached machine code costs ~1.2 s of CPU).  Every function here makes
exactly the decisions of its numpy twin (``predicates``, ``raycast``,
``strategies.max_escape_time``), with the same formulas in the same order, so the two
agree bit for bit (checked by the parity test).  Compiled on first use and
cached on disk (``__pycache__``).

The segment predicates take the obstacle edges as the blocker tuple of
:attr:`tracker_planner.geometry.obstacles.Obstacles.blocker`: the union's
boundary edges u_j -> v_j, the tolerance and a uniform-grid edge index
(x0, y0, cell_w, cell_h, gx, gy, start, items) with a finer status raster (-1: an
edge passes near the cell; else 1 inside, 0 outside, uniform over the cell).
"""

import math

import numba
import numpy as np

MAX_CELLS = 16      # beyond this many bounding-box cells, visit only the crossed cells
BRUTE_EDGES = 64    # up to this many edges a segment tests them all (the index costs more)


@numba.njit(cache=True, nogil=True)
def _sign(o, t):
    if o > t:
        return 1
    if o < -t:
        return -1
    return 0


@numba.njit(cache=True, nogil=True)
def _cell(x, x0, cw, g):
    f = math.floor((x - x0) / cw)          # clamp as a float: no int overflow
    if f <= 0.0:
        return 0
    if f >= g - 1:
        return g - 1
    return int(f)


@numba.njit(cache=True, nogil=True)
def pseg(px, py, ax, ay, bx, by):
    """Return the distance from point p to segment a-b (twin of ``predicates._pseg``)."""
    dx, dy = bx - ax, by - ay
    L2 = dx * dx + dy * dy
    t = 0.0 if L2 <= 0 else ((px - ax) * dx + (py - ay) * dy) / L2
    t = min(max(t, 0.0), 1.0)
    cx, cy = ax + t * dx - px, ay + t * dy - py
    return math.sqrt(cx * cx + cy * cy)


@numba.njit(cache=True, nogil=True)
def _inside_slow(mx, my, u, v, tol, x0, y0, cw, ch, gx, gy, start, items):
    """Return whether (mx, my) lies in the region's interior, farther than tol from its edges."""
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
    # even-odd along the cell row to the right; an edge's crossing counts only in the
    # cell that holds the crossing point, so no edge counts twice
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


# The per-segment and per-point tests below are written out inside the batch loops: a
# call of a compiled function with array arguments costs reference counting on every
# array (~80 ns), several times the test itself.  The status raster answers the inside
# test at once for the cells no edge comes near; the others take _inside_slow.

@numba.njit(cache=True, nogil=True)
def inside_points(pts, u, v, tol, x0, y0, cw, ch, gx, gy, start, items, status, out):
    """Fill out[i]: point i lies strictly inside the obstacles (beyond tol from the edges)."""
    sy, sx = status.shape
    sfx, sfy = sx / (gx * cw), sy / (gy * ch)
    for i in range(pts.shape[0]):
        mx, my = pts[i, 0], pts[i, 1]
        fx, fy = (mx - x0) * sfx, (my - y0) * sfy
        if not (fx >= 0.0 and fy >= 0.0 and fx < sx and fy < sy):
            out[i] = False                # outside the edges' (grown) bounding box
            continue
        st = status[int(fy), int(fx)]
        if st >= 0:                       # no edge near this cell: its status is uniform
            out[i] = st == 1
        else:
            out[i] = _inside_slow(mx, my, u, v, tol, x0, y0, cw, ch, gx, gy, start, items)


@numba.njit(cache=True, nogil=True)
def near_edges(pts_a, pts_b, grow, u, v):
    """Return the ids of the edges whose bounding box meets that of all points (grown)."""
    lo_x = min(pts_a[:, 0].min(), pts_b[:, 0].min()) - grow
    hi_x = max(pts_a[:, 0].max(), pts_b[:, 0].max()) + grow
    lo_y = min(pts_a[:, 1].min(), pts_b[:, 1].min()) - grow
    hi_y = max(pts_a[:, 1].max(), pts_b[:, 1].max()) + grow
    out = np.empty(u.shape[0], dtype=np.int64)
    n = 0
    for j in range(u.shape[0]):
        ux, uy, vx, vy = u[j, 0], u[j, 1], v[j, 0], v[j, 1]
        if not (max(ux, vx) < lo_x or min(ux, vx) > hi_x or max(uy, vy) < lo_y
                or min(uy, vy) > hi_y):
            out[n] = j
            n += 1
    return out[:n]


@numba.njit(cache=True, nogil=True)
def _blocked_into(a, b, r, u, v, tol, x0, y0, cw, ch, gx, gy, start, items, status, cand, ts,
                  out):  # noqa: C901 - one pass over the candidate edges per segment
    """
    Set out[i] where out[i] is True: segment a_i-b_i is blocked (a may be (1, 2): one start).

    The rule of ``predicates``: blocked iff it properly crosses an edge, or the
    midpoint of a sub-segment between consecutive vertex contacts lies strictly
    inside; with r > 0 also iff some edge is nearer than r - tol.  With at most
    ``BRUTE_EDGES`` edges the edges ``cand`` are tested (those that can come near;
    see :func:`near_edges`), otherwise the index finds them.  ``ts`` is scratch
    space of at least len(items) + 1 floats.
    """
    one = a.shape[0] == 1
    brute = u.shape[0] <= BRUTE_EDGES
    sy, sx = status.shape
    sfx, sfy = sx / (gx * cw), sy / (gy * ch)
    grow = tol if r <= 0.0 else r + tol
    near = r - tol
    for i in range(b.shape[0]):
        if not out[i]:
            continue
        ia = 0 if one else i
        ax, ay, bx, by = a[ia, 0], a[ia, 1], b[i, 0], b[i, 1]
        dx, dy = bx - ax, by - ay
        len_d = math.sqrt(dx * dx + dy * dy)
        degenerate = len_d <= tol
        lo_x, hi_x = min(ax, bx) - grow, max(ax, bx) + grow
        lo_y, hi_y = min(ay, by) - grow, max(ay, by) + grow
        len_s = len_d if len_d > tol else 1.0
        t_ab = tol * len_s
        n_t = 0
        hit = False
        if brute:                         # few edges: one pass over the candidates
            ix0, ix1, iy0, iy1 = 0, 0, 0, 0
            small = True
        else:
            ix0, ix1 = _cell(lo_x, x0, cw, gx), _cell(hi_x, x0, cw, gx)
            iy0, iy1 = _cell(lo_y, y0, ch, gy), _cell(hi_y, y0, ch, gy)
            small = (ix1 - ix0 + 1) * (iy1 - iy0 + 1) <= MAX_CELLS
        for col in range(ix0, ix1 + 1):
            if small or dx == 0.0:
                r0, r1 = iy0, iy1
            else:
                # the rows the segment (grown) crosses within this column
                xl = max(lo_x, x0 + col * cw - grow)
                xr = min(hi_x, x0 + (col + 1) * cw + grow)
                ya = ay + (xl - ax) * dy / dx
                yb = ay + (xr - ax) * dy / dx
                if ya != ya or yb != yb:           # NaN: cannot happen, be safe
                    r0, r1 = iy0, iy1
                else:
                    r0 = _cell(max(lo_y, min(ya, yb) - 2.0 * grow), y0, ch, gy)
                    r1 = _cell(min(hi_y, max(ya, yb) + 2.0 * grow), y0, ch, gy)
            for row in range(r0, r1 + 1):
                c = row * gx + col
                k0, k1 = (0, cand.shape[0]) if brute else (start[c], start[c + 1])
                for k in range(k0, k1):
                    j = cand[k] if brute else items[k]
                    ux, uy, vx, vy = u[j, 0], u[j, 1], v[j, 0], v[j, 1]
                    if (max(ux, vx) < lo_x or min(ux, vx) > hi_x or max(uy, vy) < lo_y
                            or min(uy, vy) > hi_y):
                        continue
                    o1 = dx * (uy - ay) - dy * (ux - ax)
                    o2 = dx * (vy - ay) - dy * (vx - ax)
                    s1 = _sign(o1, t_ab)
                    s2 = _sign(o2, t_ab)
                    if s1 * s2 < 0:
                        ex, ey = vx - ux, vy - uy
                        t_e = tol * math.hypot(ex, ey)
                        o3 = ex * (ay - uy) - ey * (ax - ux)
                        o4 = ex * (by - uy) - ey * (bx - ux)
                        if _sign(o3, t_e) * _sign(o4, t_e) < 0:
                            hit = True
                            break
                    if r > 0.0:
                        d = min(min(pseg(ax, ay, ux, uy, vx, vy), pseg(bx, by, ux, uy, vx, vy)),
                                min(pseg(ux, uy, ax, ay, bx, by), pseg(vx, vy, ax, ay, bx, by)))
                        if d < near:
                            hit = True
                            break
                    if s1 == 0 and not degenerate:
                        t_u = ((ux - ax) * dx + (uy - ay) * dy) / (len_s * len_s)
                        t_tol = tol / len_s
                        if t_u > t_tol and t_u < 1.0 - t_tol and n_t < ts.shape[0]:
                            ts[n_t] = t_u
                            n_t += 1
                if hit:
                    break
            if hit:
                break
        if not hit:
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
                    if n_t == 0:                  # the same midpoint as the numpy path
                        mx, my = 0.5 * (ax + bx), 0.5 * (ay + by)
                    else:
                        tm = 0.5 * (prev + nxt)
                        mx, my = ax + tm * dx, ay + tm * dy
                    fx, fy = (mx - x0) * sfx, (my - y0) * sfy
                    if fx >= 0.0 and fy >= 0.0 and fx < sx and fy < sy:
                        st = status[int(fy), int(fx)]
                        if st == 1 or (st < 0 and _inside_slow(mx, my, u, v, tol, x0, y0,
                                                               cw, ch, gx, gy, start, items)):
                            hit = True
                            break
                prev = nxt
        out[i] = hit


@numba.njit(cache=True, nogil=True)
def blocked_segments(a, b, r, u, v, tol, x0, y0, cw, ch, gx, gy, start, items, status, out):
    """Fill out[i]: segment a_i-b_i is blocked (see :func:`_blocked_into`) where out[i] is True."""
    if b.shape[0] == 0:
        return
    ts = np.empty(items.shape[0] + 1)
    cand = near_edges(a, b, max(r, 0.0) + tol, u, v)
    _blocked_into(a, b, r, u, v, tol, x0, y0, cw, ch, gx, gy, start, items, status, cand, ts,
                  out)


@numba.njit(cache=True, nogil=True)
def _in_room(x, y, w, h):
    return x >= 0.0 and x <= w and y >= 0.0 and y <= h


@numba.njit(cache=True, nogil=True)
def visible_pairs(views, pts, rmin, rmax, w, h, u, v, tol, x0, y0, cw, ch, gx, gy, start,
                  items, status, out):
    """Set out[i, j]: views_i sees pts_j (both in the room, range in [rmin, rmax], not blocked)."""
    if views.shape[0] == 0 or pts.shape[0] == 0:
        return
    ts = np.empty(items.shape[0] + 1)
    cand = near_edges(views, pts, tol, u, v)
    room_j = np.empty(pts.shape[0], dtype=np.bool_)
    for j in range(pts.shape[0]):
        room_j[j] = _in_room(pts[j, 0], pts[j, 1], w, h)
    row = np.empty(pts.shape[0], dtype=np.bool_)
    ok = np.empty(pts.shape[0], dtype=np.bool_)
    # per view, only the edges whose box meets the box of the view and all the points
    p_lo_x, p_hi_x = pts[:, 0].min() - tol, pts[:, 0].max() + tol
    p_lo_y, p_hi_y = pts[:, 1].min() - tol, pts[:, 1].max() + tol
    vcand = np.empty(cand.shape[0], dtype=np.int64)
    for i in range(views.shape[0]):
        vx, vy = views[i, 0], views[i, 1]
        room_i = _in_room(vx, vy, w, h)
        for j in range(pts.shape[0]):
            d = math.hypot(pts[j, 0] - vx, pts[j, 1] - vy)
            row[j] = room_i and room_j[j] and d >= rmin and d <= rmax
        ok[:] = row
        lo_x, hi_x = min(p_lo_x, vx - tol), max(p_hi_x, vx + tol)
        lo_y, hi_y = min(p_lo_y, vy - tol), max(p_hi_y, vy + tol)
        n = 0
        for k in range(cand.shape[0]):
            j = cand[k]
            if not (max(u[j, 0], v[j, 0]) < lo_x or min(u[j, 0], v[j, 0]) > hi_x
                    or max(u[j, 1], v[j, 1]) < lo_y or min(u[j, 1], v[j, 1]) > hi_y):
                vcand[n] = j
                n += 1
        _blocked_into(views[i:i + 1], pts, 0.0, u, v, tol, x0, y0, cw, ch, gx, gy, start, items,
                      status, vcand[:n], ts, row)
        for j in range(pts.shape[0]):
            out[i, j] = ok[j] and not row[j]


@numba.njit(cache=True, nogil=True)
def reach_max(ends, grid, value, reach, out):
    """Set out[n, p] = max(0, max of value[g, p] over grid_g within reach of ends_n)."""
    for n in range(ends.shape[0]):
        for p in range(value.shape[1]):
            out[n, p] = 0.0
        for g in range(grid.shape[0]):
            if math.hypot(ends[n, 0] - grid[g, 0], ends[n, 1] - grid[g, 1]) <= reach:
                for p in range(value.shape[1]):
                    if value[g, p] > out[n, p]:
                        out[n, p] = value[g, p]


# ------------------------------------------------------------------ the ray caster

@numba.njit(cache=True, nogil=True)
def ray(ox, oy, dx, dy, cap, seg_a, seg_b, centres, radii):
    """
    Return (s, index) of the first hit along o + s d, 0 < s <= cap (twin of ``raycast._cast_np``).

    index j < len(seg_a) is segment j, len(seg_a) + c circle c; (cap, -1) when none.
    """
    best = cap
    hit = -1
    n_seg = seg_a.shape[0]
    for j in range(n_seg):
        ex = seg_b[j, 0] - seg_a[j, 0]
        ey = seg_b[j, 1] - seg_a[j, 1]
        den = dx * ey - dy * ex
        if abs(den) <= 1e-12:
            continue
        wx = seg_a[j, 0] - ox
        wy = seg_a[j, 1] - oy
        s = (wx * ey - wy * ex) / den
        if s > 1e-7 and s < best:
            t = (wx * dy - wy * dx) / den
            if t >= -1e-9 and t <= 1.0 + 1e-9:
                best = s
                hit = j
    for c in range(centres.shape[0]):
        mx = ox - centres[c, 0]
        my = oy - centres[c, 1]
        bb = dx * mx + dy * my
        cc = mx * mx + my * my - radii[c] * radii[c]
        if cc <= 0.0:
            s = 0.0
        else:
            disc = bb * bb - cc
            if disc < 0.0:
                continue
            s = -bb - math.sqrt(disc)
            if s < 0.0:
                continue
        if s < best:
            best = s
            hit = n_seg + c
    return best, hit


@numba.njit(cache=True, nogil=True)
def cast(origins, dirs, cap, seg_a, seg_b, centres, radii, out_s, out_hit):
    """Fill out_s / out_hit with :func:`ray` for every ray i (origin i, direction i, cap i)."""
    for i in range(dirs.shape[0]):
        out_s[i], out_hit[i] = ray(origins[i, 0], origins[i, 1], dirs[i, 0], dirs[i, 1], cap[i],
                                   seg_a, seg_b, centres, radii)


# ------------------------------------------------------------------ escape boundaries

@numba.njit(cache=True, nogil=True)
def gaps(q, vert, prev, nxt, seg_a, seg_b, rmin, rmax, u, v, tol, x0, y0, cw, ch, gx, gy,
         start, items, status, u_out, length, delta, valid):
    """Fill the occlusion gaps of each viewpoint (see ``max_escape_time.occlusion_gaps``)."""
    ts = np.empty(items.shape[0] + 1)
    cand = np.arange(u.shape[0])
    centres = np.zeros((0, 2))
    radii = np.zeros(0)
    nv = vert.shape[0]
    todo = np.empty(nv, dtype=np.bool_)
    seen = np.empty(nv, dtype=np.bool_)
    for i in range(q.shape[0]):
        qx, qy = q[i, 0], q[i, 1]
        for k in range(nv):
            vx, vy = vert[k, 0], vert[k, 1]
            rx, ry = vx - qx, vy - qy
            dl = np.sqrt(rx * rx + ry * ry)
            delta[i, k] = dl
            valid[i, k] = False
            length[i, k] = 0.0
            todo[k] = False
            if dl <= 1e-9 or dl > rmax or dl < rmin:
                continue
            ux, uy = rx / dl, ry / dl
            u_out[i, k, 0] = ux
            u_out[i, k, 1] = uy
            pvx, pvy = prev[k, 0] - vx, prev[k, 1] - vy
            nvx, nvy = nxt[k, 0] - vx, nxt[k, 1] - vy
            s1 = ux * pvy - uy * pvx
            s2 = ux * nvy - uy * nvx
            t = 1e-9 * (1.0 + dl)
            z1 = abs(s1) <= t
            z2 = abs(s2) <= t
            tangent = False
            if not z1 and not z2:
                tangent = s1 * s2 > 0
            elif z1 and not z2:
                tangent = pvx * ux + pvy * uy < 0
            elif z2 and not z1:
                tangent = nvx * ux + nvy * uy < 0
            todo[k] = tangent
        seen[:] = todo
        _blocked_into(q[i:i + 1], vert, 0.0, u, v, tol, x0, y0, cw, ch, gx, gy, start, items,
                      status, cand, ts, seen)
        for k in range(nv):
            if not todo[k] or seen[k]:
                continue
            L, _ = ray(vert[k, 0], vert[k, 1], u_out[i, k, 0], u_out[i, k, 1],
                       rmax - delta[i, k], seg_a, seg_b, centres, radii)
            L = max(L, 0.0)
            if L > 1e-9:
                length[i, k] = L
                valid[i, k] = True


@numba.njit(cache=True, nogil=True)
def escape(q, t, vert, uu, length, delta, valid, width, height, rmin, rmax, rt, n_circle,
           u, v, tol, x0, y0, cw, ch, gx, gy, start, items, status, vis, gap_m, lever, outer,
           circ_ok):  # noqa: C901
    """Fill visibility and escape distances per (viewpoint, target point)."""
    ts = np.empty(items.shape[0] + 1)
    cand = np.arange(u.shape[0])
    two_pi = 2.0 * np.pi
    finite = rmax < 1e300
    n_t = t.shape[0]
    circ = np.empty((n_circle, 2))
    c_ok = np.empty(n_circle, dtype=np.bool_)
    radial = np.empty((n_t, 2))
    r_ok = np.empty(n_t, dtype=np.bool_)
    v_ok = np.empty(n_t, dtype=np.bool_)
    blocked_r = np.empty(n_t, dtype=np.bool_)
    room_t = np.empty(n_t, dtype=np.bool_)
    for j in range(n_t):
        room_t[j] = _in_room(t[j, 0], t[j, 1], width, height)
    for i in range(q.shape[0]):
        qx, qy = q[i, 0], q[i, 1]
        room_i = _in_room(qx, qy, width, height)
        if finite:
            for c in range(n_circle):
                ang = two_pi * (c + 0.5) / n_circle
                cx, cy = qx + rmax * np.cos(ang), qy + rmax * np.sin(ang)
                circ[c, 0] = cx
                circ[c, 1] = cy
                c_ok[c] = cx >= rt and cy >= rt and cx <= width - rt and cy <= height - rt
                circ_ok[i, c] = c_ok[c]
            _blocked_into(q[i:i + 1], circ, 0.0, u, v, tol, x0, y0, cw, ch, gx, gy, start, items,
                          status, cand, ts, c_ok)
            for c in range(n_circle):
                circ_ok[i, c] = circ_ok[i, c] and not c_ok[c]
        for j in range(n_t):
            tx, ty = t[j, 0], t[j, 1]
            rx, ry = tx - qx, ty - qy
            dist = np.sqrt(rx * rx + ry * ry)
            dh = math.hypot(rx, ry)               # the predicates' distance
            vis[i, j] = room_i and room_t[j] and dh >= rmin and dh <= rmax
            v_ok[j] = vis[i, j]
            r_ok[j] = False
            if finite and dist > 1e-12:
                px, py = qx + rmax * rx / dist, qy + rmax * ry / dist
                radial[j, 0] = px
                radial[j, 1] = py
                r_ok[j] = px >= rt and py >= rt and px <= width - rt and py <= height - rt
            else:
                radial[j, 0] = tx
                radial[j, 1] = ty
        _blocked_into(q[i:i + 1], t, 0.0, u, v, tol, x0, y0, cw, ch, gx, gy, start, items,
                      status, cand, ts, v_ok)
        blocked_r[:] = r_ok
        _blocked_into(t, radial, 0.0, u, v, tol, x0, y0, cw, ch, gx, gy, start, items, status,
                      cand, ts, blocked_r)
        for j in range(n_t):
            vis[i, j] = vis[i, j] and not v_ok[j]
            tx, ty = t[j, 0], t[j, 1]
            rx, ry = tx - qx, ty - qy
            dist = np.sqrt(rx * rx + ry * ry)
            best, blev = np.inf, 0.0
            for k in range(vert.shape[0]):
                if not valid[i, k]:
                    continue
                vx, vy = vert[k, 0], vert[k, 1]
                ux, uy = uu[i, k, 0], uu[i, k, 1]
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
                if r_ok[j] and not blocked_r[j]:
                    ob = min(ob, rmax - dist)
            outer[i, j] = max(ob, 0.0)


# ------------------------------------------------------------------ warm-up

def warm(_module=None) -> None:
    """Call every kernel once with the argument types the wrappers pass (loads the cache)."""
    sq = np.array([[1.0, 1.0], [2.0, 1.0], [2.0, 2.0], [1.0, 2.0]])
    a, b = sq, np.roll(sq, -1, axis=0)
    start = np.array([0, 4], dtype=np.int64)
    items = np.arange(4, dtype=np.int64)
    blk = (a, b, 1e-9, 0.0, 0.0, 3.0, 3.0, 1, 1, start, items,
           np.full((2, 2), -1, dtype=np.int8))
    pts = np.array([[0.5, 0.5], [1.5, 1.5]])
    f2 = np.zeros((2, 2))
    inside_points(pts, *blk, np.zeros(2, dtype=np.bool_))
    blocked_segments(pts, pts[::-1].copy(), 0.1, *blk, np.ones(2, dtype=np.bool_))
    visible_pairs(pts, pts, 0.0, 3.0, 3.0, 3.0, *blk, np.zeros((2, 2), dtype=np.bool_))
    reach_max(pts, pts, f2, 1.0, np.zeros((2, 2)))
    cast(pts, np.array([[1.0, 0.0], [0.0, 1.0]]), np.ones(2), a, b, pts, np.ones(2),
         np.zeros(2), np.zeros(2, dtype=np.int64))
    n, nv = 2, len(sq)
    uu = np.zeros((n, nv, 2))
    length, delta = np.zeros((n, nv)), np.zeros((n, nv))
    valid = np.zeros((n, nv), dtype=np.bool_)
    gaps(pts, sq, np.roll(sq, 1, axis=0), b, a, b, 0.1, 2.0, *blk, uu, length, delta, valid)
    escape(pts, f2, sq, uu, length, delta, valid, 3.0, 3.0, 0.1, 2.0, 0.1, 4, *blk,
           np.zeros((n, 2), dtype=np.bool_), np.zeros((n, 2)), np.zeros((n, 2)),
           np.zeros((n, 2)), np.zeros((n, 4), dtype=np.bool_))
