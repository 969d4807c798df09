"""Sec. 4.2 machinery: the disk integration error bound and the Cartesian target model."""

import itertools
import math

import numpy as np
import pytest
from shapely.geometry import Point
from tracker_planner import geometry
from tracker_planner.scenario import scenario_from_dict
from tracker_planner.strategies.helpers.cartesian_model import (CartesianModel, gaussian_moments,
                                                                lattice_distribution,
                                                                predict_points)
from tracker_planner.strategies.max_probability import (disk_quadrature, integration_error_bound,
                                                        visible_probability)

OBSTACLES = [[(3.0, 3.0), (5.0, 3.0), (5.0, 4.5), (3.0, 4.5)],
             [(6.0, 5.5), (7.0, 5.0), (7.5, 6.5), (6.2, 7.0)]]


def _scenario():
    return scenario_from_dict({
        'name': 'p', 'workspace': [10.0, 10.0],
        'obstacles': [[list(p) for p in o] for o in OBSTACLES],
        'observer': {'start': [1.0, 1.0], 'max_speed': 1.0},
        'target': {'start': [9.0, 9.0], 'radius': 0.0, 'max_speed': 1.0,
                   'motion': {'type': 'random'}}})


def test_quadrature_weights_sum_to_the_disk_area():
    for r, n in ((0.5, 3), (1.3, 6), (2.0, 10)):
        off, w = disk_quadrature(r, n)
        assert w.sum() == pytest.approx(math.pi * r * r, rel=2e-5)
        assert np.all(np.hypot(*off.T) <= r + r / n)


def _pieces(geom):
    if geom.is_empty:
        return 0.0, 0
    parts = getattr(geom, 'geoms', [geom])
    return geom.length, len(parts)


@pytest.mark.parametrize('seed', range(6))
def test_probability_error_within_the_stated_bound(seed):
    sc = _scenario()
    rng = np.random.default_rng(seed)
    free = geometry.grown_obstacles(sc, 0.0)
    while True:
        c = rng.uniform(2.0, 8.0, 2)
        q = rng.uniform(0.5, 9.5, 2)
        if not free.contains(Point(c)) and not free.contains(Point(q)):
            break
    r = rng.uniform(0.8, 1.8)
    n = int(rng.integers(4, 12))
    off, w = disk_quadrature(r, n)
    p_hat = visible_probability(sc, q[None], c + off, w)[0]
    disk = Point(c).buffer(r, quad_segs=256)
    f_set = disk.difference(free)
    s_set = f_set.intersection(geometry.visibility_polygon(sc, tuple(q)))
    p_true = s_set.area / f_set.area
    rim = disk.exterior.buffer(1e-7)
    h = r / n
    err_s = integration_error_bound(h, *_pieces(s_set.boundary.difference(rim)))
    err_f = integration_error_bound(h, *_pieces(f_set.boundary.difference(rim)))
    bound = (err_s + err_f) / max(w.sum() - err_f, 1e-12)
    assert abs(p_hat - p_true) <= bound + 1e-9
    # and the bound is not vacuous at fine resolution
    off2, w2 = disk_quadrature(r, 40)
    assert abs(visible_probability(sc, q[None], c + off2, w2)[0] - p_true) < 0.05


def test_lattice_matches_brute_force_enumeration():
    m = CartesianModel(tau_s=0.2, a_unit_mps2=0.5, levels=(-1, 0, 2), probs=(0.2, 0.5, 0.3))
    n = 4
    vals, probs = lattice_distribution(m, n)
    brute = {}
    for seq in itertools.product(range(3), repeat=n):
        a = np.array([m.levels[k] for k in seq]) * m.a_unit_mps2
        x, v = 0.0, 0.0
        for ai in a:
            x += v * m.tau_s + 0.5 * ai * m.tau_s ** 2
            v += ai * m.tau_s
        key = round(x, 12)
        brute[key] = brute.get(key, 0.0) + float(np.prod([m.probs[k] for k in seq]))
    assert len(vals) == len(brute) < 3 ** n
    for x, p in zip(vals, probs):
        assert brute[round(float(x), 12)] == pytest.approx(p)


@pytest.mark.parametrize('n', [1, 3, 8, 30])
def test_gaussian_moments_equal_the_exact_lattice_moments(n):
    m = CartesianModel(tau_s=0.1, a_unit_mps2=1.0, levels=(-1, 0, 2), probs=(0.3, 0.4, 0.3))
    vals, probs = lattice_distribution(m, n)
    g = gaussian_moments(m, n)
    mean = float(vals @ probs)
    assert mean == pytest.approx(g['mean'])
    assert float((vals - mean) ** 2 @ probs) == pytest.approx(g['var'])


def test_paper_sv_sa_moments_against_monte_carlo():
    m = CartesianModel(tau_s=0.1, a_unit_mps2=1.0, levels=(-1, 0, 2), probs=(0.3, 0.4, 0.3))
    n, trials = 40, 40000
    rng = np.random.default_rng(0)
    a = rng.choice(np.array(m.levels, float), size=(trials, n), p=m.probs) * m.a_unit_mps2
    i = np.arange(1, n + 1)
    sv = m.tau_s ** 2 * (a * (n - i)).sum(axis=1)
    sa = 0.5 * m.tau_s ** 2 * a.sum(axis=1)
    g = gaussian_moments(m, n)
    for x, mean, var in ((sv, g['mean_Sv'], g['var_Sv']), (sa, g['mean_Sa'], g['var_Sa']),
                         (sv + sa, g['mean'], g['var'])):
        se = math.sqrt(var / trials)
        assert abs(x.mean() - mean) < 4 * se
        assert x.var() == pytest.approx(var, rel=0.05)


def test_gaussian_approximates_the_lattice_for_large_n():
    m = CartesianModel(tau_s=0.05, a_unit_mps2=1.0)
    n = 32
    vals, probs = lattice_distribution(m, n)
    g = gaussian_moments(m, n)
    from scipy.stats import norm
    ks = np.max(np.abs(np.cumsum(probs) - norm.cdf(vals, g['mean'], math.sqrt(g['var']))))
    assert ks < 0.03
    off, p = predict_points(m, n, (1.0, 0.0), exact_max_n=10)
    assert p.sum() == pytest.approx(1.0)
    assert off[:, 0] @ p == pytest.approx(n * m.tau_s * 1.0 + g['mean'], abs=1e-6)
