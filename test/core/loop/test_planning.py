"""The planning step: schedule, lost-target handling, stale poses, a failing strategy."""

import math

import pytest
from tracker_planner.actions import Action
from tracker_planner.loop.planning import PlanningConfig, PlanningStep, strategy_kwargs
from tracker_planner.resources import resolve_scenario
from tracker_planner.scenario import load_scenario
from tracker_planner.state import ObserverState, TargetBelief
from tracker_planner.strategies import make_strategy
from tracker_planner.strategies.base import Decision

CFG = PlanningConfig(period_s=0.05, fallback_period_s=0.5, estimate_timeout_s=1.0,
                     pose_timeout_s=2.0)


class Spy:
    """A strategy that records what it is asked and goes to the belief's position."""

    name = 'spy'

    def __init__(self, fail_on=()):
        self.calls = []
        self.fail_on = set(fail_on)

    def decide(self, observer, belief, time_s):
        self.calls.append((observer, belief, time_s))
        if len(self.calls) in self.fail_on:
            raise ValueError('degenerate input')
        action = Action(0.0, 0.0, 0.5, observer.position, observer.position)
        return Decision(belief.position, (observer.position, belief.position), 1.0, 's',
                        action)


def _step(spy=None, config=CFG):
    step = PlanningStep(spy or Spy(), config, 'spy')
    return step, step.strategy


def _pose(t):
    return ObserverState((1.0, 1.0), 0.0, 0.0, t)


def test_nothing_is_decided_before_both_inputs():
    step, spy = _step()
    assert step.on_detected(True, 0.0) is None
    step.on_pose(_pose(0.0))
    assert step.on_detected(True, 0.1) is None
    step.on_estimate(TargetBelief((3.0, 1.0), stamp_s=0.2))
    out = step.on_detected(True, 0.2)
    assert out.decision.goal == (3.0, 1.0) and out.t_s == 0.2
    assert len(spy.calls) == 1 and spy.calls[0][1].visible


def test_one_decision_per_image_at_most_one_per_period():
    step, spy = _step()
    step.on_pose(_pose(0.0))
    decided = []
    for k in range(10):  # images every 30 ms: the 50 ms period skips every other one
        t = 0.03 * k
        step.on_estimate(TargetBelief((3.0, 1.0), stamp_s=t))
        decided.append(step.on_detected(True, t) is not None)
    assert decided == [True, False, True, False, True, False, True, False, True, False]
    assert step.decided_s == pytest.approx(0.24)


def test_the_fallback_timer_decides_only_when_images_stop():
    step, spy = _step()
    step.on_pose(_pose(0.0))
    step.on_estimate(TargetBelief((3.0, 1.0), stamp_s=0.0))
    assert step.on_detected(True, 0.0) is not None
    assert step.on_timer(0.3) is None          # an image came 0.3 s ago
    step.on_detected(True, 0.4)                # decides (period passed)
    assert step.on_timer(0.8) is None          # 0.4 s since the last image and decision
    out = step.on_timer(0.9)
    assert out is not None and out.decision is not None
    assert step.on_timer(1.0) is None


def test_a_lost_target_is_planned_from_the_last_image_that_saw_it():
    step, spy = _step()
    step.on_pose(_pose(0.0))
    seen = TargetBelief((3.0, 1.0), (0.4, 0.0), stamp_s=1.0)
    step.on_estimate(seen)
    step.on_detected(True, 1.0)
    # The tracker's prediction drifts on (through a wall, say), then an image misses.
    step.on_estimate(TargetBelief((3.5, 1.0), (0.4, 0.0), stamp_s=1.5, visible=False))
    step.on_pose(_pose(1.5))
    step.on_detected(False, 1.5)
    belief = spy.calls[-1][1]
    assert belief.position == seen.position and belief.stamp_s == seen.stamp_s
    assert belief.visible is False


def test_an_old_estimate_counts_as_lost_even_when_detected():
    step, spy = _step()
    step.on_pose(_pose(5.0))
    step.on_estimate(TargetBelief((3.0, 1.0), stamp_s=1.0))
    step.on_detected(True, 5.0)
    assert spy.calls[-1][1].visible is False


def test_a_stale_pose_is_refused_and_the_schedule_does_not_advance():
    step, spy = _step()
    step.on_pose(_pose(0.0))
    step.on_estimate(TargetBelief((3.0, 1.0), stamp_s=3.0))
    out = step.on_detected(True, 3.0)
    assert out.decision is None and 'stale' in out.problem and '/observer/pose' in out.problem
    assert not spy.calls and step.decided_s == -math.inf
    step.on_pose(_pose(3.0))
    assert step.on_detected(True, 3.01).decision is not None


def test_a_failing_strategy_costs_one_period_not_the_loop():
    step, spy = _step(Spy(fail_on={1}))
    step.on_pose(_pose(0.0))
    step.on_estimate(TargetBelief((3.0, 1.0), stamp_s=0.0))
    out = step.on_detected(True, 0.0)
    assert out.decision is None and 'spy failed on this input (ValueError' in out.problem
    out = step.on_detected(True, 0.01)  # no decision was made: not held back by the period
    assert out.decision is not None and step.last_decision is out.decision


def test_config_from_planner_parameters_uses_the_stage_period_for_zero():
    sc = load_scenario(resolve_scenario('default'))
    params = {'planning_period_s': 0.0, 'fallback_period_s': 0.0, 'estimate_timeout_s': 0.7,
              'pose_timeout_s': 1.5, 'n_headings': 8, 'n_speeds': 2, 'horizon_s': 0.0,
              'target_speed_mps': 0.3}
    cfg = PlanningConfig.from_params(sc, params)
    assert cfg == PlanningConfig(sc.stage_period, sc.stage_period, 0.7, 1.5)
    assert strategy_kwargs(params) == {'n_headings': 8, 'n_speeds': 2, 'target_speed_mps': 0.3}


def test_a_real_strategy_plans_a_search_when_the_target_is_lost():
    sc = load_scenario(resolve_scenario('default'))
    step = PlanningStep(make_strategy('chase', sc), CFG, 'chase')
    step.on_pose(ObserverState((1.5, 1.2), 0.0, 0.0, 0.0))
    step.on_estimate(TargetBelief((3.5, 1.2), stamp_s=0.0))
    seen = step.on_detected(True, 0.0).decision
    step.on_estimate(TargetBelief((9.0, 8.0), stamp_s=0.1))  # a drifted prediction
    lost = step.on_detected(False, 0.1).decision
    # Planned from the last sighting, not the drifted prediction: the goal moves toward
    # (3.5, 1.2), as when the target was seen.
    assert math.dist(lost.goal, seen.goal) < 0.2


def test_a_lost_tracker_is_a_lost_target_at_once_until_it_is_alive_and_sees_again():
    step, spy = _step()
    step.on_pose(_pose(0.0))
    seen = TargetBelief((3.0, 1.0), (0.4, 0.0), stamp_s=1.0)
    step.on_estimate(seen)
    out = step.on_detected(True, 1.0)
    assert out.target_seen and spy.calls[-1][1].visible
    # the tracker dies 0.1 s later: the estimate is fresh, but decided as lost at once
    out = step.on_tracker_alive(False, 1.1)
    assert out is not None and out.t_s == 1.1 and not out.target_seen
    assert spy.calls[-1][1].visible is False and spy.calls[-1][1].position == seen.position
    assert step.on_tracker_alive(False, 1.15) is None      # no change, no decision
    # a late message of the dead tracker (stamped before the loss) changes nothing; the
    # fallback timer searches on
    step.on_estimate(TargetBelief((3.5, 1.0), stamp_s=1.05))
    step.on_detected(True, 1.2)
    assert step.on_timer(2.0).target_seen is False
    assert all(not b.visible and b.position == seen.position for _, b, _ in spy.calls[2:])
    # a restarted tracker: alive again; its first image that sees the target is seen
    assert step.on_tracker_alive(True, 3.0) is None
    step.on_pose(_pose(3.0))
    step.on_estimate(TargetBelief((4.0, 1.0), stamp_s=3.1))
    out = step.on_detected(True, 3.1)
    assert out.target_seen and spy.calls[-1][1].position == (4.0, 1.0)


def test_an_estimate_stamped_after_a_tracker_loss_makes_it_alive_again():
    """A lease missed under load: the tracker's next estimate heals it."""
    step, spy = _step()
    step.on_pose(_pose(0.0))
    step.on_estimate(TargetBelief((3.0, 1.0), stamp_s=1.0))
    step.on_detected(True, 1.0)
    assert not step.on_tracker_alive(False, 1.1).target_seen
    step.on_estimate(TargetBelief((3.2, 1.0), stamp_s=1.15))   # maybe the dead one's
    assert not step.tracker_alive
    step.on_estimate(TargetBelief((3.2, 1.0), stamp_s=1.35))
    assert step.tracker_alive
    out = step.on_detected(True, 1.4)
    assert out.target_seen and spy.calls[-1][1].position == (3.2, 1.0)


def test_a_decision_made_elsewhere_answers_the_request_as_the_strategy_would():
    """request + complete (an outside agent) follows the schedule as decide does."""
    inside, spy = _step()
    outside, idle = _step()
    for step in (inside, outside):
        step.on_pose(_pose(0.0))
        step.on_estimate(TargetBelief((3.0, 1.0), stamp_s=0.0))
    got = []
    for k in range(6):
        t = 0.03 * k
        want = inside.on_detected(k != 2, t)
        if outside.detected_due(k != 2, t):
            request = outside.request(t)
            assert request.belief.visible == (k != 2) and request.t_s == t
            goal = spy.calls[-1][1].position if want else None
            got.append(outside.complete(request, Decision(goal, (), 0.0, 'agent', None)))
            assert want is not None and got[-1].decision.goal == want.decision.goal
            assert got[-1].target_seen == want.target_seen
        else:
            assert want is None
    assert len(got) == len(spy.calls) == 3 and not idle.calls
    assert outside.request(0.3 + 2.1).problem.startswith('/observer/pose: stale')
