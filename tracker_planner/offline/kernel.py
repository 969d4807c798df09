"""
Bellman backup kernels for eq. (3) with bilinear interpolation.

For a fixed action the successor of every node is the node shifted by the
same displacement, so interpolating L*_{k+1} at all successors is a weighted
sum of (at most) four shifted slices of one padded array with weights that
are constants of the action.  :class:`CompiledKernel` (C, ``_ckernel.c``,
built by setup.py) and ``backup_numba`` (its fallback, numba) fuse all actions
of one row into a single pass (cache-resident rows, branch-free SIMD inner
loops over contiguous columns, a running minimum and its action); the whole-segment
collision masks enter only as short per-action lists of the blocked nodes
where masking changes anything (:func:`blocked_lists`).  ``backup_numpy`` is
the plain per-action numpy loop kept as the baseline for the benchmark and as
a cross-check in the tests.

+inf rule: a successor whose interpolation stencil has a positive weight on
an infinite node (obstacle, or unreachable) is itself +inf.  Zero-weight
stencil nodes are skipped, so an exact node hit is never poisoned by an
obstacle next to it.

Both compiled forms load through :mod:`tracker_planner.geometry.kernels` (kernels
``c`` and ``dp``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np
from tracker_planner.geometry import kernels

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


@dataclass(frozen=True)
class Blocked:
    """
    Per action and row, the nodes whose own action mask says "blocked".

    CSR layout: the blocked columns of action a in row iy are
    ``cols[row_ptr[a, iy]:row_ptr[a, iy + 1]]``.  Only nodes where masking
    can change the result need to be listed (see :func:`blocked_lists`).
    """

    row_ptr: np.ndarray
    cols: np.ndarray


def blocked_mask(allowed: np.ndarray, stencil: Stencil,
                 always_inf: Optional[np.ndarray] = None) -> np.ndarray:
    """Return bool (A, ny, nx): the pairs :func:`blocked_lists` lists, as a dense mask."""
    n_act, ny, nx = allowed.shape
    blocked = allowed == 0
    if always_inf is not None:
        usable = ~np.asarray(always_inf, dtype=bool)
        pad = stencil.pad
        up = np.pad(usable, pad, mode='edge')
        for a in range(n_act):
            reach = usable.copy()
            r0, c0 = pad + stencil.fy[a], pad + stencil.fx[a]
            for n, (dy, dx) in enumerate(((0, 0), (0, 1), (1, 0), (1, 1))):
                if stencil.w[a, n] > 0:
                    reach &= up[r0 + dy:r0 + dy + ny, c0 + dx:c0 + dx + nx]
            blocked[a] &= reach
    return blocked


def blocked_lists(allowed: np.ndarray, stencil: Stencil,
                  always_inf: Optional[np.ndarray] = None) -> Blocked:
    """
    Return the blocked (action, node) pairs of ``allowed`` (A, ny, nx) as :class:`Blocked`.

    ``always_inf`` (ny, nx), if given, marks nodes where L*_{k+1} is +inf at
    every stage (obstacle nodes).  Pairs whose start is such a node, or whose
    successor stencil has a positive weight on one (clamped lookup, as the
    kernel), get +inf anyway and are left out, so the lists hold only segments
    that cut an obstacle between two usable nodes (a few % of the pairs).
    """
    blocked = blocked_mask(allowed, stencil, always_inf)
    n_act, ny, nx = blocked.shape
    a_idx, iy, ix = np.nonzero(blocked)
    counts = np.bincount(a_idx * ny + iy, minlength=n_act * ny)
    row_ptr = np.zeros(n_act * ny + 1, dtype=np.int64)
    np.cumsum(counts, out=row_ptr[1:])
    starts = row_ptr[:-1].reshape(n_act, ny)
    ptr = np.empty((n_act, ny + 1), dtype=np.int64)
    ptr[:, :ny] = starts
    ptr[:, ny] = row_ptr[ny::ny]
    return Blocked(row_ptr=ptr, cols=ix.astype(np.int64))


def backup_numba(next_cost: np.ndarray, stencil: Stencil, cost: np.ndarray,
                 allowed: Optional[np.ndarray], stage_cost: np.ndarray,
                 policy: np.ndarray, blocked: Optional[Blocked] = None) -> np.ndarray:
    """
    Return L*_k = stage_cost + min_a (cost_a + L*_{k+1}(node + d_a)) over allowed actions.

    ``next_cost`` (ny, nx) float64 or float32, ``allowed`` uint8 (A, ny, nx)
    (or None when ``blocked``, the same masks as :func:`blocked_lists`, is
    given), ``stage_cost`` (ny, nx) (+inf in obstacles).  Nodes with no
    allowed action, or an infinite stage cost, get +inf.  The minimising
    action (the first on ties; the dtype's maximum where the result is +inf
    because every action is, or at nodes outside the row's span of finite
    stage costs) is written to ``policy`` (ny, nx), an unsigned integer array
    with room for A + 1 values.
    """
    dtype = next_cost.dtype
    if blocked is None:
        blocked = blocked_lists(allowed, stencil)
    out = np.empty_like(next_cost)
    padded = pad_edge(next_cost, stencil.pad)
    _numba()._backup_rows(padded, stencil.pad, stencil.fy, stencil.fx,
                          stencil.w.astype(dtype), stencil.kind, np.asarray(cost, dtype=dtype),
                          blocked.row_ptr, blocked.cols, stage_cost.astype(dtype, copy=False),
                          out, policy, np.iinfo(policy.dtype).max)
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
    _numba()._evaluate_rows(padded, stencil.pad, stencil.fy, stencil.fx,
                            stencil.w.astype(dtype), stencil.kind,
                            np.asarray(cost, dtype=dtype), policy,
                            stage_cost.astype(dtype, copy=False), out,
                            np.iinfo(policy.dtype).max)
    return out


def warm_up(precisions=(np.float32, np.float64), policy_types=(np.uint8, np.uint16)) -> None:
    """
    Load (or compile, the first time) the numba kernels so timings exclude the JIT.

    Only the given cost-to-go float types and policy integer types are loaded:
    each specialisation read from the cache costs tens of milliseconds.
    """
    st = make_stencil(np.array([[0.0, 0.0], [0.5, 0.25]]), 1.0)
    for ftype in precisions:
        for itype in policy_types:
            pol = np.zeros((3, 3), itype)
            zero = np.zeros((3, 3), ftype)
            cost = backup_numba(zero, st, np.array([0.0, 1.0]),
                                np.ones((2, 3, 3), np.uint8), zero, pol)
            evaluate_policy(cost, st, np.array([0.0, 1.0]), pol, zero)


def blocked_bits(blocked, shape: tuple[int, int]) -> np.ndarray:
    """
    Return the blocked pairs as bits: uint8 (A, ny, 4 * ceil(nx / 32)).

    Bit ix % 8 (least significant first) of byte ix // 8 of row (a, iy) is set
    when (a, node (iy, ix)) is in ``blocked`` (:class:`Blocked` lists, or a dense
    bool mask (A, ny, nx)); rows are padded to whole 32-bit words.
    """
    ny, nx = shape
    nbw = 4 * ((nx + 31) // 32)
    if isinstance(blocked, np.ndarray):       # a dense mask (A, ny, nx), see blocked_mask
        dense = np.zeros((blocked.shape[0], ny, nbw * 8), dtype=bool)
        dense[:, :, :nx] = blocked
        return np.packbits(dense, axis=2, bitorder='little')
    n_act = blocked.row_ptr.shape[0]
    dense = np.zeros((n_act, ny, nbw * 8), dtype=bool)
    counts = np.diff(blocked.row_ptr, axis=1).reshape(-1)
    rows = np.repeat(np.arange(n_act * ny), counts)
    starts = blocked.row_ptr[:, :ny].reshape(-1)
    idx = np.repeat(starts, counts) + (np.arange(counts.sum()) - np.repeat(
        np.cumsum(counts) - counts, counts))
    dense.reshape(n_act * ny, -1)[rows, blocked.cols[idx]] = True
    return np.packbits(dense, axis=2, bitorder='little')


def _c():
    """Return the C kernel module (``_ckernel``), or None when it is not built."""
    return kernels.require('c')


def _numba():
    """Return the numba DP kernels; RuntimeError when numba is missing or switched off."""
    module = kernels.require('dp')
    if module is None:
        raise RuntimeError(f'numba DP kernel unavailable ({kernels.missing_reason("dp")})')
    return module


def have_compiled() -> bool:
    """Return whether the compiled kernels (``_ckernel``) are built and importable."""
    return _c() is not None


def have_numba() -> bool:
    """Return whether the numba DP kernels can be used."""
    return kernels.require('dp') is not None


def c_missing_reason() -> str:
    """Return why the C kernel is not available ('' when it is)."""
    return kernels.missing_reason('c')


class CompiledKernel:
    """
    The backup and policy replay of one problem with the compiled kernels.

    Same contract as :func:`backup_numba` / :func:`evaluate_policy` (same
    arithmetic in the same order, so the same values bit for bit; the policy
    also stores "none" on vector chunks whose stage costs are all +inf), for
    float32/float64 cost-to-go arrays and uint8/uint16 policies.  Holds the
    converted stencil, the blocked pairs (:class:`Blocked` lists or the dense
    mask of :func:`blocked_mask`) as bits, and one padded scratch array, so a
    stage costs one call.  Raises RuntimeError when ``_ckernel`` is missing.
    """

    def __init__(self, stencil: Stencil, cost: np.ndarray, shape: tuple[int, int],
                 dtype, blocked=None) -> None:
        self._c = _c()
        if self._c is None:
            raise RuntimeError(f'compiled DP kernel not built ({c_missing_reason()})')
        self.dtype = np.dtype(dtype)
        if self.dtype not in (np.float32, np.float64):
            raise ValueError(f'dtype must be float32 or float64, got {self.dtype}')
        self.ny, self.nx = shape
        self.pad = stencil.pad
        self.fy = np.ascontiguousarray(stencil.fy, dtype=np.int64)
        self.fx = np.ascontiguousarray(stencil.fx, dtype=np.int64)
        self.kind = np.ascontiguousarray(stencil.kind, dtype=np.int64)
        self.w = np.ascontiguousarray(stencil.w, dtype=self.dtype)
        self.cost = np.ascontiguousarray(cost, dtype=self.dtype)
        # blocked: Blocked lists or a dense bool mask (A, ny, nx); only its bits are kept
        self.bits = None if blocked is None else blocked_bits(blocked, shape)
        self.any_bits = None if blocked is None else np.bitwise_or.reduce(self.bits, axis=0)
        # the C side pads by ``pad`` and 32 more columns on the right (whole vector chunks)
        self.scratch = np.empty((self.ny + 2 * self.pad, self.nx + 2 * self.pad + 32),
                                self.dtype)

    def release_masks(self) -> None:
        """Drop the blocked-pair masks (only :meth:`evaluate` works afterwards)."""
        self.bits = None
        self.any_bits = None

    def _check(self, *arrays: np.ndarray) -> None:
        for arr in arrays:
            if arr.dtype != self.dtype or arr.shape != (self.ny, self.nx):
                raise ValueError(f'expected {self.dtype} {(self.ny, self.nx)}, got '
                                 f'{arr.dtype} {arr.shape}')

    def backup(self, next_cost: np.ndarray, stage_cost: np.ndarray, policy: np.ndarray,
               packed: Optional[np.ndarray] = None,
               count: Optional[np.ndarray] = None) -> np.ndarray:
        """
        Return L*_k (see :func:`backup_numba`), writing the policy; needs ``blocked``.

        With ``packed`` (the V_k bits, ``np.packbits`` along x) ``stage_cost``
        is the cost off V_k and the stage cost is built on the fly; ``count``
        (int32, grid shape) then gets +1 at the nodes of V_k.
        """
        next_cost = np.ascontiguousarray(next_cost)
        stage_cost = np.ascontiguousarray(stage_cost, dtype=self.dtype)
        self._check(next_cost, stage_cost)
        if policy.dtype not in (np.uint8, np.uint16) or policy.shape != (self.ny, self.nx):
            raise ValueError('policy: uint8/uint16 of the grid shape needed')
        if self.bits is None:
            raise ValueError('backup needs the blocked lists')
        if packed is not None:
            packed = np.ascontiguousarray(packed, dtype=np.uint8)
            if packed.shape != (self.ny, (self.nx + 7) // 8):
                raise ValueError('packed: (ny, ceil(nx / 8)) bytes needed')
        if count is not None and (packed is None or count.dtype != np.int32
                                  or count.shape != (self.ny, self.nx)
                                  or not count.flags.c_contiguous):
            raise ValueError('count: int32 of the grid shape, with packed, needed')
        out = np.empty_like(next_cost)
        self._c.backup(next_cost, self.ny, self.nx, self.pad, self.fy, self.fx, self.w,
                       self.kind, self.cost, self.bits, self.any_bits, stage_cost, out, policy,
                       self.scratch, self.dtype.itemsize, policy.dtype.itemsize, packed, count)
        return out

    def evaluate(self, next_cost: np.ndarray, policy: np.ndarray, stage_cost: np.ndarray,
                 packed: Optional[np.ndarray] = None,
                 window: Optional[tuple[int, int, int, int]] = None) -> np.ndarray:
        """
        Return L*_k from the stored policy (see :func:`evaluate_policy`).

        With ``packed`` (the V_k bits, ``np.packbits`` along x) ``stage_cost``
        is the cost off V_k and the stage cost is built on the fly.  With
        ``window`` (r0, r1, c0, c1) only nodes in rows r0..r1-1 and columns
        c0..c1-1 are evaluated (the rest is +inf); they need L*_{k+1} only
        within ``pad`` nodes of the window.
        """
        next_cost = np.ascontiguousarray(next_cost)
        stage_cost = np.ascontiguousarray(stage_cost, dtype=self.dtype)
        self._check(next_cost, stage_cost)
        if policy.dtype not in (np.uint8, np.uint16) or policy.shape != (self.ny, self.nx):
            raise ValueError('policy: uint8/uint16 of the grid shape needed')
        if packed is not None:
            packed = np.ascontiguousarray(packed, dtype=np.uint8)
            if packed.shape != (self.ny, (self.nx + 7) // 8):
                raise ValueError('packed: (ny, ceil(nx / 8)) bytes needed')
        r0, r1, c0, c1 = window if window is not None else (0, self.ny, 0, self.nx)
        out = np.empty_like(next_cost)
        self._c.evaluate(next_cost, self.ny, self.nx, self.pad, self.fy, self.fx, self.w,
                         self.kind, self.cost, np.ascontiguousarray(policy), stage_cost,
                         packed, out, self.scratch, self.dtype.itemsize,
                         policy.dtype.itemsize, r0, r1, c0, c1)
        return out


def stage_cost_packed(packed: np.ndarray, nx: int, unseen: np.ndarray,
                      count: Optional[np.ndarray] = None) -> np.ndarray:
    """
    Return ``where(bits, 0, unseen)`` for the V_k bits packed along x (``np.packbits``).

    ``count`` (int32, grid shape), if given, gets +1 where a bit is set.  Uses
    the compiled kernel when built, numpy otherwise (same values).
    """
    ckernel = _c()
    if ckernel is not None and unseen.dtype in (np.float32, np.float64) \
            and unseen.flags.c_contiguous and (count is None or (
                count.dtype == np.int32 and count.flags.c_contiguous)):
        out = np.empty_like(unseen)
        ckernel.stage_cost(np.ascontiguousarray(packed), unseen.shape[0], nx, unseen, out,
                           count, unseen.dtype.itemsize)
        return out
    vis = np.unpackbits(packed, axis=1, count=nx).view(bool)
    if count is not None:
        count += vis
    return np.where(vis, unseen.dtype.type(0), unseen)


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
