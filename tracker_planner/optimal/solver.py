"""
Dynamic programming over the joint state: eq. (5) (worst case) and eq. (6) (expected).

With V indexed [observer node, target node], one backup is

    V'(o, t) = l(o, t) + min_u [ c(u) + gamma * R_theta V(o + u, t + theta) ]

where ``R_theta`` is the max over the target's collision-free moves (eq. (5), the
target answers the observer's action) or their uniform mean (eq. (6)).  The target's
reduction does not depend on u, so a backup costs (At + Ao) * No * Nt operations:
first the target reduction M = R_theta V, then the observer's min over M's rows.

The invariant set is the greatest fixed point S = S_0 ∩ Pre(S) with S_0 the states in
view and Pre(S) the states from which some observer action keeps every target move in
S; from S the target can be kept in view forever against any move sequence.

The same code solves a team's game (a TeamGame: V indexed [o_1, ..., o_K, t], the
joint action u = (u_1, ..., u_K)): the target reduction runs on V viewed as
(N_1 ... N_K, Nt), and the team's min over the product of the action sets is taken one
member at a time (``team_min``), exact because each member's move changes only its own
index and the costs add; a backup costs (At + A_1 + ... + A_K) per state.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
import math
from typing import Callable, Optional

import numba
import numpy as np
from tracker_planner.optimal.game import JointGame

WORST = 'worst_case'
EXPECTED = 'expected'
_MODES = {WORST: 0, EXPECTED: 1}
#: Relative tolerance under which two actions tie when a tie-break criterion is given.
TIE_TOLERANCE = 1e-3


@numba.njit(cache=True)
def _target_reduce_kernel(v, filled, weight, mode, out):  # pragma: no cover - compiled
    """
    out[o, t] = max (mode 0), weighted sum (1) or min (2) of v[o, filled[a, t]] over a.

    ``filled`` (At, Nt) has invalid moves replaced by stay (harmless for max and min)
    and ``weight[a, t]`` is 1/count for valid moves, 0 otherwise (the uniform mean).
    """
    n_o, n_t = v.shape
    n_a = filled.shape[0]
    for o in range(n_o):
        row = v[o]
        acc = out[o]
        idx = filled[0]
        if mode == 1:
            w = weight[0]
            for t in range(n_t):
                acc[t] = row[idx[t]] * w[t]
        else:
            for t in range(n_t):
                acc[t] = row[idx[t]]
        for a in range(1, n_a):
            idx = filled[a]
            if mode == 0:
                for t in range(n_t):
                    acc[t] = max(acc[t], row[idx[t]])
            elif mode == 1:
                w = weight[a]
                for t in range(n_t):
                    acc[t] += row[idx[t]] * w[t]
            else:
                for t in range(n_t):
                    acc[t] = min(acc[t], row[idx[t]])


def _target_tables(tgt_next: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    valid = tgt_next >= 0
    filled = np.where(valid, tgt_next, np.arange(len(tgt_next))[:, None]).astype(np.int32)
    weight = (valid / valid.sum(axis=1, keepdims=True)).astype(np.float32)
    return np.ascontiguousarray(filled.T), np.ascontiguousarray(weight.T)


def _target_reduce(v, tgt_next, mode, out):
    """
    out[..., t] = max (mode 0), uniform mean (1) or min (2) of v[..., t'] over t's moves.

    ``v`` and ``out`` are C-contiguous, the target's node last (any observer axes first).
    """
    filled, weight = _target_tables(tgt_next)
    n_t = v.shape[-1]
    _target_reduce_kernel(v.reshape(-1, n_t), filled, weight, mode, out.reshape(-1, n_t))


@numba.njit(cache=True)
def _observer_min(m, obs_next, obs_cost, discount, out):  # pragma: no cover - compiled
    """out[i, o, k] = min_u (cost[u] + discount * m[i, obs_next[o, u], k]), 3-D arrays."""
    n_i, n_o, n_k = m.shape
    n_a = obs_next.shape[1]
    for i in range(n_i):
        mi = m[i]
        oi = out[i]
        for o in range(n_o):
            row = oi[o]
            for k in range(n_k):
                row[k] = np.inf
            for a in range(n_a):
                j = obs_next[o, a]
                if j < 0:
                    continue
                c = obs_cost[a]
                src = mi[j]
                for k in range(n_k):
                    val = c + discount * src[k]
                    if val < row[k]:
                        row[k] = val


@numba.njit(cache=True)
def _observer_argmin(m, m2, obs_next, obs_cost, discount, tie_tol, best_out, best2_out,
                     arg_out):  # pragma: no cover - compiled
    """
    arg_out[i, o, k] = argmin_u (cost[u] + discount * m[i, obs_next[o, u], k]), 3-D arrays.

    Actions within ``tie_tol`` (relative) of the best are tied; ties go to the smaller
    ``cost[u] + discount * m2[...]`` (a secondary criterion), then to the first index.
    +inf marks a forbidden successor: it is only chosen when every action is forbidden.
    ``best_out`` and ``best2_out`` receive the chosen action's two values.
    """
    n_i, n_o, n_k = m.shape
    n_a = obs_next.shape[1]
    for i in range(n_i):
        for o in range(n_o):
            for k in range(n_k):
                best = np.inf
                best2 = np.inf
                arg = -1
                for a in range(n_a):
                    j = obs_next[o, a]
                    if j < 0:
                        continue
                    val = obs_cost[a] + discount * m[i, j, k]
                    val2 = obs_cost[a] + discount * m2[i, j, k]
                    take = False
                    if arg < 0:
                        take = True
                    elif val == np.inf:
                        take = False
                    elif best == np.inf:
                        take = True
                    else:
                        tol = tie_tol * max(1.0, abs(val))
                        if val < best - tol:
                            take = True
                        elif val <= best + tol and val2 < best2 - 1e-9:
                            take = True
                            val = min(val, best)
                    if take:
                        best = val
                        best2 = val2
                        arg = a
                best_out[i, o, k] = best
                best2_out[i, o, k] = best2
                arg_out[i, o, k] = max(arg, 0)


def _axis_view(a: np.ndarray, axis: int) -> np.ndarray:
    """Return a 3-D view (before, n_axis, after) of a C-contiguous array."""
    shape = a.shape
    before = int(np.prod(shape[:axis], dtype=np.int64))
    after = int(np.prod(shape[axis + 1:], dtype=np.int64))
    return a.reshape(before, shape[axis], after)


def team_min(observers, m: np.ndarray, discount: float, out: np.ndarray,
             scratch: Optional[np.ndarray] = None) -> np.ndarray:
    """
    out[o_1..o_K, t] = min over (u_1..u_K) of sum_k c_k(u_k) + discount * m(o_k + u_k, t).

    ``m`` is indexed [o_1, ..., o_K, t] by the post-decision observer nodes.  The min over
    the product of the observers' action sets is taken one observer at a time (the last
    first): each observer's move changes only its own index and the costs add, so
    min_{u_1..u_K} = min_{u_1} ... min_{u_K} exactly, at sum_k A_k (not prod_k A_k)
    operations per state.  ``scratch`` (same shape) is needed when K > 1.
    """
    k_obs = len(observers)
    src = m
    for k in range(k_obs - 1, -1, -1):
        dst = out if k % 2 == 0 else scratch  # the last pass (k = 0) writes out
        gamma = np.float32(discount if k == k_obs - 1 else 1.0)
        _observer_min(_axis_view(src, k), observers[k].successors, observers[k].cost, gamma,
                      _axis_view(dst, k))
        src = dst
    return out


def team_argmin(observers, m: np.ndarray, m2: np.ndarray, discount: float,
                tie_tol: float) -> np.ndarray:
    """
    Return the team's argmin actions, int8 (K, N_1, ..., N_K, Nt), of ``team_min``.

    Computed as ``team_min`` is, one observer at a time: for the last observer first,
    at every (post-decision o_1..o_{K-1}, o_K, t), its best move; then for the one before
    with the last's best value, and so on.  The joint action is read back from the first
    observer on.  Ties (``tie_tol`` relative, per observer) go to the smaller ``m2``,
    so the chosen joint action is within K * tie_tol of the optimum.
    """
    k_obs = len(observers)
    src, src2 = m, m2
    args = [None] * k_obs
    for k in range(k_obs - 1, -1, -1):
        gamma = np.float32(discount if k == k_obs - 1 else 1.0)
        best, best2 = np.empty_like(src), np.empty_like(src)
        arg = np.empty(src.shape, dtype=np.int8)
        _observer_argmin(_axis_view(src, k), _axis_view(src2, k), observers[k].successors,
                         observers[k].cost, gamma, float(tie_tol), _axis_view(best, k),
                         _axis_view(best2, k), _axis_view(arg, k))
        args[k] = arg
        src, src2 = best, best2
    out = np.empty((k_obs,) + m.shape, dtype=np.int8)
    index = list(np.indices(m.shape, sparse=True))
    post = list(index)
    for k in range(k_obs):
        u = args[k][tuple(post)]
        out[k] = u
        post[k] = observers[k].successors[index[k], u]
    return out


@dataclass(frozen=True, eq=False)
class Solution:
    """
    A solved game.

    Arrays have the game's state shape: (No, Nt) for one observer, (N_1, ..., N_K, Nt)
    for a team.  ``value`` float32: the cost-to-go (finite horizon: of ``horizon``
    stages; stationary: the discounted loss); ``policy`` int8: index of the optimal
    observer action (into ``game.obs_offsets``; for a horizon, the first stage's), for a
    team (K, N_1, ..., N_K, Nt), member k's move index;
    ``invariant`` bool: the greatest fixed point; ``guaranteed_stages``
    float32: how many stages (this one included) the observer can guarantee the
    target in view against any target moves (inf on the invariant set);
    ``target_reduced``: M(o', t) = max (or mean) over the target's moves from t
    of the next value with the observer at o', so that the loss of action u from (o, t)
    is ``l(o, t) + cost[u] + discount * M(o + u, t)``; ``values`` the value of every
    horizon 0..K when asked for (else None).
    """

    model: str
    horizon: Optional[int]
    discount: float
    value: np.ndarray
    policy: np.ndarray
    invariant: np.ndarray
    guaranteed_stages: np.ndarray
    iterations: int
    residual: float
    target_reduced: Optional[np.ndarray] = None
    values: Optional[np.ndarray] = None

    def summary(self) -> dict:
        """Return a JSON-ready summary of the solution."""
        finite = self.guaranteed_stages[np.isfinite(self.guaranteed_stages)]
        return {'model': self.model, 'horizon': self.horizon, 'discount': self.discount,
                'iterations': self.iterations, 'residual': self.residual,
                'value_min': float(self.value.min()), 'value_max': float(self.value.max()),
                'value_mean': float(self.value.mean()),
                'invariant_states': int(self.invariant.sum()),
                'invariant_fraction': float(self.invariant.mean()),
                'max_finite_guaranteed_stages': float(finite.max()) if finite.size else 0.0}


def _reduce(game, v: np.ndarray, mode: int, out: np.ndarray) -> np.ndarray:
    _target_reduce(v, game.tgt_next, mode, out)
    return out


def _free_moves(observers) -> tuple:
    """Return the observers with their motion costs set to 0."""
    return tuple(replace(p, cost=np.zeros_like(p.cost)) for p in observers)


def invariant_set(game, max_iterations: int = 100_000,
                  progress: Optional[Callable[[int, int], None]] = None):
    """
    Return (invariant bool, guaranteed_stages float32, iterations), both of the state shape.

    S_0 = states in view; S_{j+1} = S_j ∩ {x : exists u, for all theta, f(x,u,theta) in S_j}.
    A state is in S_j iff the observer (or team: u is the joint action) can guarantee j+1
    stages in view; the loop stops at the greatest fixed point (no state leaves), which
    is the returned invariant set.
    """
    s = game.visible.copy()
    stages = np.where(s, np.inf, 0.0).astype(np.float32)
    lost = (~s).astype(np.float32)
    m = np.empty_like(lost)
    b = np.empty_like(lost)
    scratch = np.empty_like(lost) if len(game.observers) > 1 else None
    observers = _free_moves(game.observers)
    j = 0
    while j < max_iterations:
        _reduce(game, lost, 0, m)
        team_min(observers, m, 1.0, b, scratch)
        leaving = s & (b > 0)
        j += 1
        if progress is not None:
            progress(j, int(s.sum()))
        if not leaving.any():
            break
        stages[leaving] = j
        s &= ~leaving
        lost[leaving] = 1.0
    return s, stages, j


def _policy(game, m: np.ndarray, discount: float, invariant: np.ndarray,
            keep_invariant: bool, tie_break: Optional[np.ndarray] = None) -> np.ndarray:
    """
    Return the argmin actions (K, state shape) int8 of ``l + c(u) + discount * m(post)``.

    With ``keep_invariant``, from invariant states only actions whose every target answer
    stays in the invariant set are allowed: a constraint on the post-decision state, so
    it is applied as +inf on ``m`` and stays separable over the observers.
    """
    if tie_break is None:
        m2, tie_tol = np.zeros_like(m), 1e-6
    else:
        m2, tie_tol = np.asarray(tie_break, dtype=np.float32), TIE_TOLERANCE
    policy = team_argmin(game.observers, m, m2, discount, tie_tol)
    if keep_invariant and invariant.any():
        safe = np.empty_like(m)
        _reduce(game, invariant.astype(np.float32), 2, safe)
        kept = team_argmin(game.observers, np.where(safe > 0.5, m, np.float32(np.inf)), m2,
                           discount, tie_tol)
        policy = np.where(invariant[None], kept, policy)
    return policy


def solve(game: JointGame, model: str = WORST, *, horizon: Optional[int] = None,
          discount: float = 0.95, tol: float = 1e-4, max_iterations: int = 10_000,
          keep_values: bool = False, keep_invariant: bool = True,
          tie_break: Optional[np.ndarray] = None,
          invariant: Optional[tuple[np.ndarray, np.ndarray]] = None,
          progress: Optional[Callable[[str, int, float], None]] = None) -> Solution:
    """
    Solve eq. (5) (``model='worst_case'``) or eq. (6) (``'expected'``, uniform target moves).

    With ``horizon`` K: K backups from V_0 = 0 without discount, so ``value`` is the least
    worst-case (or expected) loss summed over stages 1..K; ``policy`` is the stage-1
    policy; ``keep_values`` keeps V_0..V_K as ``values`` (K+1, No, Nt).  Without horizon:
    value iteration of the discounted problem until the largest change is below
    ``tol * (1 - discount)`` (so ``value`` is within ``tol`` of the fixed point) or below
    4 float32 ulps of the largest value.
    With ``keep_invariant`` the policy only picks, from invariant states, actions that
    keep every target move inside the invariant set (the guarantee of the invariant set
    holds for the policy itself), and is optimal among those.  ``tie_break`` (No, Nt),
    e.g. the ``target_reduced`` of the expected-loss solution, splits actions whose loss
    is within ``TIE_TOLERANCE`` (relative) of the best: in the worst case, once the target
    can win whatever the observer does, every action has the same value and the first
    (stay) would freeze the observer; the expected loss then picks a sensible move.
    ``invariant``: the (invariant, guaranteed_stages) of ``invariant_set(game)`` when
    already computed (it does not depend on the model).

    ``game`` is a JointGame (one observer; ``policy`` (No, Nt)) or a TeamGame (observers
    1..K; ``policy`` (K, N_1, ..., N_K, Nt), the joint action).
    """
    if model not in _MODES:
        raise ValueError(f'model must be {WORST} or {EXPECTED}, got {model!r}')
    if horizon is not None and horizon < 0:
        raise ValueError(f'horizon must be >= 0, got {horizon}')
    if not 0.0 < discount <= 1.0:
        raise ValueError(f'discount must be in (0, 1], got {discount}')
    if horizon is None and discount >= 1.0:
        raise ValueError('the stationary problem needs discount < 1 (or give a horizon)')
    mode = _MODES[model]
    loss = game.stage_loss
    v = np.zeros(loss.shape, dtype=np.float32)
    m = np.empty_like(v)
    nxt = np.empty_like(v)
    values = [v.copy()] if keep_values and horizon is not None else None
    gamma = 1.0 if horizon is not None else float(discount)
    n_iter = horizon if horizon is not None else max_iterations
    residual = math.inf
    it = 0
    scratch = np.empty_like(v) if len(game.observers) > 1 else None
    for it in range(1, n_iter + 1):
        _reduce(game, v, mode, m)
        team_min(game.observers, m, gamma, nxt, scratch)
        nxt += loss
        residual = float(np.abs(nxt - v).max())
        v, nxt = nxt, v
        if values is not None:
            values.append(v.copy())
        if progress is not None:
            progress(model, it, residual)
        # float32 values cannot settle below a few ulps of their magnitude.
        floor = 4.0 * float(np.spacing(np.float32(max(1.0, float(v.max())))))
        if horizon is None and residual < max(tol * (1.0 - gamma), floor):
            break
    if it == 0:
        m = np.zeros_like(v)  # horizon 0: nothing to decide, stay
    # The last backup computed V_K from m = R_theta V_{K-1}: m gives the stage-1 policy.
    if invariant is None:
        invariant = invariant_set(game)[:2]
    inv, stages = invariant
    policy = _policy(game, m, gamma, inv, keep_invariant, tie_break)
    if isinstance(game, JointGame):
        policy = policy[0]
    return Solution(model=model, horizon=horizon, discount=gamma, value=v, policy=policy,
                    invariant=inv, guaranteed_stages=stages, iterations=it,
                    residual=residual if math.isfinite(residual) else 0.0, target_reduced=m,
                    values=np.stack(values) if values is not None else None)


def step(game: JointGame, obs: int, tgt: int, action: int, move: int) -> tuple[int, int]:
    """Return the next joint state, or raise ValueError when a move is not valid."""
    o2 = int(game.obs_next[obs, action])
    t2 = int(game.tgt_next[tgt, move])
    if o2 < 0 or t2 < 0:
        raise ValueError(f'invalid move: observer action {action}, target move {move}')
    return o2, t2
