"""
Visual target tracker: a constant-velocity Kalman filter on map-frame detections.

A target detection (camera bearing + scan range, or the apparent width of the
known radius) is turned into a map-frame position with the observer's pose
belief; its covariance carries both the sensor noise and the pose uncertainty.
Measurements whose Mahalanobis distance exceeds the gate are rejected; after
``reinit_after_rejects`` rejections in a row the track restarts at the detection;
after an occlusion of ``reacquire_after_misses`` images or more, the first
rejected detection restarts it at once (a CV prediction through an occlusion is
often far off, and there is only one target-coloured object).
While the target is not seen the filter only predicts and its covariance grows.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
import math
from typing import Optional

import numpy as np
from tracker_planner.perception.detection import Detection, range_from_width, TARGET
from tracker_planner.settings import setting


@dataclass(frozen=True)
class TrackerConfig:
    """Noise model (white acceleration), sensor noise and gates of the tracker."""

    accel_sigma_mps2: float = setting(1.0, 'White-acceleration std of the CV model (m/s^2).')
    bearing_sigma_rad: float = setting(0.006, 'Target bearing noise std (rad).')
    range_sigma_m: float = setting(0.04, 'Target scan range noise std, constant part (m).')
    range_sigma_frac: float = setting(0.01, 'Target scan range noise std, proportional part.')
    width_range_sigma_frac: float = setting(
        0.1, 'Std of a range from the apparent width, per metre of range.')
    init_speed_sigma_mps: float = setting(0.5, 'Speed std of a new track (m/s).')
    gate_chi2: float = setting(13.8, 'Mahalanobis gate (chi-square, 2 dof).')
    reinit_after_rejects: int = setting(3, 'Restart the track after this many rejections.')
    reacquire_after_misses: int = setting(
        2, 'After this many images without the target, a rejected detection restarts the track at '
        'once.')
    target_radius_m: float = setting(0.25, 'Target radius (m).')
    camera_yaw_offset_rad: float = setting(0.0, 'Camera yaw relative to base_link (calibration).')
    range_scale: float = setting(1.0, 'Scan range scale bias (measured / true; calibration).')


@dataclass(frozen=True)
class TrackState:
    """
    CV state (x, y, vx, vy) in map with its 4x4 covariance.

    ``rejects``: gated-out detections in a row; ``misses``: images in a row
    without a detection (occlusion).
    """

    t_s: float
    mean: tuple[float, float, float, float]
    cov: tuple[tuple[float, ...], ...]
    detected: bool = False
    rejects: int = 0
    misses: int = 0

    def mean_array(self) -> np.ndarray:
        """Return the mean as a (4,) array."""
        return np.asarray(self.mean, dtype=float)

    def cov_array(self) -> np.ndarray:
        """Return the covariance as a (4, 4) array."""
        return np.asarray(self.cov, dtype=float)


def _state(t_s, mean, cov, detected, rejects, misses=0) -> TrackState:
    cov = 0.5 * (cov + cov.T)
    return TrackState(t_s, tuple(float(v) for v in mean),
                      tuple(tuple(float(v) for v in row) for row in cov), detected, rejects,
                      misses)


def target_measurement(detection: Detection, observer_mean: np.ndarray,
                       observer_cov: np.ndarray,
                       config: TrackerConfig) -> Optional[tuple[np.ndarray, np.ndarray]]:
    """
    Map-frame target position and its 2x2 covariance from one detection.

    Range: the scan range (divided by the range scale) plus the target radius at
    the blob centre, else the apparent width.  Returns None if neither is usable.
    """
    bearing = detection.bearing_rad + config.camera_yaw_offset_rad
    if math.isfinite(detection.range_m) and detection.range_m > 0:
        dist = detection.range_m / config.range_scale + config.target_radius_m
        sig_r = config.range_sigma_m + config.range_sigma_frac * dist
    elif detection.width_rad < math.pi:
        dist = range_from_width(detection.width_rad, config.target_radius_m)
        sig_r = config.width_range_sigma_frac * dist
    else:
        return None
    x, y, yaw = (float(v) for v in observer_mean)
    a = yaw + bearing
    ca, sa = math.cos(a), math.sin(a)
    z = np.array([x + dist * ca, y + dist * sa])
    j_polar = np.array([[ca, -dist * sa], [sa, dist * ca]])         # d z / d (r, bearing)
    j_pose = np.array([[1.0, 0.0, -dist * sa], [0.0, 1.0, dist * ca]])
    r_polar = np.diag([sig_r ** 2, config.bearing_sigma_rad ** 2])
    cov = j_polar @ r_polar @ j_polar.T + j_pose @ observer_cov @ j_pose.T
    return z, cov


def initial_state(t_s: float, z: np.ndarray, z_cov: np.ndarray,
                  config: TrackerConfig) -> TrackState:
    """Start a track at a measured position with zero velocity."""
    cov = np.zeros((4, 4))
    cov[:2, :2] = z_cov
    cov[2, 2] = cov[3, 3] = config.init_speed_sigma_mps ** 2
    return _state(t_s, [z[0], z[1], 0.0, 0.0], cov, True, 0)


def predict(state: TrackState, t_s: float, config: TrackerConfig) -> TrackState:
    """Constant-velocity prediction to t_s (no-op backwards); marks it undetected."""
    dt = t_s - state.t_s
    if dt <= 0.0:
        return state
    f = np.eye(4)
    f[0, 2] = f[1, 3] = dt
    q1 = np.array([[dt ** 4 / 4, dt ** 3 / 2], [dt ** 3 / 2, dt ** 2]])
    q = np.zeros((4, 4))
    q[np.ix_([0, 2], [0, 2])] = q1
    q[np.ix_([1, 3], [1, 3])] = q1
    q *= config.accel_sigma_mps2 ** 2
    p = state.cov_array()
    return _state(t_s, f @ state.mean_array(), f @ p @ f.T + q, False, state.rejects,
                  state.misses)


def update(state: TrackState, z: np.ndarray, z_cov: np.ndarray,
           config: TrackerConfig) -> tuple[TrackState, bool]:
    """
    Gated Kalman update with a position measurement; return (state, accepted).

    A rejected measurement leaves the estimate unchanged, except that after
    ``reinit_after_rejects`` consecutive rejections the track restarts there.
    """
    h = np.zeros((2, 4))
    h[0, 0] = h[1, 1] = 1.0
    m, p = state.mean_array(), state.cov_array()
    innov = z - h @ m
    s_cov = h @ p @ h.T + z_cov
    d2 = float(innov @ np.linalg.solve(s_cov, innov))
    if d2 > config.gate_chi2:
        if (state.rejects + 1 >= config.reinit_after_rejects
                or state.misses >= config.reacquire_after_misses):
            return initial_state(state.t_s, z, z_cov, config), True
        return _state(state.t_s, m, p, False, state.rejects + 1, state.misses), False
    gain = p @ h.T @ np.linalg.inv(s_cov)
    ikh = np.eye(4) - gain @ h
    p_new = ikh @ p @ ikh.T + gain @ z_cov @ gain.T
    return _state(state.t_s, m + gain @ innov, p_new, True, 0), True


class TargetTracker:
    """The filter plus its life cycle: start at the first detection, predict, update."""

    def __init__(self, config: TrackerConfig = TrackerConfig()) -> None:
        self.config = config
        self.state: Optional[TrackState] = None

    def step(self, t_s: float, detections: list[Detection], observer_mean: np.ndarray,
             observer_cov: np.ndarray) -> Optional[TrackState]:
        """
        Process one image's detections; return the new state (None before any sighting).

        With several target blobs, the one nearest (Mahalanobis) to the prediction is used.
        """
        return self.fuse(t_s, [(detections, observer_mean, observer_cov)])

    def _measurements(self, detections, observer_mean, observer_cov) -> list:
        targets = [d for d in detections if d.label == TARGET and not d.partial]
        if not targets:
            targets = [d for d in detections if d.label == TARGET]
        meas = [target_measurement(d, observer_mean, observer_cov, self.config)
                for d in targets]
        return [m for m in meas if m is not None]

    def fuse(self, t_s: float, views) -> Optional[TrackState]:
        """
        Process the images of several cameras taken at ``t_s``; return the new state.

        ``views`` holds one ``(detections, observer_mean, observer_cov)`` per camera:
        each camera's target measurement is made with its own observer's pose and
        covariance, and the measurements update the one prediction in turn (each
        gated), so the estimate fuses every view.  The state is ``detected`` when any
        view's measurement was taken; a view without the target adds nothing, and
        the occlusion count grows only when no view has it.
        """
        per_view = [self._measurements(*v) for v in views]
        if self.state is None:
            first = next((m for m in per_view if m), None)
            if first is None:
                return None
            self.state = initial_state(t_s, first[0][0], first[0][1], self.config)
            rest = [m for m in per_view if m is not first]
            if not any(rest):
                return self.state
            per_view = rest
            pred = self.state
        else:
            pred = predict(self.state, t_s, self.config)
        if not any(per_view):
            self.state = replace(pred, misses=pred.misses + 1)
            return self.state
        state, detected = pred, False
        for meas in per_view:
            if not meas:
                continue
            pos, pcov = state.mean_array()[:2], state.cov_array()[:2, :2]

            def dist2(mz, pos=pos, pcov=pcov):
                e = mz[0] - pos
                return float(e @ np.linalg.solve(pcov + mz[1], e))
            z, z_cov = min(meas, key=dist2)
            new, _ = update(replace(state, detected=False), z, z_cov, self.config)
            # A non-finite result (absurd inputs) is not taken: keep the state.
            if np.all(np.isfinite(new.mean_array())) and np.all(np.isfinite(new.cov_array())):
                detected = detected or new.detected
                state = new
        if not detected and state is pred:
            state = replace(pred, misses=pred.misses + 1)
        elif detected and not state.detected:
            state = replace(state, detected=True, misses=0)
        self.state = state
        return self.state

    def predict_to(self, t_s: float) -> Optional[TrackState]:
        """Return the prediction at t_s without storing it (None before any sighting)."""
        if self.state is None:
            return None
        return predict(self.state, t_s, self.config)
