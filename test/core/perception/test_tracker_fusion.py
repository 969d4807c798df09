"""One tracker fusing several cameras: each view with its own pose and covariance."""

import math

import numpy as np
import pytest
from tracker_planner.perception.detection import Detection, TARGET
from tracker_planner.perception.target_tracker import TargetTracker, TrackerConfig

CONFIG = TrackerConfig(bearing_sigma_rad=0.03, range_sigma_m=0.04, range_sigma_frac=0.0,
                       target_radius_m=0.25)
#: Two observers looking at the target's path from orthogonal directions; the second
#: one's pose is less certain (and its pose mean is drawn with that uncertainty).
OBSERVERS = [((-5.0, 0.0, 0.0), 0.0004), ((0.0, -5.0, math.pi / 2), 0.0025)]


def _detection(rng, truth, pose, pose_sigma2):
    x, y, yaw = pose
    dx, dy = truth[0] - x, truth[1] - y
    bearing = math.atan2(dy, dx) - yaw + rng.normal(0, CONFIG.bearing_sigma_rad)
    rng_m = math.hypot(dx, dy) - CONFIG.target_radius_m + rng.normal(0, CONFIG.range_sigma_m)
    mean = np.array([x, y, yaw]) + rng.normal(0, math.sqrt(pose_sigma2), 3) * [1, 1, 0.1]
    cov = np.diag([pose_sigma2, pose_sigma2, 0.01 * pose_sigma2])
    return [Detection(TARGET, bearing, 0.1, rng_m, 0, 5)], mean, cov


def _rmse(views_used, seed):
    rng = np.random.default_rng(seed)
    tracker = TargetTracker(CONFIG)
    errors = []
    for k in range(200):
        t = 0.1 * k
        truth = (0.4 * math.cos(0.3 * t), 0.4 * math.sin(0.3 * t))
        views = [_detection(rng, truth, *OBSERVERS[i]) for i in range(2)]
        state = tracker.fuse(t, [views[i] for i in views_used])
        assert state is not None and state.detected
        if k >= 20:
            errors.append(np.hypot(*(state.mean_array()[:2] - truth)))
    return float(np.sqrt(np.mean(np.square(errors))))


@pytest.mark.parametrize('seed', [1, 2, 3])
def test_fusing_two_views_beats_either_alone(seed):
    a, b, both = _rmse([0], seed), _rmse([1], seed), _rmse([0, 1], seed)
    assert both < 0.85 * min(a, b), (a, b, both)


def test_one_view_is_step():
    rng = np.random.default_rng(0)
    one, fused = TargetTracker(CONFIG), TargetTracker(CONFIG)
    for k in range(30):
        view = _detection(rng, (0.1 * k, 0.0), *OBSERVERS[0])
        if k % 7 == 3:
            view = ([], view[1], view[2])
        assert one.step(0.1 * k, *view) == fused.fuse(0.1 * k, [view])


def test_detected_when_any_view_sees_it():
    rng = np.random.default_rng(0)
    tracker = TargetTracker(CONFIG)
    seen = _detection(rng, (0.0, 0.0), *OBSERVERS[0])
    blind = ([], *_detection(rng, (0.0, 0.0), *OBSERVERS[1])[1:])
    assert tracker.fuse(0.0, [blind]) is None
    assert tracker.fuse(0.1, [blind, seen]).detected
    state = tracker.fuse(0.2, [blind, blind])
    assert not state.detected and state.misses == 1
