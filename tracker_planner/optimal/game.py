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
class Player:
    """
    One robot of a game on the node grid; every array is read-only.

    ``nodes`` (N,) flat ids of its free nodes, ``xy`` (N, 2) their positions,
    ``offsets`` (A, 2) its moves (stay first), ``successors`` (N, A) int32 successor (-1:
    not collision-free), ``cost`` (A,) float32 motion cost of each move (0 for a target).
    """

    nodes: np.ndarray
    xy: np.ndarray
    offsets: np.ndarray
    successors: np.ndarray
    cost: np.ndarray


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

    @property
    def observers(self) -> tuple['Player', ...]:
        """Return the one observer as a Player (the solver's view of every game)."""
        return (Player(nodes=self.obs_nodes, xy=self.obs_xy, offsets=self.obs_offsets,
                       successors=self.obs_next, cost=self.obs_cost),)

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


@dataclass(frozen=True, eq=False)
class TeamGame:
    """
    The joint game of K observers (a team) and the target; every array is read-only.

    A state is (o_1, ..., o_K, t), arrays indexed in that order (the target last).  The
    team's action is (u_1, ..., u_K), each from its own observer's move set; the target
    answers with one move.  The stage loss is 1 when no observer has the target in view
    (eq. (2) for a team: the target is seen by at least one member) plus the members'
    motion costs.  Observers neither occlude nor block each other here: dropping those
    constraints can only help the team, so the game's value stays a ceiling (a lower
    bound on the loss) for the team with them.

    - ``observers``: one Player per member; ``target``: the target's Player.
    - ``member_visible``: per member, bool (N_k, Nt), the single-observer "in view".
    - ``visible`` bool and ``stage_loss`` float32, both (N_1, ..., N_K, Nt).
    """

    nx: int
    ny: int
    resolution_m: float
    stage_period_s: float
    observers: tuple[Player, ...]
    target: Player
    member_visible: tuple[np.ndarray, ...]
    visible: np.ndarray
    stage_loss: np.ndarray

    @property
    def tgt_next(self) -> np.ndarray:
        """Return the target's successor table (Nt, At)."""
        return self.target.successors

    @property
    def shape(self) -> tuple[int, ...]:
        """Return the shape of the state arrays: (N_1, ..., N_K, Nt)."""
        return tuple(len(p.nodes) for p in self.observers) + (len(self.target.nodes),)

    @property
    def n_states(self) -> int:
        """Return the number of joint states N_1 * ... * N_K * Nt."""
        return int(np.prod(self.shape, dtype=np.int64))

    def snap(self, observers_xy, target_xy) -> tuple[int, ...]:
        """Return the state (o_1, ..., o_K, t): each robot's nearest own free node."""
        if len(observers_xy) != len(self.observers):
            raise ValueError(f'{len(observers_xy)} observer positions for a team of '
                             f'{len(self.observers)}')
        return tuple(_nearest(p.xy, xy) for p, xy in zip(self.observers, observers_xy)) + (
            _nearest(self.target.xy, target_xy),)

    def summary(self) -> dict:
        """Return sizes as a JSON-ready dict."""
        return {'nx': self.nx, 'ny': self.ny, 'resolution_m': self.resolution_m,
                'stage_period_s': self.stage_period_s,
                'observer_nodes': [int(len(p.nodes)) for p in self.observers],
                'target_nodes': int(len(self.target.nodes)), 'joint_states': self.n_states,
                'observer_actions': [int(len(p.offsets)) for p in self.observers],
                'target_moves': int(len(self.target.offsets)),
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


@dataclass(frozen=True)
class _Layout:
    """The node grid and stage of a game, shared by every player."""

    scenario: Scenario
    config: GameConfig
    grid: geometry.Grid
    nx: int
    ny: int
    xy_all: np.ndarray
    stage_period_s: float


def _layout(scenario: Scenario, config: GameConfig) -> _Layout:
    h = float(config.resolution_m)
    try:
        grid = geometry.Grid.for_scene(scenario, h)
    except ValueError as exc:
        raise InputError(f'{scenario.source or scenario.name}: {exc}') from None
    vt = scenario.target.max_speed
    if config.stage_period_s is not None:
        dt = float(config.stage_period_s)
    elif vt > 0:
        dt = h / vt
    else:
        raise InputError('target.max_speed is 0: give the game a stage_period_s')
    return _Layout(scenario=scenario, config=config, grid=grid, nx=grid.nx, ny=grid.ny,
                   xy_all=grid.node_xy().reshape(-1, 2), stage_period_s=dt)


def _player(layout: _Layout, robot, reach_cells: float, observer: bool, name: str) -> Player:
    """Return the free nodes, moves and successors of one robot (``robot``: a RobotSpec)."""
    scenario, config = layout.scenario, layout.config
    nodes = np.flatnonzero(_free_nodes(scenario, robot.radius, layout.grid))
    if len(nodes) == 0:
        raise InputError(f'{scenario.source or scenario.name}: {name}: no free grid node at '
                         f'resolution {config.resolution_m:g} (try a finer grid)')
    offsets = move_offsets(reach_cells, config.metric)
    nxt = _successors(nodes, layout.xy_all, layout.nx, layout.ny, offsets, scenario,
                      robot.radius)
    length = np.hypot(offsets[:, 0], offsets[:, 1])
    if not observer:
        cost = np.zeros(len(offsets))
    elif config.motion == 'binary':
        cost = config.motion_cost * (length > 0)
    else:
        cost = config.motion_cost * length / max(reach_cells, 1e-12)
    player = Player(nodes=nodes, xy=layout.xy_all[nodes], offsets=offsets, successors=nxt,
                    cost=np.asarray(cost, dtype=np.float32))
    _freeze(player.nodes, player.xy, player.offsets, player.successors, player.cost)
    return player


def _target_player(layout: _Layout) -> Player:
    h, dt = layout.config.resolution_m, layout.stage_period_s
    target = layout.scenario.target
    rt = layout.config.target_reach_cells
    if rt is None:
        rt = target.max_speed * dt / h
    return _player(layout, target, rt, False, 'target')


def _observer_player(layout: _Layout, robot, name: str) -> Player:
    ro = layout.config.observer_reach_cells
    if ro is None:
        ro = max(1.0, robot.max_speed * layout.stage_period_s / layout.config.resolution_m)
    return _player(layout, robot, ro, True, name)


def _in_view(layout: _Layout, observers: tuple[Player, ...], target: Player,
             sensors=None) -> list:
    """
    Return, per observer, the bool (N_k, Nt) table of eq. (2)'s "target in view".

    In view: the segment meets no obstacle interior, the distance lies within the sensor
    range (and the loss distance band, when used); both robots on one node count as in
    view with ``same_node_in_view``.  One visibility matrix over the union of all the
    players' nodes serves every observer.  ``sensors``: one SensorSpec per observer
    (default: the scenario's sensor for all).
    """
    scenario, config = layout.scenario, layout.config
    union = target.nodes
    for obs in observers:
        union = np.union1d(union, obs.nodes)
    vis_u = _pair_visibility(scenario, layout.xy_all[union])
    ti = np.searchsorted(union, target.nodes)
    band = scenario.loss.distance_band
    sensors = [scenario.sensor] * len(observers) if sensors is None else list(sensors)
    out = []
    for obs, sensor in zip(observers, sensors):
        visible = vis_u[np.ix_(np.searchsorted(union, obs.nodes), ti)]
        delta = obs.xy[:, None, :] - target.xy[None, :, :]
        dist = np.hypot(delta[..., 0], delta[..., 1])
        visible &= (dist >= sensor.min_range) & (dist <= sensor.max_range)
        if config.same_node_in_view:
            visible |= obs.nodes[:, None] == target.nodes[None, :]
        if config.use_distance_band and band is not None:
            visible &= (dist >= band[0]) & (dist <= band[1])
        out.append(visible)
    return out


def build_game(scenario: Scenario, config: GameConfig) -> JointGame:
    """
    Discretise ``scenario`` into the joint game of Sec. 4.1.

    Guarantees: stay is action 0 of both players and is always valid; ``obs_next`` and
    ``tgt_next`` only contain collision-free moves between free nodes; the sensor's
    field of view is ignored (the turret is assumed to point at the target).
    """
    layout = _layout(scenario, config)
    obs = _observer_player(layout, scenario.observer, 'observer')
    tgt = _target_player(layout)
    (in_view,) = _in_view(layout, (obs,), tgt)
    loss = (~in_view).astype(np.float32)
    game = JointGame(nx=layout.nx, ny=layout.ny, resolution_m=float(config.resolution_m),
                     stage_period_s=layout.stage_period_s,
                     obs_nodes=obs.nodes, tgt_nodes=tgt.nodes, obs_xy=obs.xy,
                     tgt_xy=tgt.xy, obs_offsets=obs.offsets, tgt_offsets=tgt.offsets,
                     obs_next=obs.successors, tgt_next=tgt.successors, obs_cost=obs.cost,
                     visible=in_view, stage_loss=loss)
    _freeze(game.visible, game.stage_loss)
    return game


def build_team_game(scenario: Scenario, config: GameConfig, observers=None) -> TeamGame:
    """
    Discretise ``scenario`` into the joint game of a team (Sec. 4.1 with a team action).

    ``observers``: the members' RobotSpecs (radius, max_speed and, for an ObserverSpec,
    its own sensor are used); default ``scenario.team``.  The grid, the moves, the
    collision checks and the visibility are those of ``build_game`` (one observer), so a
    team of one is that game.
    """
    members = tuple(scenario.team if observers is None else observers)
    if not members:
        raise InputError(f'{scenario.source or scenario.name}: a team needs an observer')
    layout = _layout(scenario, config)
    tgt = _target_player(layout)
    players = tuple(_observer_player(layout, r, f'observer {k + 1}')
                    for k, r in enumerate(members))
    sensors = [getattr(m, 'sensor', None) or scenario.sensor for m in members]
    views = _in_view(layout, players, tgt, sensors)
    k_obs = len(players)
    lost = np.ones(tuple(len(p.nodes) for p in players) + (len(tgt.nodes),), dtype=bool)
    for k, view in enumerate(views):
        shape = [1] * k_obs + [len(tgt.nodes)]
        shape[k] = len(players[k].nodes)
        lost &= ~view.reshape(shape)
    game = TeamGame(nx=layout.nx, ny=layout.ny, resolution_m=float(config.resolution_m),
                    stage_period_s=layout.stage_period_s, observers=players, target=tgt,
                    member_visible=tuple(views), visible=~lost,
                    stage_loss=lost.astype(np.float32))
    _freeze(game.visible, game.stage_loss, *game.member_visible)
    return game
