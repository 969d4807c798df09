"""Joint-state DP of Sec. 4.1: eq. (5)/(6) against exhaustive search, invariant set."""

import itertools
import math

import numpy as np
import pytest
from shapely.geometry import LineString, Point, Polygon
from tracker_planner.optimal.game import build_game, GameConfig, move_offsets
from tracker_planner.optimal.solver import invariant_set, solve
from tracker_planner.resources import resolve_scenario
from tracker_planner.scenario import load_scenario, scenario_from_dict


def _tiny(width, height, obstacles, max_range=math.inf, vt=1.0, vo=1.0):
    return scenario_from_dict({
        'name': 'tiny', 'workspace': [width, height], 'obstacles': obstacles,
        'observer': {'start': [0.5, 0.5], 'max_speed': vo},
        'target': {'start': [width - 0.5, height - 0.5], 'max_speed': vt,
                   'motion': {'type': 'evasive'}},
        'sensor': {'max_range': max_range}})


TINY = {
    'ring3x3': _tiny(3, 3, [[[1, 1], [2, 1], [2, 2], [1, 2]]]),
    'room4x3': _tiny(4, 3, [[[1, 1], [2, 1], [2, 2], [1, 2]]], max_range=2.5),
    'open3x2': _tiny(3, 2, [], max_range=1.2),
}


class Reference:
    """An independent model of the tiny game, built with shapely only."""

    def __init__(self, scenario):
        ws = scenario.workspace
        self.blocked = [Polygon(p) for p in ws.obstacles]
        self.nodes = [(ix + 0.5, iy + 0.5) for iy in range(int(ws.height))
                      for ix in range(int(ws.width))
                      if not any(b.covers(Point(ix + 0.5, iy + 0.5)) for b in self.blocked)]
        self.max_range = scenario.sensor.max_range
        offsets = [(dx, dy) for dx in (-1, 0, 1) for dy in (-1, 0, 1)]
        self.moves = {n: [m for m in (self._add(n, d) for d in offsets) if m is not None]
                      for n in self.nodes}
        self._loss = {(o, t): self._loss_of(o, t) for o in self.nodes for t in self.nodes}

    def _free(self, a, b):
        if a == b:
            return True
        seg = LineString([a, b])
        return not any(seg.relate_pattern(p, 'T********') for p in self.blocked)

    def _add(self, n, d):
        m = (n[0] + d[0], n[1] + d[1])
        return m if m in self.nodes and self._free(n, m) else None

    def loss(self, o, t):
        return self._loss[o, t]

    def _loss_of(self, o, t):
        if o == t:
            return 0.0
        ok = self._free(o, t) and math.dist(o, t) <= self.max_range
        return 0.0 if ok else 1.0

    def minimax(self, o, t, k):
        """Exhaustive game tree of eq. (5): observer moves, target answers (no memo)."""
        if k == 0:
            return 0.0
        return self.loss(o, t) + min(max(self.minimax(o2, t2, k - 1) for t2 in self.moves[t])
                                     for o2 in self.moves[o])

    def expectimax(self, o, t, k):
        """Exhaustive tree of eq. (6) with uniform target moves."""
        if k == 0:
            return 0.0
        return self.loss(o, t) + min(
            sum(self.expectimax(o2, t2, k - 1) for t2 in self.moves[t]) / len(self.moves[t])
            for o2 in self.moves[o])


def _index(game, xy_arr, p):
    return int(np.flatnonzero(np.all(np.isclose(xy_arr, p), axis=1))[0])


@pytest.mark.parametrize('name', sorted(TINY))
@pytest.mark.parametrize('model', ['worst_case', 'expected'])
def test_dp_equals_exhaustive_tree(name, model):
    scenario = TINY[name]
    game = build_game(scenario, GameConfig(resolution_m=1.0))
    ref = Reference(scenario)
    assert len(ref.nodes) == len(game.obs_nodes) == len(game.tgt_nodes)
    horizon = 3
    sol = solve(game, model, horizon=horizon, keep_values=True)
    search = ref.minimax if model == 'worst_case' else ref.expectimax
    for o, t in itertools.product(ref.nodes, ref.nodes):
        i, j = _index(game, game.obs_xy, o), _index(game, game.tgt_xy, t)
        assert game.stage_loss[i, j] == ref.loss(o, t)
        for k in range(horizon + 1):
            assert sol.values[k, i, j] == pytest.approx(search(o, t, k), abs=1e-5)


def test_some_tiny_state_is_lost_and_some_kept():
    # Guard that the exhaustive comparison is not trivial (all 0 or all 1).
    game = build_game(TINY['room4x3'], GameConfig(resolution_m=1.0))
    sol = solve(game, 'worst_case', horizon=3)
    assert 0 < (sol.value == 0).sum() < sol.value.size
    assert sol.value.max() >= 2


@pytest.fixture(scope='module')
def default_game():
    scenario = load_scenario(resolve_scenario('default'))
    return build_game(scenario, GameConfig(resolution_m=0.75))


@pytest.mark.parametrize('model', ['worst_case', 'expected'])
def test_value_monotone_in_horizon(default_game, model):
    sol = solve(default_game, model, horizon=12, keep_values=True)
    diffs = np.diff(sol.values, axis=0)
    assert (diffs >= -1e-5).all()
    assert (diffs <= 1 + 1e-5).all()  # one stage adds at most one unit of loss
    assert sol.values[-1].max() > sol.values[1].max()


def test_worst_case_dominates_expected(default_game):
    worst = solve(default_game, 'worst_case', horizon=8).value
    mean = solve(default_game, 'expected', horizon=8).value
    assert (worst >= mean - 1e-4).all()
    assert (worst > mean + 1e-3).any()


def test_stationary_zero_exactly_on_invariant_set(default_game):
    sol = solve(default_game, 'worst_case', discount=0.9)
    assert sol.invariant.any() and not sol.invariant.all()
    np.testing.assert_array_equal(sol.value <= 1e-6, sol.invariant)
    assert np.isinf(sol.guaranteed_stages[sol.invariant]).all()
    assert np.isfinite(sol.guaranteed_stages[~sol.invariant]).all()


@pytest.mark.parametrize('name', sorted(TINY))
def test_guaranteed_stages_match_horizon_values(name):
    # Outside the invariant set, with g guaranteed stages, the target can force a loss
    # within g + 1 stages but not within g (exhaustive minimax of the reference).
    scenario = TINY[name]
    game = build_game(scenario, GameConfig(resolution_m=1.0))
    inv, stages, _ = invariant_set(game)
    ref = Reference(scenario)
    for i, j in zip(*np.nonzero(~inv)):
        g = int(stages[i, j])
        o, t = tuple(game.obs_xy[i]), tuple(game.tgt_xy[j])
        if g + 1 <= 4:
            assert ref.minimax(o, t, g) == 0.0
            assert ref.minimax(o, t, g + 1) >= 1.0


def _closure_ok(game, policy, start):
    """Return True when every state reachable from ``start`` under ``policy`` is in view."""
    reached = start.copy()
    frontier = start.copy()
    while frontier.any():
        oi, ti = np.nonzero(frontier)
        o2 = game.obs_next[oi, policy[oi, ti]]
        t2 = game.tgt_next[ti]
        keep = t2 >= 0
        nxt = np.zeros_like(reached)
        nxt[np.repeat(o2, t2.shape[1])[keep.ravel()], t2.ravel()[keep.ravel()]] = True
        if not game.visible[nxt].all():
            return False
        frontier = nxt & ~reached
        reached |= nxt
    return True


@pytest.mark.parametrize('model', ['worst_case', 'expected'])
def test_policy_keeps_invariant_set_against_all_sequences(default_game, model):
    # The closure of the invariant set under the policy and every target move is the set
    # of states reachable by any move sequence of any length: all must be in view.
    sol = solve(default_game, model, discount=0.9)
    assert sol.invariant.sum() > 100
    assert _closure_ok(default_game, sol.policy, sol.invariant)
    # Can fail: the unrestricted stay-policy does not keep the target in view.
    assert not _closure_ok(default_game, np.zeros_like(sol.policy), sol.invariant)


@pytest.mark.parametrize('name', sorted(TINY))
def test_policy_keeps_tiny_invariant_set_exhaustively(name):
    game = build_game(TINY[name], GameConfig(resolution_m=1.0))
    sol = solve(game, 'worst_case', discount=0.9)
    inv = sol.invariant
    for i, j in zip(*np.nonzero(inv)):
        for seq in itertools.product(range(game.tgt_next.shape[1]), repeat=3):
            o, t = i, j
            for mv in seq:
                if game.tgt_next[t, mv] < 0:
                    break
                o, t = game.obs_next[o, sol.policy[o, t]], game.tgt_next[t, mv]
                assert game.visible[o, t] and inv[o, t]


def test_policy_keeps_target_on_larger_grid_random_and_adversarial():
    scenario = load_scenario(resolve_scenario('default'))
    game = build_game(scenario, GameConfig(resolution_m=0.5))
    sol = solve(game, 'worst_case', discount=0.9)
    expected = solve(game, 'expected', discount=0.9).value
    rng = np.random.default_rng(3)
    starts = np.argwhere(sol.invariant)
    assert len(starts) > 100
    for i, j in starts[rng.choice(len(starts), 20, replace=False)]:
        for adversarial in (False, True):
            o, t = int(i), int(j)
            for _ in range(100):
                o = int(game.obs_next[o, sol.policy[o, t]])
                moves = game.tgt_next[t][game.tgt_next[t] >= 0]
                if adversarial:  # the move whose state is worst for the observer on average
                    t = int(moves[np.argmax(expected[o, moves])])
                else:
                    t = int(rng.choice(moves))
                assert game.visible[o, t]


def test_move_offsets():
    assert len(move_offsets(1.0, 'chebyshev')) == 9
    assert len(move_offsets(1.0, 'euclidean')) == 5
    assert len(move_offsets(1.5, 'euclidean')) == 9
    assert tuple(move_offsets(2.0, 'chebyshev')[0]) == (0, 0)


def test_tie_break_keeps_worst_case_optimality(default_game):
    game = default_game
    expected = solve(game, 'expected', discount=0.9)
    plain = solve(game, 'worst_case', discount=0.9)
    broken = solve(game, 'worst_case', discount=0.9, tie_break=expected.target_reduced)
    o = np.arange(len(game.obs_nodes))[:, None]
    t = np.arange(len(game.tgt_nodes))[None, :]

    def q(policy, m):
        return 0.9 * m[game.obs_next[o, policy], t]

    best = q(plain.policy, plain.target_reduced)
    chosen = q(broken.policy, plain.target_reduced)
    assert (chosen <= best + 1e-3 * np.maximum(1.0, best) + 1e-6).all()
    # It changes something: somewhere the plain policy stays while the broken one moves.
    assert ((plain.policy == 0) & (broken.policy != 0)).any()
    assert _closure_ok(game, broken.policy, broken.invariant)
