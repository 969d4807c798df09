"""
Shared test setup and helpers.

Isolation: a random ROS_DOMAIN_ID per test process, discovery on localhost only,
a private rclpy context per test (``ros_context``). Helpers every layer uses,
imported as ``from conftest import ...``: ``REPO``, ``spin_until`` / ``spin_for``
(bounded executor loops), the perception tests' synthetic room (``default_room``,
``frame``, ``true_bearing``), the geometry tests' lattice scenes and brute force
(``random_scene``, ``brute_visible``, ``degenerate_segments``, ``scenarios``, ...), the
strategy plugin packages of test/fixtures pip-installed for the session
(``strategy_plugins``) and the compiled-kernel rule (``require_c_kernel``: where a C
compiler and the Python headers exist, a missing C kernel fails instead of skipping).
"""

import functools
import importlib
import math
import os
from pathlib import Path
import random
import shutil
import subprocess
import sys
import sysconfig
import time
from typing import Callable

import numpy as np
import pytest
import shapely
from shapely.geometry import box, LineString, Point, Polygon
from tracker_planner.resources import resolve_scenario
from tracker_planner.scenario import load_scenario, scenario_from_dict, Workspace
from tracker_planner.trial.wiring import dds_env

# Set before anything creates an rclpy context, so every test process of this run
# talks only to itself (and to the child processes it starts, which inherit it).
if 'TRACKER_PLANNER_TEST_DOMAIN' not in os.environ:
    os.environ['TRACKER_PLANNER_TEST_DOMAIN'] = str(random.SystemRandom().randint(1, 101))
os.environ['ROS_DOMAIN_ID'] = os.environ['TRACKER_PLANNER_TEST_DOMAIN']
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('MPLBACKEND', 'Agg')
# The trials' Fast DDS profile (config/fastdds.xml) in the test processes too (Fast DDS reads
# it once, at a process's first participant): a test watching a trial then discovers a
# restarted node as soon as the trial's own nodes do, and misses none of its first messages.
os.environ.update(dds_env(os.environ))

#: The source tree (a Path; os.path functions take it too).
REPO = Path(__file__).resolve().parent.parent


@pytest.fixture
def ros_context():
    """A private, initialised rclpy context, shut down after the test."""
    import rclpy
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        yield ctx
    finally:
        rclpy.try_shutdown(context=ctx)


#: Strategy plugin packages in test/fixtures (folder -> distribution name).
PLUGIN_PACKAGES = {'example_strategy_plugin': 'example-strategy-plugin',
                   'broken_strategy_plugins': 'broken-strategy-plugins'}


def _pip(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, '-m', 'pip', *args], capture_output=True, text=True,
                          timeout=300)


@pytest.fixture(scope='session')
def strategy_plugins(tmp_path_factory):
    """
    Install test/fixtures' plugin packages into this venv for the session; uninstall after.

    Offline (no index, no build isolation: the venv's setuptools builds them), from a
    copy (a build writes next to its sources). Installing over an earlier install is
    fine, so a session that died before uninstalling leaves nothing to clean by hand.
    """
    build = tmp_path_factory.mktemp('plugins')
    for folder in PLUGIN_PACKAGES:
        shutil.copytree(REPO / 'test' / 'fixtures' / folder, build / folder)
    done = _pip('install', '--quiet', '--no-deps', '--no-build-isolation', '--no-index',
                *(str(build / folder) for folder in PLUGIN_PACKAGES))
    assert done.returncode == 0, done.stderr[-3000:]
    importlib.invalidate_caches()  # this process sees the new modules and entry points
    try:
        yield PLUGIN_PACKAGES
    finally:
        _pip('uninstall', '--yes', '--quiet', *PLUGIN_PACKAGES.values())
        importlib.invalidate_caches()


@pytest.fixture
def repo_root():
    """Absolute path of the source tree."""
    return str(REPO)


def spin_until(executor, condition: Callable[[], bool], timeout_s: float = 10.0,
               period_s: float = 0.02) -> bool:
    """
    Spin ``executor`` until ``condition()`` holds or ``timeout_s`` of wall time passes.

    Returns the condition's last value: True as soon as it holds, so a test asserts
    on the result and never sleeps a fixed time.
    """
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if condition():
            return True
        executor.spin_once(timeout_sec=period_s)
    return bool(condition())


def spin_for(executor, duration_s: float, period_s: float = 0.01) -> None:
    """Keep ``executor`` spinning for ``duration_s`` wall seconds (feeding, draining)."""
    end = time.monotonic() + duration_s
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=min(period_s, max(end - time.monotonic(), 0.0)))


@functools.lru_cache(maxsize=1)
def default_room():
    """Return (scenario, landmark xy, radii, map segments) of the default scenario."""
    import numpy as np
    from tracker_planner.perception.pipeline import map_segments
    from tracker_planner.resources import resolve_scenario
    from tracker_planner.scenario import load_scenario
    sc = load_scenario(resolve_scenario('default'))
    lm = np.array([lk.position for lk in sc.landmarks])
    radii = np.array([lk.radius for lk in sc.landmarks])
    segs = map_segments(sc)
    return sc, lm, radii, segs


def true_bearing(pose, point):
    """Bearing of a point from a pose, wrapped to [-pi, pi)."""
    b = math.atan2(point[1] - pose[1], point[0] - pose[0]) - pose[2]
    return (b + math.pi) % (2 * math.pi) - math.pi


def frame(pose, target=None, offset_rad=0.0, scale=1.0, seed=0, noise=4.0):
    """Render one synthetic frame of the default room."""
    import numpy as np
    from tracker_planner.perception.synthetic import render, SyntheticCamera
    _, lm, radii, segs = default_room()
    cam = SyntheticCamera(camera_yaw_offset_rad=offset_rad, range_scale=scale,
                          pixel_noise_sigma=noise)
    return render(cam, pose, lm, radii, target, 0.25, segs, np.random.default_rng(seed))


# ------------------------------------------------------------------ geometry test scenes
# Lattice scenes and brute-force checks for the geometry tests.  The brute force uses
# shapely's DE-9IM ``relate`` (does the segment meet the interior of the obstacle
# union?) and exact point-distance tests, never the geometry package's own code paths.
# Scenes live on a lattice (integer vertices, query points at multiples of 1/2) so that
# collinear vertices, points on edges, vertices on rays and touching obstacles happen
# often and are decided exactly.

W, H = 20, 16


def _valid(poly, room):
    shape = Polygon(poly)
    return shape.is_valid and shape.area > 0 and room.covers(shape)


def random_scene(rng: np.random.Generator) -> Workspace:
    """Lattice obstacles: rectangles, touching pairs, collinear vertices, stars."""
    room = box(0, 0, W, H)
    obstacles = []
    for _ in range(rng.integers(2, 5)):              # plain and overlapping rectangles
        x0, y0 = rng.integers(0, W - 2), rng.integers(0, H - 2)
        x1 = min(W, x0 + rng.integers(1, 6))
        y1 = min(H, y0 + rng.integers(1, 6))
        obstacles.append([(x0, y0), (x1, y0), (x1, y1), (x0, y1)])
    # a pair sharing an edge, a pair sharing only a corner
    x0, y0 = rng.integers(1, W - 6), rng.integers(1, H - 6)
    obstacles.append([(x0, y0), (x0 + 2, y0), (x0 + 2, y0 + 2), (x0, y0 + 2)])
    obstacles.append([(x0 + 2, y0), (x0 + 4, y0), (x0 + 4, y0 + 3), (x0 + 2, y0 + 3)])
    obstacles.append([(x0 + 4, y0 + 3), (x0 + 5, y0 + 3), (x0 + 5, y0 + 5), (x0 + 4, y0 + 5)])
    # collinear vertices: a rectangle with midpoints on its edges, a wall-touching one
    x0, y0 = rng.integers(0, W - 4), rng.integers(0, H - 4)
    obstacles.append([(x0, y0), (x0 + 2, y0), (x0 + 4, y0), (x0 + 4, y0 + 2), (x0 + 4, y0 + 4),
                      (x0 + 2, y0 + 4), (x0, y0 + 4), (x0, y0 + 2)])
    y0 = rng.integers(0, H - 3)
    obstacles.append([(0, y0), (1, y0), (1, y0 + 1), (1, y0 + 2), (0, y0 + 2)])
    for _ in range(2):                               # star-shaped lattice polygons
        c = rng.integers(3, [W - 3, H - 3])
        k = rng.integers(3, 8)
        ang = np.sort(rng.uniform(0, 2 * np.pi, k))
        rad = rng.uniform(1, 3, k)
        pts = np.round(c + np.stack([rad * np.cos(ang), rad * np.sin(ang)], 1)).astype(int)
        obstacles.append([tuple(p) for p in pts])
    keep, union = [], Polygon()
    for poly in obstacles:
        poly = [(float(x), float(y)) for x, y in poly]
        if not _valid(poly, room):
            continue
        # keep the union's vertices on the lattice too (partial overlaps of slanted
        # edges would add rounded intersection points, and brute force and module
        # would then judge slightly different unions)
        merged = union.union(Polygon(poly))
        coords = shapely.get_coordinates(merged)
        if np.array_equal(coords, np.round(coords)):
            keep.append(tuple(poly))
            union = merged
    return Workspace(float(W), float(H), tuple(keep))


def brute_visible(ws: Workspace, union, p, q) -> bool:
    """Visible iff both ends in the rectangle and pq meets no interior of the union."""
    room = box(0, 0, ws.width, ws.height)
    if not (room.covers(Point(p)) and room.covers(Point(q))):
        return False
    seg = Point(p) if tuple(p) == tuple(q) else LineString([p, q])
    return not shapely.relate_pattern(seg, union, 'T********')


def observer_points(ws: Workspace, rng: np.random.Generator) -> list:
    """Observer positions: vertices, edge midpoints, lattice and generic points."""
    verts = np.array([v for poly in ws.obstacles for v in poly])
    mids = np.array([0.5 * (np.add(poly[i], poly[i - 1]))
                     for poly in ws.obstacles for i in range(len(poly))])
    pts = [verts[rng.integers(len(verts))] for _ in range(2)]
    pts += [mids[rng.integers(len(mids))] for _ in range(2)]
    pts += [rng.integers(0, [2 * W + 1, 2 * H + 1], 2) * 0.5 for _ in range(2)]
    pts += [rng.uniform(0, [W, H]) for _ in range(2)]
    pts.append(np.array([0.0, rng.integers(0, 2 * H + 1) * 0.5]))   # on the wall
    return [np.asarray(p, dtype=float) for p in pts]


def lattice_queries(rng, n):
    return rng.integers(0, [2 * W + 1, 2 * H + 1], (n, 2)) * 0.5


def degenerate_segments(ws: Workspace, rng: np.random.Generator, n: int):
    """
    Return (a, b) (n, 2): segments grazing a vertex, collinear with an edge, ending on an edge.

    Built from the obstacles' own vertices and edges, on the lattice or at exact
    edge fractions, so the decisions are exact.
    """
    polys = [np.asarray(p, dtype=float) for p in ws.obstacles]
    ea = np.concatenate(polys)
    eb = np.concatenate([np.roll(p, -1, axis=0) for p in polys])
    a, b = [], []
    for k in range(n):
        j = rng.integers(len(ea))
        u, v = ea[j], eb[j]
        kind = k % 4
        if kind == 0:                  # through a vertex: from a lattice point, past u
            p = rng.integers(0, [2 * W + 1, 2 * H + 1]) * 0.5
            a.append(p)
            b.append(u + (u - p) * rng.choice([0.5, 1.0, 2.0]))
        elif kind == 1:                # collinear with an edge: along its line, beyond it
            d = v - u
            a.append(u - d * rng.choice([0.0, 0.5, 1.0]))
            b.append(v + d * rng.choice([0.0, 0.5, 1.0]))
        elif kind == 2:                # ending on an edge (at an exact fraction of it)
            a.append(rng.integers(0, [2 * W + 1, 2 * H + 1]) * 0.5)
            b.append(u + (v - u) * rng.choice([0.25, 0.5, 0.75]))
        else:                          # both ends on edges (possibly the same one)
            j2 = rng.integers(len(ea))
            a.append(u + (v - u) * rng.choice([0.0, 0.5, 1.0]))
            b.append(ea[j2] + (eb[j2] - ea[j2]) * rng.choice([0.0, 0.5, 1.0]))
    return np.array(a, dtype=float), np.array(b, dtype=float)


def empty_room():
    """Return a scenario without obstacles."""
    return scenario_from_dict({
        'name': 'empty', 'workspace': [6.0, 4.0], 'obstacles': [],
        'observer': {'start': [1.0, 1.0], 'radius': 0.2, 'max_speed': 1.0},
        'target': {'start': [3.0, 1.0], 'max_speed': 0.5, 'motion': {'type': 'random'}},
        'sensor': {'min_range': 0.0, 'max_range': float('inf')}, 'stage_period': 0.5})


SCENARIOS = ('default', 'fig2', 'fig3a', 'fig3b')


def scenarios():
    """Return the shipped scenarios, the empty room and a lattice scene (as a scenario)."""
    out = [load_scenario(resolve_scenario(n)) for n in SCENARIOS] + [empty_room()]
    ws = random_scene(np.random.default_rng(77))
    out.append(scenario_from_dict({
        'name': 'lattice', 'workspace': [ws.width, ws.height],
        'obstacles': [[list(v) for v in p] for p in ws.obstacles],
        'observer': {'start': [0.5, 0.5], 'radius': 0.25, 'max_speed': 1.0},
        'target': {'start': [1.0, 0.5], 'max_speed': 0.5, 'motion': {'type': 'random'}},
        'sensor': {'min_range': 0.5, 'max_range': 6.0}, 'stage_period': 0.5}))
    return out


# ------------------------------------------------------------------ the compiled kernel

def compiled_kernel_expected() -> tuple[bool, str]:
    """
    Return (expected, why): True when a C compiler and the Python headers are present.

    setup.py builds ``tracker_planner.offline._ckernel`` as an optional extension,
    so an install on such a machine must have it; a test that finds it missing
    there fails instead of skipping.
    """
    cc = (sysconfig.get_config_var('CC') or 'cc').split()[0]
    compiler = shutil.which(cc) or shutil.which('gcc') or shutil.which('cc')
    header = os.path.join(sysconfig.get_paths()['include'], 'Python.h')
    if not compiler:
        return False, f'no C compiler ({cc}) on PATH'
    if not os.path.exists(header):
        return False, f'no Python headers ({header})'
    return True, f'a C compiler ({compiler}) and the Python headers ({header}) exist'


def require_c_kernel():
    """
    Return the C kernel module; fail where it should be built, skip only where it cannot be.

    This is how CI turns a skipped compiled-kernel test into a failure wherever a
    compiler is present.
    """
    import pytest
    from tracker_planner.geometry import kernels
    ck = kernels.require('c')
    if ck is None:
        expected, why = compiled_kernel_expected()
        if expected:
            pytest.fail(f'the C kernel is not built although {why} '
                        f'({kernels.missing_reason("c")}; pip install -e . builds it)')
        pytest.skip(f'no C kernel can be built here: {why}')
    return ck
