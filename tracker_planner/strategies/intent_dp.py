"""
``intent_dp``: speculate the target's intentions and plan on them with the Sec. 3 DP.

Sec. 5 of the paper: "the intentions of the target could be speculated by the
observer in order to narrow the number of possible target routes".  The map's
destinations are known (``Scenario.destinations``); an :class:`~tracker_planner.intent.
IntentModel` turns the observed track into a posterior over the one the target is
heading for and predicts its route (``IntentModel.predict``).  When a destination is
credible (posterior >= ``credible_p``) and the target is in view, the offline
dynamic programme of Sec. 3 (``tracker_planner.offline.plan_offline``) plans the
observer's motion for the next ``horizon_stages`` stages against the most likely
route, as if that route were the known trajectory of a predictable target:

- the problem is posed on a window of the grid around the observer and the
  predicted route (``window_margin_m`` around both, the obstacles clipped to it;
  sight lines between two points of a rectangle stay in it, so visibility in the
  window is exact), at ``dp_resolution_m``;
- the loss is eq. (1) with ``visibility_penalty`` per unseen stage, the distance
  moved as the motion cost, and the distance band [sensor min range,
  ``band_m``] (close enough to react when the prediction is wrong);
- receding horizon: the plan is followed stage by stage and made again when the
  posterior changes (another most likely destination, or its probability moved by
  ``replan_p``), after ``replan_stages`` stages, or when the target or the
  observer is ``deviation_m`` off the plan;
- the goal sent is the plan's next position pushed ``lead`` stages along its
  heading when free (as ``reach_guard`` does; the controller reaches a goal one
  stage ahead only about 63 %).

Otherwise -- no destination credible (a random or evasive target, a map without
destinations), or the target out of view -- it is ``reach_guard`` (the reactive
default, with its lost-target search).  ``last_prediction`` and ``last_plan`` keep
what it planned on, for pictures.
"""

from __future__ import annotations

from dataclasses import replace
import math
from typing import Optional

import numpy as np
from tracker_planner.actions import Action
from tracker_planner.intent import IntentConfig, IntentModel, Prediction
from tracker_planner.scenario import (LossSpec, RobotSpec, Scenario, SensorSpec, TargetSpec,
                                      WaypointMotion, Workspace)
from tracker_planner.state import ObserverState, TargetBelief
from tracker_planner.strategies.base import Decision, register
from tracker_planner.strategies.reach_guard import ReachGuard


def window_scenario(scenario: Scenario, observer_xy, route: np.ndarray, margin_m: float,
                    resolution_m: float, stages: int, loss: LossSpec,
                    sensor: SensorSpec, polygons=None) -> tuple[Scenario, np.ndarray]:
    """
    Return (sub-scenario, origin): the DP problem on a window around observer and route.

    The window is the bounding box of the observer and the route grown by
    ``margin_m``, clipped to the workspace, snapped to the grid; coordinates are
    shifted by ``-origin``; obstacles are clipped to the window.  The target follows
    ``route`` (its stage positions, k = 0..stages) as a ``waypoints`` motion.
    ``polygons``: the obstacles as shapely polygons, if the caller keeps them.
    """
    from shapely.geometry import box, Polygon
    ws = scenario.workspace
    pts = np.vstack([np.asarray(observer_xy, float)[None], route])
    h = resolution_m
    lo = np.maximum(np.floor((pts.min(axis=0) - margin_m) / h) * h, 0.0)
    hi = np.minimum(np.ceil((pts.max(axis=0) + margin_m) / h) * h, [ws.width, ws.height])
    size = np.maximum(np.floor((hi - lo) / h + 1e-9) * h, 2 * h)
    lo = np.maximum(np.minimum(lo, np.array([ws.width, ws.height]) - size), 0.0)
    win = box(lo[0], lo[1], lo[0] + size[0], lo[1] + size[1])
    obstacles = []
    for shape in polygons if polygons is not None else map(Polygon, scenario.obstacles):
        if not shape.intersects(win):
            continue
        part = shape.intersection(win)
        for g in getattr(part, 'geoms', [part]):
            if isinstance(g, Polygon) and g.area > 1e-9:
                ring = np.asarray(g.exterior.coords)[:-1] - lo
                obstacles.append(tuple(map(tuple, ring)))
    local = route - lo
    step = float(np.hypot(*np.diff(local, axis=0).T).max()) if len(local) > 1 else 0.0
    speed = step / scenario.stage_period
    if speed <= 0:
        local = np.vstack([local[:1], local[:1]])
    motion = WaypointMotion(speed=max(speed, 1e-9), points=tuple(map(tuple, local)))
    o = np.asarray(observer_xy, float) - lo
    sub = replace(
        scenario, name=f'{scenario.name}_window', source='',
        workspace=Workspace(float(size[0]), float(size[1]), tuple(obstacles)), landmarks=(),
        observer=RobotSpec(start=(float(o[0]), float(o[1])), radius=scenario.observer.radius,
                           max_speed=scenario.observer.max_speed),
        target=TargetSpec(start=motion.points[0], radius=scenario.target.radius,
                          max_speed=scenario.target.max_speed, motion=motion),
        sensor=sensor, stages=int(stages), loss=loss, map_destinations=())
    return sub, lo


@register('intent_dp')
class IntentDP(ReachGuard):
    """Receding-horizon Sec. 3 DP on the predicted route; reach_guard otherwise."""

    score_name = 'plan_visible'

    @classmethod
    def extra_params(cls):
        """Return reach_guard's parameters and the intent / DP ones (module docstring)."""
        return dict(super().extra_params(), credible_p=0.6, horizon_stages=8,
                    dp_resolution_m=0.2, window_margin_m=1.5, visibility_penalty=10.0,
                    band_m=3.5, replan_stages=2, replan_p=0.1, deviation_m=0.4,
                    dp_headings=16, dp_speeds=2, beta=IntentConfig.beta,
                    tempering=IntentConfig.tempering, outlier_p=IntentConfig.outlier_p,
                    change_of_mind_per_s=IntentConfig.change_of_mind_per_s)

    def __init__(self, scenario, **params):
        super().__init__(scenario, **params)
        cfg = IntentConfig(beta=float(self.param('beta')),
                           tempering=float(self.param('tempering')),
                           outlier_p=float(self.param('outlier_p')),
                           change_of_mind_per_s=float(self.param('change_of_mind_per_s')))
        self.intent = IntentModel(scenario, config=cfg)
        sensor = scenario.sensor
        far = min(sensor.max_range, float(self.param('band_m')))
        self._loss = LossSpec(visibility_penalty=float(self.param('visibility_penalty')),
                              motion='proportional',
                              distance_band=(sensor.min_range, far) if far > sensor.min_range
                              else None)
        self._masks = None
        from shapely.geometry import Polygon
        self._polygons = [Polygon(p) for p in scenario.obstacles]
        self._reset_plan()

    def _reset_plan(self) -> None:
        self.last_prediction: Optional[Prediction] = None
        self.last_plan: Optional[np.ndarray] = None
        self._plan_t = -math.inf
        self._plan_dest: Optional[int] = None
        self._plan_p = 0.0
        self._seen_stamp: Optional[float] = None
        self.replans = 0

    def reset(self) -> None:
        """Forget the track, the posterior, the plan and the lost-target particles."""
        super().reset()
        self.intent.reset()
        self._reset_plan()

    def _observe(self, belief: TargetBelief, time_s: float) -> None:
        stamp = float(belief.stamp_s) if belief.stamp_s else float(time_s)
        if belief.visible and stamp != self._seen_stamp:
            self._seen_stamp = stamp
            self.intent.update(belief.position, stamp)

    def _stale(self, dest: int, observer: ObserverState, target_xy: np.ndarray,
               time_s: float) -> bool:
        if self.last_plan is None or self._plan_dest != dest:
            return True
        stage = self.scenario.stage_period
        k = int(math.floor((time_s - self._plan_t) / stage + 1e-6))
        if k >= int(self.param('replan_stages')) or k + 1 >= len(self.last_plan):
            return True
        if abs(self.intent.posterior[dest] - self._plan_p) > float(self.param('replan_p')):
            return True
        route = self.last_prediction.routes[dest]
        dev = float(np.hypot(*(route[min(k, len(route) - 1)] - target_xy)))
        obs = float(np.hypot(*(self.last_plan[k] - np.asarray(observer.position))))
        return max(dev, obs) > float(self.param('deviation_m'))

    def _map_masks(self, cfg) -> tuple:
        """Return (grid, free, allowed) of the whole map at the DP resolution (once)."""
        if self._masks is None:
            from tracker_planner.geometry import free_mask, Grid
            from tracker_planner.offline.dp import allowed_masks, build_actions
            sc = replace(self.scenario, loss=self._loss)
            grid = Grid.for_scene(sc, cfg.resolution)
            free = free_mask(sc, sc.observer.radius, grid)
            self._masks = (grid, free, allowed_masks(sc, grid, build_actions(sc, cfg), free))
        return self._masks

    def _window_masks(self, origin: np.ndarray, grid, actions, cfg) -> tuple:
        """
        Return (free, allowed) of a window grid, sliced from the map's masks.

        The window's nodes are map nodes (its origin is on the map grid); a node is free
        when it is on the map and its disc inside the window, a move allowed when it is
        on the map and ends inside the window (the window's walls).
        """
        mgrid, mfree, mallowed = self._map_masks(cfg)
        h = grid.resolution
        c0, r0 = int(round(origin[0] / h)), int(round(origin[1] / h))
        ny, nx = grid.shape
        r1, c1 = min(r0 + ny, mgrid.ny), min(c0 + nx, mgrid.nx)
        free = np.zeros((ny, nx), dtype=bool)
        free[:r1 - r0, :c1 - c0] = mfree[r0:r1, c0:c1]
        allowed = np.zeros((len(mallowed), ny, nx), dtype=np.uint8)
        allowed[:, :r1 - r0, :c1 - c0] = mallowed[:, r0:r1, c0:c1]
        r = self.scenario.observer.radius
        xs, ys = grid.xs(), grid.ys()
        w, hh = grid.width, grid.height
        free &= ((ys >= r) & (ys <= hh - r))[:, None] & ((xs >= r) & (xs <= w - r))[None, :]
        for a, d in enumerate(actions.displacements):
            okx = (xs + d[0] >= r) & (xs + d[0] <= w - r)
            oky = (ys + d[1] >= r) & (ys + d[1] <= hh - r)
            allowed[a] &= (free & oky[:, None] & okx[None, :]).astype(np.uint8)
        return free, allowed

    def warm_up(self) -> None:
        """Build the map's DP masks and run one small DP (kernels, imports) before trials."""
        sc = self.scenario
        if not self.intent.n:
            return
        start = np.asarray(sc.observer.start or (sc.workspace.width / 2,
                                                 sc.workspace.height / 2), dtype=float)
        self.plan(ObserverState(tuple(start)), np.asarray(self.intent.destinations[0]), 0, 0.0)
        self._reset_plan()

    def plan(self, observer: ObserverState, target_xy: np.ndarray, dest: int,
             time_s: float) -> Optional[np.ndarray]:
        """Return the DP's observer path (K+1, 2) on the predicted route (None: no plan)."""
        from tracker_planner.offline import OfflineConfig, plan_offline
        sc = self.scenario
        n = int(self.param('horizon_stages'))
        speed = self.intent.speed_estimate(self.target_speed_mps)
        pred = self.intent.predict(target_xy, n, sc.stage_period, speed)
        route = pred.routes[dest]
        sub, origin = window_scenario(sc, observer.position, route,
                                      float(self.param('window_margin_m')),
                                      float(self.param('dp_resolution_m')), n, self._loss,
                                      sc.sensor, self._polygons)
        cfg = OfflineConfig(resolution=float(self.param('dp_resolution_m')), actions='speeds',
                            headings=int(self.param('dp_headings')),
                            speeds=int(self.param('dp_speeds')))
        res = plan_offline(sub, cfg, progress=lambda _msg: None,
                           masks=lambda grid, actions: self._window_masks(origin, grid,
                                                                          actions, cfg))
        self.replans += 1
        self.last_prediction = pred
        if res.observer_path is None or 1 in res.fallback_stages:
            self.last_plan = None
            return None
        self.last_plan = res.observer_path + origin
        self._plan_t = time_s
        self._plan_dest = dest
        self._plan_p = float(self.intent.posterior[dest])
        return self.last_plan

    def decide(self, observer: ObserverState, belief: TargetBelief, time_s: float) -> Decision:
        """Plan on the predicted route when a destination is credible, else reach_guard."""
        self._observe(belief, time_s)
        dest = self.intent.credible(float(self.param('credible_p')))
        if dest is None or not belief.visible:
            self.last_plan = None
            return super().decide(observer, belief, time_s)
        target_xy = np.asarray(self.estimate(belief, time_s), dtype=float)
        if self._stale(dest, observer, target_xy, time_s):
            if self.plan(observer, target_xy, dest, time_s) is None:
                return super().decide(observer, belief, time_s)
        self.hunt.reset()
        stage = self.scenario.stage_period
        k = int(math.floor((time_s - self._plan_t) / stage + 1e-6))
        path = self.last_plan
        nxt = path[min(k + 1, len(path) - 1)]
        start = np.asarray(observer.position, dtype=float)
        d = nxt - start
        dist = float(np.hypot(*d))
        heading = math.atan2(d[1], d[0]) if dist > 1e-9 else 0.0
        speed = min(dist / stage, self.scenario.observer.max_speed)
        end = (float(nxt[0]), float(nxt[1]))
        action = Action(heading, speed, stage, (float(start[0]), float(start[1])), end)
        rest = tuple((float(p[0]), float(p[1])) for p in path[k + 1:])
        dec = Decision(end, (action.start,) + rest, float(self.intent.posterior[dest]),
                       self.score_name, action, 1, self.name)
        if dist <= 1e-9:
            return dec
        led = self._lead(dec)
        return replace(led, path=(action.start,) + rest) if led is not dec else dec
