"""
The numba versions of the DP kernels (fallback when the compiled ``_ckernel`` is missing).

Loaded only on demand (kernel ``dp`` of :mod:`tracker_planner.geometry.kernels`): importing numba
and loading its cache costs about 0.8 s, most of the command's time.
"""

import numba
import numpy as np


# fastmath stays off: the policy evaluation below must reproduce these sums bit for bit
# (and without it LLVM does not contract to FMA).  The inner loops run over contiguous
# row slices with no mask and no branch, so LLVM vectorises them; blocked (action, node)
# pairs are handled outside the loop by saving and restoring the running minimum there.
@numba.njit(cache=True, nogil=True)
def _backup_rows(padded, pad, fy, fx, w, kind, cost, row_ptr, cols, stage_cost, out,
                 policy, none):  # noqa: C901
    ny, nx = out.shape
    n_act = cost.shape[0]
    best = np.empty(nx, dtype=out.dtype)
    arg = np.empty(nx, dtype=np.int32)
    save_b = np.empty(nx, dtype=out.dtype)
    save_a = np.empty(nx, dtype=np.int32)
    inf = np.inf
    for iy in range(ny):
        srow = stage_cost[iy]
        orow = out[iy]
        prow = policy[iy]
        # only the span of nodes with a finite stage cost can end finite
        lo = 0
        while lo < nx and not srow[lo] < inf:
            lo += 1
        hi = nx
        while hi > lo and not srow[hi - 1] < inf:
            hi -= 1
        for ix in range(lo):
            orow[ix] = inf
            prow[ix] = none
        for ix in range(hi, nx):
            orow[ix] = inf
            prow[ix] = none
        n = hi - lo
        if n == 0:
            continue
        b = best[:n]
        g = arg[:n]
        for j in range(n):
            b[j] = inf
            g[j] = 0
        for a in range(n_act):
            r0 = iy + pad + fy[a]
            c0 = pad + fx[a] + lo
            p0 = padded[r0, c0:c0 + n + 1]
            p1 = padded[r0 + 1, c0:c0 + n + 1]
            s = row_ptr[a, iy]
            e = row_ptr[a, iy + 1]
            m = 0
            for t in range(s, e):
                j = cols[t] - lo
                if 0 <= j < n:
                    save_b[m] = b[j]
                    save_a[m] = g[j]
                    m += 1
            c = cost[a]
            k = kind[a]
            w0 = w[a, 0]
            w1 = w[a, 1]
            w2 = w[a, 2]
            w3 = w[a, 3]
            if k == 0:
                for j in range(n):
                    v = c + p0[j]
                    better = v < b[j]
                    b[j] = v if better else b[j]
                    g[j] = a if better else g[j]
            elif k == 1:
                for j in range(n):
                    v = c + w0 * p0[j] + w1 * p0[j + 1]
                    better = v < b[j]
                    b[j] = v if better else b[j]
                    g[j] = a if better else g[j]
            elif k == 2:
                for j in range(n):
                    v = c + w0 * p0[j] + w2 * p1[j]
                    better = v < b[j]
                    b[j] = v if better else b[j]
                    g[j] = a if better else g[j]
            else:
                for j in range(n):
                    v = c + w0 * p0[j] + w1 * p0[j + 1] + w2 * p1[j] + w3 * p1[j + 1]
                    better = v < b[j]
                    b[j] = v if better else b[j]
                    g[j] = a if better else g[j]
            m = 0
            for t in range(s, e):
                j = cols[t] - lo
                if 0 <= j < n:
                    b[j] = save_b[m]
                    g[j] = save_a[m]
                    m += 1
        for j in range(n):
            orow[lo + j] = srow[lo + j] + b[j]
            prow[lo + j] = g[j] if b[j] < inf else none


@numba.njit(cache=True, nogil=True)
def _evaluate_rows(padded, pad, fy, fx, w, kind, cost, policy, stage_cost, out, none):
    ny, nx = out.shape
    for iy in range(ny):
        for ix in range(nx):
            a = policy[iy, ix]
            if a == none:
                out[iy, ix] = np.inf
                continue
            r0 = iy + pad + fy[a]
            c0 = pad + fx[a] + ix
            c = cost[a]
            k = kind[a]
            if k == 0:
                v = c + padded[r0, c0]
            elif k == 1:
                v = c + w[a, 0] * padded[r0, c0] + w[a, 1] * padded[r0, c0 + 1]
            elif k == 2:
                v = c + w[a, 0] * padded[r0, c0] + w[a, 2] * padded[r0 + 1, c0]
            else:
                v = (c + w[a, 0] * padded[r0, c0] + w[a, 1] * padded[r0, c0 + 1]
                     + w[a, 2] * padded[r0 + 1, c0] + w[a, 3] * padded[r0 + 1, c0 + 1])
            out[iy, ix] = stage_cost[iy, ix] + v
