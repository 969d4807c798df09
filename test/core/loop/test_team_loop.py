"""A team in the closed loop: one loop for N observers, in both perception modes."""

import json

import numpy as np
import pytest
from tracker_planner import mapgen
from tracker_planner.commands.evaluate import main as evaluate
from tracker_planner.evaluation import (IdealLoop, run_trial, team_visible, trial_scenario,
                                        trial_strategy, TrialSpec)
from tracker_planner.loop.planning import run_loop
from tracker_planner.loop.system import make_system
from tracker_planner.resources import resolve_scenario
from tracker_planner.scenario import load_scenario


@pytest.fixture(scope='module')
def scenario():
    return load_scenario(resolve_scenario('default'))


@pytest.fixture(scope='module')
def camera_run(scenario):
    spec = TrialSpec('team_cover', 'random', scenario, 3, duration_s=6.0, observers=2,
                     target_speed_ratio=1.5, perception='camera')
    system = make_system(trial_scenario(spec), 'team_cover', 3)
    return system, system.run(6.0)


@pytest.fixture(scope='module')
def ideal_loop(scenario):
    spec = TrialSpec('team_cover', 'evasive', scenario, 5, duration_s=12.0, observers=2,
                     target_speed_ratio=1.5)
    loop = IdealLoop(spec, trial_strategy(spec))
    return loop, run_loop(loop.steps(), loop.planning)


def test_camera_team_each_member_localizes_and_drives(camera_run):
    system, record = camera_run
    assert system.members == ('observer', 'observer_2')
    assert len(system.localizers) == len(system.drivings) == 2
    xy = np.asarray(record.observer_xy)                   # (T, 2 members, 2)
    assert xy.shape[1:] == (2, 2)
    travelled = np.hypot(*np.diff(xy, axis=0).transpose(2, 0, 1)).sum(axis=0)
    assert (travelled > 0.3).all(), travelled
    for localizer, name in zip(system.localizers, system.members):
        truth = system.world.state(name).position
        est = localizer.pose(system.now_s).mean
        assert np.hypot(est[0] - truth[0], est[1] - truth[1]) < 0.3, name
    assert record.detected and any(record.detected)


def test_team_visibility_is_seen_by_any_member(camera_run):
    system, record = camera_run
    sc = system.scenario
    xy = np.asarray(record.observer_xy)
    tgt = np.asarray(record.target_xy)
    each = [team_visible(sc, xy[:, i], tgt) for i in range(xy.shape[1])]
    assert np.array_equal(team_visible(sc, xy, tgt), np.logical_or(*each))


def test_ideal_team_members_take_their_own_goals(ideal_loop):
    loop, result = ideal_loop
    assert result.observers == 2 and result.label == 'team_cover x2'
    by = np.array(loop.seen_by)
    assert np.array_equal(by.any(axis=1), np.array(loop.seen))
    xy = np.array(loop.observer_xy)
    # The members do not follow in a column: they stand apart most of the time.
    gap = np.hypot(*(xy[:, 0] - xy[:, 1]).T)
    assert np.median(gap) > 0.8, np.median(gap)


def test_a_team_of_one_is_the_single_observer_loop(scenario):
    base = TrialSpec('reach_guard', 'random', scenario, 2, duration_s=6.0)
    one = run_trial(base)
    team = run_trial(TrialSpec('reach_guard', 'random', scenario, 2, duration_s=6.0,
                               observers=1))
    assert one == team and one.observers == 1


def test_evaluate_observers_and_target_speed_ratio(tmp_path, capsys):
    out = tmp_path / 'team.json'
    assert evaluate(['default', '--perception', 'ideal', '--strategies',
                     'team_independent,team_chase', '--behaviours', 'random',
                     '--duration', '4', '--observers', '2', '--target-speed-ratio', '1.5',
                     '--jobs', '1', '--quiet', '--json', str(out)]) == 0
    data = json.loads(out.read_text())
    assert [s['strategy'] for s in data['summary']] == ['team_independent x2',
                                                        'team_chase x2']
    assert all(t['observers'] == 2 for t in data['trials'])
    with pytest.raises(SystemExit) as bad:
        evaluate(['default', '--observers', '0'])
    assert bad.value.code == 2 and '--observers' in capsys.readouterr().err


def test_extra_members_start_free_and_seeded(scenario):
    a = trial_scenario(TrialSpec('team_cover', 'random', scenario, 7, observers=3))
    b = trial_scenario(TrialSpec('team_cover', 'random', scenario, 7, observers=3))
    c = trial_scenario(TrialSpec('team_cover', 'random', scenario, 8, observers=3))
    assert a.team == b.team and a.team != c.team and len(a.team) == 3
    assert mapgen.with_observers(scenario, 3, 7).team == a.team


def test_team_trial_picture(ideal_loop, tmp_path):
    from tracker_planner.trial.team_plot import plot_team_trial
    loop, _ = ideal_loop
    t = np.arange(len(loop.seen)) * loop.dt
    path = plot_team_trial(loop.scenario, t, loop.observer_xy, loop.target_xy, loop.seen_by,
                           tmp_path / 'team.png', loop.members)
    from matplotlib.image import imread
    img = imread(path)
    assert img.shape[0] > 400 and img.std() > 0.05
