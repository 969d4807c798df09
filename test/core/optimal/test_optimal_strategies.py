"""Optimal strategies: registry, lookup execution from the continuous state, policy files."""

import math

import numpy as np
import pytest
from tracker_planner.errors import InputError
from tracker_planner.optimal.game import build_game, GameConfig
from tracker_planner.optimal.policy import PolicyTable
from tracker_planner.optimal.solver import solve
from tracker_planner.resources import resolve_scenario
from tracker_planner.scenario import load_scenario
from tracker_planner.strategies import make_strategy, ObserverState, strategy_names, TargetBelief

H = 0.75


@pytest.fixture(scope='module')
def scenario():
    return load_scenario(resolve_scenario('default'))


@pytest.fixture(scope='module')
def worst(scenario):
    return make_strategy('optimal_worst_case', scenario, resolution_m=H, discount=0.9)


def test_registered():
    names = strategy_names()
    assert 'optimal_worst_case' in names and 'optimal_expected' in names


def test_snap_executes_the_table_policy(worst):
    table = worst.table
    rng = np.random.default_rng(0)
    for _ in range(50):
        o = int(rng.integers(len(table.obs_xy)))
        t = int(rng.integers(len(table.tgt_xy)))
        # A continuous position a little off the node snaps back to it.
        jitter = rng.uniform(-0.2, 0.2, 2) * H
        d = worst.decide(ObserverState(tuple(table.obs_xy[o] + jitter)),
                         TargetBelief(tuple(table.tgt_xy[t])), 0.0)
        nxt = table.obs_next[o, table.policy[o, t]]
        assert d.path[1] == pytest.approx(tuple(table.obs_xy[nxt]))
        if nxt != o:  # the goal lies on the ray through the successor node
            ray = np.subtract(d.path[1], d.path[0])
            to_goal = np.subtract(d.goal, d.path[0])
            assert abs(ray[0] * to_goal[1] - ray[1] * to_goal[0]) < 1e-9
            assert np.dot(ray, to_goal) >= np.dot(ray, ray) - 1e-9
        assert d.score == pytest.approx(-table.action_loss(o, t, int(table.policy[o, t])))
        assert d.score_name == 'neg_worst_loss' and d.strategy == 'optimal_worst_case'
        assert math.dist(d.goal, d.path[0]) <= 1.5 * H * 1.5


def test_closed_loop_from_invariant_state_keeps_target_in_view(worst):
    # Continuous closed loop on the nodes: the observer goes to each decision's goal,
    # the target takes random moves; from an invariant state it never leaves the view.
    table = worst.table
    game = build_game(worst.scenario, GameConfig(resolution_m=H))
    rng = np.random.default_rng(1)
    starts = np.argwhere(table.invariant)
    for o, t in starts[rng.choice(len(starts), 10, replace=False)]:
        obs, tgt = tuple(table.obs_xy[o]), int(t)
        for _ in range(60):
            d = worst.decide(ObserverState(obs), TargetBelief(tuple(game.tgt_xy[tgt])), 0.0)
            obs = d.path[1]
            moves = game.tgt_next[tgt][game.tgt_next[tgt] >= 0]
            tgt = int(rng.choice(moves))
            oi = game.snap_observer(obs)
            assert game.visible[oi, tgt]


def test_expected_and_interpolated(scenario):
    s = make_strategy('optimal_expected', scenario, resolution_m=H, discount=0.9,
                      execution='interpolate')
    d = s.decide(ObserverState(scenario.observer.start), TargetBelief(scenario.target.start), 0.0)
    assert d.score_name == 'neg_expected_loss'
    assert d.score <= 0.0 and np.isfinite(d.score)
    assert d.n_candidates > 9


def test_bad_parameters(scenario):
    with pytest.raises(InputError, match='execution'):
        make_strategy('optimal_worst_case', scenario, resolution_m=H, execution='nearest')
    with pytest.raises(InputError, match='unknown parameter'):
        make_strategy('optimal_worst_case', scenario, horizon_steps=3)


def test_policy_file_round_trip(tmp_path, scenario, worst):
    game = build_game(scenario, GameConfig(resolution_m=H))
    sol = solve(game, 'worst_case', discount=0.9)
    path = PolicyTable.from_solution(game, sol, {'scenario': 'default'}).save(tmp_path / 'p.npz')
    back = PolicyTable.load(path)
    np.testing.assert_array_equal(back.policy, sol.policy)
    np.testing.assert_array_equal(back.invariant, sol.invariant)
    assert back.meta['scenario'] == 'default' and back.model == 'worst_case'
    s = make_strategy('optimal_worst_case', scenario, policy_file=str(path))
    d0 = s.decide(ObserverState((5.0, 4.0)), TargetBelief((8.0, 4.5)), 0.0)
    d1 = worst.decide(ObserverState((5.0, 4.0)), TargetBelief((8.0, 4.5)), 0.0)
    np.testing.assert_allclose(np.array(d0.path), np.array(d1.path))
    with pytest.raises(InputError, match='needs expected'):
        make_strategy('optimal_expected', scenario, policy_file=str(path))
    bad = tmp_path / 'bad.npz'
    bad.write_bytes(b'not a zip')
    with pytest.raises(InputError, match='bad.npz'):
        PolicyTable.load(bad)


def test_target_speed_bound_sets_the_game_stage(scenario):
    slow = make_strategy('optimal_worst_case', scenario, resolution_m=H, discount=0.9)
    fast = make_strategy('optimal_worst_case', scenario, resolution_m=H, discount=0.9,
                         target_speed_mps=2 * scenario.target.max_speed)
    assert fast.table.stage_period_s == pytest.approx(slow.table.stage_period_s / 2)
