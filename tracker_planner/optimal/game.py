"""
The joint observer-target game on a coarse grid of free space (paper Sec. 4.1).

A state is a pair (observer node, target node), both on the cell-centre grid of
``Grid(width, height, resolution)`` (nodes at ((i+0.5)h, (j+0.5)h)), each restricted to
its own C-space free nodes (obstacles grown by the robot's radius).  One stage lasts
``stage_period_s``; in it the observer applies one node offset from its action set and
the target one offset from its speed disk (``theta_k``), each only when the straight
segment between the two nodes is collision-free.  "Stay" is always the action 0.

The stage loss is eq. (2): 1 when the target is not visible (a segment that meets an
obstacle interior, a distance outside the sensor range, or outside the loss's distance
band), plus an optional motion cost per observer action.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Optional

import numpy as np
from tracker_planner import geometry
from tracker_planner.errors import InputError
from tracker_planner.scenario import Scenario

STAY = 0


@dataclass(frozen=True)
class GameConfig:
    """
    How the continuous scenario is discretised into the joint game.

    ``stage_period_s`` defaults to ``resolution_m / target max speed`` (the target
    crosses at most one cell per stage).  A player's moves are the node offsets d with
    ``norm(d) <= reach`` cells; reach defaults to ``max_speed * stage_period / h``
    (at least 1 for the observer, so it always has stay + 8 neighbours); ``metric`` is
    ``chebyshev`` (reach 1 = stay + the 8 neighbours, the benchmark's model) or
    ``euclidean`` (the speed disk).  ``motion_cost`` is added to the stage loss per
    observer move: times 1 (``motion='binary'``) or times the moved distance over the
    observer's reach (``'proportional'``).  ``use_distance_band`` counts a target
    outside the scenario's loss distance band as not visible.  With
    ``same_node_in_view`` both robots on one node (touching at this resolution: the
    target is caught) count as in view whatever the sensor's minimum range.
    """

    resolution_m: float
    stage_period_s: Optional[float] = None
    target_reach_cells: Optional[float] = None
    observer_reach_cells: Optional[float] = None
    metric: str = 'chebyshev'
    motion_cost: float = 0.0
    motion: str = 'binary'
    use_distance_band: bool = True
    same_node_in_view: bool = True

    def __post_init__(self) -> None:
        if not (self.resolution_m > 0 and math.isfinite(self.resolution_m)):
            raise InputError(f'resolution_m must be a finite number > 0, got {self.resolution_m}')
        if self.metric not in ('chebyshev', 'euclidean'):
            raise InputError(f'metric must be chebyshev or euclidean, got {self.metric!r}')
        if self.motion not in ('binary', 'proportional'):
            raise InputError(f'motion must be binary or proportional, got {self.motion!r}')
        if not self.motion_cost >= 0:
            raise InputError(f'motion_cost must be >= 0, got {self.motion_cost}')


@dataclass(frozen=True, eq=False)
class JointGame:
    """
    The discretised game; every array is read-only.

    - ``nx, ny, resolution_m``: the node grid; flat node id = iy * nx + ix.
    - ``obs_nodes`` (No,), ``tgt_nodes`` (Nt,): flat ids of the free nodes of each player;
      ``obs_xy`` (No, 2), ``tgt_xy`` (Nt, 2): their positions.
    - ``obs_offsets`` (Ao, 2), ``tgt_offsets`` (At, 2): node offsets (dx, dy), stay first.
    - ``obs_next`` (No, Ao), ``tgt_next`` (Nt, At): int32 index of the successor among
      the player's free nodes, -1 where the move is not collision-free (stay never is).
    - ``obs_cost`` (Ao,): motion cost of each observer action.
    - ``visible`` (No, Nt) bool and ``stage_loss`` (No, Nt) float32 (eq. (2)).
    """

    nx: int
    ny: int
    resolution_m: float
    stage_period_s: float
    obs_nodes: np.ndarray
    tgt_nodes: np.ndarray
    obs_xy: np.ndarray
    tgt_xy: np.ndarray
    obs_offsets: np.ndarray
    tgt_offsets: np.ndarray
    obs_next: np.ndarray
    tgt_next: np.ndarray
    obs_cost: np.ndarray
    visible: np.ndarray
    stage_loss: np.ndarray

    @property
    def n_states(self) -> int:
        """Return the number of joint states No * Nt."""
        return int(len(self.obs_nodes) * len(self.tgt_nodes))

    def snap_observer(self, xy) -> int:
        """Return the index of the observer free node nearest to ``xy``."""
        return _nearest(self.obs_xy, xy)

    def snap_target(self, xy) -> int:
        """Return the index of the target free node nearest to ``xy``."""
        return _nearest(self.tgt_xy, xy)

    def summary(self) -> dict:
        """Return sizes as a JSON-ready dict."""
        return {'nx': self.nx, 'ny': self.ny, 'resolution_m': self.resolution_m,
                'stage_period_s': self.stage_period_s,
                'observer_nodes': int(len(self.obs_nodes)),
                'target_nodes': int(len(self.tgt_nodes)), 'joint_states': self.n_states,
                'observer_actions': int(len(self.obs_offsets)),
                'target_moves': int(len(self.tgt_offsets)),
                'visible_fraction': float(self.visible.mean()) if self.visible.size else 0.0}


def _nearest(nodes_xy: np.ndarray, xy) -> int:
    d2 = ((nodes_xy - np.asarray(xy, float)[None, :]) ** 2).sum(axis=1)
    return int(np.argmin(d2))


def _freeze(*arrays: np.ndarray) -> None:
    for a in arrays:
        a.setflags(write=False)


def move_offsets(reach_cells: float, metric: str) -> np.ndarray:
    """
    Return the int offsets (dx, dy) with norm <= reach, stay first, then by length.

    >>> move_offsets(1.0, 'chebyshev').shape
    (9, 2)
    """
    r = int(math.floor(reach_cells + 1e-6))
    d = np.array([(dx, dy) for dy in range(-r, r + 1) for dx in range(-r, r + 1)], dtype=int)
    norm = np.abs(d).max(axis=1) if metric == 'chebyshev' else np.hypot(d[:, 0], d[:, 1])
    d = d[norm <= reach_cells + 1e-6]
    length = np.hypot(d[:, 0], d[:, 1])
    angle = np.mod(np.arctan2(d[:, 1], d[:, 0]), 2 * np.pi)
    return d[np.lexsort((angle, length))]


def _free_nodes(scenario: Scenario, radius: float, grid: geometry.Grid) -> np.ndarray:
    """Return bool (ny * nx,): node free for a robot of this radius (touching is free)."""
    return geometry.free_mask(scenario, radius, grid).reshape(-1)


def _segments_free(scenario: Scenario, radius: float, a: np.ndarray, b: np.ndarray):
    return geometry.segments_free(scenario, radius, a, b)


def _pair_visibility(scenario: Scenario, xy: np.ndarray) -> np.ndarray:
    """Return the symmetric (N, N) bool matrix: segment xy_i-xy_j meets no obstacle interior."""
    n = len(xy)
    out = np.ones((n, n), dtype=bool)
    iu, ju = np.triu_indices(n, 1)
    chunk = 200_000
    for k in range(0, len(iu), chunk):
        i, j = iu[k:k + chunk], ju[k:k + chunk]
        out[i, j] = geometry.segments_visible(scenario, xy[i], xy[j])
    np.fill_diagonal(out, geometry.segments_visible(scenario, xy, xy))
    return np.where(np.tri(n, dtype=bool), out.T, out)


def _successors(nodes: np.ndarray, xy_all: np.ndarray, nx: int, ny: int,
                offsets: np.ndarray, scenario: Scenario, radius: float) -> np.ndarray:
    index_of = -np.ones(nx * ny, dtype=np.int64)
    index_of[nodes] = np.arange(len(nodes))
    ix, iy = nodes % nx, nodes // nx
    jx = ix[:, None] + offsets[None, :, 0]
    jy = iy[:, None] + offsets[None, :, 1]
    inside = (jx >= 0) & (jx < nx) & (jy >= 0) & (jy < ny)
    flat = np.where(inside, jy * nx + jx, 0)
    nxt = np.where(inside, index_of[flat], -1)
    a_i, a_k = np.nonzero(nxt >= 0)
    src = xy_all[nodes[a_i]]
    dst = xy_all[nodes[nxt[a_i, a_k]]]
    ok = _segments_free(scenario, radius, src, dst)
    nxt[a_i[~ok], a_k[~ok]] = -1
    nxt[:, STAY] = np.arange(len(nodes))
    return nxt.astype(np.int32)


def build_game(scenario: Scenario, config: GameConfig) -> JointGame:
    """
    Discretise ``scenario`` into the joint game of Sec. 4.1.

    Guarantees: stay is action 0 of both players and is always valid; ``obs_next`` and
    ``tgt_next`` only contain collision-free moves between free nodes; the sensor's
    field of view is ignored (the turret is assumed to point at the target).
    """
    h = float(config.resolution_m)
    try:
        grid = geometry.Grid.for_scene(scenario, h)
    except ValueError as exc:
        raise InputError(f'{scenario.source or scenario.name}: {exc}') from None
    nx, ny = grid.nx, grid.ny
    xy_all = grid.node_xy().reshape(-1, 2)
    vt, vo = scenario.target.max_speed, scenario.observer.max_speed
    if config.stage_period_s is not None:
        dt = float(config.stage_period_s)
    elif vt > 0:
        dt = h / vt
    else:
        raise InputError('target.max_speed is 0: give the game a stage_period_s')
    rt = config.target_reach_cells if config.target_reach_cells is not None else vt * dt / h
    ro = config.observer_reach_cells
    if ro is None:
        ro = max(1.0, vo * dt / h)
    obs_free = np.flatnonzero(_free_nodes(scenario, scenario.observer.radius, grid))
    tgt_free = np.flatnonzero(_free_nodes(scenario, scenario.target.radius, grid))
    if len(obs_free) == 0 or len(tgt_free) == 0:
        raise InputError(f'{scenario.source or scenario.name}: no free grid node at resolution '
                         f'{h:g} (try a finer grid)')
    obs_off = move_offsets(ro, config.metric)
    tgt_off = move_offsets(rt, config.metric)
    obs_next = _successors(obs_free, xy_all, nx, ny, obs_off, scenario, scenario.observer.radius)
    tgt_next = _successors(tgt_free, xy_all, nx, ny, tgt_off, scenario, scenario.target.radius)
    length = np.hypot(obs_off[:, 0], obs_off[:, 1])
    if config.motion == 'binary':
        cost = config.motion_cost * (length > 0)
    else:
        cost = config.motion_cost * length / max(ro, 1e-12)
    union = np.union1d(obs_free, tgt_free)
    vis_u = _pair_visibility(scenario, xy_all[union])
    oi, ti = np.searchsorted(union, obs_free), np.searchsorted(union, tgt_free)
    visible = vis_u[np.ix_(oi, ti)]
    delta = xy_all[obs_free][:, None, :] - xy_all[tgt_free][None, :, :]
    dist = np.hypot(delta[..., 0], delta[..., 1])
    sensor = scenario.sensor
    visible &= (dist >= sensor.min_range) & (dist <= sensor.max_range)
    if config.same_node_in_view:
        visible |= obs_free[:, None] == tgt_free[None, :]
    in_view = visible.copy()
    band = scenario.loss.distance_band
    if config.use_distance_band and band is not None:
        in_view &= (dist >= band[0]) & (dist <= band[1])
    loss = (~in_view).astype(np.float32)
    game = JointGame(nx=nx, ny=ny, resolution_m=h, stage_period_s=dt,
                     obs_nodes=obs_free, tgt_nodes=tgt_free, obs_xy=xy_all[obs_free],
                     tgt_xy=xy_all[tgt_free], obs_offsets=obs_off, tgt_offsets=tgt_off,
                     obs_next=obs_next, tgt_next=tgt_next,
                     obs_cost=np.asarray(cost, dtype=np.float32), visible=in_view,
                     stage_loss=loss)
    _freeze(game.obs_nodes, game.tgt_nodes, game.obs_xy, game.tgt_xy, game.obs_offsets,
            game.tgt_offsets, game.obs_next, game.tgt_next, game.obs_cost, game.visible,
            game.stage_loss)
    return game
