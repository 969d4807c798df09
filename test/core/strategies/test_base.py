"""Tests of the strategy interface, registry and candidate actions."""

import numpy as np
import pytest
from tracker_planner.errors import InputError
from tracker_planner.scenario import scenario_from_dict
from tracker_planner.strategies import (candidate_actions, make_strategy, ObserverState,
                                        strategy_names, TargetBelief)


def _scenario(obstacles=(), **extra):
    data = {'name': 't', 'workspace': [10.0, 10.0], 'obstacles': [list(map(list, o))
                                                                  for o in obstacles],
            'observer': {'start': [1.0, 1.0], 'radius': 0.2, 'max_speed': 1.0},
            'target': {'start': [3.0, 1.0], 'max_speed': 1.0, 'motion': {'type': 'random'}},
            'stage_period': 1.0}
    data.update(extra)
    return scenario_from_dict(data)


def test_registry_builds_chase_and_rejects_unknown():
    sc = _scenario()
    assert 'chase' in strategy_names()
    assert make_strategy('chase', sc).name == 'chase'
    with pytest.raises(InputError, match='unknown strategy'):
        make_strategy('nope', sc)
    with pytest.raises(InputError, match='unknown parameter'):
        make_strategy('chase', sc, bogus=1)


def test_strategy_modules_are_named_after_what_they_register():
    import importlib
    import pkgutil
    from tracker_planner import strategies
    from tracker_planner.strategies.base import module_stem, REGISTRY
    strategy_names()
    by_module = {}
    for name, factory in REGISTRY.items():
        by_module.setdefault(factory.__module__, set()).add(name)
    assert set(by_module) == set(strategies.STRATEGY_MODULES)
    # make_strategy relies on it: a name imports only the modules whose stem begins it.
    for module, names in by_module.items():
        stem = module_stem(module)
        assert all(n.startswith(stem) for n in names), (module, sorted(names))
    # Every other module of the package is shared machinery, not a strategy.
    others = {m.name for m in pkgutil.iter_modules(strategies.__path__)} - \
        {m.split('.')[-1] for m in by_module}
    for name in others:
        importlib.import_module(f'tracker_planner.strategies.{name}')
    assert not any(f.__module__.split('.')[-1] in others for f in REGISTRY.values())
    assert others <= {'base', 'geometry', 'geodesic', '_kernels', 'helpers', 'plugins'}, \
        sorted(others)


def test_one_action_set_serves_strategies_and_offline_dp():
    from tracker_planner.actions import ActionSet
    from tracker_planner.offline.dp import build_actions, OfflineConfig
    sc = _scenario()
    online = candidate_actions(sc, ObserverState((5.0, 5.0)), n_headings=4, n_speeds=1)
    offline = build_actions(sc, OfflineConfig(resolution=0.25, actions='headings',
                                              headings=4))
    assert isinstance(online, ActionSet) and isinstance(offline, ActionSet)
    assert online.displacements == pytest.approx(offline.displacements, abs=1e-12)
    assert offline.costs[0] == 0.0 and np.all(offline.costs[1:] > 0)
    assert offline.action(1).end == pytest.approx((1.0, 0.0))


def test_candidates_are_collision_free_and_stay_first():
    wall = [(4.0, 0.0), (4.5, 0.0), (4.5, 10.0), (4.0, 10.0)]
    sc = _scenario([wall])
    obs = ObserverState((3.5, 5.0))
    acts = candidate_actions(sc, obs, n_headings=8, n_speeds=2, duration_s=1.0)
    assert acts.speeds_mps[0] == 0.0
    assert np.allclose(acts.ends[0], (3.5, 5.0))
    # moving +x by 0.5 or 1.0 hits the grown wall (x >= 3.8); other headings are fine
    assert not np.any((np.abs(acts.headings_rad) < 1e-9) & (acts.speeds_mps > 0))
    assert len(acts) == 1 + 8 * 2 - 6  # E, NE, SE blocked at both speeds (x > 3.8)


def test_belief_prediction_and_covariance_growth():
    b = TargetBelief((1.0, 2.0), (0.5, 0.0), np.eye(2) * 0.1, np.eye(2) * 0.2, stamp_s=1.0)
    p = b.predicted(3.0)
    assert p.position == pytest.approx((2.0, 2.0))
    assert p.position_cov[0, 0] == pytest.approx(0.1 + 4 * 0.2)
