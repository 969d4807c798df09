"""
Every compiled kernel against its twin, from one table: the same answers, bit for bit.

A restarting node decides with the twins until the kernels have loaded in the
background, and ``TRACKER_PLANNER_NO_NUMBA`` keeps the twins for good, so the
two paths must agree exactly.  Each row of ``CASES`` runs one operation with a
given implementation (``numpy``, ``numba`` or ``c``) on the shipped scenarios,
an empty room and a lattice scene, on random inputs and on degenerate ones
(vertices, edge points, points a hair off an edge).  The numba rows need numba
(they fail without it unless ``TRACKER_PLANNER_NO_NUMBA`` is set); the C rows
need the C kernel wherever a compiler and the Python headers exist (see
``conftest.require_c_kernel``), and are skipped only where they do not.
"""

from conftest import degenerate_segments, require_c_kernel, scenarios
import numpy as np
import pytest
from tracker_planner import geometry as geo
from tracker_planner.geometry import kernels, predicates, raycast
from tracker_planner.geometry.raster import winding_numbers

from tracker_planner.offline import kernel as dp_kernel
from tracker_planner.strategies import max_escape_time as escape

SCENES = scenarios()


def _points(sc, rng, n, margin=0.5):
    w, h = sc.workspace.width, sc.workspace.height
    return rng.uniform([-margin, -margin], [w + margin, h + margin], (n, 2))


def _vertex_points(sc, rng, n):
    """Points on and next to obstacle vertices and edges (the degenerate cases)."""
    obs = geo.obstacles(sc)
    if not len(obs.vert):
        return _points(sc, rng, n)
    i = rng.integers(0, len(obs.a), n)
    t = rng.choice([0.0, 0.5, 1.0, rng.uniform()], n)[:, None]
    on = obs.a[i] + t * (obs.b[i] - obs.a[i])
    jitter = rng.choice([0.0, 1e-10, 1e-3], n)[:, None] * rng.normal(size=(n, 2))
    return on + jitter


def _pairs(sc, rng, n=1500):
    a = np.concatenate([_points(sc, rng, n), _vertex_points(sc, rng, n // 3)])
    b = np.concatenate([_points(sc, rng, n), _vertex_points(sc, rng, n // 3)])
    if sc.obstacles and sc.name == 'lattice':
        da, db = degenerate_segments(sc.workspace, rng, 400)
        a, b = np.concatenate([a, da]), np.concatenate([b, db])
    return a, b


def _module(impl):
    """Return the kernel module for an implementation, or None for the numpy twin."""
    if impl == 'numpy':
        return None
    if impl == 'numba':
        k = kernels.require('geometry')
        if k is None:
            if kernels.numba_disabled():
                pytest.skip(f'{kernels.NO_NUMBA_ENV} is set')
            pytest.fail(f'numba kernels missing: {kernels.missing_reason("geometry")}')
        return k
    raise AssertionError(impl)


# ------------------------------------------------------------------ geometry rows
# Each takes (kernel module or None, scenario, rng) and returns a tuple of arrays.

def _visible(k, sc, rng):
    a, b = _pairs(sc, rng)
    return (predicates._segments_visible(k, sc, a, b),
            predicates._segments_visible(k, sc, a, b, 0.5, 4.0))


def _free(k, sc, rng):
    a = np.concatenate([_points(sc, rng, 1500), _vertex_points(sc, rng, 500)])
    b = a + rng.normal(0.0, 0.6, a.shape)
    return tuple(predicates._segments_free(k, sc, r, a, b) for r in (0.0, 0.25))


def _points_free(k, sc, rng):
    p = np.concatenate([_points(sc, rng, 1500), _vertex_points(sc, rng, 500)])
    return (predicates._segments_free(k, sc, 0.3, p, p),)


def _inside(k, sc, rng):
    p = np.concatenate([_points(sc, rng, 2000), _vertex_points(sc, rng, 500)])
    return (predicates._inside_obstacle(k, sc, p),)


def _visible_from(k, sc, rng):
    views = np.concatenate([_points(sc, rng, 70), _vertex_points(sc, rng, 10)])
    pts = np.concatenate([_points(sc, rng, 90), _vertex_points(sc, rng, 10)])
    if np.isfinite(sc.sensor.max_range):      # points exactly at the range limit
        ring = views[:5, None, :] + sc.sensor.max_range * geo.unit(np.arange(4.0))[None]
        pts = np.concatenate([pts, ring.reshape(-1, 2)])
    return (predicates._visible_from(k, sc, views, pts),)


def _reach_max(k, sc, rng):
    ends, grid = _points(sc, rng, 80), _points(sc, rng, 100)
    value = rng.uniform(0.0, 1.0, (100, 6))
    return tuple(predicates._reach_max(k, ends, grid, value, r) for r in (0.0, 0.4, 2.0))


def _cast(k, sc, rng):
    obs = geo.obstacles(sc)
    o = np.concatenate([_points(sc, rng, 1500, 0.0), _vertex_points(sc, rng, 500)])
    u = geo.unit(rng.uniform(0.0, 2 * np.pi, len(o)))
    cap = np.where(rng.uniform(size=len(o)) < 0.5, np.inf, rng.uniform(0.0, 8.0, len(o)))
    centres, radii = o[:7] + 0.3, np.full(7, 0.2)
    return (raycast._cast(k, o, u, cap, obs.seg_a, obs.seg_b, centres, radii)
            + raycast._cast(k, o[0], u, 5.0, obs.seg_a, obs.seg_b))


def _gaps(k, sc, rng):
    vp = np.concatenate([_points(sc, rng, 60, 0.0), _vertex_points(sc, rng, 5)])
    g = escape.occlusion_gaps(sc, vp, k)
    return g.valid, g.u, g.length, g.delta


def _escape(k, sc, rng):
    vp = np.concatenate([_points(sc, rng, 60, 0.0), _vertex_points(sc, rng, 5)])
    tp = np.concatenate([_points(sc, rng, 150, 0.0), _vertex_points(sc, rng, 10)])
    e = escape.escape_distances(sc, vp, tp, kernels=k)
    return e.visible, e.gap_m, e.gap_lever, e.outer_m, e.inner_m


GEOMETRY = {
    'segments_visible': _visible, 'segments_free': _free, 'points_free': _points_free,
    'inside_obstacle': _inside, 'visible_from': _visible_from, 'reach_max': _reach_max,
    'cast': _cast, 'occlusion_gaps': _gaps, 'escape_distances': _escape,
}


@pytest.mark.parametrize('scene', range(len(SCENES)), ids=[s.name for s in SCENES])
@pytest.mark.parametrize('op', sorted(GEOMETRY))
def test_geometry_kernels_equal_their_numpy_twins(op, scene):
    sc = SCENES[scene]
    k = _module('numba')
    got = GEOMETRY[op](k, sc, np.random.default_rng(scene))
    want = GEOMETRY[op](None, sc, np.random.default_rng(scene))
    for i, (g, w) in enumerate(zip(got, want)):
        assert g.dtype == w.dtype and g.shape == w.shape, (op, i)
        assert np.array_equal(g, w, equal_nan=True), (op, i, np.count_nonzero(g != w))
    flags = [g for g in got if g.dtype == bool]
    if flags and sc.obstacles:                  # the comparison is not vacuous
        assert any(f.any() and not f.all() for f in flags), op


# ------------------------------------------------------------------ DP and raster rows

def _require_c():
    return require_c_kernel()


def _dp_problem(dtype, rng):
    ny, nx = 31, 43           # not a whole number of vector chunks, an odd row count
    values = rng.uniform(0, 50, size=(ny, nx))
    values[rng.random(values.shape) < 0.1] = np.inf
    disp = np.array([[0, 0], [1, 0], [0.7, 0.7], [-2.3, 1.1], [0, -3], [1.5, -0.25],
                     [0.25, 0], [0, 0.75]])
    st = dp_kernel.make_stencil(disp, 0.5)
    cost = np.array([0, 1, 1, 2.5, 1, 0.3, 0.2, 0.5])
    allowed = (rng.random((len(disp), ny, nx)) < 0.8).astype(np.uint8)
    stage = np.where(rng.random((ny, nx)) < 0.5, 0.0, 7.0)
    stage[3, :] = np.inf
    stage[7, 10:30] = np.inf
    return values.astype(dtype), st, cost, allowed, stage.astype(dtype)


def _dp_backup(impl, dtype):
    values, st, cost, allowed, stage = _dp_problem(dtype, np.random.default_rng(4))
    pol = np.zeros(values.shape, np.uint8)
    if impl == 'c':
        _require_c()
        ck = dp_kernel.CompiledKernel(st, cost, values.shape, dtype,
                                      dp_kernel.blocked_lists(allowed, st))
        out = ck.backup(values, stage, pol)
        return out, ck.evaluate(values, pol, stage)
    _module('numba')
    out = dp_kernel.backup_numba(values, st, cost, allowed, stage, pol)
    return out, dp_kernel.evaluate_policy(values, st, cost, pol, stage)


def _winding(impl):
    rng = np.random.default_rng(11)
    grid = geo.Grid(10.0, 8.0, 0.25)
    # random rings, some far beyond the grid, some through node centres exactly
    rings = [rng.uniform(-3, 13, size=(rng.integers(3, 9), 2)) for _ in range(20)]
    rings.append(np.array([[0.125, 0.125], [5.125, 0.125], [5.125, 4.125]]))
    rings.append(np.array([[-100.0, -50.0], [200.0, 3.0], [4.0, 300.0]]))
    if impl == 'c':
        _require_c()
        return (winding_numbers(rings, grid),)
    with kernels.twins_only('c'):
        return (winding_numbers(rings, grid),)


def _stage_cost(impl):
    rng = np.random.default_rng(12)
    unseen = rng.uniform(0.0, 9.0, (21, 37))
    bits = np.packbits(rng.random((21, 37)) < 0.4, axis=1)
    count = np.zeros((21, 37), np.int32)
    if impl == 'c':
        _require_c()
        return dp_kernel.stage_cost_packed(bits, 37, unseen, count), count
    with kernels.twins_only('c'):
        return dp_kernel.stage_cost_packed(bits, 37, unseen, count), count


# (name, implementation, reference implementation, run(impl))
TWINS = [
    ('dp backup float32', 'c', 'numba', lambda impl: _dp_backup(impl, np.float32)),
    ('dp backup float64', 'c', 'numba', lambda impl: _dp_backup(impl, np.float64)),
    ('winding numbers', 'c', 'numpy', _winding),
    ('stage cost', 'c', 'numpy', _stage_cost),
]


@pytest.mark.parametrize('name, impl, ref, run', TWINS, ids=[t[0] for t in TWINS])
def test_compiled_dp_and_raster_kernels_equal_their_twins(name, impl, ref, run):
    got, want = run(impl), run(ref)
    for g, w in zip(got, want):
        assert g.dtype == w.dtype and np.array_equal(g, w), name


# ------------------------------------------------------------------ whole decisions

@pytest.mark.parametrize('name', ['max_escape_time', 'escape_lookahead', 'max_probability',
                                  'chase', 'reach_guard', 'visibility_chase'])
def test_decisions_equal_with_the_kernels_and_with_the_twins(name):
    """A restarting planner decides with the twins: the same goals and scores."""
    from tracker_planner.strategies import make_strategy, ObserverState, TargetBelief
    _module('numba')
    sc = SCENES[0]
    rng = np.random.default_rng(3)
    cases = []
    while len(cases) < 25:
        o, t = _points(sc, rng, 2, -0.5)
        if geo.points_free(sc, sc.observer.radius, np.array([o, t])).all():
            cases.append((ObserverState(tuple(o), 0.3), TargetBelief(
                tuple(t), tuple(rng.normal(0, 0.3, 2)), visible=bool(rng.uniform() < 0.8))))

    def run():
        strategy = make_strategy(name, sc)
        return [strategy.decide(o, b, 0.5 * i) for i, (o, b) in enumerate(cases)]
    with_numba = run()
    with kernels.twins_only('geometry'):
        with_numpy = run()
    for a, b in zip(with_numba, with_numpy):
        assert a.goal == b.goal and a.score == b.score


@pytest.mark.parametrize('limit_m', [1.0, 3.0, np.inf])
def test_python_dijkstra_matches_scipy_bit_for_bit(limit_m):
    """The geodesic fields' stand-in Dijkstra gives scipy's distances exactly, limit included."""
    from tracker_planner.strategies import geodesic
    sc = SCENES[0]
    gg = geodesic.GeodesicGrid(sc.workspace, sc.observer.radius, 0.15)
    csgraph = kernels.require('csgraph')
    assert csgraph is not None, kernels.missing_reason('csgraph')
    rng = np.random.default_rng(3)
    for node in rng.choice(gg._free_idx, 8):
        ours = geodesic.dijkstra_py(gg._indptr.tolist(), gg._indices.tolist(),
                                    gg._weights.tolist(), int(node), limit_m)
        ref = csgraph.dijkstra(gg.graph, directed=True, indices=int(node), limit=limit_m)
        assert np.isfinite(ours).sum() > 1
        assert np.array_equal(ours, ref)
