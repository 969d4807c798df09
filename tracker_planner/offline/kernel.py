"""
Bellman backup kernels for eq. (3) with bilinear interpolation.

For a fixed action the successor of every node is the node shifted by the
same displacement, so interpolating L*_{k+1} at all successors is a weighted
sum of (at most) four shifted slices of one padded array.  ``backup_numba``
fuses all actions of one row into a single pass (cache-resident rows, SIMD
inner loops); ``backup_numpy`` is the plain per-action numpy loop kept as the
baseline for the benchmark and as a cross-check in the tests.

+inf rule: a successor whose interpolation stencil has a positive weight on
an infinite node (obstacle, or unreachable) is itself +inf.  Zero-weight
stencil nodes are skipped, so an exact node hit is never poisoned by an
obstacle next to it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

_SNAP = 1e-9   # shifts within this many cells of an integer are integers


@dataclass(frozen=True)
class Stencil:
    """
    Per-action interpolation stencils, in grid cells.

    ``fy``/``fx`` floor shifts, ``w`` weights (A, 4) for the nodes
    (fy, fx), (fy, fx+1), (fy+1, fx), (fy+1, fx+1); ``kind`` 0 exact node,
    1 x-fraction only, 2 y-fraction only, 3 both; ``pad`` the margin a padded
    array needs.
    """

    fy: np.ndarray
    fx: np.ndarray
    w: np.ndarray
    kind: np.ndarray
    pad: int


def make_stencil(displacements: np.ndarray, resolution: float) -> Stencil:
    """Return the stencils of displacements (A, 2) in world units on a grid of this size."""
    s = np.asarray(displacements, dtype=float) / resolution
    near = np.round(s)
    s = np.where(np.abs(s - near) < _SNAP, near, s)
    fl = np.floor(s)
    tx, ty = s[:, 0] - fl[:, 0], s[:, 1] - fl[:, 1]
    w = np.stack([(1 - ty) * (1 - tx), (1 - ty) * tx, ty * (1 - tx), ty * tx], axis=1)
    kind = (tx > 0).astype(np.int64) + 2 * (ty > 0).astype(np.int64)
    pad = int(np.max(np.abs(fl))) + 2 if len(fl) else 1
    return Stencil(fy=fl[:, 1].astype(np.int64), fx=fl[:, 0].astype(np.int64),
                   w=np.ascontiguousarray(w), kind=kind, pad=pad)


def pad_edge(values: np.ndarray, pad: int) -> np.ndarray:
    """Return the array padded by ``pad`` cells replicating its border (clamped lookup)."""
    return np.pad(values, pad, mode='edge')


# fastmath stays off: the policy evaluation below must reproduce these sums bit for bit.
@numba.njit(cache=True, nogil=True)
def _backup_rows(padded, pad, fy, fx, w, kind, cost, allowed, stage_cost, out,
                 policy, none):  # noqa: C901
    ny, nx = out.shape
    n_act = cost.shape[0]
    best = np.empty(nx, dtype=out.dtype)
    arg = np.empty(nx, dtype=np.int32)
    for iy in range(ny):
        for ix in range(nx):
            best[ix] = np.inf
            arg[ix] = 0
        for a in range(n_act):
            r0 = iy + pad + fy[a]
            c0 = pad + fx[a]
            p0 = padded[r0]
            p1 = padded[r0 + 1]
            ok = allowed[a, iy]
            c = cost[a]
            k = kind[a]
            if k == 0:
                for ix in range(nx):
                    v = c + p0[c0 + ix]
                    v = v if ok[ix] != 0 else np.inf
                    better = v < best[ix]
                    best[ix] = v if better else best[ix]
                    arg[ix] = a if better else arg[ix]
            elif k == 1:
                w0, w1 = w[a, 0], w[a, 1]
                for ix in range(nx):
                    v = c + w0 * p0[c0 + ix] + w1 * p0[c0 + ix + 1]
                    v = v if ok[ix] != 0 else np.inf
                    better = v < best[ix]
                    best[ix] = v if better else best[ix]
                    arg[ix] = a if better else arg[ix]
            elif k == 2:
                w0, w2 = w[a, 0], w[a, 2]
                for ix in range(nx):
                    v = c + w0 * p0[c0 + ix] + w2 * p1[c0 + ix]
                    v = v if ok[ix] != 0 else np.inf
                    better = v < best[ix]
                    best[ix] = v if better else best[ix]
                    arg[ix] = a if better else arg[ix]
            else:
                w0, w1, w2, w3 = w[a, 0], w[a, 1], w[a, 2], w[a, 3]
                for ix in range(nx):
                    v = (c + w0 * p0[c0 + ix] + w1 * p0[c0 + ix + 1]
                         + w2 * p1[c0 + ix] + w3 * p1[c0 + ix + 1])
                    v = v if ok[ix] != 0 else np.inf
                    better = v < best[ix]
                    best[ix] = v if better else best[ix]
                    arg[ix] = a if better else arg[ix]
        for ix in range(nx):
            out[iy, ix] = stage_cost[iy, ix] + best[ix]
            policy[iy, ix] = arg[ix] if best[ix] < np.inf else none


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


def backup_numba(next_cost: np.ndarray, stencil: Stencil, cost: np.ndarray,
                 allowed: np.ndarray, stage_cost: np.ndarray,
                 policy: np.ndarray) -> np.ndarray:
    """
    Return L*_k = stage_cost + min_a (cost_a + L*_{k+1}(node + d_a)) over allowed actions.

    ``next_cost`` (ny, nx) float64, ``allowed`` uint8 (A, ny, nx), ``stage_cost``
    (ny, nx) float64 (+inf in obstacles).  Nodes with no allowed action get +inf.
    The minimising action (the first on ties; the dtype's maximum where every
    action is +inf) is written to ``policy`` (ny, nx), an unsigned integer
    array with room for A + 1 values.
    """
    dtype = next_cost.dtype
    out = np.empty_like(next_cost)
    padded = pad_edge(next_cost, stencil.pad)
    _backup_rows(padded, stencil.pad, stencil.fy, stencil.fx, stencil.w.astype(dtype),
                 stencil.kind, np.asarray(cost, dtype=dtype), allowed,
                 stage_cost.astype(dtype, copy=False), out, policy,
                 np.iinfo(policy.dtype).max)
    return out


def evaluate_policy(next_cost: np.ndarray, stencil: Stencil, cost: np.ndarray,
                    policy: np.ndarray, stage_cost: np.ndarray) -> np.ndarray:
    """
    Return stage_cost + cost_pi + L*_{k+1}(node + d_pi) for the stored policy pi.

    With the policy written by :func:`backup_numba` this reproduces L*_k bit for
    bit at 1/A of the cost (one action per node instead of A).
    """
    dtype = next_cost.dtype
    out = np.empty_like(next_cost)
    padded = pad_edge(next_cost, stencil.pad)
    _evaluate_rows(padded, stencil.pad, stencil.fy, stencil.fx, stencil.w.astype(dtype),
                   stencil.kind, np.asarray(cost, dtype=dtype), policy,
                   stage_cost.astype(dtype, copy=False), out,
                   np.iinfo(policy.dtype).max)
    return out


def warm_up() -> None:
    """Load (or compile, the first time) the numba kernel so timings exclude the JIT."""
    st = make_stencil(np.array([[0.0, 0.0], [0.5, 0.25]]), 1.0)
    for ftype in (np.float32, np.float64):
        for itype in (np.uint8, np.uint16):
            pol = np.zeros((3, 3), itype)
            zero = np.zeros((3, 3), ftype)
            cost = backup_numba(zero, st, np.array([0.0, 1.0]),
                                np.ones((2, 3, 3), np.uint8), zero, pol)
            evaluate_policy(cost, st, np.array([0.0, 1.0]), pol, zero)


def backup_numpy(next_cost: np.ndarray, stencil: Stencil, cost: np.ndarray,
                 allowed: np.ndarray, stage_cost: np.ndarray,
                 policy: np.ndarray) -> np.ndarray:
    """Return the same as :func:`backup_numba` with a plain per-action numpy loop."""
    ny, nx = next_cost.shape
    pad = stencil.pad
    padded = pad_edge(next_cost, pad)
    dtype = next_cost.dtype
    best = np.full((ny, nx), np.inf, dtype=dtype)
    policy[...] = np.iinfo(policy.dtype).max
    for a in range(len(cost)):
        r0, c0 = pad + stencil.fy[a], pad + stencil.fx[a]
        q = np.full((ny, nx), cost[a], dtype=dtype)
        for n, (dy, dx) in enumerate(((0, 0), (0, 1), (1, 0), (1, 1))):
            wn = dtype.type(stencil.w[a, n])
            if wn > 0:
                q += wn * padded[r0 + dy:r0 + dy + ny, c0 + dx:c0 + dx + nx]
        q[allowed[a] == 0] = np.inf
        better = q < best
        policy[better] = a
        np.minimum(best, q, out=best)
    return stage_cost.astype(dtype, copy=False) + best


def interpolate(values: np.ndarray, xy: np.ndarray, resolution: float) -> np.ndarray:
    """
    Return bilinear interpolations of node values at points xy (N, 2), same +inf rule.

    Points beyond the outermost nodes are clamped to them (as the padded kernels do).
    """
    ny, nx = values.shape
    g = np.asarray(xy, dtype=float) / resolution - 0.5
    near = np.round(g)
    g = np.where(np.abs(g - near) < _SNAP, near, g)
    gx = np.clip(g[:, 0], 0, nx - 1)
    gy = np.clip(g[:, 1], 0, ny - 1)
    ix = np.minimum(np.floor(gx).astype(np.int64), nx - 1)
    iy = np.minimum(np.floor(gy).astype(np.int64), ny - 1)
    tx, ty = gx - ix, gy - iy
    ix1, iy1 = np.minimum(ix + 1, nx - 1), np.minimum(iy + 1, ny - 1)
    corners = ((iy, ix, (1 - ty) * (1 - tx)), (iy, ix1, (1 - ty) * tx),
               (iy1, ix, ty * (1 - tx)), (iy1, ix1, ty * tx))
    out = np.zeros(len(g))
    for r, c, wn in corners:
        val = values[r, c]
        out += np.where(wn > 0, val, 0.0) * wn
    return out
