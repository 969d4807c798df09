"""
Shared test setup and helpers.

Isolation: a random ROS_DOMAIN_ID per test process, discovery on localhost only,
a private rclpy context per test (``ros_context``). Helpers every layer uses,
imported as ``from conftest import ...``: ``REPO``, ``spin_until`` / ``spin_for``
(bounded executor loops) and the perception tests' synthetic room (``default_room``,
``frame``, ``true_bearing``).
"""

import functools
import math
import os
from pathlib import Path
import random
import time
from typing import Callable

import pytest

# Set before anything creates an rclpy context, so every test process of this run
# talks only to itself (and to the child processes it starts, which inherit it).
if 'TRACKER_PLANNER_TEST_DOMAIN' not in os.environ:
    os.environ['TRACKER_PLANNER_TEST_DOMAIN'] = str(random.SystemRandom().randint(1, 101))
os.environ['ROS_DOMAIN_ID'] = os.environ['TRACKER_PLANNER_TEST_DOMAIN']
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('MPLBACKEND', 'Agg')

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
