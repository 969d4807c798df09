"""Strategy plugins: entry points and module:attr names, typed parameters, one-line errors."""

import math
import pickle

from conftest import REPO
import numpy as np
import pytest
from tracker_planner.errors import InputError
from tracker_planner.geometry import is_visible
from tracker_planner.scenario import scenario_from_dict
from tracker_planner.strategies import (candidate_actions, check_params, make_strategy,
                                        ObserverState, strategy_names, TargetBelief)
from tracker_planner.strategies.base import strategy_defaults
from tracker_planner.strategies.plugins import PluginError

EXAMPLE = REPO / 'test' / 'fixtures' / 'example_strategy_plugin'


def _scenario(obstacles=()):
    return scenario_from_dict({
        'name': 'plugin_room', 'workspace': [10.0, 10.0],
        'obstacles': [list(map(list, o)) for o in obstacles],
        'observer': {'start': [1.0, 1.0], 'radius': 0.2, 'max_speed': 1.0},
        'target': {'start': [8.0, 8.0], 'max_speed': 1.0, 'motion': {'type': 'random'}},
        'stage_period': 1.0})


def _box(x0, y0, x1, y1):
    return [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]


def _follow(strategy, observer, target, stages):
    """Move the observer to each decision's goal (a still target); return its last position."""
    xy = np.asarray(observer, dtype=float)
    for k in range(stages):
        goal = strategy.decide(ObserverState(tuple(xy)), TargetBelief(target, stamp_s=k), k).goal
        xy = np.asarray(goal, dtype=float)
    return xy


def test_installed_entry_points_are_listed_and_built(strategy_plugins):
    from example_strategy_plugin import StandoffStrategy
    from tracker_planner.strategies.chase import Chase
    names = strategy_names()
    assert {'standoff', 'standoff_near', 'reach_guard', 'chase'} <= set(names)
    assert len(names) == len(set(names))
    sc = _scenario()
    s = make_strategy('standoff', sc, n_headings=8, standoff_m=2)
    assert isinstance(s, StandoffStrategy) and s.name == 'standoff' and s.n_headings == 8
    assert s.standoff_m == 2.0
    d = s.decide(ObserverState((2.0, 2.0)), TargetBelief((6.0, 6.0)), 0.0)
    assert d.strategy == 'standoff' and d.score_name == 'neg_standoff_error_m'
    near = make_strategy('standoff_near', sc)  # a factory entry point
    assert isinstance(near, StandoffStrategy) and near.standoff_m == 0.6
    assert near.name == 'standoff_near'
    assert strategy_defaults('standoff') == {'standoff_m': 1.2}
    assert strategy_defaults('standoff_near') == {'standoff_m': 0.6}
    # An entry point named like a built-in does not replace it.
    assert type(make_strategy('chase', sc)) is Chase


def test_module_attr_names_a_class_or_factory_from_pythonpath(monkeypatch):
    monkeypatch.syspath_prepend(str(EXAMPLE))
    sc = _scenario()
    s = make_strategy('example_strategy_plugin:StandoffStrategy', sc, standoff_m=1.5)
    assert s.name == 'example_strategy_plugin:StandoffStrategy' and s.standoff_m == 1.5
    f = make_strategy('example_strategy_plugin:standoff_near', sc)
    assert f.standoff_m == 0.6
    assert strategy_defaults('example_strategy_plugin:StandoffStrategy') == {'standoff_m': 1.2}
    # A built-in by module:attr is a plugin like any other.
    c = make_strategy('tracker_planner.strategies.chase:Chase', sc, distance_m=1.0)
    assert c.param('distance_m') == 1.0
    # The same class under both names decides the same.
    a = make_strategy('example_strategy_plugin:StandoffStrategy', sc)
    obs, belief = ObserverState((2.0, 3.0)), TargetBelief((7.0, 4.0))
    assert a.decide(obs, belief, 0.0).goal == make_strategy(
        'example_strategy_plugin:standoff_near', sc, standoff_m=1.2).decide(obs, belief, 0.0).goal


@pytest.mark.parametrize('standoff_m', [0.8, 2.5])
def test_standoff_strategy_settles_at_its_standoff_distance(monkeypatch, standoff_m):
    monkeypatch.syspath_prepend(str(EXAMPLE))
    s = make_strategy('example_strategy_plugin:StandoffStrategy', _scenario(),
                      standoff_m=standoff_m)
    end = _follow(s, (1.0, 1.0), (7.0, 6.0), stages=12)
    # Within the finest step (a quarter of a 1 m stage move) of the standoff distance.
    assert math.dist(end, (7.0, 6.0)) == pytest.approx(standoff_m, abs=0.26)


def test_standoff_strategy_prefers_a_move_that_keeps_the_target_in_sight(monkeypatch):
    monkeypatch.syspath_prepend(str(EXAMPLE))
    sc = _scenario([_box(4.2, 5.8, 4.8, 6.2)])
    s = make_strategy('example_strategy_plugin:StandoffStrategy', sc, standoff_m=0.0)
    observer, target = ObserverState((5.0, 5.0)), TargetBelief((5.0, 8.5))
    actions = candidate_actions(sc, observer, n_headings=16, n_speeds=4)
    scores = s.score_actions(actions, observer, target, 0.0)
    seen = np.array([is_visible(sc, e, (5.0, 8.5)) for e in actions.ends])
    assert seen.any() and not seen.all()  # the box hides the target from some ends
    assert np.all(scores[seen] > -1000.0) and np.all(scores[~seen] <= -1000.0)
    assert is_visible(sc, s.decide(observer, target, 0.0).goal, (5.0, 8.5))


@pytest.mark.parametrize('params, words, checked', [
    ({'standoff_m': 'far'}, ['parameter standoff_m', 'expected a number', "'far'"], True),
    ({'standoff_m': True}, ['parameter standoff_m', 'expected a number'], True),
    ({'standof_m': 1.0}, ['unknown parameter', 'standof_m', 'extra parameters: standoff_m'],
     True),
    # A value of the right type the plugin refuses: only building finds it.
    ({'standoff_m': -1.0}, ['bad parameters', 'ValueError', 'standoff_m must be'], False),
])
def test_plugin_parameters_are_typed_and_checked(strategy_plugins, params, words, checked):
    attempts = [lambda: make_strategy('standoff', _scenario(), **params)]
    if checked:
        attempts.append(lambda: check_params('standoff', params))
    else:
        check_params('standoff', params)
    for attempt in attempts:
        with pytest.raises(PluginError) as err:
            attempt()
        text = str(err.value)
        assert '\n' not in text and text.startswith('strategy plugin standoff ')
        for w in words:
            assert w in text, text


@pytest.mark.parametrize('name, words', [
    ('broken_import', ['broken_strategy_plugins.import_error:Strategy',
                       'ModuleNotFoundError', 'tracker_planner_no_such_dependency']),
    ('missing_attr', ['broken-strategy-plugins 0.1.0', "no attribute 'no_such_strategy'"]),
    ('not_a_strategy', ['NotAStrategy is not a subclass of tracker_planner.strategies.Strategy']),
    ('not_callable', ['int object is neither a Strategy subclass nor a factory']),
    ('returns_none', ['factory returned NoneType, not a tracker_planner.strategies.Strategy']),
    ('bad_param_types', ['extra_params() must return a dict', 'got list']),
    ('no_such_module_for_tests:Thing', ["no module named 'no_such_module_for_tests'",
                                        'PYTHONPATH']),
    ('broken_strategy_plugins:NotAStrategy', ['is not a subclass']),
    ('broken_strategy_plugins:returns_none', ['factory returned NoneType']),
    ('tracker_planner.strategies.base:REGISTRY', ['dict object is neither']),
    ('a:b:c', ["'a:b:c' is not a module:attr reference"]),
    ('no_such_strategy', ['unknown strategy', 'standoff', 'reach_guard', 'module:attr']),
])
def test_a_bad_plugin_is_one_line_naming_it_and_spares_the_others(
        strategy_plugins, name, words):
    sc = _scenario()
    attempts = [lambda: make_strategy(name, sc)]
    if 'returns_none' not in name:  # only building finds what a factory returns
        attempts += [lambda: strategy_defaults(name), lambda: check_params(name, {})]
    for attempt in attempts:
        with pytest.raises(InputError) as err:
            attempt()
        text = str(err.value)
        assert '\n' not in text and name in text, text
        for w in words:
            assert w in text, text
    assert isinstance(err.value, PluginError) == (name != 'no_such_strategy')
    if isinstance(err.value, PluginError):  # an evaluate worker's error reaches the parent
        assert str(pickle.loads(pickle.dumps(err.value))) == text
    # Listing and the good plugins still work.
    assert 'standoff' in strategy_names()
    assert make_strategy('standoff', sc).name == 'standoff'


@pytest.mark.parametrize('name, fence', [('pyproject.toml', 'toml'),
                                         ('example_strategy_plugin.py', 'python')])
def test_the_docs_show_the_example_plugin_verbatim(name, fence):
    docs = (REPO / 'docs' / 'strategies.md').read_text(encoding='utf-8')
    section = docs[docs.index('## Write your own strategy'):]
    assert f'```{fence}\n{(EXAMPLE / name).read_text(encoding="utf-8")}```' in section


def test_an_entry_point_two_distributions_define_is_refused_naming_both(monkeypatch):
    from importlib import metadata
    from tracker_planner.strategies import plugins
    both = [metadata.EntryPoint('twice', f'pkg_{k}:Strategy', plugins.GROUP) for k in 'ab']
    monkeypatch.setattr(plugins.metadata, 'entry_points',
                        lambda group: both if group == plugins.GROUP else [])
    assert 'twice' in strategy_names()
    with pytest.raises(PluginError, match=r'strategy plugin twice: entry point defined by '
                                          r'several distributions: .*\(pkg_a:Strategy\), '
                                          r'.*\(pkg_b:Strategy\)'):
        make_strategy('twice', _scenario())
