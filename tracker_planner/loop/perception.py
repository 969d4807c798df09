"""
The perception steps of the closed loop: image + scan + odometry in, pose and target out.

Two steps, one per perception node, with the same classes those nodes use
(``detect``, ``LandmarkLocalizer``, ``TargetTracker``, ``FramePairer``):

- ``LocalizerStep``: odometry predicts, each camera frame's landmark posts correct, and
  ``pose(now)`` is the belief predicted to now with the last odometry twist (what
  localizer_node publishes every ``publish_period_s``). Frames older than the odometry
  by more than ``max_image_age_s`` are dropped.
- ``TrackerStep``: keeps the recent published poses and processes each frame with the
  pose nearest the image stamp (none within ``max_pose_age_s``: dropped); a frame older
  than the track is dropped; ``prediction(now)`` is the constant-velocity prediction
  published when no image came for ``publish_period_s``.

Each input method returns what went wrong (a short message naming the topic), or an
empty string; the nodes log those messages throttled, the evaluator counts them. A
frame is an image with the scan of its stamp (the nodes pair them as they arrive,
``nodes.common.subscribe_camera``), or, in process, its detections, computed once and
given to both steps.

``CalibrationStep`` is calibration_node's collection without the spin: it pairs each
frame with the odometry pose at its stamp (from the scenario's start pose) for
``collect_duration_s`` of odometry, then fits the camera yaw offset and range scale that
the localizer and the tracker take (``set_calibration``).

``target_belief`` turns a track into the planner's ``TargetBelief`` (what the
/target/estimate message carries).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, fields, replace
import math
from typing import Optional, Sequence

import numpy as np
from tracker_planner.perception.calibration import (calibrate, CalibrationResult,
                                                    CalibrationSample)
from tracker_planner.perception.detection import detect, Detection
from tracker_planner.perception.localizer import (compose, LandmarkLocalizer,
                                                  LocalizerConfig, PoseBelief, relative)
from tracker_planner.perception.pipeline import PerceptionMap
from tracker_planner.perception.target_tracker import TargetTracker, TrackerConfig, TrackState
from tracker_planner.pose import Pose2D
from tracker_planner.state import ObserverState, TargetBelief

IMAGE_TOPIC = '/observer/camera/image_raw'

#: Largest |coordinate| (m) and |speed| (m/s, rad/s) accepted from odometry.
MAX_ABS_M = 1e5
MAX_ABS_RATE = 100.0


def _config(cls: type, params: dict):
    """Return ``cls`` (a config dataclass) with the fields ``params`` has, of their types."""
    d = cls()
    return cls(**{f.name: type(getattr(d, f.name))(params[f.name]) for f in fields(cls)
                  if f.name in params})


def target_belief(state: TrackState) -> TargetBelief:
    """Return a track as the planner's belief (map: position, velocity, covariances)."""
    m, p = state.mean_array(), state.cov_array()
    return TargetBelief((m[0], m[1]), (m[2], m[3]), p[:2, :2], p[2:, 2:], state.t_s,
                        state.detected)


def observer_state(belief: PoseBelief) -> ObserverState:
    """Return a pose belief as the planner's observer state (speed not carried)."""
    return ObserverState((belief.mean[0], belief.mean[1]), belief.mean[2], 0.0, belief.t_s)


def initial_pose(perception_map: PerceptionMap, x_m: float = math.nan, y_m: float = math.nan,
                 yaw_rad: float = math.nan, sigma_xy_m: float = 0.1,
                 sigma_yaw_rad: float = 0.05) -> PoseBelief:
    """Return the localizer's initial belief at time 0 (NaN: the scenario's start)."""
    x0, y0, yaw0 = (s if math.isfinite(s) else d
                    for s, d in zip((x_m, y_m, yaw_rad), perception_map.start_xyyaw))
    return PoseBelief(0.0, (x0, y0, yaw0), ((sigma_xy_m ** 2, 0.0, 0.0),
                                            (0.0, sigma_xy_m ** 2, 0.0),
                                            (0.0, 0.0, sigma_yaw_rad ** 2)))


class LocalizerStep:
    """EKF localization from wheel odometry and colour-coded landmark posts."""

    def __init__(self, perception_map: PerceptionMap, initial: PoseBelief,
                 config: LocalizerConfig = LocalizerConfig(),
                 max_image_age_s: float = 0.8) -> None:
        self.map = perception_map
        self.localizer = LandmarkLocalizer(perception_map.landmarks_xy,
                                           perception_map.landmark_radii_m, initial, config)
        self.max_image_age_s = float(max_image_age_s)
        self.twist = (0.0, 0.0)
        self.have_odom = False
        self.radii = perception_map.radii_by_label()

    @classmethod
    def from_params(cls, perception_map: PerceptionMap, params: dict) -> 'LocalizerStep':
        """
        Build the step from localizer_node's parameters.

        ``params``: ``initial_x_m`` / ``_y_m`` / ``_yaw_rad`` (NaN: the scenario start),
        ``initial_sigma_xy_m``, ``initial_sigma_yaw_rad``, ``max_image_age_s`` and any
        ``LocalizerConfig`` fields.
        """
        cfg = _config(LocalizerConfig, params)
        initial = initial_pose(perception_map, *(float(params[f'initial_{k}'])
                                                 for k in ('x_m', 'y_m', 'yaw_rad')),
                               float(params['initial_sigma_xy_m']),
                               float(params['initial_sigma_yaw_rad']))
        return cls(perception_map, initial, cfg, float(params['max_image_age_s']))

    def set_calibration(self, **values: float) -> None:
        """Replace calibration values (camera_yaw_offset_rad, range_scale) of the config."""
        self.localizer.config = replace(self.localizer.config, **values)

    def on_odometry(self, t_s: float, pose: Pose2D, v_mps: float, omega_radps: float) -> str:
        """Predict with one odometry message; return the problem ('' when none)."""
        values = (t_s, pose.x_m, pose.y_m, pose.yaw_rad, v_mps, omega_radps)
        if not all(math.isfinite(v) for v in values) \
                or max(abs(pose.x_m), abs(pose.y_m)) > MAX_ABS_M \
                or max(abs(v_mps), abs(omega_radps)) > MAX_ABS_RATE:
            return '/observer/odom: non-finite or huge pose/twist; dropped'
        if self.have_odom and t_s < self.localizer.belief.t_s:
            return '/observer/odom: stamp goes backwards; dropped'
        problem = ''
        if not self.localizer.on_odometry(t_s, pose):
            problem = ('/observer/odom: jump longer than max_odom_step_m (odometry reset?); '
                       'taken as the new reference')
        self.twist = (float(v_mps), float(omega_radps))
        self.have_odom = True
        return problem

    def on_frame(self, t_s: float, image: np.ndarray, ranges) -> str:
        """Process one frame (image, scan or None); return the problem ('' when none)."""
        if self._stale(t_s):
            return f'{IMAGE_TOPIC}: stale stamp; dropped'
        return self.on_detections(t_s, detect(image, ranges, radii_m=self.radii))

    def on_detections(self, t_s: float, detections: Sequence[Detection]) -> str:
        """Correct with one frame's detections; return the problem ('' when none)."""
        if self._stale(t_s):
            return f'{IMAGE_TOPIC}: stale stamp; dropped'
        self.localizer.on_detections(t_s, detections)
        return ''

    def _stale(self, t_s: float) -> bool:
        return self.have_odom and t_s < self.localizer.belief.t_s - self.max_image_age_s

    def pose(self, now_s: float) -> Optional[PoseBelief]:
        """Return the belief predicted to now_s (None when it is not finite)."""
        belief = self.localizer.extrapolated(now_s, *self.twist) if self.have_odom \
            else replace(self.localizer.belief, t_s=now_s)
        if not all(math.isfinite(v) for v in belief.mean) \
                or not math.isfinite(float(np.trace(belief.cov_array()))):
            return None
        return belief


@dataclass(frozen=True)
class TrackOutput:
    """One processed image: the track (None before any sighting) and whether it saw the target."""

    state: Optional[TrackState]
    detected: bool


class TrackerStep:
    """Constant-velocity Kalman tracking of the target seen by the panoramic camera."""

    #: Poses kept for the pose-by-stamp lookup (5 s at 40 Hz).
    POSE_HISTORY = 200

    def __init__(self, perception_map: PerceptionMap, config: TrackerConfig = TrackerConfig(),
                 max_pose_age_s: float = 0.5, publish_period_s: float = 0.05) -> None:
        self.map = perception_map
        self.tracker = TargetTracker(config)
        self.max_pose_age_s = float(max_pose_age_s)
        self.publish_period_s = float(publish_period_s)
        self.poses: deque = deque(maxlen=self.POSE_HISTORY)
        #: A team's pose histories by member (member 0's is ``poses``).
        self.team_poses: dict[int, deque] = {0: self.poses}
        self.radii = perception_map.radii_by_label()
        #: A team's frames not fused yet, as they arrive: {stamp: {member: detections}}.
        self._pending: dict[float, dict[int, list]] = {}

    @classmethod
    def from_params(cls, perception_map: PerceptionMap, params: dict) -> 'TrackerStep':
        """
        Build the step from tracker_node's parameters.

        ``params``: ``max_pose_age_s``, ``publish_period_s`` and any ``TrackerConfig``
        fields (``target_radius_m`` <= 0: the scenario's target radius).
        """
        cfg = _config(TrackerConfig, params)
        if cfg.target_radius_m <= 0:
            cfg = replace(cfg, target_radius_m=perception_map.target_radius_m)
        return cls(perception_map, cfg, float(params['max_pose_age_s']),
                   float(params['publish_period_s']))

    def set_calibration(self, **values: float) -> None:
        """Replace calibration values (camera_yaw_offset_rad, range_scale) of the config."""
        self.tracker.config = replace(self.tracker.config, **values)

    def on_pose(self, belief: PoseBelief, member: int = 0) -> None:
        """Keep a published observer pose (of team member ``member``) for the lookup."""
        if member not in self.team_poses:
            self.team_poses[member] = deque(maxlen=self.POSE_HISTORY)
        self.team_poses[member].append(belief)

    def on_views(self, t_s: float,
                 views: Sequence[tuple[int, Sequence[Detection]]]
                 ) -> tuple[Optional[TrackOutput], str]:
        """
        Fuse the frames of several cameras taken at ``t_s`` (a team: one per member).

        ``views`` holds ``(member, detections)``; each is measured with that member's
        pose nearest the stamp (a view without one is dropped, its problem returned).
        Returns (output or None when no view was usable, problem).
        """
        usable, problem = [], ''
        for member, detections in views:
            pose, why = self._pose_for(t_s, member)
            if pose is None:
                problem = problem or why
                continue
            usable.append((list(detections), np.asarray(pose.mean), pose.cov_array()))
        if not usable:
            return None, problem
        state = self.tracker.fuse(t_s, usable)
        return TrackOutput(state, state is not None and state.detected), problem

    def on_view(self, member: int, team_size: int, t_s: float, image: np.ndarray,
                ranges) -> list[tuple[Optional[TrackOutput], str]]:
        """
        Take one team member's frame as it arrives; fuse a stamp's once all have come.

        Returns the ``on_views`` results of the stamps now complete, oldest first. A
        camera whose frame of a stamp never comes (dropped) does not hold the others back
        past the next stamp: a later frame fuses the earlier stamps as they are.
        """
        views = self._pending.setdefault(t_s, {})
        views[member] = detect(image, ranges, radii_m=self.radii)
        results = []
        for stamp in sorted(self._pending):
            if stamp > t_s or (stamp == t_s and len(views) < team_size):
                break
            group = self._pending.pop(stamp)
            results.append(self.on_views(stamp, sorted(group.items())))
        return results

    def on_frame(self, t_s: float, image: np.ndarray,
                 ranges) -> tuple[Optional[TrackOutput], str]:
        """Process one frame (image, scan or None); return (output or None, problem)."""
        pose, problem = self._pose_for(t_s)
        if pose is None:
            return None, problem
        return self._track(t_s, detect(image, ranges, radii_m=self.radii), pose), ''

    def on_detections(self, t_s: float,
                      detections: Sequence[Detection]) -> tuple[Optional[TrackOutput], str]:
        """Process one frame's detections; return (output or None, problem)."""
        pose, problem = self._pose_for(t_s)
        if pose is None:
            return None, problem
        return self._track(t_s, detections, pose), ''

    def _pose_for(self, t_s: float, member: int = 0) -> tuple[Optional[PoseBelief], str]:
        poses = self.team_poses.get(member) or ()
        if not poses:
            return None, f'{IMAGE_TOPIC}: no /observer/pose yet; image dropped'
        stamps = np.fromiter((b.t_s for b in poses), float, len(poses))
        pose = poses[int(np.argmin(np.abs(stamps - t_s)))]  # the first of equals
        if abs(pose.t_s - t_s) > self.max_pose_age_s:
            return None, (f'{IMAGE_TOPIC}: no /observer/pose within {self.max_pose_age_s} s '
                          'of the image; dropped')
        if self.tracker.state is not None and t_s < self.tracker.state.t_s:
            return None, f'{IMAGE_TOPIC}: stamp older than the track; dropped'
        return pose, ''

    def _track(self, t_s: float, detections: Sequence[Detection],
               pose: PoseBelief) -> TrackOutput:
        state = self.tracker.step(t_s, list(detections), np.asarray(pose.mean),
                                  pose.cov_array())
        return TrackOutput(state, state is not None and state.detected)

    def prediction(self, now_s: float) -> Optional[TrackState]:
        """Return the prediction to publish at now_s: None while images keep it fresh."""
        last = self.tracker.state
        if last is None or now_s - last.t_s < self.publish_period_s - 1e-9:
            return None
        state = self.tracker.predict_to(now_s)
        if state is None or state.t_s <= last.t_s:
            return None
        return replace(state, detected=False)


class CalibrationStep:
    """
    Collect frames at odometry poses for a while, then fit the camera calibration.

    With ``spin_rate_radps`` > 0 the observer spins on the spot while it collects, for
    ``spin_turns`` turns (``spin_command``); otherwise it collects for
    ``collect_duration_s`` from the motion it makes anyway.
    """

    #: Odometry messages kept for the pose-at-stamp interpolation.
    ODOM_HISTORY = 400

    def __init__(self, perception_map: PerceptionMap, collect_duration_s: float = 5.0,
                 spin_rate_radps: float = 0.0, spin_turns: float = 1.0) -> None:
        self.map = perception_map
        self.spin_rate_radps = float(spin_rate_radps)
        self.collect_s = float(collect_duration_s) if not self.spin_rate_radps > 0 else \
            float(spin_turns) * 2 * math.pi / max(self.spin_rate_radps, 1e-3)
        self.odom: deque = deque(maxlen=self.ODOM_HISTORY)
        self.odom0: Optional[np.ndarray] = None
        self.t0: Optional[float] = None
        self.samples: list[CalibrationSample] = []
        self.result: Optional[CalibrationResult] = None

    @property
    def collecting(self) -> bool:
        """Return True from the first odometry message until the fit."""
        return self.odom0 is not None and self.result is None

    def on_odometry(self, t_s: float, pose: Pose2D) -> str:
        """Keep one odometry pose; return the problem ('' when none)."""
        if not all(math.isfinite(v) for v in (pose.x_m, pose.y_m, pose.yaw_rad)):
            return '/observer/odom: non-finite pose; dropped'
        if self.odom and t_s < self.odom[-1][0]:
            return '/observer/odom: stamp goes backwards; dropped'
        p = np.array([pose.x_m, pose.y_m, pose.yaw_rad])
        if self.odom0 is None:
            self.odom0, self.t0 = p, t_s
        self.odom.append((t_s, p))
        return ''

    def _odom_at(self, t_s: float) -> Optional[np.ndarray]:
        items = list(self.odom)
        for (t0, p0), (t1, p1) in zip(items, items[1:]):
            if t0 <= t_s <= t1:
                f = 0.0 if t1 <= t0 else (t_s - t0) / (t1 - t0)
                return compose(p0, f * relative(p0, p1))
        return None

    def on_detections(self, t_s: float, detections: Sequence[Detection], ranges) -> None:
        """Keep one frame (its detections and scan) at the odometry pose of its stamp."""
        if not self.collecting:
            return
        odom = self._odom_at(t_s)
        if odom is None:
            return
        pose = compose(np.asarray(self.map.start_xyyaw), relative(self.odom0, odom))
        self.samples.append(CalibrationSample(
            tuple(float(v) for v in pose), tuple(detections),
            None if ranges is None else tuple(float(r) for r in ranges)))

    def on_frame(self, t_s: float, image: np.ndarray, ranges) -> None:
        """Keep one frame (image and scan or None), detected here."""
        if self.collecting:
            self.on_detections(t_s, detect(image, ranges, radii_m=self.map.radii_by_label()),
                               ranges)

    def elapsed_s(self) -> float:
        """Return the odometry time collected so far."""
        return self.odom[-1][0] - self.t0 if self.odom else 0.0

    def spin_command(self) -> Optional[float]:
        """Return the spin rate to command while collecting (None: no spin, or done)."""
        if self.spin_rate_radps > 0 and self.collecting and self.elapsed_s() < self.collect_s:
            return self.spin_rate_radps
        return None

    def finish(self, duration_s: Optional[float] = None) -> Optional[CalibrationResult]:
        """Fit once ``duration_s`` (default: collect_duration_s) of odometry is in; else None."""
        if not self.collecting or self.elapsed_s() < (duration_s or self.collect_s):
            return None
        m = self.map
        self.result = calibrate(self.samples, m.landmarks_xy, m.landmark_radii_m,
                                m.segments, m.max_range_m)
        return self.result
