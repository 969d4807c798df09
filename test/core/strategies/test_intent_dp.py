"""intent_dp: the Sec. 3 DP on a window around the predicted route, reach_guard otherwise."""

from dataclasses import replace

import numpy as np
import pytest
from tracker_planner import geometry, mapgen
from tracker_planner.geometry import free_mask, Grid
from tracker_planner.offline import OfflineConfig
from tracker_planner.offline.dp import allowed_masks, build_actions
from tracker_planner.resources import resolve_scenario
from tracker_planner.scenario import load_scenario, RandomMotion
from tracker_planner.strategies import make_strategy, ObserverState, TargetBelief
from tracker_planner.strategies.intent_dp import window_scenario


@pytest.fixture(scope='module')
def goals():
    return load_scenario(resolve_scenario('goals'))


def _walk(strategy, scenario, dest, steps=24, speed=0.6, observer=(1.5, 1.2), follow=True):
    """Feed a target walking the predicted shortest path to ``dest``; return decisions."""
    from tracker_planner.intent import IntentModel
    route = IntentModel(scenario).route(dest, scenario.target.start, steps * speed * 0.5)
    from tracker_planner.intent import resample
    pts = resample(route, speed * 0.5 * np.arange(steps))
    out = []
    for k, p in enumerate(pts):
        t = 0.5 * k
        v = (pts[min(k + 1, steps - 1)] - p) / 0.5
        belief = TargetBelief(tuple(p), tuple(v), stamp_s=t, visible=True)
        out.append(strategy.decide(ObserverState(observer, 0.0, 0.0, t), belief, t))
        if follow:   # the observer gets to the decision's next point
            observer = out[-1].path[1]
    return out


def test_window_keeps_the_map_s_visibility_and_masks(goals):
    s = make_strategy('intent_dp', goals)
    from tracker_planner.intent import resample
    corners = np.array([[4.0, 1.2], [5.0, 1.2], [5.5, 2.0], [5.5, 4.5]])
    route = resample(corners, 0.3 * np.arange(4))      # stage positions, equally spaced
    sub, origin = window_scenario(goals, (2.0, 1.0), route, 1.0, 0.2, 3, s._loss, goals.sensor)
    assert origin[0] % 0.2 == pytest.approx(0.0, abs=1e-9) or \
        origin[0] % 0.2 == pytest.approx(0.2, abs=1e-9)
    assert sub.workspace.width <= goals.workspace.width
    rng = np.random.default_rng(0)
    a = origin + rng.uniform([0, 0], [sub.workspace.width, sub.workspace.height], (300, 2))
    b = origin + rng.uniform([0, 0], [sub.workspace.width, sub.workspace.height], (300, 2))
    # sight lines between points of the window stay in it: the same answer
    np.testing.assert_array_equal(geometry.segments_visible(goals, a, b),
                                  geometry.segments_visible(sub, a - origin, b - origin))
    np.testing.assert_allclose(sub.target_stage_positions()[:4] + origin, route, atol=1e-9)
    cfg = OfflineConfig(resolution=0.2, actions='speeds', headings=16, speeds=2)
    grid = Grid.for_scene(sub, 0.2)
    acts = build_actions(sub, cfg)
    free, allowed = s._window_masks(origin, grid, acts, cfg)
    own_free = free_mask(sub, sub.observer.radius, grid)
    np.testing.assert_array_equal(free, own_free)
    own = allowed_masks(sub, grid, acts, own_free)
    assert np.mean(allowed != own) < 0.01       # the map's masks, sliced (edge nodes differ)


def test_a_goal_directed_target_is_planned_for_with_the_dp(goals):
    s = make_strategy('intent_dp', goals)
    decisions = _walk(s, goals, 1)
    assert s.replans >= 1 and s.intent.credible(0.6) == 1
    late = decisions[-6:]
    assert all(d.strategy == 'intent_dp' and d.score_name == 'p_destination' for d in late)
    # replans only when the posterior or the plan's age asks for it, not every decision
    assert s.replans < len(decisions)
    for d in decisions:
        g = np.array([d.goal])
        assert geometry.points_free(goals, goals.observer.radius, g)[0]
        # the plan's stages are the DP's moves (the first from where the plan began)
        steps = np.hypot(*np.diff(np.array(d.path[1:]), axis=0).T)
        assert np.all(steps <= goals.observer.max_speed * goals.stage_period + 1e-6)
    # the plan it follows sees the predicted route at most stages
    from tracker_planner.evaluation import visible_pairs
    plan, route = s.last_plan, s._plan_route
    assert visible_pairs(goals, plan, route).mean() > 0.6


def test_with_no_credible_destination_it_is_reach_guard(goals):
    # no destinations on the map: every decision is reach_guard's, bit for bit
    plain = replace(goals, target=replace(goals.target, motion=RandomMotion(seed=1)))
    assert plain.destinations == ()
    a, b = make_strategy('intent_dp', plain), make_strategy('reach_guard', plain)
    da, db = _walk(a, goals, 1, steps=10), _walk(b, goals, 1, steps=10)
    assert all(d.score_name == 'p_guarded' for d in da)
    assert [d.goal for d in da] == [d.goal for d in db]
    assert a.replans == 0


def test_lost_with_a_credible_destination_it_heads_along_the_route(goals):
    s = make_strategy('intent_dp', goals, lost_horizon_s=3.0)
    _walk(s, goals, 1)
    assert s.intent.credible(0.6) == 1
    last = s.intent.track[-1]
    lost = TargetBelief((last[1], last[2]), (0.0, 0.0), stamp_s=last[0], visible=False)
    d = s.decide(ObserverState((1.5, 1.2), 0.0, 0.0, last[0] + 2.0), lost, last[0] + 2.0)
    assert d.strategy == 'intent_dp' and s._plan_seen is False
    # much later the prediction is stale: reach_guard's search takes over
    later = last[0] + 1.0 + s.param('lost_horizon_s')
    d = s.decide(ObserverState((1.5, 1.2), 0.0, 0.0, later), lost, later)
    assert d.score_name == 'p_guarded' and s.last_plan is None
    # by default (lost_horizon_s 0) a lost target is reach_guard's search at once
    s = make_strategy('intent_dp', goals)
    _walk(s, goals, 1)
    d = s.decide(ObserverState((1.5, 1.2), 0.0, 0.0, last[0] + 0.5), lost, last[0] + 0.5)
    assert d.score_name == 'p_guarded'


def test_on_a_generated_map_with_destinations(goals):
    sc = mapgen.generate('corridors', 4242, destinations=4)
    assert len(sc.destinations) == 4
    s = make_strategy('intent_dp', sc)
    s.warm_up()
    assert s._masks is not None and s.replans == 0


def test_it_plans_on_the_prediction_only_while_the_predictions_hold(goals):
    s = make_strategy('intent_dp', goals)
    _walk(s, goals, 1, steps=16)
    assert s.validated() and s._pred_n >= 3 and s._pred_err < 0.4
    # the target stops where the prediction had it walk on (it hides, say): the model's
    # predictions fail and reach_guard decides, though the destination stays credible
    last = s.intent.track[-1]
    here = (last[1], last[2])
    for k in range(1, 8):
        t = last[0] + 0.5 * k
        d = s.decide(ObserverState((5.0, 4.0), 0.0, 0.0, t),
                     TargetBelief(here, (0.0, 0.0), stamp_s=t, visible=True), t)
    assert not s.validated() and s._pred_err > 0.4
    assert d.score_name == 'p_guarded'
