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
