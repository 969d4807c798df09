"""Landmark EKF on synthetic frames and odometry with known ground truth."""

import math

import numpy as np
from perception_fixtures import default_room, frame
import pytest
from tracker_planner.perception import localizer as loc
from tracker_planner.perception.detection import detect, Detection
from tracker_planner.pose import Pose2D


def _belief(x, y, yaw, sigma_xy=0.3, sigma_yaw=0.1):
    return loc.PoseBelief(0.0, (x, y, yaw),
                          tuple(map(tuple, np.diag([sigma_xy ** 2, sigma_xy ** 2,
                                                    sigma_yaw ** 2]))))


def _make(initial):
    _, lm, radii, _ = default_room()
    return loc.LandmarkLocalizer(lm, radii, initial)


def test_compose_relative_inverse_roundtrip():
    a, b = np.array([1.0, 2.0, 0.7]), np.array([-0.5, 0.3, 2.9])
    assert loc.compose(a, loc.relative(a, b)) == pytest.approx(b)
    assert loc.compose(a, loc.inverse(a)) == pytest.approx(np.zeros(3), abs=1e-12)


def test_static_robot_converges_from_a_wrong_guess():
    truth = (6.0, 4.6, 0.4)
    est = _make(_belief(6.25, 4.4, 0.48))
    est.on_odometry(0.0, Pose2D(0.0, 0.0, 0.0))
    for k in range(5):
        image, ranges = frame(truth, seed=k)
        est.on_detections(0.0, detect(image, ranges))
    m = est.belief.mean
    assert math.hypot(m[0] - truth[0], m[1] - truth[1]) < 0.02
    assert abs(m[2] - truth[2]) < 0.005
    assert np.trace(est.belief.cov_array()[:2, :2]) < 1e-3


def _drive(est, n_steps, blind_steps=(), odom_bias=0.04, seed=0):
    """Drive a circle; odometry over-reads distance by odom_bias; return errors."""
    rng = np.random.default_rng(seed)
    truth = np.array([6.0, 4.6, 0.0])
    odom = np.zeros(3)
    errs, traces = [], []
    dt, v, w = 0.1, 0.5, 0.35
    est.on_odometry(0.0, Pose2D(*odom))
    for k in range(1, n_steps + 1):
        step = np.array([v * dt, 0.0, w * dt])
        truth = loc.compose(truth, step)
        noisy = step * np.array([1 + odom_bias, 1, 1.03]) + rng.normal(0, [0.002, 0, 0.002])
        odom = loc.compose(odom, noisy)
        est.on_odometry(k * dt, Pose2D(*odom))
        if k not in blind_steps:
            image, ranges = frame(tuple(truth), seed=seed * 1000 + k)
            est.on_detections(k * dt, detect(image, ranges))
        m = est.belief.mean
        errs.append(math.hypot(m[0] - truth[0], m[1] - truth[1]))
        traces.append(np.trace(est.belief.cov_array()[:2, :2]))
    return np.array(errs), np.array(traces)


def test_tracks_a_circle_despite_biased_odometry():
    est = _make(_belief(6.0, 4.6, 0.0, 0.05, 0.02))
    errs, _ = _drive(est, 60)
    assert float(np.sqrt(np.mean(errs ** 2))) < 0.05


def test_blind_stretch_grows_covariance_then_snaps_back():
    est = _make(_belief(6.0, 4.6, 0.0, 0.05, 0.02))
    blind = set(range(10, 40))
    errs, traces = _drive(est, 55, blind_steps=blind)
    assert np.all(np.diff(traces[10:39]) > 0)       # only grows while blind
    assert traces[38] > 5 * traces[8]
    assert errs[38] > errs[8]
    assert traces[-1] < 0.3 * traces[38]             # snaps back
    assert errs[-1] < 0.05


def test_gate_rejects_a_wrong_bearing():
    est = _make(_belief(6.0, 4.6, 0.4, 0.02, 0.01))
    est.on_odometry(0.0, Pose2D(0.0, 0.0, 0.0))
    image, ranges = frame((6.0, 4.6, 0.4))
    good = [d for d in detect(image, ranges) if d.label >= 0]
    bad = Detection(good[0].label, good[0].bearing_rad + 0.5, 0.05, math.inf, 0, 3)
    report = est.on_detections(0.0, [bad])
    assert (report.used, report.rejected) == (0, 1)
    report = est.on_detections(0.0, good)
    assert report.used == len(good) and report.rejected == 0


def test_delayed_image_uses_the_odometry_since():
    # The robot turned 0.5 rad after the image: the update must not drag the yaw back.
    truth_then = (6.0, 4.6, 0.0)
    est = _make(_belief(6.0, 4.6, 0.0, 0.02, 0.01))
    est.on_odometry(0.0, Pose2D(0.0, 0.0, 0.0))
    est.on_odometry(0.2, Pose2D(0.0, 0.0, 0.5))
    image, ranges = frame(truth_then, seed=2)
    est.on_detections(0.0, detect(image, ranges))
    assert est.belief.mean[2] == pytest.approx(0.5, abs=0.01)


def test_extrapolation_moves_and_inflates():
    est = _make(_belief(1.0, 1.0, 0.0, 0.01, 0.01))
    b = est.extrapolated(0.4, 0.5, 0.0)
    assert b.mean[0] == pytest.approx(1.2)
    late = est.extrapolated(5.0, 0.5, 0.0)           # odometry stopped: motion capped
    assert late.mean[0] == pytest.approx(1.25)
    assert np.trace(late.cov_array()) > np.trace(b.cov_array())
    assert np.trace(b.cov_array()) > np.trace(est.belief.cov_array())


def test_recovers_from_an_unseen_push():
    # The robot is shoved 0.2 m sideways and the odometry does not see it (a collision).
    est = _make(_belief(6.0, 4.6, 0.4, 0.01, 0.003))
    est.on_odometry(0.0, Pose2D(0.0, 0.0, 0.0))
    truth = (6.0, 4.8, 0.4)
    for k in range(8):
        image, ranges = frame(truth, seed=k)
        est.on_detections(0.0, detect(image, ranges))
    m = est.belief.mean
    assert est.recoveries >= 1
    assert math.hypot(m[0] - truth[0], m[1] - truth[1]) < 0.02


def test_odometry_jump_is_a_reset_not_a_motion():
    est = _make(_belief(1.0, 1.0, 0.0, 0.01, 0.01))
    assert est.on_odometry(0.0, Pose2D(0.0, 0.0, 0.0))
    assert not est.on_odometry(0.1, Pose2D(5e4, 0.0, 0.0))
    assert est.belief.mean == pytest.approx((1.0, 1.0, 0.0))
    assert est.on_odometry(0.2, Pose2D(5e4 + 0.1, 0.0, 0.0))
    assert est.belief.mean[0] == pytest.approx(1.1)
    assert not est.on_odometry(0.15, Pose2D(0.0, 0.0, 0.0))     # backwards in time


def test_measurement_jacobian_matches_central_differences():
    from tracker_planner.perception.localizer import _measure, _measure_jacobian, compose
    rng = np.random.default_rng(0)
    for _ in range(300):
        m = rng.uniform([-5, -5, -3], [5, 5, 3])
        back = rng.uniform([-0.3, -0.3, -0.5], [0.3, 0.3, 0.5])
        lm = rng.uniform(-6, 6, 2)
        for with_range in (True, False):
            z, jac = _measure_jacobian(m, back, lm, with_range)
            assert z == pytest.approx(_measure(compose(m, back), lm, with_range), abs=1e-12)
            for k in range(3):
                e = np.zeros(3)
                e[k] = 1e-6
                diff = _measure(compose(m + e, back), lm, with_range) - \
                    _measure(compose(m - e, back), lm, with_range)
                diff[0] = (diff[0] + np.pi) % (2 * np.pi) - np.pi
                assert jac[:, k] == pytest.approx(diff / 2e-6, abs=1e-6)
