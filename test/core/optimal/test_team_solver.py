"""The team's joint-state DP (o1, o2, t): eq. (5)/(6) with a team action, by brute force."""

from dataclasses import replace
import itertools

import numpy as np
import pytest
from test_solver import Reference, TINY
from tracker_planner.optimal.game import build_game, build_team_game, GameConfig
from tracker_planner.optimal.solver import (_reduce, invariant_set, solve, team_argmin,
                                            team_min)
from tracker_planner.scenario import ObserverSpec

CONFIG = GameConfig(resolution_m=1.0)
NAMES = ('open3x2', 'ring3x3')


def _pair(scenario, **second):
    """Return the scenario with a team of two: its observer and a variant of it."""
    one = scenario.observer
    first = ObserverSpec(start=one.start, radius=one.radius, max_speed=one.max_speed,
                         name='a')
    return replace(scenario, observers=(first, replace(first, name='b', **second)))


class TeamReference(Reference):
    """The shapely reference of the tiny game, with a brute-force team game tree."""

    def team_loss(self, o1, o2, t):
        return min(self.loss(o1, t), self.loss(o2, t))

    def team_tree(self, o1, o2, t, k, worst):
        """Min over all joint actions (u1, u2), then max / mean over the target's moves."""
        if k <= 1:  # the last stage only adds its own loss: every action gives 0 after it
            return self.team_loss(o1, o2, t) if k else 0.0
        best = np.inf
        for p1, p2 in itertools.product(self.moves[o1], self.moves[o2]):
            nxt = [self.team_tree(p1, p2, t2, k - 1, worst) for t2 in self.moves[t]]
            best = min(best, max(nxt) if worst else sum(nxt) / len(nxt))
        return self.team_loss(o1, o2, t) + best


def _index(xy_arr, p):
    return int(np.flatnonzero(np.all(np.isclose(xy_arr, p), axis=1))[0])


@pytest.fixture(scope='module', params=NAMES)
def tiny(request):
    scenario = _pair(TINY[request.param])
    game = build_team_game(scenario, CONFIG)
    return request.param, game, TeamReference(scenario)


@pytest.mark.parametrize('model', ['worst_case', 'expected'])
def test_team_dp_equals_exhaustive_game_tree(tiny, model):
    name, game, ref = tiny
    assert [len(p.nodes) for p in game.observers] == [len(ref.nodes)] * 2
    horizon = 2
    sol = solve(game, model, horizon=horizon, keep_values=True)
    worst = model == 'worst_case'
    xy1, xy2, xyt = game.observers[0].xy, game.observers[1].xy, game.target.xy
    for o1, o2, t in itertools.product(ref.nodes, ref.nodes, ref.nodes):
        i, j, k = _index(xy1, o1), _index(xy2, o2), _index(xyt, t)
        assert game.stage_loss[i, j, k] == ref.team_loss(o1, o2, t)
        for h in range(horizon + 1):
            assert sol.values[h, i, j, k] == pytest.approx(
                ref.team_tree(o1, o2, t, h, worst), abs=1e-5)


@pytest.mark.parametrize('model', ['worst_case', 'expected'])
def test_team_dp_three_stages_on_sampled_states(tiny, model):
    name, game, ref = tiny
    sol = solve(game, model, horizon=3)
    rng = np.random.default_rng(11)
    states = list(itertools.product(ref.nodes, ref.nodes, ref.nodes))
    for n in rng.choice(len(states), 16, replace=False):
        o1, o2, t = states[n]
        i, j = _index(game.observers[0].xy, o1), _index(game.observers[1].xy, o2)
        k = _index(game.target.xy, t)
        assert sol.value[i, j, k] == pytest.approx(
            ref.team_tree(o1, o2, t, 3, model == 'worst_case'), abs=1e-5)


def test_tiny_team_game_is_not_trivial(tiny):
    # Guard: the comparison above sees lost and kept states, and the team does better
    # than one observer somewhere (and never worse).
    name, game, ref = tiny
    team = solve(game, 'worst_case', horizon=3).value
    assert 0 < (team == 0).sum() < team.size and team.max() >= 1
    single = solve(build_game(TINY[name], CONFIG), 'worst_case', horizon=3).value
    diag = team[np.arange(team.shape[0]), np.arange(team.shape[0])]
    assert (diag <= single + 1e-6).all()
    assert (team.min(axis=1) < single - 0.5).any()


def test_separable_min_equals_min_over_all_joint_actions():
    # The separable backup against the |U1| x |U2| joint-action backup on a random value,
    # with different move sets (a faster second observer) and motion costs.
    scenario = _pair(TINY['room4x3'], max_speed=2.0)
    game = build_team_game(scenario, replace(CONFIG, motion_cost=0.1))
    a, b = game.observers
    assert len(b.offsets) > len(a.offsets)
    m = np.random.default_rng(2).random(game.shape, dtype=np.float32)
    out, scratch = np.empty_like(m), np.empty_like(m)
    team_min(game.observers, m, 0.9, out, scratch)
    brute = np.full(m.shape, np.inf, dtype=np.float32)
    for u1, u2 in itertools.product(range(len(a.offsets)), range(len(b.offsets))):
        n1, n2 = a.successors[:, u1], b.successors[:, u2]
        q = a.cost[u1] + b.cost[u2] + np.float32(0.9) * m[np.maximum(n1, 0)][:, np.maximum(n2, 0)]
        ok = (n1 >= 0)[:, None, None] & (n2 >= 0)[None, :, None]
        brute = np.where(ok, np.minimum(brute, q), brute)
    np.testing.assert_allclose(out, brute, rtol=1e-6, atol=1e-6)
    # The argmin reads back a joint action that attains the min.
    policy = team_argmin(game.observers, m, np.zeros_like(m), 0.9, 1e-6)
    i, j, k = np.indices(m.shape)
    n1, n2 = a.successors[i, policy[0]], b.successors[j, policy[1]]
    assert (n1 >= 0).all() and (n2 >= 0).all()
    chosen = a.cost[policy[0]] + b.cost[policy[1]] + np.float32(0.9) * m[n1, n2, k]
    np.testing.assert_allclose(chosen, brute, rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize('name', NAMES)
def test_team_guaranteed_stages_match_game_tree(name):
    scenario = _pair(TINY[name])
    game = build_team_game(scenario, CONFIG)
    inv, stages, _ = invariant_set(game)
    ref = TeamReference(scenario)
    assert inv.any() and not inv.all()
    checked = 0
    for i, j, k in zip(*np.nonzero(~inv)):
        g = int(stages[i, j, k])
        if g + 1 > 2:
            continue
        o1, o2 = tuple(game.observers[0].xy[i]), tuple(game.observers[1].xy[j])
        t = tuple(game.target.xy[k])
        assert ref.team_tree(o1, o2, t, g, True) == 0.0
        assert ref.team_tree(o1, o2, t, g + 1, True) >= 1.0
        checked += 1
    assert checked > 0


@pytest.mark.parametrize('name', NAMES)
@pytest.mark.parametrize('model', ['worst_case', 'expected'])
def test_team_policy_keeps_invariant_set_against_every_target_move(name, model):
    # Closure of the invariant set under the joint policy and every target move: all
    # reached states are invariant and in view.
    game = build_team_game(_pair(TINY[name]), CONFIG)
    sol = solve(game, model, discount=0.9)
    a, b = game.observers
    assert sol.policy.shape == (2,) + game.shape
    reached = sol.invariant.copy()
    frontier = reached.copy()
    while frontier.any():
        i, j, k = np.nonzero(frontier)
        n1, n2 = a.successors[i, sol.policy[0, i, j, k]], b.successors[j, sol.policy[1, i, j, k]]
        nxt = np.zeros_like(reached)
        for t2 in game.target.successors[k].T:
            ok = t2 >= 0
            nxt[n1[ok], n2[ok], t2[ok]] = True
        assert sol.invariant[nxt].all() and game.visible[nxt].all()
        frontier = nxt & ~reached
        reached |= nxt
    if model == 'worst_case':
        np.testing.assert_array_equal(sol.value <= 1e-6, sol.invariant)


def test_target_reduction_is_the_single_observer_one():
    # One kernel for both games: the team's target reduction of a value that does not
    # depend on the second observer is the single game's.
    single = build_game(TINY['room4x3'], CONFIG)
    team = build_team_game(_pair(TINY['room4x3']), CONFIG)
    v = np.random.default_rng(5).random(single.stage_loss.shape, dtype=np.float32)
    v3 = np.ascontiguousarray(np.broadcast_to(v[:, None, :], team.shape))
    m, m3 = np.empty_like(v), np.empty_like(v3)
    _reduce(single, v, 0, m)
    _reduce(team, v3, 0, m3)
    np.testing.assert_array_equal(m3, np.broadcast_to(m[:, None, :], team.shape))
