"""The team interface: observers' states and one belief in, one decision per member out."""

import os

from conftest import REPO
import pytest
from tracker_planner.errors import InputError, ScenarioError
from tracker_planner.scenario import load_scenario, scenario_from_text
from tracker_planner.strategies import (make_strategy, make_team_strategy, ObserverState,
                                        strategy_names, TargetBelief, TeamDecision,
                                        TeamStrategy)
import yaml

DEFAULT = os.path.join(REPO, 'config', 'scenarios', 'default.yaml')


def _team_text(**second):
    data = yaml.safe_load(open(DEFAULT, encoding='utf-8'))
    one = data.pop('observer')
    data['observers'] = [dict(one, name='scout'), {**one, 'name': 'guard', **second}]
    return yaml.safe_dump(data)


@pytest.fixture(scope='module')
def team():
    return scenario_from_text(_team_text(start=[9.0, 6.0], max_speed=0.5,
                                         sensor={'max_range': 4.0}))


def test_team_scenario_members(team):
    assert team.team_names == ('scout', 'guard')
    assert team.observer is team.team[0]
    guard = team.member(1)
    assert guard.observer.max_speed == 0.5 and guard.sensor.max_range == 4.0
    assert team.member(0).sensor == team.sensor
    one = load_scenario(DEFAULT)
    assert one.team == (one.observer,) and one.member(0) is one


@pytest.mark.parametrize('second, field', [
    ({'max_speed': -1}, 'observers[1].max_speed'),
    ({'name': 'scout'}, 'observers[1].name'),
    ({'sensor': {'fov': 9.0}}, 'observers[1].sensor.fov'),
    ({'wheels': 3}, 'observers[1].wheels'),
])
def test_team_loader_errors_name_the_entry(second, field):
    with pytest.raises(ScenarioError, match=field.replace('[', r'\[').replace(']', r'\]')):
        scenario_from_text(_team_text(**second))


def test_observer_and_observers_conflict():
    data = yaml.safe_load(_team_text())
    data['observer'] = data['observers'][0]
    with pytest.raises(ScenarioError, match='not both'):
        scenario_from_text(yaml.safe_dump(data))


def test_team_strategies_registered():
    names = strategy_names()
    for n in ('team_independent', 'team_chase', 'team_cover'):
        assert n in names


def test_one_decision_per_member(team):
    states = [ObserverState(m.start) for m in team.team]
    belief = TargetBelief(team.target.start)
    for name in ('team_independent', 'team_chase', 'team_cover', 'chase'):
        strat = make_team_strategy(name, team)
        assert isinstance(strat, TeamStrategy)
        out = strat.decide_team(states, belief, 0.0)
        assert isinstance(out, TeamDecision) and len(out) == 2
        # The slower member's goal is within its own reach (its own view of the scenario).
        moved = [abs(complex(*g) - complex(*s.position)) for g, s in zip(out.goals, states)]
        assert moved[1] <= 0.5 * team.stage_period * 2.0 + 1e-6
        with pytest.raises(ValueError):
            strat.decide_team(states[:1], belief, 0.0)


def test_single_strategy_unchanged_for_a_team_of_one():
    sc = load_scenario(DEFAULT)
    obs, belief = ObserverState(sc.observer.start), TargetBelief(sc.target.start)
    alone = make_strategy('reach_guard', sc).decide(obs, belief, 0.0)
    as_team = make_team_strategy('reach_guard', sc).decide_team([obs], belief, 0.0)
    independent = make_strategy('team_independent', sc).decide(obs, belief, 0.0)
    assert as_team.decisions[0].goal == alone.goal == independent.goal


def test_unknown_team_strategy():
    with pytest.raises(InputError, match='unknown strategy'):
        make_team_strategy('team_nobody', load_scenario(DEFAULT))
