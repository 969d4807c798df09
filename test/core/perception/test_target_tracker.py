"""Constant-velocity target tracker with gating and occlusions."""

import math

from conftest import frame
import numpy as np
import pytest
from tracker_planner.perception import target_tracker as tt
from tracker_planner.perception.detection import detect, Detection, TARGET

OBS_COV = np.diag([1e-4, 1e-4, 1e-5])


def _det_of(observer, target, sigma_b=0.0, sigma_r=0.0, rng=None):
    rng = rng or np.random.default_rng(0)
    dx, dy = target[0] - observer[0], target[1] - observer[1]
    b = math.atan2(dy, dx) - observer[2] + rng.normal(0, sigma_b) if sigma_b else \
        math.atan2(dy, dx) - observer[2]
    r = math.hypot(dx, dy) - 0.25 + (rng.normal(0, sigma_r) if sigma_r else 0.0)
    return Detection(TARGET, b, 0.2, r, 0, 10)


def test_measurement_from_synthetic_image():
    observer, target = (6.0, 4.5, 0.7), (8.0, 6.5)
    image, ranges = frame(observer, target=target, seed=4)
    (d,) = [d for d in detect(image, ranges) if d.label == TARGET]
    z, cov = tt.target_measurement(d, np.array(observer), OBS_COV, tt.TrackerConfig())
    assert z == pytest.approx(np.array(target), abs=0.03)
    assert np.all(np.linalg.eigvalsh(cov) > 0)


def test_width_range_when_the_scan_is_empty():
    d = Detection(TARGET, 0.0, 2 * math.asin(0.25 / 2.0), math.inf, 0, 10)
    z, _ = tt.target_measurement(d, np.zeros(3), OBS_COV, tt.TrackerConfig())
    assert z == pytest.approx([2.0, 0.0])


def test_constant_velocity_is_recovered():
    rng = np.random.default_rng(1)
    trk = tt.TargetTracker(tt.TrackerConfig(accel_sigma_mps2=0.1))
    observer = np.array([0.0, 0.0, 0.0])
    for k in range(100):
        t = 0.1 * k
        target = (2.0 + 0.3 * t, 1.0 - 0.2 * t)
        state = trk.step(t, [_det_of(observer, target, 0.005, 0.03, rng)], observer, OBS_COV)
    m = state.mean_array()
    assert m[:2] == pytest.approx(target, abs=0.05)
    assert m[2:] == pytest.approx([0.3, -0.2], abs=0.05)
    assert state.detected


def test_gate_rejects_outlier_then_reinitialises():
    trk = tt.TargetTracker(tt.TrackerConfig(reinit_after_rejects=3))  # no occlusion here
    observer = np.zeros(3)
    for k in range(20):
        trk.step(0.1 * k, [_det_of(observer, (2.0, 1.0))], observer, OBS_COV)
    before = trk.state.mean_array()[:2]
    trk.step(2.0, [_det_of(observer, (4.0, -2.0))], observer, OBS_COV)
    assert trk.state.mean_array()[:2] == pytest.approx(before, abs=0.01)
    assert not trk.state.detected
    trk.step(2.1, [_det_of(observer, (4.0, -2.0))], observer, OBS_COV)
    trk.step(2.2, [_det_of(observer, (4.0, -2.0))], observer, OBS_COV)
    assert trk.state.mean_array()[:2] == pytest.approx([4.0, -2.0], abs=0.05)


def test_occlusion_predicts_only_and_covariance_grows():
    trk = tt.TargetTracker()
    observer = np.zeros(3)
    for k in range(50):
        t = 0.1 * k
        trk.step(t, [_det_of(observer, (1.0 + 0.4 * t, 2.0))], observer, OBS_COV)
    traces = []
    for k in range(50, 70):
        state = trk.step(0.1 * k, [], observer, OBS_COV)
        traces.append(np.trace(state.cov_array()[:2, :2]))
        assert not state.detected
    assert np.all(np.diff(traces) > 0)
    assert state.mean_array()[0] == pytest.approx(1.0 + 0.4 * 6.9, abs=0.05)


def test_nothing_before_first_sighting():
    trk = tt.TargetTracker()
    assert trk.step(0.0, [], np.zeros(3), OBS_COV) is None
    assert trk.predict_to(1.0) is None


def test_reacquires_at_once_after_an_occlusion():
    trk = tt.TargetTracker()
    observer = np.zeros(3)
    for k in range(20):
        trk.step(0.1 * k, [_det_of(observer, (2.0 + 0.3 * 0.1 * k, 1.0))], observer, OBS_COV)
    for k in range(20, 30):                       # hidden; it really turned back
        trk.step(0.1 * k, [], observer, OBS_COV)
    assert trk.state.misses == 10
    trk.step(3.0, [_det_of(observer, (1.5, 0.2))], observer, OBS_COV)
    assert trk.state.mean_array()[:2] == pytest.approx([1.5, 0.2], abs=0.05)
    assert trk.state.detected and trk.state.misses == 0
