"""The one ray caster: its hit rule by hand, ray_exit, and the camera's use of it."""

import math

import numpy as np
import pytest
from tracker_planner import geometry as geo
from tracker_planner.geometry import kernels
from tracker_planner.scenario import Workspace

SQ = ((4.0, 4.0), (6.0, 4.0), (6.0, 6.0), (4.0, 6.0))


@pytest.fixture(params=['numpy', 'numba'])
def kernel(request):
    """Run a test with the numpy twin or with the compiled kernel."""
    if request.param == 'numba':
        if kernels.require('geometry') is None:
            pytest.skip(f'numba kernels off: {kernels.missing_reason("geometry")}')
        yield request.param
    else:
        with kernels.twins_only('geometry'):
            yield request.param


def test_ray_exit_hits_wall_and_obstacle(kernel):
    ws = Workspace(10.0, 10.0, (SQ,))
    d = geo.ray_exit(ws, np.array([[1.0, 5.0], [1.0, 1.0]]),
                     geo.unit(np.array([0.0, math.pi / 2])), np.inf)
    assert d == pytest.approx([3.0, 9.0])
    assert geo.ray_exit(ws, [1.0, 5.0], [1.0, 0.0], 2.0) == pytest.approx(2.0)   # capped


def test_hit_rule_by_hand(kernel):
    obs = geo.obstacles(Workspace(10.0, 10.0, (SQ,)))
    a, b = obs.seg_a, obs.seg_b
    n_seg = len(a)
    o = np.array([[4.0, 4.0],      # leaving a vertex outward: not its own edges
                  [2.0, 2.0],      # through the vertex (4, 4): hits it
                  [2.0, 4.0],      # along the bottom edge's line: stops at its vertex (4, 4)
                  [5.0, 1.0],      # into a circle ahead
                  [8.0, 8.0]])     # inside a circle: hit at 0
    d = geo.unit(np.array([-3 * math.pi / 4, math.pi / 4, 0.0, math.pi / 2, 0.0]))
    centres, radii = np.array([[5.0, 2.5], [8.0, 8.0]]), np.array([0.5, 0.5])
    s, hit = geo.cast(o, d, np.inf, a, b, centres, radii)
    assert s[0] == pytest.approx(4.0 * math.sqrt(2)) and hit[0] >= 4   # a wall, then (0, 0)
    assert s[1] == pytest.approx(2.0 * math.sqrt(2)) and hit[1] < 4
    assert s[2] == pytest.approx(2.0) and hit[2] < 4
    assert s[3] == pytest.approx(1.0) and hit[3] == n_seg
    assert s[4] == 0.0 and hit[4] == n_seg + 1
    s, hit = geo.cast(o[:1], d[:1], 1.0, a, b)
    assert s[0] == 1.0 and hit[0] == -1                                 # nothing within cap


def test_camera_rays_are_the_ray_caster(kernel):
    from sim_world.camera import Camera, CameraConfig, HIT_OBSTACLE
    from tracker_planner.resources import resolve_scenario
    from tracker_planner.scenario import load_scenario
    sc = load_scenario(resolve_scenario('default'))
    cam = Camera(sc, CameraConfig(pixel_noise_std=0.0))
    x, y = sc.observer.start
    dist, label = cam.cast(x, y, 0.3)
    obs = geo.obstacles(sc)
    s, hit = geo.cast((x, y), geo.unit(0.3 + cam.bearings), np.inf, obs.seg_a, obs.seg_b,
                      cam.centres[:-1], cam.radii[:-1])
    assert np.array_equal(dist, s)
    assert np.array_equal(label == HIT_OBSTACLE, (hit >= 0) & (hit < len(obs.seg_a)))
