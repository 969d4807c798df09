"""Shared synthetic data for the perception tests (the default scenario's room)."""

import functools
import math

import numpy as np
from tracker_planner.perception.pipeline import map_segments
from tracker_planner.perception.synthetic import render, SyntheticCamera
from tracker_planner.resources import resolve_scenario
from tracker_planner.scenario import load_scenario


@functools.lru_cache(maxsize=1)
def default_room():
    """Return (scenario, landmark xy, radii, map segments) of the default scenario."""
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
    _, lm, radii, segs = default_room()
    cam = SyntheticCamera(camera_yaw_offset_rad=offset_rad, range_scale=scale,
                          pixel_noise_sigma=noise)
    return render(cam, pose, lm, radii, target, 0.25, segs, np.random.default_rng(seed))
