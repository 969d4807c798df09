"""Strategies on hand-built situations with a known right answer (paper Sec. 4.2, 4.3)."""

import math

import numpy as np
import pytest
from tracker_planner import geometry as geo
from tracker_planner.scenario import scenario_from_dict
from tracker_planner.strategies import make_strategy, ObserverState, TargetBelief
from tracker_planner.strategies.max_escape_time import (escape_distances,
                                                        geodesic_escape_distance, occlusion_gaps)

SEEING = ['max_probability', 'max_probability_heading', 'max_probability_cartesian',
          'max_escape_time', 'max_escape_time_geodesic', 'escape_lookahead', 'reach_guard']


def _scenario(obstacles=(), max_range=None, min_range=0.0, vmax=1.0, size=(10.0, 10.0)):
    sensor = {'min_range': min_range}
    if max_range is not None:
        sensor['max_range'] = max_range
    return scenario_from_dict({
        'name': 't', 'workspace': list(size),
        'obstacles': [[list(p) for p in o] for o in obstacles],
        'observer': {'start': [1.0, 1.0], 'radius': 0.25, 'max_speed': vmax},
        'target': {'start': [9.0, 9.0], 'radius': 0.0, 'max_speed': vmax,
                   'motion': {'type': 'random'}},
        'sensor': sensor, 'stage_period': 1.0})


# A slab rising from the bottom wall: x in [3, 5], y in [0, 4].
SLAB = [(3.0, 0.0), (5.0, 0.0), (5.0, 4.0), (3.0, 4.0)]


@pytest.mark.parametrize('name', SEEING)
def test_observer_steps_around_the_corner(name):
    # The target (5.5, 3) hides behind the slab's top-right corner as seen from (4, 4.6);
    # only moves east (ending at x >= 4.9) see it again.  Every seeing strategy must
    # pick such a move; staying or going west keeps it hidden.
    sc = _scenario([SLAB])
    obs = ObserverState((4.0, 4.6))
    belief = TargetBelief((5.5, 3.0), (0.0, -0.2), stamp_s=0.0, visible=False)
    strategy = make_strategy(name, sc)
    d = strategy.decide(obs, belief, 0.0)
    assert not geo.is_visible(sc, (4.0, 4.6), (5.5, 3.0))
    seen = geo.visible_from(sc, np.array([d.goal]), np.array([[5.5, 3.0]]))[0, 0]
    assert seen, (name, d.goal)
    assert d.goal[0] > 4.5


def test_chase_keeps_its_distance_on_open_ground():
    sc = _scenario()
    d = make_strategy('chase', sc, distance_m=1.0).decide(
        ObserverState((2.0, 5.0)), TargetBelief((5.0, 5.0)), 0.0)
    # 3 m away, preferred 1 m, one stage at <= 1 m/s: full speed straight at the target.
    assert d.goal == pytest.approx((3.0, 5.0), abs=1e-6)


def test_escape_time_is_distance_over_speed_to_the_range_circle():
    sc = _scenario(max_range=5.0, vmax=2.0)
    e = escape_distances(sc, np.array([[2.0, 5.0]]), np.array([[4.0, 5.0]]))
    assert e.nearest_m()[0, 0] == pytest.approx(3.0)   # R - |t - q| = 5 - 2
    d = make_strategy('max_escape_time', sc, n_headings=4, n_speeds=1, horizon_s=1e-6)
    dec = d.decide(ObserverState((2.0, 5.0)), TargetBelief((4.0, 5.0)), 0.0)
    assert dec.score == pytest.approx(3.0 / 2.0, rel=1e-4)  # t_esc = d / v_t, in seconds
    assert dec.score_name == 't_esc_s'


def test_walls_are_not_escape_boundaries():
    # Omnidirectional, unlimited range, one obstacle far from the target's side:
    # the wall next to the target is no escape; the nearest is the obstacle's gap.
    sq = [(6.0, 6.0), (8.0, 6.0), (8.0, 8.0), (6.0, 8.0)]
    sc = _scenario([sq])
    q, t = np.array([[2.0, 2.0]]), np.array([[0.1, 5.0]])
    e = escape_distances(sc, q, t)
    assert np.isinf(e.outer_m[0, 0]) and np.isinf(e.inner_m[0, 0])
    assert e.gap_m[0, 0] > 5.0          # much farther than the wall (0.1 m)
    empty = _scenario()
    assert np.isinf(escape_distances(empty, q, t).nearest_m()[0, 0])


def test_occlusion_gap_geometry_is_exact():
    # Observer (1, 1), square [4,6]^2: tangent vertices (6, 4) and (4, 6); the gap from
    # (6, 4) runs along (5, 3)/|.| to the wall x = 10.
    sq = [(4.0, 4.0), (6.0, 4.0), (6.0, 6.0), (4.0, 6.0)]
    sc = _scenario([sq])
    g = occlusion_gaps(sc, np.array([[1.0, 1.0]]))
    starts = {tuple(v) for v, ok in zip(g.v[0], g.valid[0]) if ok}
    assert starts == {(6.0, 4.0), (4.0, 6.0)}
    k = [i for i, v in enumerate(g.v[0]) if tuple(v) == (6.0, 4.0)][0]
    assert g.length[0, k] == pytest.approx(4.0 / (5.0 / math.hypot(5, 3)))
    # target at (8, 3.6): distance to that gap line
    t = np.array([[8.0, 3.6]])
    u = np.array([5.0, 3.0]) / math.hypot(5, 3)
    rel = t[0] - np.array([6.0, 4.0])
    expect = abs(rel[0] * u[1] - rel[1] * u[0])
    assert escape_distances(sc, np.array([[1.0, 1.0]]), t).gap_m[0, 0] == pytest.approx(expect)


def test_geodesic_distance_is_never_shorter_than_euclidean():
    rng = np.random.default_rng(3)
    sc = _scenario([SLAB, [(6.5, 5.0), (8.0, 5.0), (8.0, 8.5), (6.5, 8.5)]], max_range=6.0)
    q = rng.uniform(0.5, 9.5, (40, 2))
    q = q[~geo.inside_obstacle(sc, q)]
    t = np.array([5.5, 2.5])
    eu = escape_distances(sc, q, t[None]).nearest_m()[:, 0]
    gd = geodesic_escape_distance(sc, q, t, resolution_m=0.1)
    both = (eu > 0) & np.isfinite(eu) & np.isfinite(gd)
    assert both.sum() > 10
    # grid cell (0.1 m) and boundary sampling (R pi / 48 on the arc) tolerance
    assert np.all(gd[both] >= eu[both] - 0.15 - 6.0 * math.pi / 48)
    # ... and somewhere the target must walk around an obstacle to escape
    assert np.any(gd[both] > eu[both] + 0.3)


def test_heading_prior_puts_mass_ahead():
    sc = _scenario()
    s = make_strategy('max_probability_heading', sc)
    pts, w = s.density(TargetBelief((5.0, 5.0), (1.0, 0.0)), 0.0, 1.0)
    ahead = w[pts[:, 0] > 5.0].sum()
    behind = w[pts[:, 0] < 5.0].sum()
    assert ahead > 3 * behind
    pts0, w0 = make_strategy('max_probability', sc).density(
        TargetBelief((5.0, 5.0), (1.0, 0.0)), 0.0, 1.0)
    assert w0[pts0[:, 0] > 5.0].sum() == pytest.approx(w0[pts0[:, 0] < 5.0].sum())


def test_lookahead_prefers_keeping_the_gap_covered():
    # Target in the open, 1 m right of the slab's top edge; observer above-left.
    # Every candidate sees it now; the worst case over one stage punishes ends from
    # which a 1 m move hides the target behind the slab corner.
    sc = _scenario([SLAB], max_range=6.0)
    s = make_strategy('escape_lookahead', sc)
    d = s.decide(ObserverState((2.0, 5.0)), TargetBelief((5.6, 4.4)), 0.0)
    assert d.score > 0
    e = escape_distances(sc, np.array([d.goal, (2.0, 5.0)]), np.array([[5.6, 4.4]]))
    assert e.nearest_m()[0, 0] >= e.nearest_m()[1, 0] - 1e-9


def test_reach_guard_stands_wide_of_the_corner():
    # Target (5.4, 4.3) just past the slab's top-right corner (5, 4), observer (4.4, 4.8)
    # above the slab.  Both see it now, but a one-stage move of the target south along
    # the slab's right face to (5.4, 3.3) is hidden from the observer's spot.  The right
    # answer is to step east, wide of the corner, so that escape stays in view.  The
    # preferred distance is the current one, so the distance term alone says "stay"
    # (chase with the same distance does not move east and loses that escape).
    sc = _scenario([SLAB], max_range=6.0)
    t, o = (5.4, 4.3), (4.4, 4.8)
    escape = np.array([[5.4, 3.3]])
    d = make_strategy('reach_guard', sc, distance_m=math.dist(t, o)).decide(
        ObserverState(o), TargetBelief(t), 0.0)
    end = np.array([d.action.end])
    assert d.action.end[0] > o[0] + 0.5
    assert geo.visible_from(sc, end, escape)[0, 0]
    assert not geo.visible_from(sc, np.array([o]), escape)[0, 0]
    c = make_strategy('chase', sc, distance_m=math.dist(t, o)).decide(
        ObserverState(o), TargetBelief(t), 0.0)
    assert not geo.visible_from(sc, np.array([c.action.end]), escape)[0, 0]
    # The goal leads the chosen move by up to two stages along the same heading.
    g = np.array(d.goal) - np.array(o)
    assert np.hypot(*g) == pytest.approx(2 * np.hypot(*(end[0] - o)), rel=1e-6)


def test_reach_guard_only_commands_moves_the_controller_drives():
    # The controller's keep-clear needs radius + 0.02 m; a move that is free for the
    # bare radius but ends 0.26 m from the box is dropped (it would stall for ever).
    box = [(2.0, 5.26), (8.0, 5.26), (8.0, 7.0), (2.0, 7.0)]
    sc = _scenario([box], max_range=6.0, vmax=0.2)
    from tracker_planner.strategies.base import candidate_actions

    def _clearance(scenario, pts):
        return geo.clearance(scenario, pts)
    o = ObserverState((5.0, 4.9))
    base = candidate_actions(sc, o)
    assert np.any(_clearance(sc, base.ends) < 0.27)
    acts = make_strategy('reach_guard', sc).candidates(o)
    assert 1 < len(acts) < len(base)
    assert np.all(_clearance(sc, acts.ends[1:]) >= 0.28 - 1e-9)
    # From inside the band only moves that keep or increase the clearance remain.
    inside = ObserverState((5.0, 4.99))
    acts = make_strategy('reach_guard', sc).candidates(inside)
    assert len(acts) > 1
    assert np.all(_clearance(sc, acts.ends) >= 0.27 - 1e-9)


def test_ballistic_search_spreads_at_the_target_speed_and_drops_seen_particles():
    from tracker_planner.strategies.helpers.lost_target_search import BallisticSearch
    sc = _scenario(max_range=1.0)
    s = BallisticSearch(sc, seed=1)
    far = np.array([1.0, 1.0])
    p0 = s.update(far, (5.0, 5.0), (1.0, 0.0), 0.0, 1.0)
    p = s.update(far, (5.0, 5.0), (1.0, 0.0), 2.0, 1.0)
    r = np.hypot(*(p - [5.0, 5.0]).T)
    assert len(p0) == len(p) == s.n
    assert r.max() <= 2.0 + 0.5              # never faster than ||v_t|| (plus the jitter)
    assert np.median(r) > 0.6                # ballistic, not a sqrt(t) random walk
    # a third keeps the last seen heading (+x): more particles ahead than behind
    assert np.sum(p[:, 0] > 5.5) > 1.3 * np.sum(p[:, 0] < 4.5)
    # Negative information: an observer standing in the cloud rules out what it sees.
    q = s.update(np.array([6.0, 5.0]), (5.0, 5.0), (1.0, 0.0), 2.5, 1.0)
    assert not geo.visible_from(sc, np.array([[6.0, 5.0]]), q)[0].any()


@pytest.mark.parametrize('style, opts', [
    ('corridors', {}), ('rooms', {'nx': 4, 'ny': 3, 'furniture': 1}),
    ('clutter', {'n_obstacles': 24, 'size_m': 1.6, 'min_gap_m': 0.6})])
def test_suite_maps_are_seeded_connected_and_start_in_view(style, opts):
    # The default suite's generated layouts (tracker_planner.mapgen): same seed, same
    # map; the observer's free space is one connected region (every wall has a door,
    # every corridor is open); the two robots start in view of each other.
    from scipy import ndimage
    from tracker_planner import mapgen
    from tracker_planner.geometry import free_mask, Grid
    sc = mapgen.generate(style, 5001, **opts)
    assert sc.obstacles == mapgen.generate(style, 5001, **opts).obstacles
    assert sc.obstacles != mapgen.generate(style, 5002, **opts).obstacles
    grid = Grid(sc.workspace.width, sc.workspace.height, 0.1)
    free = free_mask(sc, sc.observer.radius + 0.02, grid)
    _, n = ndimage.label(free)
    assert n == 1
    assert geo.visible_from(sc, np.array([sc.observer.start]),
                            np.array([sc.target.start]))[0, 0]
    with pytest.raises(ValueError):
        mapgen.generate('maze', 1)
