"""
Optimal observer motion for a predictable target by dynamic programming (Sec. 3).

The four steps of Sec. 3.1:

1. a grid of the observer's free configuration space (nodes at cell centres)
   times the stages k = 1..K+1;
2. per stage, the nodes from which the target (at its known position) is
   visible: the target's visibility polygon (the complement of the shadows
   the obstacle edges cast, the same region as
   ``visibility_polygon``) is scan-converted onto the grid,
   then the sensor ranges and the distance band are applied exactly per node;
3. the backward recursion of eq. (3) from stage K+1 down to 1, with L*_{k+1}
   evaluated at the continuous successor by bilinear interpolation
   (:mod:`tracker_planner.offline.kernel`, +inf rule documented there);
4. extraction: eq. (3) is re-evaluated at the actual continuous state at every
   stage (exact segment checks, interpolated L*_{k+1}); node indices are
   never replayed.  The extracted path's loss is then recomputed with exact
   visibility (:func:`trajectory_loss`).

Loss (eq. (1), (2)): the sum over k=1..K of the motion cost of u_k plus
``visibility_penalty`` for every stage k=1..K+1 at which the target is not
visible.  Motion cost is 1 per moving stage (``binary``) or the distance
moved (``proportional``).

Memory: extraction needs L*_{k+1} at arbitrary points, which a per-node policy
alone cannot give.  The backward pass stores the minimising action per node
and stage (uint8) and, when all K+1 float arrays do not fit
``store_budget_mb``, only every c-th cost-to-go array (c ~ sqrt(K)).
Extraction rebuilds one block of c arrays at a time from the next checkpoint
by *evaluating the stored policy* (one action per node instead of A, bit for
bit the same values): O(sqrt(K)) float arrays plus K bytes per node.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
import sys
import time
import tracemalloc
from typing import Callable, Optional

import numpy as np
import shapely
from tracker_planner.actions import ActionSet
from tracker_planner.errors import InputError
from tracker_planner.geometry import (free_mask, Grid, grown_obstacles, kernels,
                                      obstacle_union, segments_free, segments_visible)
from tracker_planner.geometry.raster import (oriented_rings, ring_edges, shadow_polygons,
                                             swept_mask, winding_of_polygons)
from tracker_planner.offline import ACTION_SETS, kernel
from tracker_planner.scenario import Scenario

_TIE_REL = 1e-9         # extraction: costs this close count as equal (stay wins)
KERNELS = ('c', 'numba', 'numpy')


@dataclass(frozen=True)
class OfflineConfig:
    """
    Discretisation and mode of the offline DP.

    ``resolution`` grid spacing (scenario units); ``actions`` one of
    ``ACTION_SETS``; ``headings`` M and ``speeds`` S of the action sets;
    ``feasibility`` backchains V_k intersected with A_k instead of optimising
    the penalty (Sec. 3, first paragraphs); ``kernel`` ``c`` (the compiled
    ``_ckernel``; falls back to numba with a one-line notice when it is not
    built), ``numba`` or ``numpy`` (the per-action baseline); ``precision``
    the cost-to-go arrays' float type (float32 halves memory and doubles the
    SIMD width; costs up to 1e5 keep about 0.01 absolute precision, and the
    reported loss is recomputed in float64 from the path anyway);
    ``store_budget_mb`` bounds the cost-to-go arrays kept for extraction.
    """

    resolution: float = 1.0
    actions: str = 'headings'
    headings: int = 16
    speeds: int = 3
    feasibility: bool = False
    kernel: str = 'c'
    precision: str = 'float32'
    store_budget_mb: float = 24.0

    def __post_init__(self) -> None:
        if not (self.resolution > 0 and math.isfinite(self.resolution)):
            raise InputError(f'resolution: must be a finite number > 0, got {self.resolution}')
        if self.actions not in ACTION_SETS:
            raise InputError(f'actions: must be one of {", ".join(ACTION_SETS)}, '
                             f'got {self.actions!r}')
        if not 1 <= self.headings <= 360:
            raise InputError(f'headings: must be in [1, 360], got {self.headings}')
        if not 1 <= self.speeds <= 32:
            raise InputError(f'speeds: must be in [1, 32], got {self.speeds}')
        if self.kernel not in KERNELS:
            raise InputError(f'kernel: must be one of {", ".join(KERNELS)}, '
                             f'got {self.kernel!r}')
        if self.precision not in ('float32', 'float64'):
            raise InputError(f'precision: must be float32 or float64, got {self.precision!r}')


@dataclass(frozen=True)
class OfflineResult:
    """
    The DP's outcome for one scenario.

    ``observer_path`` (K+1, 2) is the extracted trajectory; ``loss``,
    ``lost_stages`` (1-based stage numbers), ``motion_loss`` and
    ``visibility_loss`` are recomputed from it with exact visibility;
    ``loss_grid`` is the DP's own estimate L*_1 at the start.  In feasibility
    mode ``feasible`` tells whether some trajectory keeps the target visible at
    every stage and ``feasible_initial`` marks the nodes it can start from
    (None otherwise).  ``fallback_stages`` lists stages at which no action had
    a finite interpolated cost at the continuous state (the observer stayed).
    ``stationary_lost`` is the fewest stages an observer standing still on any
    free node loses (grid flags): > 0 means motion is necessary.
    """

    scenario: Scenario
    config: OfflineConfig
    grid: Grid
    actions: ActionSet
    target_path: np.ndarray
    observer_path: Optional[np.ndarray]
    visible: Optional[np.ndarray]
    loss: Optional[float]
    loss_grid: float
    motion_loss: Optional[float]
    visibility_loss: Optional[float]
    lost_stages: tuple[int, ...]
    observer_distance: Optional[float]
    feasible: Optional[bool]
    feasible_initial: Optional[np.ndarray]
    fallback_stages: tuple[int, ...]
    stationary_lost: int = 0
    seconds: dict = field(default_factory=dict)
    peak_memory_mb: float = 0.0
    kernel_used: str = ''


# --------------------------------------------------------------------------- actions

def build_actions(scenario: Scenario, config: OfflineConfig) -> ActionSet:
    """
    Return the action set: stay first, then the moves of eq. (4).

    ``headings``: max speed in M headings; ``speeds``: S levels v_max*s/S times
    M headings; ``grid8``: one step to each of the 8 neighbouring nodes.  No
    displacement exceeds max_speed * stage_period.
    """
    step_max = scenario.observer.max_speed * scenario.stage_period
    h = config.resolution
    if config.actions == 'grid8':
        if h * math.sqrt(2.0) > step_max * (1 + 1e-12):
            raise InputError(f'resolution: grid8 needs resolution <= max_speed * stage_period'
                             f' / sqrt(2) = {step_max / math.sqrt(2.0):g}, got {h:g}')
        moves = [(dx * h, dy * h) for dy in (-1, 0, 1) for dx in (-1, 0, 1) if dx or dy]
    else:
        ang = 2 * math.pi * np.arange(config.headings) / config.headings
        unit = np.round(np.stack([np.cos(ang), np.sin(ang)], axis=1), 15)
        levels = [1.0] if config.actions == 'headings' else \
            [s / config.speeds for s in range(1, config.speeds + 1)]
        moves = [tuple(step_max * lv * u) for lv in levels for u in unit] if step_max > 0 else []
    disp = np.array([(0.0, 0.0)] + moves, dtype=float)
    length = np.hypot(disp[:, 0], disp[:, 1])
    if scenario.loss.motion == 'proportional':
        costs = length
    else:
        costs = (length > 0).astype(float)
    dt = scenario.stage_period
    headings = np.arctan2(disp[:, 1], disp[:, 0])
    speeds = length / dt if dt > 0 else np.zeros_like(length)
    return ActionSet(np.zeros(2), disp, headings, speeds, dt, costs)


# --------------------------------------------------------------------------- geometry

def stage_visibility(scenario: Scenario, grid: Grid, free: np.ndarray,
                     targets: np.ndarray) -> np.ndarray:
    """
    Return bool (K+1, ny, nx), packed along x (``np.packbits`` axis 2): V_k on the grid.

    A node is marked when it is free, its segment to the target meets no
    obstacle interior (the target's visibility polygon, scan-converted as the
    complement of the union of the shadows the obstacle edges cast from the
    target, :func:`tracker_planner.geometry.raster.shadow_polygons`; the same
    set as :func:`tracker_planner.geometry.visibility_polygon`) and it is
    within the sensor ranges and the distance band, applied exactly per node
    (Sec. 3.1, step 2).  No node sees a target outside the workspace or inside
    an obstacle.
    """
    xs, ys = grid.xs(), grid.ys()
    sensor, band = scenario.sensor, scenario.loss.distance_band
    lo = max(sensor.min_range, band[0] if band else 0.0)
    hi = min(sensor.max_range, band[1] if band else math.inf)
    ws = scenario.workspace
    union = obstacle_union(scenario)
    rings = oriented_rings(union) if not union.is_empty else []
    edges = ring_edges(rings)
    # every node is within reach / sqrt(2) of any target in the workspace
    reach = 2.0 * math.hypot(ws.width, ws.height) + 1.0
    targets = np.asarray(targets, dtype=float)
    usable = ((targets[:, 0] >= 0) & (targets[:, 0] <= ws.width) & (targets[:, 1] >= 0)
              & (targets[:, 1] <= ws.height))
    if rings:
        usable &= ~shapely.contains_xy(union, targets[:, 0], targets[:, 1])
    packed = np.zeros((len(targets), grid.ny, (grid.nx + 7) // 8), dtype=np.uint8)
    for k, t in enumerate(targets):
        if not usable[k]:
            continue
        inside = free.copy()
        if rings:
            amb = np.zeros(free.shape, dtype=bool)
            inside &= winding_of_polygons(shadow_polygons(edges, t, reach), grid, amb) <= 0
            # nodes on a shadow's edge (a ray grazing a vertex): decide exactly
            amb &= free
            if amb.any():
                iy, ix = np.nonzero(amb)
                pts = np.stack([xs[ix], ys[iy]], axis=1)
                inside[iy, ix] = segments_visible(scenario, pts, np.broadcast_to(t, pts.shape))
        if lo > 0 or math.isfinite(hi):
            d2 = (xs[None, :] - t[0]) ** 2 + (ys[:, None] - t[1]) ** 2
            inside &= (d2 >= lo * lo) & (d2 <= hi * hi)
        packed[k] = np.packbits(inside, axis=1)
    return packed


def allowed_masks(scenario: Scenario, grid: Grid, actions: ActionSet,
                  free: np.ndarray) -> np.ndarray:
    """
    Return uint8 (A, ny, nx): 1 where the whole segment node -> node + d_a is free.

    Exact for nodes: the start node is free, the end lies in the workspace
    shrunk by the robot radius, and the node is outside the Minkowski sum of
    the grown obstacles with the segment (static, so computed once).
    """
    r = scenario.observer.radius
    ws = scenario.workspace
    rings = oriented_rings(grown_obstacles(scenario, r))
    xs, ys = grid.xs(), grid.ys()
    tol = 1e-9 * max(ws.width, ws.height)
    out = np.empty((actions.count, grid.ny, grid.nx), dtype=np.uint8)
    for a, d in enumerate(actions.displacements):
        okx = (xs + d[0] >= r - tol) & (xs + d[0] <= ws.width - r + tol)
        oky = (ys + d[1] >= r - tol) & (ys + d[1] <= ws.height - r + tol)
        ok = free & oky[:, None] & okx[None, :]
        if rings:
            ok &= ~swept_mask(rings, d, grid)
        out[a] = ok
    return out


def trajectory_loss(scenario: Scenario, path: np.ndarray,
                    targets: Optional[np.ndarray] = None) -> tuple[float, float, float,
                                                                   np.ndarray]:
    """
    Return (loss, motion_loss, visibility_loss, visible (K+1,)) of a path, exactly.

    Visibility uses :func:`tracker_planner.geometry.segments_visible` with the
    sensor ranges and the distance band; motion costs as in the loss spec.
    """
    path = np.asarray(path, dtype=float)
    if targets is None:
        targets = scenario.target_stage_positions()
    sensor, spec = scenario.sensor, scenario.loss
    visible = segments_visible(scenario, path, targets, sensor.min_range, sensor.max_range,
                               spec.distance_band)
    steps = np.hypot(*np.diff(path, axis=0).T)
    motion = float(steps.sum() if spec.motion == 'proportional'
                   else np.count_nonzero(steps > 1e-12))
    vis = float(spec.visibility_penalty * np.count_nonzero(~visible))
    return motion + vis, motion, vis, visible


# --------------------------------------------------------------------------- the DP

class _Backward:
    """The backward recursion of eq. (3) over stages, with optional checkpoints."""

    def __init__(self, scenario: Scenario, config: OfflineConfig, actions: ActionSet,
                 allowed: np.ndarray, vis_packed: np.ndarray, free: np.ndarray,
                 grid: Grid, kernel_name: str) -> None:
        self.k_final = scenario.stages + 1
        self.nx = grid.nx
        self.free = free
        self.vis = vis_packed
        self.stencil = kernel.make_stencil(actions.displacements, grid.resolution)
        if kernel_name in ('c', 'numba'):
            # obstacle nodes are +inf at every stage: only corner-cutting pairs need listing
            if kernel_name == 'c':     # the compiled kernel takes them as a dense bit mask
                self.blocked = kernel.blocked_mask(allowed, self.stencil, always_inf=~free)
            else:
                self.blocked = kernel.blocked_lists(allowed, self.stencil, always_inf=~free)
            self.allowed = None
        else:
            self.blocked = None
            self.allowed = allowed
        self.feasibility = config.feasibility
        self.penalty = float(scenario.loss.visibility_penalty)
        self.costs = actions.costs
        self.dtype = np.dtype(config.precision)
        self.kernel_name = kernel_name
        self.compiled = kernel.CompiledKernel(self.stencil, self.costs, free.shape, self.dtype,
                                              self.blocked) if kernel_name == 'c' else None
        if self.compiled is not None:
            self.blocked = None     # the kernel keeps them as bits
        # stage cost off V_k: the penalty (or +inf in feasibility mode), +inf in obstacles
        off = np.inf if self.feasibility else self.penalty
        self.unseen_cost = np.where(free, off, np.inf).astype(self.dtype)
        self.visible_count: Optional[np.ndarray] = np.zeros(free.shape, dtype=np.int32)
        # the compact per-stage policy: action index per node (uint8 below 255 actions)
        dtype = np.uint8 if actions.count < 255 else np.uint16
        self.policy = np.zeros((self.k_final - 1,) + free.shape, dtype=dtype)

    def stage_cost(self, k: int) -> np.ndarray:
        """Return l_v at stage k per node: penalty (or +inf when feasibility) if not in V_k."""
        # V_k holds free nodes only, so this equals penalty/inf off V_k and inf in obstacles
        return kernel.stage_cost_packed(self.vis[k - 1], self.nx, self.unseen_cost,
                                        self.visible_count)

    def step(self, k: int, next_cost: np.ndarray) -> np.ndarray:
        """Return L*_k from L*_{k+1} (eq. (3)), storing the minimising action of stage k."""
        if self.compiled is not None:
            return self.compiled.backup(next_cost, self.unseen_cost, self.policy[k - 1],
                                        packed=self.vis[k - 1], count=self.visible_count)
        if self.kernel_name == 'numba':
            return kernel.backup_numba(next_cost, self.stencil, self.costs, None,
                                       self.stage_cost(k), self.policy[k - 1], self.blocked)
        return kernel.backup_numpy(next_cost, self.stencil, self.costs, self.allowed,
                                   self.stage_cost(k), self.policy[k - 1])

    def replay(self, k: int, next_cost: np.ndarray,
               window: Optional[tuple[int, int, int, int]] = None) -> np.ndarray:
        """
        Return L*_k again from L*_{k+1} and the stored policy (bit for bit, 1/A the work).

        With the compiled kernel and a ``window`` (r0, r1, c0, c1) only those
        nodes are evaluated (+inf elsewhere).
        """
        if self.compiled is not None:
            return self.compiled.evaluate(next_cost, self.policy[k - 1], self.unseen_cost,
                                          packed=self.vis[k - 1], window=window)
        return kernel.evaluate_policy(next_cost, self.stencil, self.costs, self.policy[k - 1],
                                      self.stage_cost(k))

    def run(self, k_top: int, cost_top: np.ndarray, k_low: int,
            keep: Callable[[int], bool], replay: bool = False,
            windows: Optional[dict] = None) -> tuple[np.ndarray, dict[int, np.ndarray]]:
        """
        Return (L*_{k_low}, kept arrays {k: L*_k}) going down from L*_{k_top}.

        ``windows`` {k: (r0, r1, c0, c1)} limits replayed stages to those nodes.
        """
        kept = {k_top: cost_top} if keep(k_top) else {}
        cost = cost_top
        for k in range(k_top - 1, k_low - 1, -1):
            if replay:
                cost = self.replay(k, cost, None if windows is None else windows.get(k))
            else:
                cost = self.step(k, cost)
            if keep(k):
                kept[k] = cost
        return cost, kept


_MAX_NODES = 4_000_000
_MAX_MASK_BYTES = 128_000_000
_MAX_WORK = 4e9
_MAX_ACTIONS = 1024


def _check_size(n_cells: int, n_actions: int, stages: int) -> None:
    """Refuse problems that would not fit in memory or would run for minutes."""
    if n_actions > _MAX_ACTIONS:
        raise InputError(f'actions: {n_actions} actions is too many (at most {_MAX_ACTIONS}); '
                         'use fewer --headings or --speeds')
    if n_cells > _MAX_NODES:
        raise InputError(f'resolution: {n_cells} grid nodes is too many (at most '
                         f'{_MAX_NODES}); use a coarser --resolution')
    if n_cells * n_actions > _MAX_MASK_BYTES:
        raise InputError(f'actions: {n_actions} actions x {n_cells} nodes needs more than '
                         f'{_MAX_MASK_BYTES // 1_000_000} MB of action masks; use fewer '
                         'headings/speeds or a coarser --resolution')
    if float(n_cells) * n_actions * stages > _MAX_WORK:
        raise InputError(f'stages: {stages} stages x {n_actions} actions x {n_cells} nodes '
                         f'is more than {_MAX_WORK:.0e} backups; use a coarser --resolution '
                         'or fewer actions')


def _block_size(k_final: int, array_mb: float, budget_mb: float) -> int:
    """
    Return the checkpoint spacing c: the shortest blocks whose arrays fit the budget.

    The pass keeps about k_final / c checkpoints and extraction rebuilds one
    block of c arrays at a time, so c is the least c >= 2 with
    ceil(k_final / c) + c arrays within ``budget_mb``; if none fits, the
    O(sqrt(K)) spacing.
    """
    n_budget = budget_mb / array_mb if array_mb > 0 else math.inf
    for c in range(2, k_final + 1):
        if math.ceil(k_final / c) + 1 + c <= n_budget:
            return c
    return max(2, int(math.ceil(math.sqrt(k_final))))


def _nearest_free_node(grid: Grid, free: np.ndarray, p) -> np.ndarray:
    xy = grid.node_xy()
    d2 = (xy[..., 0] - p[0]) ** 2 + (xy[..., 1] - p[1]) ** 2
    d2[~free] = np.inf
    iy, ix = np.unravel_index(int(np.argmin(d2)), d2.shape)
    if not np.isfinite(d2[iy, ix]):
        raise InputError('observer.start: no free grid node to snap the start to')
    return xy[iy, ix].copy()


def plan_offline(scenario: Scenario, config: OfflineConfig,
                 progress: Optional[Callable[[str], None]] = None,
                 masks: Optional[Callable[[Grid, ActionSet], tuple]] = None) -> OfflineResult:
    """
    Solve the offline problem of Sec. 3 and extract the optimal trajectory.

    ``masks(grid, actions)`` may return (free, allowed) as :func:`free_mask` and
    :func:`allowed_masks` would (a caller that solves many windows of one map slices
    them from the map's, computed once).

    Guarantees: every extracted step is one of the action set's displacements
    (so never faster than ``observer.max_speed``), passes an exact segment
    check against the grown obstacles, and the reported loss is recomputed
    from the path with exact visibility.  Raises InputError when the target
    is not predictable or the grid is unusable.
    """
    say = progress or (lambda _msg: None)
    secs: dict[str, float] = {}
    clock = _Clock(secs)
    clock.start('jit')
    kernel_name = config.kernel
    if kernel_name == 'c' and not kernel.have_compiled():
        kernel_name = 'numba'
        (progress or _stderr)('compiled DP kernel not built '
                              f'({kernel.c_missing_reason()}); using numba')
    if kernel_name == 'numba' and not kernel.have_numba():
        (progress or _stderr)(f'numba DP kernel unavailable ({kernels.missing_reason("dp")}); '
                              'using numpy')
        kernel_name = 'numpy'
    if kernel_name == 'numba':
        # only the specialisation this problem uses (policy uint8 below 255 actions)
        n_act = build_actions(scenario, config).count
        kernel.warm_up((np.dtype(config.precision).type,),
                       (np.uint8 if n_act < 255 else np.uint16,))
    clock.stop('jit')
    meter = _PeakMemory()
    clock.start('total')
    try:
        targets = scenario.target_stage_positions()
        try:
            grid = Grid.for_scene(scenario, config.resolution)
        except ValueError as exc:
            raise InputError(f'resolution: {exc}') from None
        actions = build_actions(scenario, config)
        n_cells = grid.nx * grid.ny
        _check_size(n_cells, actions.count, scenario.stages)

        clock.start('actions')
        if masks is None:
            free = free_mask(scenario, scenario.observer.radius, grid)
            allowed = allowed_masks(scenario, grid, actions, free)
        else:
            free, allowed = masks(grid, actions)
        clock.stop('actions')
        clock.start('visibility')
        vis = stage_visibility(scenario, grid, free, targets)
        clock.stop('visibility')
        say(f'grid {grid.nx} x {grid.ny}, {actions.count} actions, {scenario.stages} stages; '
            f'visibility {secs["seconds_visibility"]:.2f} s')

        back = _Backward(scenario, config, actions, allowed, vis, free, grid, kernel_name)
        del allowed     # the numba kernel keeps only the short blocked lists
        k_final = back.k_final
        array_mb = n_cells * np.dtype(config.precision).itemsize / 1e6
        store_all = (k_final + 1) * array_mb <= config.store_budget_mb
        block = 1 if store_all else _block_size(k_final, array_mb, config.store_budget_mb)

        def is_checkpoint(k: int) -> bool:
            return store_all or (k - 1) % block == 0 or k == k_final

        clock.start('dp')
        cost1, kept = back.run(k_final, back.stage_cost(k_final), 1, is_checkpoint)
        clock.stop('dp')
        # the best an observer standing still on a node can do (grid flags)
        stationary_lost = int(k_final - back.visible_count[free].max()) if free.any() \
            else k_final
        back.visible_count = None
        back.allowed = None     # extraction checks segments exactly; free the masks
        back.blocked = None
        if back.compiled is not None:
            back.compiled.release_masks()       # extraction only replays the policy
        mode = 'all arrays kept' if store_all else f'checkpoints every {block} stages'
        say(f'dp {secs["seconds_dp"]:.2f} s ({mode})')

        clock.start('extract')
        finite = np.isfinite(cost1)
        start = scenario.observer.start
        feasible = None
        feasible_initial = None
        if config.feasibility:
            feasible_initial = finite.copy()
        if start is None:
            if not finite.any():
                x1 = None
            else:
                iy, ix = np.unravel_index(int(np.argmin(cost1)), cost1.shape)
                x1 = grid.node_xy()[iy, ix].copy()
        elif config.actions == 'grid8':
            x1 = _nearest_free_node(grid, free, start)
        else:
            x1 = np.asarray(start, dtype=float)
        loss_grid = math.inf if x1 is None else float(
            kernel.interpolate(cost1, x1[None], grid.resolution)[0])
        if config.feasibility:
            feasible = bool(math.isfinite(loss_grid))
            if start is not None and config.actions != 'grid8':
                # the start need not be a node: one eq. (3) step decides it
                feasible = None
        path = None
        fallback: list[int] = []
        if x1 is not None and feasible is not False:
            path, fallback, first_finite = _extract(scenario, back, kept, x1, actions, grid)
            if config.feasibility and feasible is None:
                feasible = first_finite and _stage_visible(back, grid, 1, x1)
        del kept
        clock.stop('extract')

        loss = motion = vis_loss = distance = None
        visible = None
        lost: tuple[int, ...] = ()
        if path is not None:
            loss, motion, vis_loss, visible = trajectory_loss(scenario, path, targets)
            lost = tuple(int(k) + 1 for k in np.flatnonzero(~visible))
            distance = float(np.hypot(*np.diff(path, axis=0).T).sum())
        clock.stop('total')
    finally:
        peak = meter.stop()
    return OfflineResult(
        scenario=scenario, config=config, grid=grid, actions=actions, target_path=targets,
        observer_path=path, visible=visible, loss=loss, loss_grid=loss_grid,
        motion_loss=motion, visibility_loss=vis_loss, lost_stages=lost,
        observer_distance=distance, feasible=feasible, feasible_initial=feasible_initial,
        fallback_stages=tuple(fallback), stationary_lost=stationary_lost, seconds=secs,
        peak_memory_mb=peak, kernel_used=kernel_name)


def _stderr(msg: str) -> None:
    sys.stderr.write(f'tracker_planner.offline: {msg}\n')


class _Clock:
    """Wall (``seconds_<name>``) and CPU (``cpu_seconds_<name>``) time of named phases."""

    def __init__(self, out: dict) -> None:
        self.out = out
        self.started: dict[str, tuple[float, float]] = {}

    def start(self, name: str) -> None:
        """Start timing a phase."""
        self.started[name] = (time.perf_counter(), time.process_time())

    def stop(self, name: str) -> None:
        """Record the phase's wall and CPU seconds."""
        wall, cpu = self.started.pop(name)
        self.out[f'seconds_{name}'] = time.perf_counter() - wall
        self.out[f'cpu_seconds_{name}'] = time.process_time() - cpu


class _PeakMemory:
    """
    Peak memory of the planning itself, in MB above the resident size at start.

    Linux: resets the kernel's high-water mark (``/proc/self/clear_refs``) and
    reads ``VmHWM``; elsewhere falls back to tracemalloc (Python allocations).
    Exact in a fresh process (the command); in a long-running process memory
    the allocator already holds is reused and the figure is a lower bound.
    """

    def __init__(self) -> None:
        self.base = None
        try:
            with open('/proc/self/clear_refs', 'w') as f:
                f.write('5')
            self.base = self._status('VmRSS')
        except OSError:
            self.tracing = not tracemalloc.is_tracing()
            if self.tracing:
                tracemalloc.start()
            tracemalloc.reset_peak()

    @staticmethod
    def _status(key: str) -> float:
        with open('/proc/self/status') as f:
            for line in f:
                if line.startswith(key + ':'):
                    return float(line.split()[1]) / 1024.0
        raise OSError(f'{key} not in /proc/self/status')

    def stop(self) -> float:
        """Return the peak in MB since construction."""
        if self.base is not None:
            return max(0.0, self._status('VmHWM') - self.base)
        peak = tracemalloc.get_traced_memory()[1] / 1e6
        if self.tracing:
            tracemalloc.stop()
        return peak


def _stage_visible(back: _Backward, grid: Grid, k: int, x: np.ndarray) -> bool:
    cost = back.stage_cost(k)
    return bool(np.isfinite(kernel.interpolate(cost, x[None], grid.resolution)[0]))


def _reach_windows(back: _Backward, grid: Grid, x: np.ndarray, k: int,
                   top: int) -> Optional[dict]:
    """
    Return {m: (r0, r1, c0, c1)} for stages k+1..top-1: the nodes extraction can need.

    From stage k on the observer moves at most ``pad - 2`` nodes per stage, and
    a stencil reaches one node further, so L*_{m} is needed only within
    ``pad * (m - k) + 2`` nodes of x_k's node; a replayed node reads L*_{m+1}
    at most ``pad - 1`` nodes away, inside the next, larger window.  None
    without the compiled kernel (the fallbacks replay whole arrays).
    """
    if back.compiled is None:
        return None
    pad = back.stencil.pad
    g = np.asarray(x, dtype=float) / grid.resolution - 0.5
    cx, cy = int(math.floor(g[0])), int(math.floor(g[1]))
    out = {}
    for m in range(k + 1, top):
        r = pad * (m - k) + 2
        out[m] = (max(0, cy - r), min(grid.ny, cy + r + 2), max(0, cx - r),
                  min(grid.nx, cx + r + 2))
    return out


def _inside(box: tuple[int, int, int, int], x: np.ndarray, actions: ActionSet, grid: Grid,
            pad: int) -> bool:
    """Return whether every successor stencil of x lies in the window box."""
    g = (x[None, :] + actions.displacements) / grid.resolution - 0.5
    lo = np.floor(g).astype(np.int64)
    lo[:, 0] = np.clip(lo[:, 0], 0, grid.nx - 1)
    lo[:, 1] = np.clip(lo[:, 1], 0, grid.ny - 1)
    hi_x = np.minimum(lo[:, 0] + 1, grid.nx - 1)
    hi_y = np.minimum(lo[:, 1] + 1, grid.ny - 1)
    r0, r1, c0, c1 = box
    return bool(lo[:, 1].min() >= r0 and hi_y.max() < r1 and lo[:, 0].min() >= c0
                and hi_x.max() < c1)


def _cheapest_free(scenario: Scenario, radius: float, x: np.ndarray, cand: np.ndarray,
                   vals: np.ndarray) -> Optional[int]:
    """
    Return the first action whose segment is free and whose value is the least (ties).

    Values within ``_TIE_REL`` of the least free one count as equal, so the
    lowest index wins (stay first).  The exact segment checks run in order of
    increasing value, a few at a time, and stop once the least free value and
    everything tied with it are known: the same action as checking all.
    None when no free action has a finite value.
    """
    order = np.argsort(vals, kind='stable')
    order = order[np.isfinite(vals[order])]
    ok = np.zeros(len(vals), dtype=bool)
    i, chunk = 0, 4
    while i < len(order):
        idx = order[i:i + chunk]
        i += len(idx)
        ok[idx] = segments_free(scenario, radius, np.broadcast_to(x, (len(idx), 2)), cand[idx])
        hit = idx[ok[idx]]
        if len(hit):
            best = float(vals[hit[0]])
            lim = best + _TIE_REL * max(1.0, abs(best))
            rest = order[i:][vals[order[i:]] <= lim]
            if len(rest):
                ok[rest] = segments_free(scenario, radius,
                                         np.broadcast_to(x, (len(rest), 2)), cand[rest])
            return int(np.flatnonzero(ok & (vals <= lim))[0])
        chunk *= 2
    return None


def _extract(scenario: Scenario, back: _Backward, kept: dict, x1: np.ndarray,
             actions: ActionSet, grid: Grid) -> tuple[np.ndarray, list[int], bool]:
    """
    Return (path (K+1, 2), fallback stages, whether every chosen step was finite).

    Eq. (3) at the continuous state: for each action, an exact segment check and
    L*_{k+1} interpolated at the successor; the cheapest wins (stay on ties).
    """
    k_final = back.k_final
    radius = scenario.observer.radius
    path = np.empty((k_final, 2))
    path[0] = x1
    x = x1
    fallback = []
    all_finite = True
    block_costs: dict[int, np.ndarray] = {}
    windows = None
    for k in range(1, k_final):
        if k + 1 in kept:
            nxt = kept[k + 1]
        else:
            if k + 1 not in block_costs:
                # recompute L*_{k+1} .. from the next checkpoint above (O(block) arrays),
                # only in windows around x_k that the coming stages can reach
                top = k + 2
                while top not in kept:
                    top += 1
                windows = _reach_windows(back, grid, x, k, top)
                _, block_costs = back.run(top, kept[top], k + 1, lambda kk: kk < top,
                                          replay=True, windows=windows)
            nxt = block_costs.pop(k + 1)
            box = None if windows is None else windows.get(k + 1)
            if box is not None and not _inside(box, x, actions, grid, back.stencil.pad):
                # cannot happen with the windows' margins; recompute exactly to be safe
                _, block_costs = back.run(top, kept[top], k + 1, lambda kk: kk < top,
                                          replay=True)
                windows = None
                nxt = block_costs.pop(k + 1)
        kept.pop(k, None)
        cand = x[None, :] + actions.displacements
        vals = actions.costs + kernel.interpolate(nxt, cand, grid.resolution)
        a = _cheapest_free(scenario, radius, x, cand, vals)
        if a is None:
            all_finite = False
            fallback.append(k)
            ok = segments_free(scenario, radius, np.broadcast_to(x, cand.shape), cand)
            a = 0 if ok[0] else int(np.argmax(ok)) if ok.any() else 0
        x = cand[a]
        path[k] = x
    return path, fallback, all_finite
