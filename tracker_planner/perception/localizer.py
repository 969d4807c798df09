"""
Landmark EKF localizer: wheel odometry as the motion model, colour-coded posts as beacons.

State (x, y, yaw) of ``observer/base_link`` in ``map``.  Prediction composes the
odometry increment (body frame) onto the estimate and adds noise proportional
to the distance and angle travelled.  Each landmark detection gives a bearing
(and, when the scan sees the post, a range) whose prediction is computed at the
image's time stamp from the current estimate and the odometry since then.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, replace
import math
from typing import Optional, Sequence

import numpy as np
from tracker_planner.perception.detection import Detection
from tracker_planner.pose import Pose2D, wrap_angle


@dataclass(frozen=True)
class LocalizerConfig:
    """
    Noise model and gates of the EKF.

    Odometry noise: sigma_xy = ``odom_trans_sigma_per_m`` * distance +
    ``odom_trans_sigma_per_rad`` * |turn|, sigma_yaw = ``odom_rot_sigma_per_rad`` * |turn|
    + ``odom_rot_sigma_per_m`` * distance, plus a small floor per second.

    Divergence recovery: when, in ``recover_after_frames`` images in a row, the gate
    rejects at least as many landmarks as it accepts, the motion was not what the
    odometry said (a push, wheel slip): the covariance is inflated by
    ``recover_sigma_*`` and the image is used again.
    """

    bearing_sigma_rad: float = 0.006
    range_sigma_m: float = 0.05
    range_sigma_frac: float = 0.02
    use_range: bool = True
    odom_trans_sigma_per_m: float = 0.05
    odom_trans_sigma_per_rad: float = 0.01
    odom_rot_sigma_per_rad: float = 0.05
    odom_rot_sigma_per_m: float = 0.03
    floor_sigma_per_s: float = 0.002
    gate_chi2: float = 13.8
    camera_yaw_offset_rad: float = 0.0
    range_scale: float = 1.0
    history_s: float = 1.0
    max_odom_step_m: float = 1.0
    recover_after_frames: int = 3
    recover_sigma_xy_m: float = 0.2
    recover_sigma_yaw_rad: float = 0.05


@dataclass(frozen=True)
class PoseBelief:
    """A Gaussian pose belief at a time: mean (x, y, yaw) and 3x3 covariance."""

    t_s: float
    mean: tuple[float, float, float]
    cov: tuple[tuple[float, ...], ...]

    @property
    def pose(self) -> Pose2D:
        """Return the mean as a Pose2D."""
        return Pose2D(*self.mean)

    def cov_array(self) -> np.ndarray:
        """Return the covariance as a (3, 3) array."""
        return np.asarray(self.cov, dtype=float)


def _belief(t_s: float, mean: np.ndarray, cov: np.ndarray) -> PoseBelief:
    cov = 0.5 * (cov + cov.T)
    m = (float(mean[0]), float(mean[1]), wrap_angle(float(mean[2])))
    return PoseBelief(t_s, m, tuple(tuple(float(v) for v in row) for row in cov))


def compose(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Return a (+) b for planar poses (x, y, yaw)."""
    c, s = math.cos(a[2]), math.sin(a[2])
    return np.array([a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1],
                     wrap_angle(a[2] + b[2])])


def relative(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Return a^-1 (+) b: b expressed in the frame of a."""
    c, s = math.cos(a[2]), math.sin(a[2])
    dx, dy = b[0] - a[0], b[1] - a[1]
    return np.array([c * dx + s * dy, -s * dx + c * dy, wrap_angle(b[2] - a[2])])


def inverse(a: np.ndarray) -> np.ndarray:
    """Return the inverse of a planar pose."""
    return relative(a, np.zeros(3))


def predict(belief: PoseBelief, delta: np.ndarray, t_s: float,
            config: LocalizerConfig) -> PoseBelief:
    """EKF prediction with a body-frame odometry increment delta = (dx, dy, dyaw)."""
    m = np.asarray(belief.mean, dtype=float)
    p = belief.cov_array()
    c, s = math.cos(m[2]), math.sin(m[2])
    jx = np.array([[1.0, 0.0, -s * delta[0] - c * delta[1]],
                   [0.0, 1.0, c * delta[0] - s * delta[1]],
                   [0.0, 0.0, 1.0]])
    ju = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    dist = math.hypot(delta[0], delta[1])
    turn = abs(delta[2])
    dt = max(0.0, t_s - belief.t_s)
    s_xy = config.odom_trans_sigma_per_m * dist + config.odom_trans_sigma_per_rad * turn
    s_yaw = config.odom_rot_sigma_per_rad * turn + config.odom_rot_sigma_per_m * dist
    floor = config.floor_sigma_per_s ** 2 * dt
    q = np.diag([s_xy ** 2 + floor, s_xy ** 2 + floor, s_yaw ** 2 + floor])
    return _belief(t_s, compose(m, delta), jx @ p @ jx.T + ju @ q @ ju.T)


def _measure(pose: np.ndarray, lm_xy: Sequence[float], with_range: bool) -> np.ndarray:
    dx, dy = lm_xy[0] - pose[0], lm_xy[1] - pose[1]
    b = wrap_angle(math.atan2(dy, dx) - pose[2])
    return np.array([b, math.hypot(dx, dy)]) if with_range else np.array([b])


def _measure_jacobian(m: np.ndarray, back: np.ndarray, lm_xy: Sequence[float],
                      with_range: bool) -> tuple[np.ndarray, np.ndarray]:
    """
    Return h(m) and dh/dm for h(x) = _measure(compose(x, back), lm_xy): bearing (, range).

    The Jacobian is analytic: the chain rule through the composition (the image pose
    is the belief pose (+) ``back``) and the bearing / range of the landmark from it.
    """
    c, s = math.cos(m[2]), math.sin(m[2])
    px = m[0] + c * back[0] - s * back[1]
    py = m[1] + s * back[0] + c * back[1]
    dx, dy = lm_xy[0] - px, lm_xy[1] - py
    r2 = dx * dx + dy * dy
    r = math.sqrt(r2)
    # d(px, py) / d yaw of the belief; d(px, py) / d(x, y) is the identity.
    dpx, dpy = -s * back[0] - c * back[1], c * back[0] - s * back[1]
    bearing = wrap_angle(math.atan2(dy, dx) - (m[2] + back[2]))
    jb = (dy / r2, -dx / r2, dy / r2 * dpx - dx / r2 * dpy - 1.0)
    if not with_range:
        return np.array([bearing]), np.array([jb])
    jr = (-dx / r, -dy / r, -(dx * dpx + dy * dpy) / r)
    return np.array([bearing, r]), np.array([jb, jr])


@dataclass(frozen=True)
class UpdateReport:
    """What an update did: landmarks used and rejected by the gate."""

    used: int
    rejected: int


def update(belief: PoseBelief, detections: Sequence[Detection],
           landmarks_xy: np.ndarray, landmark_radii_m: np.ndarray,
           config: LocalizerConfig,
           image_to_now: Optional[np.ndarray] = None) -> tuple[PoseBelief, UpdateReport]:
    """
    EKF update with landmark detections taken at an earlier time.

    ``image_to_now`` is the odometry motion from the image time to the belief
    time (body frame of the image pose); the prediction uses
    pose_image = pose_now (+) inverse(image_to_now).  Detections are associated
    by colour code (code index = landmark index mod the code count, nearest
    predicted bearing wins) and gated by Mahalanobis distance.  Partial blobs
    are skipped.
    """
    from tracker_planner.colours import landmark_code_count
    back = inverse(np.asarray(image_to_now if image_to_now is not None else np.zeros(3)))
    m = np.asarray(belief.mean, dtype=float)
    p = belief.cov_array()
    used = rejected = 0
    n_codes = landmark_code_count()
    for det in detections:
        if det.label < 0 or det.partial:
            continue
        candidates = list(range(det.label, len(landmarks_xy), n_codes))
        if not candidates:
            continue
        rng = math.inf
        if config.use_range and math.isfinite(det.range_m):
            rng = det.range_m / config.range_scale
        best = None
        for i in candidates:
            with_range = math.isfinite(rng)
            z = np.array([wrap_angle(det.bearing_rad + config.camera_yaw_offset_rad)]
                         + ([rng + float(landmark_radii_m[i])] if with_range else []))

            zhat, jac = _measure_jacobian(m, back, landmarks_xy[i], with_range)
            sig_r = config.range_sigma_m + config.range_sigma_frac * zhat[-1]
            r_cov = np.diag([config.bearing_sigma_rad ** 2]
                            + ([sig_r ** 2] if with_range else []))
            innov = z - zhat
            innov[0] = wrap_angle(innov[0])
            s_cov = jac @ p @ jac.T + r_cov
            d2 = float(innov @ np.linalg.solve(s_cov, innov))
            if best is None or d2 < best[0]:
                best = (d2, innov, jac, s_cov)
        d2, innov, jac, s_cov = best
        if d2 > config.gate_chi2:
            rejected += 1
            continue
        gain = p @ jac.T @ np.linalg.inv(s_cov)
        m = m + gain @ innov
        m[2] = wrap_angle(m[2])
        ikh = np.eye(3) - gain @ jac
        p = ikh @ p @ ikh.T + gain @ (s_cov - jac @ p @ jac.T) @ gain.T  # Joseph form
        used += 1
    return _belief(belief.t_s, m, p), UpdateReport(used, rejected)


class LandmarkLocalizer:
    """
    The EKF with its odometry bookkeeping: feed odometry and detections in time order.

    Guarantees: ``belief`` always has a symmetric positive semi-definite covariance;
    without landmark updates its covariance only grows.
    """

    def __init__(self, landmarks_xy: np.ndarray, landmark_radii_m: np.ndarray,
                 initial: PoseBelief, config: LocalizerConfig = LocalizerConfig()) -> None:
        self.landmarks_xy = np.asarray(landmarks_xy, dtype=float).reshape(-1, 2)
        self.landmark_radii_m = np.asarray(landmark_radii_m, dtype=float).reshape(-1)
        self.config = config
        self.belief = initial
        self._odom: deque[tuple[float, np.ndarray]] = deque()
        self.last_report = UpdateReport(0, 0)
        self._inconsistent = 0
        self.recoveries = 0

    def set_calibration(self, camera_yaw_offset_rad: float, range_scale: float) -> None:
        """Replace the camera calibration used by later updates."""
        self.config = replace(self.config, camera_yaw_offset_rad=camera_yaw_offset_rad,
                              range_scale=range_scale)

    def on_odometry(self, t_s: float, odom_pose: Pose2D) -> bool:
        """
        Predict with the motion since the previous odometry pose (any odom frame).

        Returns False (and predicts nothing) for a stamp older than the last one;
        a step longer than ``max_odom_step_m`` is an odometry reset: the new pose
        becomes the reference without a prediction, and False is returned.
        """
        cur = np.array([odom_pose.x_m, odom_pose.y_m, odom_pose.yaw_rad])
        if self._odom:
            t_prev, prev = self._odom[-1]
            if t_s < t_prev:
                return False
            delta = relative(prev, cur)
            if math.hypot(delta[0], delta[1]) > self.config.max_odom_step_m:
                self._odom.clear()
                self._odom.append((t_s, cur))
                return False
            self.belief = predict(self.belief, delta, t_s, self.config)
        else:
            self.belief = replace(self.belief, t_s=max(self.belief.t_s, t_s))
        self._odom.append((t_s, cur))
        while self._odom and self._odom[0][0] < t_s - self.config.history_s:
            self._odom.popleft()
        return True

    def _odom_at(self, t_s: float) -> Optional[np.ndarray]:
        if not self._odom:
            return None
        items = list(self._odom)
        if t_s <= items[0][0]:
            return items[0][1]
        for (t0, p0), (t1, p1) in zip(items, items[1:]):
            if t0 <= t_s <= t1:
                f = 0.0 if t1 <= t0 else (t_s - t0) / (t1 - t0)
                d = relative(p0, p1)
                return compose(p0, f * d)
        return items[-1][1]

    def on_detections(self, t_s: float, detections: Sequence[Detection]) -> UpdateReport:
        """Update with detections from an image stamped t_s (at most history_s old)."""
        then = self._odom_at(t_s)
        now = self._odom[-1][1] if self._odom else None
        motion = relative(then, now) if then is not None else np.zeros(3)
        cfg = self.config
        prior = self.belief
        self.belief, rep = update(prior, detections, self.landmarks_xy,
                                  self.landmark_radii_m, cfg, motion)
        self._inconsistent = self._inconsistent + 1 if rep.rejected >= max(1, rep.used) else 0
        if self._inconsistent >= cfg.recover_after_frames:
            inflated = prior.cov_array() + np.diag([cfg.recover_sigma_xy_m ** 2] * 2
                                                   + [cfg.recover_sigma_yaw_rad ** 2])
            self.belief, rep = update(_belief(prior.t_s, np.asarray(prior.mean), inflated),
                                      detections, self.landmarks_xy, self.landmark_radii_m,
                                      cfg, motion)
            self._inconsistent = 0
            self.recoveries += 1
        self.last_report = rep
        return rep

    def extrapolated(self, t_s: float, twist_v_mps: float = 0.0,
                     twist_omega_radps: float = 0.0, max_motion_s: float = 0.5) -> PoseBelief:
        """
        Return the belief predicted to t_s with a constant body twist (not stored).

        The twist is applied for at most ``max_motion_s`` (odometry may have stopped);
        the covariance still grows with the whole gap.
        """
        dt = t_s - self.belief.t_s
        if dt <= 0.0:
            return self.belief
        dm = min(dt, max_motion_s)
        delta = np.array([twist_v_mps * dm, 0.0, twist_omega_radps * dm])
        return predict(self.belief, delta, t_s, self.config)
