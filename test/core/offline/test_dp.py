"""Offline DP planner: raster, kernels, exhaustive-search equality, path checks, CLI."""

import itertools
import json
import math

from conftest import require_c_kernel
import numpy as np
import pytest
import shapely
from shapely.geometry import LineString, Point, Polygon
from tracker_planner.commands import plan_offline as cli
from tracker_planner.geometry import free_mask, Grid, kernels, segments_free, visible_mask
from tracker_planner.geometry.raster import oriented_rings, swept_mask, winding_numbers
from tracker_planner.offline import kernel, OfflineConfig, plan_offline, trajectory_loss
from tracker_planner.offline.dp import build_actions, stage_visibility
from tracker_planner.scenario import scenario_from_dict
import yaml


def _random_scene(rng, width=6.0, height=5.0, n_obs=2, stages=4, speed=1.3, penalty=10.0,
                  motion='binary', start=None, band=None, max_speed=1.5, r_max=1.2):
    obstacles = []
    while len(obstacles) < n_obs:
        c = rng.uniform([0.8, 0.8], [width - 0.8, height - 0.8])
        r = rng.uniform(0.4, r_max, size=3)
        ang = np.sort(rng.uniform(0, 2 * np.pi, size=3))
        pts = c + np.stack([r * np.cos(ang), r * np.sin(ang)], axis=1)
        poly = Polygon(pts)
        inside = shapely.box(0.05, 0.05, width - 0.05, height - 0.05).contains(poly)
        if poly.area > 0.2 and inside and all(not poly.intersects(Polygon(o))
                                              for o in obstacles):
            obstacles.append(pts.round(4).tolist())
    union = shapely.union_all([Polygon(o) for o in obstacles])
    points = []
    while len(points) < 3:
        p = rng.uniform([0.2, 0.2], [width - 0.2, height - 0.2]).round(4)
        if not union.buffer(0.05).contains(Point(p)):
            points.append(p.tolist())
    data = {
        'name': 'random', 'workspace': [width, height], 'obstacles': obstacles,
        'observer': {'start': start, 'radius': 0.0, 'max_speed': max_speed},
        'target': {'radius': 0.0, 'max_speed': speed,
                   'motion': {'type': 'waypoints', 'speed': speed, 'points': points}},
        'stage_period': 1.0, 'stages': stages,
        'loss': {'visibility_penalty': penalty, 'motion': motion, 'distance_band': band},
    }
    return scenario_from_dict(data)


def _exhaustive(scenario, h, start_node=None):
    """Return (min loss, lost count) over all grid8 action sequences (independent search)."""
    grid = Grid.for_scene(scenario, h)
    xy = grid.node_xy().reshape(-1, 2)
    free = ~shapely.contains_xy(shapely.union_all([Polygon(o) for o in scenario.obstacles]),
                                xy[:, 0], xy[:, 1])
    targets = scenario.target_stage_positions()
    vis = np.array([visible_mask(scenario, t, xy) for t in targets])   # (K+1, N)
    moves = [(0, 0)] + [(dx, dy) for dy in (-1, 0, 1) for dx in (-1, 0, 1) if dx or dy]
    n = len(xy)
    succ = np.full((len(moves), n), -1)
    cost = np.zeros(len(moves))
    for a, (dx, dy) in enumerate(moves):
        dest = xy + np.array([dx, dy]) * h
        ok = free & segments_free(scenario, 0.0, xy, dest)
        ix = np.round(dest[:, 0] / h - 0.5).astype(int)
        iy = np.round(dest[:, 1] / h - 0.5).astype(int)
        inside = (ix >= 0) & (ix < grid.nx) & (iy >= 0) & (iy < grid.ny)
        idx = np.where(inside, iy * grid.nx + ix, 0)
        ok &= inside & free[idx]
        succ[a] = np.where(ok, idx, -1)
        if dx or dy:
            cost[a] = math.hypot(dx, dy) * h if scenario.loss.motion == 'proportional' else 1
    starts = np.flatnonzero(free) if start_node is None else np.array([start_node])
    pen = scenario.loss.visibility_penalty
    best = (math.inf, None)
    for seq in itertools.product(range(len(moves)), repeat=scenario.stages):
        state = starts.copy()
        total = np.where(vis[0, state], 0.0, pen)
        lost = (~vis[0, state]).astype(int)
        valid = np.ones(len(state), dtype=bool)
        for k, a in enumerate(seq, start=1):
            nxt = succ[a, state]
            valid &= nxt >= 0
            state = np.where(nxt >= 0, nxt, state)
            seen = vis[k, state]
            total = total + cost[a] + np.where(seen, 0.0, pen)
            lost = lost + (~seen)
        total = np.where(valid, total, math.inf)
        i = int(np.argmin(total))
        if total[i] < best[0] - 1e-9:
            best = (float(total[i]), int(lost[i]))
    return best


def _independent_loss(scenario, path):
    """Loss recomputed with shapely only (no tracker_planner geometry)."""
    union = shapely.union_all([Polygon(o) for o in scenario.obstacles])
    targets = scenario.target_stage_positions()
    band = scenario.loss.distance_band
    lost = 0
    for p, t in zip(path, targets):
        d = math.dist(p, t)
        blocked = union.relate_pattern(LineString([p, t]), 'T********') if d > 0 else False
        in_band = band is None or band[0] <= d <= band[1]
        if blocked or not in_band or not (scenario.sensor.min_range <= d
                                          <= scenario.sensor.max_range):
            lost += 1
    steps = np.hypot(*np.diff(path, axis=0).T)
    motion = steps.sum() if scenario.loss.motion == 'proportional' else np.sum(steps > 1e-12)
    return float(motion + lost * scenario.loss.visibility_penalty), lost


# --------------------------------------------------------------------------- geometry


@pytest.mark.parametrize('seed', range(4))
def test_winding_fill_matches_shapely(seed):
    rng = np.random.default_rng(seed)
    grid = Grid(10.0, 8.0, 0.25)
    ang = np.sort(rng.uniform(0, 2 * np.pi, 12))
    rad = rng.uniform(1.0, 3.5, 12)
    poly = Polygon(np.stack([5 + rad * np.cos(ang), 4 + rad * np.sin(ang)], axis=1))
    xy = grid.node_xy()
    expect = shapely.contains_xy(poly, xy[..., 0], xy[..., 1])
    got = winding_numbers(oriented_rings(poly), grid) > 0
    assert np.array_equal(got, expect)


@pytest.mark.parametrize('seed', range(3))
def test_swept_masks_equal_exact_segment_checks(seed):
    rng = np.random.default_rng(10 + seed)
    sc = _random_scene(rng, n_obs=3)
    grid = Grid.for_scene(sc, 0.5)
    rings = oriented_rings(shapely.union_all([Polygon(o) for o in sc.obstacles]))
    xy = grid.node_xy().reshape(-1, 2)
    for d in rng.uniform(-1.5, 1.5, size=(6, 2)):
        blocked = swept_mask(rings, d, grid).reshape(-1)
        exact = ~segments_free(sc, 0.0, xy, xy + d)
        inside = ((xy + d >= 0) & (xy + d <= [sc.workspace.width, sc.workspace.height])).all(1)
        assert np.array_equal(blocked[inside], exact[inside])


@pytest.mark.parametrize('seed', range(3))
def test_stage_visibility_equals_exact_visibility(seed):
    rng = np.random.default_rng(20 + seed)
    sc = _random_scene(rng, n_obs=3, band=[0.5, 3.0] if seed == 2 else None)
    grid = Grid.for_scene(sc, 0.25)
    free = free_mask(sc, 0.0, grid)
    targets = sc.target_stage_positions()
    packed = stage_visibility(sc, grid, free, targets)
    xy = grid.node_xy()
    band = sc.loss.distance_band
    for k, t in enumerate(targets):
        got = np.unpackbits(packed[k], axis=1, count=grid.nx).astype(bool)
        exact = visible_mask(sc, t, xy, distance_band=band) & free
        assert np.array_equal(got, exact)


@pytest.mark.parametrize('dtype', [np.float64, np.float32])
def test_numba_kernel_equals_numpy_baseline(dtype):
    rng = np.random.default_rng(3)
    values = rng.uniform(0, 50, size=(30, 40))
    values[rng.random(values.shape) < 0.1] = np.inf
    values = values.astype(dtype)
    disp = np.array([[0, 0], [1, 0], [0.7, 0.7], [-2.3, 1.1], [0, -3], [1.5, -0.25]])
    st = kernel.make_stencil(disp, 0.5)
    cost = np.array([0, 1, 1, 2.5, 1, 0.3])
    allowed = (rng.random((len(disp), 30, 40)) < 0.8).astype(np.uint8)
    stage = np.where(rng.random((30, 40)) < 0.5, 0.0, 7.0).astype(dtype)
    pol_a = np.zeros((30, 40), np.uint8)
    pol_b = np.zeros((30, 40), np.uint8)
    a = kernel.backup_numba(values, st, cost, allowed, stage, pol_a)
    b = kernel.backup_numpy(values, st, cost, allowed, stage, pol_b)
    assert np.array_equal(np.isinf(a), np.isinf(b))
    assert np.allclose(a[np.isfinite(a)], b[np.isfinite(b)])
    finite = np.isfinite(a)
    assert np.array_equal(pol_a[finite], pol_b[finite])
    # replaying the stored policy reproduces L*_k bit for bit
    assert np.array_equal(kernel.evaluate_policy(values, st, cost, pol_a, stage), a)
    # interpolation at the same successors agrees with the kernel's stencils
    xy = (np.argwhere(np.ones((30, 40)))[:, ::-1] + 0.5) * 0.5
    q = np.full(len(xy), np.inf)
    for i, d in enumerate(disp):
        v = cost[i] + kernel.interpolate(values, xy + d, 0.5)
        v[allowed[i].reshape(-1) == 0] = np.inf
        q = np.minimum(q, v)
    q = q.reshape(30, 40) + stage
    assert np.array_equal(np.isinf(q), np.isinf(a))
    assert np.allclose(q[np.isfinite(q)], a[np.isfinite(a)], rtol=1e-5)


@pytest.mark.parametrize('dtype,vector_bytes,policy_type', [
    (np.float32, 64, np.uint8), (np.float32, 32, np.uint16), (np.float32, 16, np.uint8),
    (np.float64, 64, np.uint8), (np.float64, 32, np.uint8), (np.float64, 16, np.uint16)])
def test_compiled_kernel_equals_numba_and_numpy(dtype, vector_bytes, policy_type):
    _ckernel = require_c_kernel()
    rng = np.random.default_rng(4)
    ny, nx = 31, 43           # not a whole number of vector chunks, an odd row count
    values = rng.uniform(0, 50, size=(ny, nx))
    values[rng.random(values.shape) < 0.1] = np.inf
    values = values.astype(dtype)
    disp = np.array([[0, 0], [1, 0], [0.7, 0.7], [-2.3, 1.1], [0, -3], [1.5, -0.25],
                     [0.25, 0], [0, 0.75]])
    st = kernel.make_stencil(disp, 0.5)
    cost = np.array([0, 1, 1, 2.5, 1, 0.3, 0.2, 0.5])
    allowed = (rng.random((len(disp), ny, nx)) < 0.8).astype(np.uint8)
    stage = np.where(rng.random((ny, nx)) < 0.5, 0.0, 7.0)
    stage[3, :] = np.inf                        # an all-infinite row
    stage[5, :20] = np.inf                      # a row whose finite span starts late
    stage[7, 10:30] = np.inf                    # infinite chunks inside the span
    stage = stage.astype(dtype)
    ck = kernel.CompiledKernel(st, cost, (ny, nx), dtype, kernel.blocked_lists(allowed, st))
    try:
        assert _ckernel.vector_bytes(vector_bytes) <= vector_bytes
        pol_c = np.zeros((ny, nx), policy_type)
        got = ck.backup(values, stage, pol_c)
    finally:
        _ckernel.vector_bytes(64)
    pol_n = np.zeros((ny, nx), policy_type)
    want = kernel.backup_numba(values, st, cost, allowed, stage, pol_n)
    assert np.array_equal(got, want)            # the same arithmetic, bit for bit
    # the policy may differ only where L*_k is +inf (skipped chunks store "none")
    assert np.all(np.isinf(got[pol_c != pol_n]))
    assert np.all(pol_c[pol_c != pol_n] == np.iinfo(policy_type).max)
    pol_b = np.zeros((ny, nx), policy_type)
    base = kernel.backup_numpy(values, st, cost, allowed, stage, pol_b)
    finite = np.isfinite(base)
    assert np.array_equal(np.isfinite(got), finite)
    assert np.allclose(got[finite], base[finite])
    assert np.array_equal(pol_c[finite], pol_b[finite])
    assert np.array_equal(ck.evaluate(values, pol_c, stage), got)


def test_missing_compiled_kernel_falls_back_with_one_notice(monkeypatch):
    rng = np.random.default_rng(7)
    sc = _random_scene(rng, stages=5)
    cfg = OfflineConfig(resolution=0.5)
    ref = plan_offline(sc, cfg)
    assert ref.kernel_used == ('c' if kernel.have_compiled() else 'numba')
    notes = []
    with kernels.twins_only('c'):
        got = plan_offline(sc, cfg, progress=notes.append)
        with pytest.raises(RuntimeError):
            kernel.CompiledKernel(kernel.make_stencil(np.zeros((1, 2)), 1.0), np.zeros(1),
                                  (2, 2), np.float32)
    assert got.kernel_used == 'numba'
    assert [n for n in notes if 'compiled DP kernel not built' in n] == [
        'compiled DP kernel not built (hidden (twins_only)); using numba']
    assert got.loss == ref.loss and got.lost_stages == ref.lost_stages
    assert np.allclose(got.observer_path, ref.observer_path)


def test_interpolation_touching_inf_is_inf():
    values = np.array([[0.0, 1.0], [2.0, np.inf]])
    got = kernel.interpolate(values, np.array([[0.5, 0.5], [1.0, 0.5], [1.0, 1.0],
                                               [0.75, 0.5]]), 1.0)
    assert got[0] == 0.0 and got[1] == pytest.approx(0.5)
    assert math.isinf(got[2])          # a positive weight on the +inf node
    assert got[3] == pytest.approx(0.25)


# --------------------------------------------------------------------------- the DP


# seeds whose optimum needs motion (and some lose the target), found by a scan
@pytest.mark.parametrize('seed,motion,fixed', [(3, 'binary', False), (8, 'binary', True),
                                               (19, 'proportional', False),
                                               (30, 'proportional', True),
                                               (32, 'binary', False)])
def test_grid8_equals_exhaustive_search(seed, motion, fixed):
    rng = np.random.default_rng(100 + seed)
    h = 1.0
    start = None
    probe = _random_scene(rng, n_obs=3, speed=2.0, motion=motion, r_max=2.0)
    grid = Grid.for_scene(probe, h)
    node = None
    if fixed:
        free = free_mask(probe, 0.0, grid).reshape(-1)
        node = int(rng.choice(np.flatnonzero(free)))
        start = grid.node_xy().reshape(-1, 2)[node].tolist()
        probe = scenario_from_dict(_scene_dict(probe, start=start))
    result = plan_offline(probe, OfflineConfig(resolution=h, actions='grid8'))
    loss, lost = _exhaustive(probe, h, node)
    assert result.loss == pytest.approx(loss)
    assert len(result.lost_stages) == lost
    assert result.loss_grid == pytest.approx(loss, rel=1e-5, abs=1e-4)   # float32 arrays
    if fixed:
        assert np.allclose(result.observer_path[0], start)
    else:
        assert result.motion_loss > 0     # the scene is not solved by standing still


def _scene_dict(sc, start):
    return {
        'name': sc.name, 'workspace': [sc.workspace.width, sc.workspace.height],
        'obstacles': [list(map(list, o)) for o in sc.obstacles],
        'observer': {'start': start, 'radius': sc.observer.radius,
                     'max_speed': sc.observer.max_speed},
        'target': {'radius': 0.0, 'max_speed': sc.target.max_speed,
                   'motion': {'type': 'waypoints', 'speed': sc.target.motion.speed,
                              'points': [list(p) for p in sc.target.motion.points]}},
        'stage_period': sc.stage_period, 'stages': sc.stages,
        'loss': {'visibility_penalty': sc.loss.visibility_penalty, 'motion': sc.loss.motion,
                 'distance_band': sc.loss.distance_band},
    }


@pytest.mark.parametrize('actions,seed,radius', [('headings', 0, 0.0), ('speeds', 1, 0.0),
                                                 ('headings', 2, 0.3), ('grid8', 3, 0.2)])
def test_extracted_path_is_free_and_within_speed(actions, seed, radius):
    rng = np.random.default_rng(200 + seed)
    sc = _random_scene(rng, width=12.0, height=10.0, n_obs=5, stages=25, speed=1.0,
                       penalty=50.0, motion='proportional' if actions == 'speeds' else 'binary')
    d = _scene_dict(sc, None)
    d['observer']['radius'] = radius
    sc = scenario_from_dict(d)
    res = plan_offline(sc, OfflineConfig(resolution=0.5, actions=actions, headings=12,
                                         speeds=2, store_budget_mb=0.01))
    path = res.observer_path
    assert path.shape == (sc.stages + 1, 2)
    steps = np.hypot(*np.diff(path, axis=0).T)
    assert steps.max() <= sc.observer.max_speed * sc.stage_period + 1e-9
    grown = shapely.union_all([Polygon(o).buffer(radius) for o in sc.obstacles])
    for a, b in zip(path[:-1], path[1:]):
        seg = LineString([a, b]) if np.any(a != b) else Point(a)
        assert not grown.relate_pattern(seg, 'T********')
        assert radius - 1e-9 <= b[0] <= sc.workspace.width - radius + 1e-9
        assert radius - 1e-9 <= b[1] <= sc.workspace.height - radius + 1e-9
    loss, lost = _independent_loss(sc, path)
    assert res.loss == pytest.approx(loss)
    assert len(res.lost_stages) == lost
    # checkpointed extraction gives the same path as keeping every array
    full = plan_offline(sc, OfflineConfig(resolution=0.5, actions=actions, headings=12,
                                          speeds=2))
    assert np.allclose(full.observer_path, path)


def test_optimal_beats_or_equals_staying_and_motion_is_needed():
    rng = np.random.default_rng(7)
    sc = _random_scene(rng, width=12.0, height=10.0, n_obs=5, stages=30, speed=1.0,
                       penalty=50.0)
    res = plan_offline(sc, OfflineConfig(resolution=0.5, headings=8))
    loss, _, _, _ = trajectory_loss(sc, res.observer_path)
    assert res.loss == pytest.approx(loss)
    assert res.loss <= res.stationary_lost * 50.0 + 1e-9


def test_feasibility_mode_keeps_target_in_view_or_says_impossible():
    rng = np.random.default_rng(11)
    sc = _random_scene(rng, width=12.0, height=10.0, n_obs=3, stages=20, speed=0.8,
                       penalty=50.0, max_speed=2.0)
    res = plan_offline(sc, OfflineConfig(resolution=0.5, headings=16, feasibility=True))
    opt = plan_offline(sc, OfflineConfig(resolution=0.5, headings=16))
    assert res.feasible_initial is not None
    if res.feasible:
        assert res.lost_stages == () and res.feasible_initial.any()
    # a closed box around the target's first position: never visible from outside
    d = _scene_dict(sc, None)
    d['obstacles'] = [[[1.0, 1.0], [11.0, 1.0], [11.0, 9.0], [1.0, 9.0]]]
    d['target']['motion']['points'] = [[0.5, 0.5], [11.5, 0.5]]
    d['workspace'] = [12.0, 10.0]
    d['observer']['start'] = [0.5, 9.5]
    blocked = scenario_from_dict(d)
    res2 = plan_offline(blocked, OfflineConfig(resolution=0.5, headings=8, feasibility=True,
                                               actions='grid8'))
    assert res2.feasible is False
    assert opt.loss is not None


def test_grid8_feasibility_matches_exhaustive():
    answers = []
    for seed in (3, 30):
        rng = np.random.default_rng(100 + seed)
        sc = _random_scene(rng, n_obs=3, speed=2.0, penalty=100.0, r_max=2.0)
        res = plan_offline(sc, OfflineConfig(resolution=1.0, actions='grid8', feasibility=True))
        _, lost = _exhaustive(sc, 1.0)
        assert res.feasible == (lost == 0)
        answers.append(res.feasible)
        if res.feasible:
            assert res.lost_stages == ()
    assert answers == [False, True]


def test_headings_actions_respect_speed_and_cost():
    rng = np.random.default_rng(0)
    sc = _random_scene(rng, motion='proportional')
    acts = build_actions(sc, OfflineConfig(actions='speeds', headings=8, speeds=3))
    assert acts.count == 1 + 24
    lengths = np.hypot(*acts.displacements.T)
    assert lengths.max() == pytest.approx(sc.observer.max_speed)
    assert np.allclose(acts.costs, lengths)


# --------------------------------------------------------------------------- command


@pytest.fixture
def small_scenario(tmp_path):
    rng = np.random.default_rng(5)
    sc = _random_scene(rng, width=12.0, height=10.0, n_obs=3, stages=10, speed=1.0)
    path = tmp_path / 'small.yaml'
    path.write_text(yaml.safe_dump(_scene_dict(sc, None)))
    return path


def test_cli_json_keys_and_plot(small_scenario, tmp_path, capsys):
    png = tmp_path / 'out.png'
    assert cli.main([str(small_scenario), '--resolution', '0.5', '--json',
                     '--plot', str(png)]) == 0
    out = json.loads(capsys.readouterr().out)
    for key in ('scenario', 'stages', 'grid', 'resolution', 'actions', 'loss', 'lost_stages',
                'observer_distance', 'initial_position', 'observer_path',
                'seconds_visibility', 'seconds_dp', 'seconds_total', 'peak_memory_mb'):
        assert key in out
    assert out['grid'] == [24, 20] and len(out['observer_path']) == 11
    assert png.stat().st_size > 1000 and png.read_bytes()[:4] == b'\x89PNG'


@pytest.mark.parametrize('args', [
    ['missing.yaml'],
    ['{s}', '--resolution', '-1'],
    ['{s}', '--resolution', 'abc'],
    ['{s}', '--actions', 'teleport'],
    ['{s}', '--headings', '0'],
    ['{s}', '--headings', '100000'],
    ['{s}', '--actions', 'grid8', '--resolution', '5'],
    ['{s}', '--resolution', '0.001'],
    ['default'],
    ['{s}', '--plot', '/proc/nonexistent/x.png'],
])
def test_cli_bad_arguments_exit_2_with_one_line(args, small_scenario, capsys):
    argv = [a.format(s=small_scenario) for a in args]
    try:
        rc = cli.main(argv)
    except SystemExit as exc:       # argparse errors exit from inside parse_args
        rc = exc.code
    assert rc == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len([line for line in err if 'error' in line]) == 1
    assert 'Traceback' not in '\n'.join(err)
