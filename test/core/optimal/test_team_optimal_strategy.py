"""team_optimal: the team's joint policy table executed through the team interface."""

import numpy as np
import pytest
from test_solver import TINY
from test_team_solver import _pair
from tracker_planner.errors import InputError
from tracker_planner.optimal.game import build_team_game, GameConfig
from tracker_planner.optimal.policy import PolicyTable, TeamPolicyTable
from tracker_planner.optimal.team_optimal import speed_ratio_reach
from tracker_planner.strategies import ObserverState, strategy_names, TargetBelief
from tracker_planner.strategies.team import make_team_strategy

PARAMS = {'resolution_m': 1.0, 'discount': 0.9}


@pytest.fixture(scope='module')
def scenario():
    return _pair(TINY['room4x3'])


@pytest.fixture(scope='module')
def team(scenario):
    return make_team_strategy('team_optimal', scenario, **PARAMS)


def test_registered_and_sized(team):
    assert 'team_optimal' in strategy_names()
    assert team.size == 2 and team.table.size == 2
    assert team.table.policy.shape == (2,) + team.table.value.shape


def test_decide_team_executes_the_joint_policy(team):
    table = team.table
    rng = np.random.default_rng(4)
    moved = 0
    for _ in range(40):
        state = tuple(int(rng.integers(len(xy))) for xy in table.obs_xy) + (
            int(rng.integers(len(table.tgt_xy))),)
        jitter = rng.uniform(-0.2, 0.2, (2, 2))
        observers = [ObserverState(tuple(table.obs_xy[k][state[k]] + jitter[k]))
                     for k in range(2)]
        out = team.decide_team(observers, TargetBelief(tuple(table.tgt_xy[state[2]])), 0.0)
        actions = tuple(int(u) for u in table.policy[(slice(None),) + state])
        for k, d in enumerate(out.decisions):
            nxt = table.obs_next[k][state[k], actions[k]]
            assert d.path[1] == pytest.approx(tuple(table.obs_xy[k][nxt]))
            moved += nxt != state[k]
        assert out.score == pytest.approx(-table.action_loss(state, actions))
        assert out.strategy == 'team_optimal' and len(out) == 2
    assert moved > 0


def test_closed_loop_from_invariant_states_keeps_target_in_view(team, scenario):
    # On the nodes: each member goes to its decision's successor node, the target takes
    # random moves; from an invariant state, some member always sees the target.
    table = team.table
    game = build_team_game(scenario, GameConfig(resolution_m=1.0))
    rng = np.random.default_rng(8)
    starts = np.argwhere(table.invariant)
    assert len(starts) > 10
    for i, j, k in starts[rng.choice(len(starts), 10, replace=False)]:
        state = (int(i), int(j), int(k))
        for _ in range(15):
            observers = [ObserverState(tuple(table.obs_xy[m][state[m]])) for m in range(2)]
            out = team.decide_team(observers, TargetBelief(tuple(table.tgt_xy[state[2]])), 0.0)
            nodes = game.snap([d.path[1] for d in out.decisions], (0.0, 0.0))[:2]
            moves = game.target.successors[state[2]]
            state = (nodes[0], nodes[1], int(rng.choice(moves[moves >= 0])))
            assert game.visible[state]


def test_policy_file_round_trip(team, scenario, tmp_path):
    path = team.table.save(tmp_path / 'team')
    loaded = TeamPolicyTable.load(path)
    np.testing.assert_array_equal(loaded.policy, team.table.policy)
    for a, b in zip(loaded.obs_next, team.table.obs_next):
        np.testing.assert_array_equal(a, b)
    again = make_team_strategy('team_optimal', scenario, policy_file=path, **PARAMS)
    np.testing.assert_array_equal(again.table.value, team.table.value)
    with pytest.raises(InputError, match='expected'):
        make_team_strategy('team_optimal', scenario, policy_file=path, model='expected')
    with pytest.raises(InputError, match='not an optimal team policy'):
        TeamPolicyTable.load(_single_file(tmp_path))
    with pytest.raises(InputError, match='not an optimal policy'):
        PolicyTable.load(path)
    with pytest.raises(InputError, match='model must be'):
        make_team_strategy('team_optimal', scenario, model='best', **PARAMS)


def _single_file(tmp_path):
    from tracker_planner.optimal.strategies import make_optimal_table
    return make_optimal_table(TINY['room4x3'], 'expected', 1.0).save(tmp_path / 'single')


@pytest.mark.parametrize('vo, vt, reach', [(0.6, 0.9, 3), (1.0, 2.0, 2), (1.0, 1.0, 1),
                                           (2.0, 1.0, 1), (1.0, 1.25, 4)])
def test_speed_ratio_reach(vo, vt, reach):
    assert speed_ratio_reach(vo, vt) == reach
