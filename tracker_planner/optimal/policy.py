"""
The optimal policy as a lookup table, executed from the continuous state.

Two ways to go from continuous positions to the table (both documented in
docs/optimal.md):

- ``snap`` (default): observer and target are snapped to their nearest free nodes
  (o, t); the action is ``policy[o, t]`` and the goal is the successor node's centre.
  This keeps the grid-level guarantee of the invariant set.
- ``interpolate``: the target is snapped to t; each continuous candidate end point p is
  scored by ``-(cost + discount * M(p, t))`` with M bilinearly interpolated over the
  observer's free nodes (the interpolation of Sec. 3, step 3), which lets the observer
  use headings between the 8 grid directions.
"""

from __future__ import annotations

from dataclasses import dataclass
import json
import os
from typing import Optional

import numpy as np
from tracker_planner.errors import InputError
from tracker_planner.optimal.game import _nearest, JointGame
from tracker_planner.optimal.solver import Solution

FORMAT = 'tracker_planner.optimal/1'


@dataclass(frozen=True, eq=False)
class _Table:
    """What every solved table holds: the grid, the stage and the solution's arrays."""

    meta: dict
    nx: int
    ny: int
    resolution_m: float
    stage_period_s: float
    discount: float
    tgt_xy: np.ndarray
    stage_loss: np.ndarray
    policy: np.ndarray
    value: np.ndarray
    target_reduced: np.ndarray
    invariant: np.ndarray
    guaranteed_stages: np.ndarray

    @staticmethod
    def _common(game, solution: Solution, meta: Optional[dict]) -> dict:
        """Return the shared fields of a solved game (JointGame or TeamGame)."""
        info = dict(meta or {})
        info.update(model=solution.model, horizon=solution.horizon,
                    discount=solution.discount, game=game.summary())
        return {'meta': info, 'nx': game.nx, 'ny': game.ny,
                'resolution_m': game.resolution_m, 'stage_period_s': game.stage_period_s,
                'discount': solution.discount, 'stage_loss': game.stage_loss,
                'policy': solution.policy, 'value': solution.value,
                'target_reduced': solution.target_reduced, 'invariant': solution.invariant,
                'guaranteed_stages': solution.guaranteed_stages}

    @property
    def model(self) -> str:
        """Return ``worst_case`` or ``expected``."""
        return str(self.meta.get('model', ''))


@dataclass(frozen=True, eq=False)
class PolicyTable(_Table):
    """
    Everything a strategy needs to execute a solved game (arrays as in JointGame/Solution).

    ``meta`` is JSON-ready (scenario name, model, grid, solver settings).
    """

    obs_nodes: np.ndarray
    obs_xy: np.ndarray
    obs_offsets: np.ndarray
    obs_next: np.ndarray
    obs_cost: np.ndarray

    @classmethod
    def from_solution(cls, game: JointGame, solution: Solution,
                      meta: Optional[dict] = None) -> 'PolicyTable':
        """Return the table of a solved game (the solution must keep ``target_reduced``)."""
        return cls(**cls._common(game, solution, meta), tgt_xy=game.tgt_xy,
                   obs_nodes=game.obs_nodes, obs_xy=game.obs_xy,
                   obs_offsets=game.obs_offsets, obs_next=game.obs_next,
                   obs_cost=game.obs_cost)

    def save(self, path: str | os.PathLike) -> str:
        """Write the table as a compressed .npz; return the path."""
        arrays = {k: getattr(self, k) for k in _ARRAYS}
        return _save(path, FORMAT, self.meta, [self.nx, self.ny, self.resolution_m,
                                               self.stage_period_s, self.discount], arrays)

    @classmethod
    def load(cls, path: str | os.PathLike) -> 'PolicyTable':
        """Read a table written by :meth:`save`; InputError names the file and problem."""
        meta, (nx, ny, h, dt, gamma), data = _load(path, FORMAT, 'optimal policy')
        arrays = {k: _array(path, data, k) for k in _ARRAYS}
        return cls(meta=meta, nx=int(nx), ny=int(ny), resolution_m=float(h),
                   stage_period_s=float(dt), discount=float(gamma), **arrays)

    def snap(self, observer_xy, target_xy) -> tuple[int, int]:
        """Return the nearest free observer node and target node (indices)."""
        return _nearest(self.obs_xy, observer_xy), _nearest(self.tgt_xy, target_xy)

    def action_loss(self, o: int, t: int, action: int) -> float:
        """Return the loss-to-go of ``action`` from state (o, t) (its Q-value)."""
        j = int(self.obs_next[o, action])
        if j < 0:
            return float('inf')
        return float(self.stage_loss[o, t] + self.obs_cost[action]
                     + self.discount * self.target_reduced[j, t])

    def lookup(self, observer_xy, target_xy) -> tuple[int, int, int, np.ndarray, float]:
        """Return (o, t, action, goal xy of the successor node, the action's loss-to-go)."""
        o, t = self.snap(observer_xy, target_xy)
        u = int(self.policy[o, t])
        nxt = int(self.obs_next[o, u])
        return o, t, u, self.obs_xy[nxt].copy(), self.action_loss(o, t, u)

    def interpolated_next_loss(self, points: np.ndarray, t: int) -> np.ndarray:
        """
        Return M(p, t) at continuous observer points p (N, 2), bilinear over free nodes.

        Corners that are not free observer nodes are left out of the weights; a point
        with no free corner takes its nearest free node's value.
        """
        pts = np.asarray(points, float).reshape(-1, 2)
        grid = np.full(self.ny * self.nx, np.nan, dtype=float)
        grid[self.obs_nodes] = self.target_reduced[:, t]
        grid = grid.reshape(self.ny, self.nx)
        fx = pts[:, 0] / self.resolution_m - 0.5
        fy = pts[:, 1] / self.resolution_m - 0.5
        x0 = np.clip(np.floor(fx).astype(int), 0, max(self.nx - 2, 0))
        y0 = np.clip(np.floor(fy).astype(int), 0, max(self.ny - 2, 0))
        ax = np.clip(fx - x0, 0.0, 1.0)
        ay = np.clip(fy - y0, 0.0, 1.0)
        total = np.zeros(len(pts))
        weight = np.zeros(len(pts))
        for dx, dy, w in ((0, 0, (1 - ax) * (1 - ay)), (1, 0, ax * (1 - ay)),
                          (0, 1, (1 - ax) * ay), (1, 1, ax * ay)):
            xi = np.minimum(x0 + dx, self.nx - 1)
            yi = np.minimum(y0 + dy, self.ny - 1)
            val = grid[yi, xi]
            ok = np.isfinite(val)
            total += np.where(ok, w * np.nan_to_num(val), 0.0)
            weight += np.where(ok, w, 0.0)
        out = np.empty(len(pts))
        good = weight > 1e-9
        out[good] = total[good] / weight[good]
        for i in np.flatnonzero(~good):
            o = int(np.argmin(((self.obs_xy - pts[i]) ** 2).sum(axis=1)))
            out[i] = self.target_reduced[o, t]
        return out


def _save(path, fmt: str, meta: dict, scalars: list, arrays: dict) -> str:
    path = os.fspath(path)
    np.savez_compressed(path, format=np.array(fmt), meta=np.array(json.dumps(meta)),
                        scalars=np.array(scalars, dtype=float), **arrays)
    return path if path.endswith('.npz') else path + '.npz'


def _load(path, fmt: str, what: str) -> tuple[dict, list, dict]:
    """Return (meta, scalars, {name: array}) of a table file; InputError on any problem."""
    path = os.fspath(path)
    try:
        with np.load(path, allow_pickle=False) as data:
            if 'format' not in data.files or str(data['format']) != fmt:
                found = str(data['format']) if 'format' in data.files else 'none'
                raise InputError(f'{path}: not an {what} file (format {found!r}, '
                                 f'expected {fmt!r})')
            meta = json.loads(str(data['meta']))
            scalars = data['scalars'].tolist()
            arrays = {k: data[k] for k in data.files if k not in ('format', 'meta', 'scalars')}
    except InputError:
        raise
    except (OSError, KeyError, ValueError) as exc:
        raise InputError(f'{path}: cannot read {what} ({exc})') from None
    return meta, scalars, arrays


def _array(path, arrays: dict, key: str) -> np.ndarray:
    if key not in arrays:
        raise InputError(f'{os.fspath(path)}: cannot read the table (no array {key!r})')
    return arrays[key]


_ARRAYS = ('obs_nodes', 'obs_xy', 'tgt_xy', 'obs_offsets', 'obs_next', 'obs_cost',
           'stage_loss', 'policy', 'value', 'target_reduced', 'invariant',
           'guaranteed_stages')


TEAM_FORMAT = 'tracker_planner.optimal.team/1'


@dataclass(frozen=True, eq=False)
class TeamPolicyTable(_Table):
    """
    A solved team game as a lookup table: joint state (o_1..o_K, t) -> joint action.

    Per member k: ``obs_xy[k]`` (N_k, 2), ``obs_next[k]`` (N_k, A_k), ``obs_cost[k]``
    (A_k,); ``tgt_xy`` (Nt, 2); ``policy`` int8 (K, N_1, ..., N_K, Nt) (member k's move
    index); ``value``, ``target_reduced``, ``stage_loss``, ``invariant`` and
    ``guaranteed_stages`` of the state shape, as in Solution.
    """

    obs_xy: tuple[np.ndarray, ...]
    obs_next: tuple[np.ndarray, ...]
    obs_cost: tuple[np.ndarray, ...]

    @classmethod
    def from_solution(cls, game, solution: Solution,
                      meta: Optional[dict] = None) -> 'TeamPolicyTable':
        """Return the table of a solved TeamGame."""
        return cls(**cls._common(game, solution, meta), tgt_xy=game.target.xy,
                   obs_xy=tuple(p.xy for p in game.observers),
                   obs_next=tuple(p.successors for p in game.observers),
                   obs_cost=tuple(p.cost for p in game.observers))

    @property
    def size(self) -> int:
        """Return the number of members K."""
        return len(self.obs_xy)

    def save(self, path: str | os.PathLike) -> str:
        """Write the table as a compressed .npz; return the path."""
        arrays = {k: getattr(self, k) for k in _TEAM_ARRAYS}
        for k in range(self.size):
            arrays.update({f'obs{k}_xy': self.obs_xy[k], f'obs{k}_next': self.obs_next[k],
                           f'obs{k}_cost': self.obs_cost[k]})
        return _save(path, TEAM_FORMAT, self.meta, [self.nx, self.ny, self.resolution_m,
                                                    self.stage_period_s, self.discount,
                                                    self.size], arrays)

    @classmethod
    def load(cls, path: str | os.PathLike) -> 'TeamPolicyTable':
        """Read a table written by :meth:`save`; InputError names the file and problem."""
        meta, scalars, data = _load(path, TEAM_FORMAT, 'optimal team policy')
        nx, ny, h, dt, gamma, size = scalars
        per = {key: tuple(_array(path, data, f'obs{k}_{key}') for k in range(int(size)))
               for key in ('xy', 'next', 'cost')}
        return cls(meta=meta, nx=int(nx), ny=int(ny), resolution_m=float(h),
                   stage_period_s=float(dt), discount=float(gamma), obs_xy=per['xy'],
                   obs_next=per['next'], obs_cost=per['cost'],
                   **{k: _array(path, data, k) for k in _TEAM_ARRAYS})

    def snap(self, observers_xy, target_xy) -> tuple[int, ...]:
        """Return the joint state: each member's and the target's nearest free node."""
        if len(observers_xy) != self.size:
            raise ValueError(f'{len(observers_xy)} observer positions for a team of '
                             f'{self.size}')
        nodes = [_nearest(xy_k, p) for xy_k, p in zip(self.obs_xy, observers_xy)]
        return tuple(nodes) + (_nearest(self.tgt_xy, target_xy),)

    def action_loss(self, state: tuple[int, ...], actions: tuple[int, ...]) -> float:
        """Return the loss-to-go of the joint action from ``state`` (its Q-value)."""
        post = []
        cost = 0.0
        for k, u in enumerate(actions):
            j = int(self.obs_next[k][state[k], u])
            if j < 0:
                return float('inf')
            post.append(j)
            cost += float(self.obs_cost[k][u])
        return float(self.stage_loss[state] + cost
                     + self.discount * self.target_reduced[tuple(post) + (state[-1],)])

    def lookup(self, observers_xy, target_xy):
        """
        Return (state, joint action, each member's successor node xy, the loss-to-go).

        The joint action is ``policy[:, o_1, ..., o_K, t]``.
        """
        state = self.snap(observers_xy, target_xy)
        actions = tuple(int(u) for u in self.policy[(slice(None),) + state])
        goals = tuple(self.obs_xy[k][int(self.obs_next[k][state[k], u])].copy()
                      for k, u in enumerate(actions))
        return state, actions, goals, self.action_loss(state, actions)


_TEAM_ARRAYS = ('tgt_xy', 'stage_loss', 'policy', 'value', 'target_reduced', 'invariant',
                'guaranteed_stages')
