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
from tracker_planner.optimal.game import JointGame
from tracker_planner.optimal.solver import Solution

FORMAT = 'tracker_planner.optimal/1'


@dataclass(frozen=True, eq=False)
class PolicyTable:
    """
    Everything a strategy needs to execute a solved game (arrays as in JointGame/Solution).

    ``meta`` is JSON-ready (scenario name, model, grid, solver settings).
    """

    meta: dict
    nx: int
    ny: int
    resolution_m: float
    stage_period_s: float
    discount: float
    obs_nodes: np.ndarray
    obs_xy: np.ndarray
    tgt_xy: np.ndarray
    obs_offsets: np.ndarray
    obs_next: np.ndarray
    obs_cost: np.ndarray
    stage_loss: np.ndarray
    policy: np.ndarray
    value: np.ndarray
    target_reduced: np.ndarray
    invariant: np.ndarray
    guaranteed_stages: np.ndarray

    @classmethod
    def from_solution(cls, game: JointGame, solution: Solution,
                      meta: Optional[dict] = None) -> 'PolicyTable':
        """Return the table of a solved game (the solution must keep ``target_reduced``)."""
        info = dict(meta or {})
        info.update(model=solution.model, horizon=solution.horizon,
                    discount=solution.discount, game=game.summary())
        return cls(meta=info, nx=game.nx, ny=game.ny, resolution_m=game.resolution_m,
                   stage_period_s=game.stage_period_s, discount=solution.discount,
                   obs_nodes=game.obs_nodes, obs_xy=game.obs_xy, tgt_xy=game.tgt_xy,
                   obs_offsets=game.obs_offsets, obs_next=game.obs_next,
                   obs_cost=game.obs_cost, stage_loss=game.stage_loss,
                   policy=solution.policy, value=solution.value,
                   target_reduced=solution.target_reduced, invariant=solution.invariant,
                   guaranteed_stages=solution.guaranteed_stages)

    @property
    def model(self) -> str:
        """Return ``worst_case`` or ``expected``."""
        return str(self.meta.get('model', ''))

    def save(self, path: str | os.PathLike) -> str:
        """Write the table as a compressed .npz; return the path."""
        path = os.fspath(path)
        arrays = {k: getattr(self, k) for k in _ARRAYS}
        np.savez_compressed(path, format=np.array(FORMAT), meta=np.array(json.dumps(self.meta)),
                            scalars=np.array([self.nx, self.ny, self.resolution_m,
                                              self.stage_period_s, self.discount]), **arrays)
        return path if path.endswith('.npz') else path + '.npz'

    @classmethod
    def load(cls, path: str | os.PathLike) -> 'PolicyTable':
        """Read a table written by :meth:`save`; InputError names the file and problem."""
        path = os.fspath(path)
        try:
            with np.load(path, allow_pickle=False) as data:
                if str(data['format']) != FORMAT:
                    raise InputError(f'{path}: not an optimal policy file '
                                     f'(format {str(data["format"])!r})')
                meta = json.loads(str(data['meta']))
                nx, ny, h, dt, gamma = data['scalars'].tolist()
                arrays = {k: data[k] for k in _ARRAYS}
        except InputError:
            raise
        except (OSError, KeyError, ValueError) as exc:
            raise InputError(f'{path}: cannot read optimal policy ({exc})') from None
        return cls(meta=meta, nx=int(nx), ny=int(ny), resolution_m=float(h),
                   stage_period_s=float(dt), discount=float(gamma), **arrays)

    def snap(self, observer_xy, target_xy) -> tuple[int, int]:
        """Return the nearest free observer node and target node (indices)."""
        o = int(np.argmin(((self.obs_xy - np.asarray(observer_xy, float)) ** 2).sum(axis=1)))
        t = int(np.argmin(((self.tgt_xy - np.asarray(target_xy, float)) ** 2).sum(axis=1)))
        return o, t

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


_ARRAYS = ('obs_nodes', 'obs_xy', 'tgt_xy', 'obs_offsets', 'obs_next', 'obs_cost',
           'stage_loss', 'policy', 'value', 'target_reduced', 'invariant',
           'guaranteed_stages')
