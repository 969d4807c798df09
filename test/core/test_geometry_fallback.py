"""
The numpy paths of the strategy geometry make the numba kernels' decisions.

A restarting planner decides with numpy until numba has loaded in the background
(``geometry.defer_kernels`` / ``load_kernels_in_background``), so both paths must
agree exactly: predicates bit for bit, distances to 1e-12, decisions equal.
"""

import math
import os
import subprocess
import sys

from conftest import REPO
import numpy as np
import pytest
from tracker_planner.resources import resolve_scenario
from tracker_planner.scenario import load_scenario, scenario_from_dict
from tracker_planner.strategies import geometry as geo
from tracker_planner.strategies import make_strategy, ObserverState, TargetBelief
from tracker_planner.strategies import max_escape_time as escape

SCENARIOS = ('default', 'fig2', 'fig3a', 'fig3b')


def _empty_room():
    return scenario_from_dict({
        'name': 'empty', 'workspace': [6.0, 4.0], 'obstacles': [],
        'observer': {'start': [1.0, 1.0], 'radius': 0.2, 'max_speed': 1.0},
        'target': {'start': [3.0, 1.0], 'max_speed': 0.5, 'motion': {'type': 'random'}},
        'sensor': {'min_range': 0.0, 'max_range': float('inf')}, 'stage_period': 0.5})


def _scenarios():
    return [load_scenario(resolve_scenario(n)) for n in SCENARIOS] + [_empty_room()]


@pytest.fixture(scope='module')
def kern():
    k = geo.load_kernels()
    if k is None:
        pytest.skip('numba unavailable or TRACKER_PLANNER_NO_NUMBA set')
    return k


def _points(sc, rng, n, margin=0.5):
    w, h = sc.workspace.width, sc.workspace.height
    return rng.uniform([-margin, -margin], [w + margin, h + margin], (n, 2))


def _vertex_points(sc, rng, n):
    """Points on and next to obstacle vertices and edges (the degenerate cases)."""
    obs = geo.obstacle_set(sc.workspace)
    if not len(obs.vert):
        return _points(sc, rng, n)
    i = rng.integers(0, len(obs.vert), n)
    t = rng.choice([0.0, 0.5, 1.0, rng.uniform()], n)[:, None]
    on = obs.a[i % len(obs.a)] + t * (obs.b[i % len(obs.a)] - obs.a[i % len(obs.a)])
    jitter = rng.choice([0.0, 1e-10, 1e-3], n)[:, None] * rng.normal(size=(n, 2))
    return on + jitter


@pytest.mark.parametrize('index', range(len(SCENARIOS) + 1))
def test_predicates_match_bit_for_bit(kern, index):
    sc = _scenarios()[index]
    obs = geo.obstacle_set(sc.workspace)
    rng = np.random.default_rng(index)
    p = np.concatenate([_points(sc, rng, 1500), _vertex_points(sc, rng, 500)])
    q = np.concatenate([_points(sc, rng, 1500), _vertex_points(sc, rng, 500)])
    assert np.array_equal(geo._sight_blocked(None, obs, p, q), geo._sight_blocked(kern, obs, p, q))
    assert np.array_equal(geo._inside_obstacle(None, obs, p),
                          geo._inside_obstacle(kern, obs, p))
    for r in (0.0, 0.25):
        q2 = p + rng.normal(0.0, 0.6, p.shape)
        assert np.array_equal(geo._segments_free(None, sc, r, p, q2),
                              geo._segments_free(kern, sc, r, p, q2))
    u = geo.unit(rng.uniform(0.0, 2 * np.pi, len(p)))
    cap = rng.uniform(0.0, 8.0, len(p))
    assert np.allclose(geo._ray_exit(None, obs, p, u, cap), geo._ray_exit(kern, obs, p, u, cap),
                       rtol=1e-12, atol=1e-12)
    # Some blocked and some free segments: the comparison is not vacuous.
    blocked = geo._sight_blocked(None, obs, p, q)
    assert blocked.any() == bool(len(obs.a)) and not blocked.all()


@pytest.mark.parametrize('index', range(len(SCENARIOS) + 1))
def test_reach_guard_kernels_match_bit_for_bit(kern, index):
    """reach_guard's visibility pairs and reply maxima: numba and numpy agree exactly."""
    from tracker_planner.strategies import reach_guard as guard
    sc = _scenarios()[index]
    obs = geo.obstacle_set(sc.workspace)
    rng = np.random.default_rng(20 + index)
    views = np.concatenate([_points(sc, rng, 70), _vertex_points(sc, rng, 10)])
    pts = np.concatenate([_points(sc, rng, 90), _vertex_points(sc, rng, 10)])
    # Points exactly at the sensor's range limits too.
    ring = views[:5, None, :] + np.stack([np.cos(np.arange(4.0)), np.sin(np.arange(4.0))],
                                         axis=1)[None] * sc.sensor.max_range
    if np.isfinite(sc.sensor.max_range):
        pts = np.concatenate([pts, ring.reshape(-1, 2)])
    ours = guard._visible(sc, obs, views, pts)
    assert np.array_equal(ours, guard._visible_np(sc, obs, views, pts))
    assert ours.any() and (not ours.all() or not sc.obstacles)
    value = rng.uniform(0.0, 1.0, (len(pts), 6))
    for reach in (0.0, 0.4, 2.0):
        got = guard._reach_max(views, pts, value, reach)
        assert np.array_equal(got, guard._reach_max_np(views, pts, value, reach))


@pytest.mark.parametrize('index', range(len(SCENARIOS) + 1))
def test_escape_distances_match(kern, index):
    sc = _scenarios()[index]
    rng = np.random.default_rng(10 + index)
    vp = np.concatenate([_points(sc, rng, 60, 0.0), _vertex_points(sc, rng, 5)])
    tp = np.concatenate([_points(sc, rng, 150, 0.0), _vertex_points(sc, rng, 10)])
    g0, g1 = escape.occlusion_gaps(sc, vp, None), escape.occlusion_gaps(sc, vp, kern)
    assert np.array_equal(g0.valid, g1.valid)
    for f in ('u', 'length', 'delta'):
        assert np.allclose(getattr(g0, f), getattr(g1, f), rtol=1e-12, atol=1e-12), f
    e0 = escape.escape_distances(sc, vp, tp, kernels=None)
    e1 = escape.escape_distances(sc, vp, tp, kernels=kern)
    assert np.array_equal(e0.visible, e1.visible)
    assert e0.visible.any() and (not e0.visible.all() or not sc.obstacles)
    for f in ('gap_m', 'gap_lever', 'outer_m', 'inner_m'):
        a, b = getattr(e0, f), getattr(e1, f)
        assert np.array_equal(np.isfinite(a), np.isfinite(b)), f
        assert np.allclose(a, b, rtol=1e-12, atol=1e-12, equal_nan=True), f


@pytest.mark.parametrize('name', ['max_escape_time', 'escape_lookahead', 'max_probability',
                                  'chase', 'reach_guard'])
def test_decisions_equal_with_numpy_and_numba(kern, name, monkeypatch):
    sc = load_scenario(resolve_scenario('default'))
    rng = np.random.default_rng(3)
    cases = []
    while len(cases) < 25:
        o, t = _points(sc, rng, 2, -0.5)
        if geo.segments_free(sc, sc.observer.radius, np.array([o, t]), np.array([o, t])).all():
            cases.append((ObserverState(tuple(o), 0.3), TargetBelief(
                tuple(t), tuple(rng.normal(0, 0.3, 2)), visible=bool(rng.uniform() < 0.8))))

    def run():
        strategy = make_strategy(name, sc)
        return [strategy.decide(o, b, 0.5 * i) for i, (o, b) in enumerate(cases)]
    with_numba = run()
    monkeypatch.setattr(geo, '_KERNELS', None)
    monkeypatch.setattr(geo, '_DEFERRED', True)
    assert geo.kernels() is None
    with_numpy = run()
    for a, b in zip(with_numba, with_numpy):
        assert a.goal == pytest.approx(b.goal, abs=1e-12)
        assert a.score == pytest.approx(b.score, rel=1e-9, abs=1e-12)


def _fresh_process(code: str) -> list[str]:
    """Run ``code`` in a fresh interpreter (numba allowed); return its stdout lines."""
    env = {k: v for k, v in os.environ.items() if k != geo.NO_NUMBA_ENV}
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         timeout=120, cwd=str(REPO), env=env)
    assert out.returncode == 0, out.stderr
    return out.stdout.split('\n')


def test_deferred_planner_imports_neither_numba_nor_scipy_before_the_first_decision():
    """A fresh process: defer, build max_escape_time, decide; numba comes in the background."""
    code = '\n'.join([
        'import sys',
        'from tracker_planner.resources import resolve_scenario',
        'from tracker_planner.scenario import load_scenario',
        'from tracker_planner.strategies import geometry, make_strategy, ObserverState, '
        'TargetBelief',
        'geometry.defer_kernels()',
        "sc = load_scenario(resolve_scenario('default'))",
        "s = make_strategy('max_escape_time', sc)",
        'd = s.decide(ObserverState(sc.observer.start), TargetBelief(sc.target.start), 0.0)',
        "print('numba' in sys.modules, 'scipy.sparse' in sys.modules, geometry.kernels())",
        'geometry.load_kernels_in_background().join()',
        "print(geometry.kernels() is not None, 'scipy.sparse.csgraph' in sys.modules)",
    ])
    assert _fresh_process(code)[:2] == ['False False None', 'True True']


def test_deferred_reach_guard_decides_without_scipy_then_loads_it():
    """reach_guard's geodesic field: pure-Python Dijkstra until scipy loads in the background."""
    code = '\n'.join([
        'import sys',
        'from tracker_planner.resources import resolve_scenario',
        'from tracker_planner.scenario import load_scenario',
        'from tracker_planner.strategies import geodesic, geometry, make_strategy, '
        'ObserverState, TargetBelief',
        'geometry.defer_kernels()',
        'geodesic.defer_scipy()',
        "sc = load_scenario(resolve_scenario('default'))",
        "s = make_strategy('reach_guard', sc)",
        'obs, tgt = ObserverState(sc.observer.start), TargetBelief(sc.target.start)',
        'a = s.decide(obs, tgt, 0.0)',
        "print('numba' in sys.modules, 'scipy' in sys.modules)",
        'geometry.load_kernels_in_background().join()',
        'geodesic.clear_field_caches()',
        's.reset()',
        'b = s.decide(obs, tgt, 0.0)',
        'print(geodesic.load_scipy_done(), a.goal == b.goal, a.score == b.score)',
    ])
    assert _fresh_process(code)[:2] == ['False False', 'True True True']


@pytest.mark.parametrize('limit_m', [1.0, 3.0, math.inf])
def test_python_dijkstra_matches_scipy_bit_for_bit(limit_m):
    """The stand-in Dijkstra gives scipy's distances exactly, limit included."""
    from tracker_planner.resources import resolve_scenario
    from tracker_planner.scenario import load_scenario
    from tracker_planner.strategies import geodesic
    sc = load_scenario(resolve_scenario('default'))
    gg = geodesic.GeodesicGrid(sc.workspace, sc.observer.radius, 0.15)
    csgraph = geodesic.load_scipy()
    rng = np.random.default_rng(3)
    for node in rng.choice(gg._free_idx, 8):
        ours = geodesic.dijkstra_py(gg._indptr.tolist(), gg._indices.tolist(),
                                    gg._weights.tolist(), int(node), limit_m)
        ref = csgraph.dijkstra(gg.graph, directed=True, indices=int(node), limit=limit_m)
        assert np.isfinite(ours).sum() > 1
        assert np.array_equal(ours, ref)
