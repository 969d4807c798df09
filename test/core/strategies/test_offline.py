"""The ``offline`` strategy follows a plan_offline result stage by stage (paper Sec. 3)."""

import json
import math

import numpy as np
import pytest
from tracker_planner.errors import InputError
from tracker_planner.geometry import visible_mask
from tracker_planner.offline import OfflineConfig, plan_offline
from tracker_planner.scenario import load_scenario
from tracker_planner.strategies import make_strategy, ObserverState, TargetBelief
from tracker_planner.strategies.offline import load_plan_file

# A block in the middle of an 8 m x 4 m room; the target drives around three of its sides
# (top, right, bottom).  No standing position sees all three, so an observer that keeps
# the target in view must move: the known right answer is 0 lost stages for the plan and
# more than 0 for standing still.
SCENARIO = """
name: offline_block
workspace: [8.0, 4.0]
obstacles:
  - [[2.0, 1.2], [6.0, 1.2], [6.0, 2.4], [2.0, 2.4]]
observer: {start: [1.0, 0.6], radius: 0.0, max_speed: 0.6}
target:
  start: [1.0, 3.3]
  radius: 0.0
  max_speed: 0.4
  motion: {type: waypoints, speed: 0.4, points: [[1.0, 3.3], [7.0, 3.3], [7.0, 0.6], [1.0, 0.6]]}
sensor: {min_range: 0.0, max_range: .inf}
stage_period: 0.5
stages: 72
loss: {visibility_penalty: 10, motion: binary, distance_band: null}
"""


@pytest.fixture(scope='module')
def scenario(tmp_path_factory):
    path = tmp_path_factory.mktemp('offline') / 'block.yaml'
    path.write_text(SCENARIO)
    return load_scenario(path)


@pytest.fixture(scope='module')
def result(scenario):
    # The numpy kernel: no JIT in this test, the same DP.
    return plan_offline(scenario, OfflineConfig(resolution=0.25, kernel='numpy'))


def _lost(scenario, observer_positions):
    targets = scenario.target_stage_positions()
    return [k for k, (o, t) in enumerate(zip(observer_positions, targets))
            if not visible_mask(scenario, o, t[None])[0]]


def test_the_situation_needs_motion_and_the_plan_sees_every_stage(scenario, result):
    k = scenario.stages
    assert result.observer_path.shape == (k + 1, 2)
    assert result.lost_stages == ()
    assert _lost(scenario, np.repeat(result.observer_path[:1], k + 1, axis=0))
    assert _lost(scenario, result.observer_path) == []


def test_goal_is_the_next_stage_point_at_every_time_in_the_stage(scenario, result):
    s = make_strategy('offline', scenario, plan=result)
    path, dt = result.observer_path, scenario.stage_period
    for k in range(scenario.stages):
        for frac in (0.0, 0.5, 0.99):
            obs = ObserverState(tuple(path[k]))
            d = s.decide(obs, TargetBelief((0.0, 0.0)), (k + frac) * dt)
            assert d.goal == pytest.approx(tuple(path[k + 1]))
            assert d.path[0] == pytest.approx(tuple(path[k]))
            n_ahead = min(scenario.stages, k + 1 + 5) - (k + 1) + 1
            assert np.allclose(d.path[1:], path[k + 1:k + 1 + n_ahead])
            assert d.score == 1.0 and d.score_name == 'plan_visible'
            assert d.strategy == 'offline' and d.n_candidates == 1
            assert d.action.speed_mps <= scenario.observer.max_speed + 1e-9
            assert d.action.end == pytest.approx(d.goal)
    # Past the plan's end it holds the last point.
    end = s.decide(ObserverState(tuple(path[-1])), TargetBelief((0.0, 0.0)), 1e3)
    assert end.goal == pytest.approx(tuple(path[-1])) and end.action.speed_mps == 0.0


def test_closed_loop_following_keeps_the_target_in_view(scenario, result):
    # The observer reaches each goal by the next stage (plan steps are feasible moves).
    s = make_strategy('offline', scenario, plan=result)
    dt = scenario.stage_period
    pos = [tuple(result.observer_path[0])]
    for k in range(scenario.stages):
        d = s.decide(ObserverState(pos[-1]), TargetBelief((0.0, 0.0)), k * dt)
        assert math.dist(d.goal, pos[-1]) <= scenario.observer.max_speed * dt + 1e-6
        pos.append(d.goal)
    assert _lost(scenario, np.array(pos)) == []


def test_start_time_shifts_the_plan(scenario, result):
    s = make_strategy('offline', scenario, plan=result, start_time_s=10.0)
    path = result.observer_path
    assert s.decide(ObserverState((1.0, 0.6)), TargetBelief((0, 0)), 10.0).goal == \
        pytest.approx(tuple(path[1]))
    assert s.decide(ObserverState((1.0, 0.6)), TargetBelief((0, 0)), 10.0 + 3 * 0.5).goal == \
        pytest.approx(tuple(path[4]))
    # Before the start: the first stage's point (the plan's initial position).
    assert s.decide(ObserverState((1.0, 0.6)), TargetBelief((0, 0)), 0.0).goal == \
        pytest.approx(tuple(path[0]))


def test_plan_file_from_plan_offline_json_equals_the_result(scenario, result, tmp_path):
    from tracker_planner.commands.plan_offline import result_dict
    out = tmp_path / 'plan.json'
    data = result_dict(result, 0.0, 'block.yaml')
    data['lost_stages'] = [3]  # pretend stage 3 is lost: its score must say so
    out.write_text(json.dumps(data))
    from_file = make_strategy('offline', scenario, plan_file=str(out))
    direct = make_strategy('offline', scenario, plan=result)
    for k in range(scenario.stages):
        obs = ObserverState(tuple(result.observer_path[k]))
        a = from_file.decide(obs, TargetBelief((0.0, 0.0)), k * 0.5)
        b = direct.decide(obs, TargetBelief((0.0, 0.0)), k * 0.5)
        assert a.goal == pytest.approx(b.goal, abs=1e-6)
        assert a.score == (0.0 if k + 1 == 2 else 1.0)  # stage 3 = path index 2


def test_plan_is_computed_on_first_use_with_resolution(scenario, result, monkeypatch):
    import tracker_planner.offline as offline_pkg
    seen = []

    def fake(sc, config):
        seen.append(config)
        return result
    monkeypatch.setattr(offline_pkg, 'plan_offline', fake, raising=False)
    s = make_strategy('offline', scenario, resolution_m=0.5)
    assert seen == []  # lazily, not at construction
    d = s.decide(ObserverState((1.0, 0.6)), TargetBelief((0.0, 0.0)), 0.0)
    assert [c.resolution for c in seen] == [0.5]
    assert d.goal == pytest.approx(tuple(result.observer_path[1]))


@pytest.mark.parametrize('text, where', [
    ('not json', 'not JSON'),
    ('{"observer_path": null}', 'observer_path: missing'),
    ('{"observer_path": [[1, 2, 3]]}', 'observer_path: expected'),
    ('[[1, 2], [NaN, 1]]', 'non-finite'),
    ('{"observer_path": [[1, 2]], "lost_stages": ["x"]}', 'lost_stages'),
])
def test_bad_plan_files_name_the_file_and_the_problem(tmp_path, text, where):
    bad = tmp_path / 'bad.json'
    bad.write_text(text)
    with pytest.raises(InputError, match=where) as err:
        load_plan_file(str(bad))
    assert str(bad) in str(err.value)


def test_missing_plan_file_and_plan_with_plan_file_are_errors(scenario, result, tmp_path):
    with pytest.raises(InputError, match='cannot read'):
        make_strategy('offline', scenario, plan_file=str(tmp_path / 'none.json'))
    ok = tmp_path / 'ok.json'
    ok.write_text('[[1.0, 0.6], [1.1, 0.7]]')
    with pytest.raises(InputError, match='not both'):
        make_strategy('offline', scenario, plan=result, plan_file=str(ok))
