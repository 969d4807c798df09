"""
Trial metrics recomputed from recorded data alone (no ROS needed).

:func:`load_trial` reads a rosbag2 folder into plain numpy series;
:func:`compute_summary` turns them into the figures of ``summary.json``. Times
are the messages' header stamps (simulated seconds) unless said otherwise; bag
times (receive times on the recorder's clock) are used only for rates and the
pipeline latency.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
import os
from typing import Optional, Sequence

import numpy as np
from tracker_planner.geometry import visible_mask
from tracker_planner.scenario import Scenario, scenario_from_text
from tracker_planner.trial.bag import iter_raw, jazzy_typestore

#: custom_data keys the recorder writes into metadata.yaml (run_trial fills them).
SCENARIO_KEY = 'tracker_planner.scenario_yaml'
STRATEGY_KEY = 'tracker_planner.strategy'
#: The trial's duration in simulated seconds: the summary covers that much, not the
#: few tenths of a second the bag runs on while the nodes stop.
DURATION_KEY = 'tracker_planner.duration_s'

#: Topics of the trial and the least rate (Hz of simulated time) each should reach.
EXPECTED_TOPICS = {
    '/clock': 'rosgraph_msgs/msg/Clock',
    '/observer/odom': 'nav_msgs/msg/Odometry',
    '/target/odom': 'nav_msgs/msg/Odometry',
    '/observer/ground_truth': 'nav_msgs/msg/Odometry',
    '/target/ground_truth': 'nav_msgs/msg/Odometry',
    '/observer/camera/image_raw': 'sensor_msgs/msg/Image',
    '/observer/camera/scan': 'sensor_msgs/msg/LaserScan',
    '/observer/drive/cmd_vel': 'geometry_msgs/msg/Twist',
    '/target/drive/cmd_vel': 'geometry_msgs/msg/Twist',
    '/observer/cmd_vel': 'geometry_msgs/msg/Twist',
    '/target/cmd_vel': 'geometry_msgs/msg/Twist',
    '/observer/pose': 'geometry_msgs/msg/PoseWithCovarianceStamped',
    '/target/estimate': 'nav_msgs/msg/Odometry',
    '/target/detected': 'std_msgs/msg/Bool',
    '/planner/goal': 'geometry_msgs/msg/PoseStamped',
    '/planner/plan': 'nav_msgs/msg/Path',
    '/planner/score': 'std_msgs/msg/Float64',
    '/diagnostics': 'diagnostic_msgs/msg/DiagnosticArray',
    '/gui/markers': 'visualization_msgs/msg/MarkerArray',
}


@dataclass
class Series:
    """A time series: stamps ``t_s`` (N,), values ``xy`` (N, 2) and ``yaw`` (N,)."""

    t_s: np.ndarray = field(default_factory=lambda: np.zeros(0))
    xy: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    yaw: np.ndarray = field(default_factory=lambda: np.zeros(0))

    def __len__(self) -> int:
        """Return the number of samples."""
        return len(self.t_s)

    def at(self, t_s: np.ndarray) -> np.ndarray:
        """Return positions linearly interpolated at ``t_s`` (held at the ends)."""
        if not len(self):
            return np.full((len(t_s), 2), np.nan)
        return np.column_stack([np.interp(t_s, self.t_s, self.xy[:, 0]),
                                np.interp(t_s, self.t_s, self.xy[:, 1])])

    def until(self, t_s: float) -> 'Series':
        """Return the samples stamped at most ``t_s``."""
        keep = self.t_s <= t_s + 1e-6
        return Series(self.t_s[keep], self.xy[keep], self.yaw[keep])


@dataclass
class TrialData:
    """Everything the report needs, read from one bag."""

    scenario: Optional[Scenario]
    strategy: str
    observer_truth: Series
    target_truth: Series
    observer_pose: Series
    target_estimate: Series
    target_estimate_cov: np.ndarray       # (N, 2, 2) x-y block
    plans: list[tuple[float, np.ndarray]]  # (stamp, (M, 2) path)
    detected: tuple[np.ndarray, np.ndarray]  # (bag t_s, bool)
    topic_counts: dict[str, int]
    topic_types: dict[str, str]
    bag_times_s: dict[str, np.ndarray]     # receive times per topic (bag clock)
    image_stamps_s: np.ndarray             # header stamps of images, aligned with bag times
    estimate_stamps_s: np.ndarray          # header stamps of /target/estimate, aligned
    custom_data: dict[str, str]


def _stamp(header) -> float:
    return header.stamp.sec + header.stamp.nanosec * 1e-9


def _yaw(q) -> float:
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def _series(rows: list[tuple[float, float, float, float]]) -> Series:
    if not rows:
        return Series()
    arr = np.array(sorted(rows), dtype=float)
    keep = np.all(np.isfinite(arr), axis=1)
    arr = arr[keep]
    return Series(arr[:, 0], arr[:, 1:3], arr[:, 3])


def read_custom_data(bag_dir: str | os.PathLike) -> dict[str, str]:
    """Return metadata.yaml's custom_data (empty when absent)."""
    import yaml
    path = os.path.join(bag_dir, 'metadata.yaml')
    try:
        with open(path, encoding='utf-8') as stream:
            top = yaml.safe_load(stream) or {}
    except (OSError, yaml.YAMLError):
        return {}
    info = top.get('rosbag2_bagfile_information') if isinstance(top, dict) else None
    if not isinstance(info, dict):
        return {}
    data = info.get('custom_data') or {}
    return {str(k): str(v) for k, v in data.items()} if isinstance(data, dict) else {}


def load_trial(bag_dir: str | os.PathLike, scenario: Optional[Scenario] = None) -> TrialData:
    """
    Read a trial bag into series; ``scenario`` overrides the one stored in the bag.

    Decodes only the topics the metrics use; counts every topic. Unknown or
    undecodable messages are counted and skipped.
    """
    custom = read_custom_data(bag_dir)
    if scenario is None and custom.get(SCENARIO_KEY):
        scenario = scenario_from_text(custom[SCENARIO_KEY], f'{bag_dir}/metadata.yaml')
    store = jazzy_typestore()
    decode = {'/observer/ground_truth', '/target/ground_truth', '/observer/pose',
              '/target/estimate', '/planner/plan', '/target/detected', '/diagnostics',
              '/observer/camera/image_raw'}
    rows: dict[str, list] = {k: [] for k in decode}
    cov: list[tuple[float, np.ndarray]] = []
    plans: list[tuple[float, np.ndarray]] = []
    det_t, det_v, img_stamps, est_stamps = [], [], [], []
    strategy = custom.get(STRATEGY_KEY, '')
    counts: dict[str, int] = {}
    times: dict[str, list[float]] = {}
    types: dict[str, str] = {}
    for topic, msgtype, t_ns, raw in iter_raw(bag_dir):
        types[topic] = msgtype
        counts[topic] = counts.get(topic, 0) + 1
        times.setdefault(topic, []).append(t_ns * 1e-9)
        if topic not in decode:
            continue
        if topic == '/observer/camera/image_raw':
            # Only the header is needed: skip decoding the pixels.
            img_stamps.append(_image_stamp(raw))
            continue
        try:
            msg = store.deserialize_cdr(raw, msgtype)
        except Exception:  # noqa: B902 - a damaged message is skipped, not fatal
            continue
        if topic in ('/observer/ground_truth', '/target/ground_truth', '/target/estimate'):
            p = msg.pose.pose
            rows[topic].append((_stamp(msg.header), p.position.x, p.position.y,
                                _yaw(p.orientation)))
            if topic == '/target/estimate':
                c = np.asarray(msg.pose.covariance, dtype=float).reshape(6, 6)
                cov.append((_stamp(msg.header), c[:2, :2]))
                est_stamps.append(_stamp(msg.header))
        elif topic == '/observer/pose':
            p = msg.pose.pose
            rows[topic].append((_stamp(msg.header), p.position.x, p.position.y,
                                _yaw(p.orientation)))
        elif topic == '/planner/plan':
            pts = np.array([[q.pose.position.x, q.pose.position.y] for q in msg.poses])
            plans.append((_stamp(msg.header), pts.reshape(-1, 2)))
        elif topic == '/target/detected':
            det_t.append(t_ns * 1e-9)
            det_v.append(bool(msg.data))
        elif topic == '/diagnostics' and not strategy:
            strategy = _strategy_from_diagnostics(msg)
    cov.sort(key=lambda item: item[0])
    return TrialData(
        scenario=scenario, strategy=strategy,
        observer_truth=_series(rows['/observer/ground_truth']),
        target_truth=_series(rows['/target/ground_truth']),
        observer_pose=_series(rows['/observer/pose']),
        target_estimate=_series(rows['/target/estimate']),
        target_estimate_cov=(np.array([c for _, c in cov]) if cov else np.zeros((0, 2, 2))),
        plans=plans, detected=(np.array(det_t), np.array(det_v, dtype=bool)),
        topic_counts=counts, topic_types=types,
        bag_times_s={k: np.array(v) for k, v in times.items()},
        image_stamps_s=np.array(img_stamps), estimate_stamps_s=np.array(est_stamps),
        custom_data=custom)


def _image_stamp(raw: bytes) -> float:
    """Header stamp of a CDR sensor_msgs/Image: 4-byte encapsulation, then sec, nanosec."""
    sec = int.from_bytes(raw[4:8], 'little', signed=True)
    nsec = int.from_bytes(raw[8:12], 'little', signed=False)
    return sec + nsec * 1e-9


def _strategy_from_diagnostics(msg) -> str:
    for status in msg.status:
        for kv in status.values:
            if kv.key == 'strategy':
                return str(kv.value)
    return ''


def load_team_truth(bag_dir: str | os.PathLike, scenario: Scenario) -> list[Series]:
    """Return every team member's ground truth (``/<name>/ground_truth``), in team order."""
    store = jazzy_typestore()
    names = scenario.team_names
    rows: dict[str, list] = {f'/{n}/ground_truth': [] for n in names}
    for topic, msgtype, _, raw in iter_raw(bag_dir, list(rows)):
        try:
            msg = store.deserialize_cdr(raw, msgtype)
        except Exception:  # noqa: B902 - a damaged message is skipped, not fatal
            continue
        p = msg.pose.pose
        rows[topic].append((_stamp(msg.header), p.position.x, p.position.y,
                            _yaw(p.orientation)))
    return [_series(rows[f'/{n}/ground_truth']) for n in names]


def team_visibility(scenario: Scenario, members: Sequence[Series],
                    target: Series) -> tuple[np.ndarray, np.ndarray]:
    """
    Return (t_s, seen_by) at the target's ground-truth stamps: (T, K) booleans.

    Member j sees the target as ``visibility_samples`` says with its own sensor
    (``Scenario.member``); the team sees it when at least one member does.
    """
    t = target.t_s
    seen = [visibility_samples(scenario.member(j), s, target)[1]
            for j, s in enumerate(members)]
    return t, (np.stack(seen, axis=1) if seen else np.zeros((len(t), 0), dtype=bool))


# ------------------------------------------------------------------ metrics

def visibility_samples(scenario: Scenario, observer: Series,
                       target: Series) -> tuple[np.ndarray, np.ndarray]:
    """
    Return (t_s, visible) at the target's ground-truth stamps.

    Visible means ground-truth line of sight within the sensor's range annulus
    (``visible_mask``), the observer's position interpolated at each stamp.
    """
    t = target.t_s
    if not len(t) or not len(observer):
        return t, np.zeros(len(t), dtype=bool)
    obs = observer.at(t)
    sensor = scenario.sensor
    vis = np.array([bool(visible_mask(scenario, o, q[None, :], sensor.min_range,
                                      sensor.max_range)[0])
                    for o, q in zip(obs, target.xy)], dtype=bool)
    return t, vis


def visible_fraction(data: 'TrialData', until_s: float = math.inf) -> Optional[float]:
    """
    Return the visible fraction of the samples stamped at most ``until_s`` (None: no data).

    A trial's bag runs a few tenths of a second past its duration while the nodes stop;
    ``until_s`` = the duration covers what an in-process trial of that duration covers.
    """
    if data.scenario is None or not len(data.target_truth) or not len(data.observer_truth):
        return None
    t, vis = visibility_samples(data.scenario, data.observer_truth, data.target_truth)
    inside = t <= until_s + 1e-6
    return float(np.mean(vis[inside])) if inside.any() else None


def loss_periods(t_s: np.ndarray, visible: np.ndarray) -> list[tuple[float, float]]:
    """Return (start, end) of every maximal run of lost visibility (end = next visible)."""
    periods = []
    start = None
    for i in range(len(t_s)):
        if not visible[i] and start is None:
            start = t_s[i]
        elif visible[i] and start is not None:
            periods.append((float(start), float(t_s[i])))
            start = None
    if start is not None:
        periods.append((float(start), float(t_s[-1])))
    return periods


def _rmse(estimate: Series, truth: Series) -> Optional[float]:
    if not len(estimate) or not len(truth):
        return None
    inside = (estimate.t_s >= truth.t_s[0]) & (estimate.t_s <= truth.t_s[-1])
    if not inside.any():
        return None
    err = estimate.xy[inside] - truth.at(estimate.t_s[inside])
    return float(np.sqrt(np.mean(np.sum(err ** 2, axis=1))))


#: The hops of :func:`pipeline_hops_s`, in pipeline order.
PIPELINE_HOPS = ('image_to_estimate', 'estimate_to_detected', 'detected_to_goal',
                 'goal_to_cmd_vel')


def pipeline_hops_s(data: TrialData) -> dict[str, np.ndarray]:
    """
    Per-hop image-to-command latencies (s) from the bag times, one entry per image.

    Each camera image is followed along the chain: the first /target/estimate
    stamped with the image's stamp (the tracker keeps it), the first
    /target/detected at or after that estimate (the tracker sends it right
    after, and it triggers the planner), the first /planner/goal at or after
    that (the planner's decision; when the planner skipped this image, the
    next decision, the earliest the image can act), and the first
    /observer/cmd_vel at or after the goal (the controller publishes at once
    on a goal). Returns arrays aligned over the images that complete the
    chain, keyed by :data:`PIPELINE_HOPS` plus ``'total'`` (image to cmd_vel).
    With the recorder's default ``stamp_source: publish`` the bag time is
    each message's publish time (DDS source timestamp, one host clock), so no
    sim-time conversion enters; with receive times it is receipt to receipt.
    """
    t_of = data.bag_times_s.get
    img_t, est_t = t_of('/observer/camera/image_raw', np.zeros(0)), \
        t_of('/target/estimate', np.zeros(0))
    det_t = np.sort(t_of('/target/detected', np.zeros(0)))
    goal_t = np.sort(t_of('/planner/goal', np.zeros(0)))
    cmd_t = np.sort(t_of('/observer/cmd_vel', np.zeros(0)))
    empty = {k: np.zeros(0) for k in PIPELINE_HOPS + ('total',)}
    if not all(len(a) for a in (img_t, est_t, det_t, goal_t, cmd_t)) or \
            len(data.image_stamps_s) != len(img_t) or len(data.estimate_stamps_s) != len(est_t):
        return empty
    first_est: dict[int, float] = {}
    for stamp, t in zip(data.estimate_stamps_s, est_t):
        first_est.setdefault(int(round(stamp * 1e6)), t)
    rows = []
    for stamp, t_img in zip(data.image_stamps_s, img_t):
        t_est = first_est.get(int(round(stamp * 1e6)))
        if t_est is None:
            continue
        chain = [t_img, t_est]
        for series in (det_t, goal_t, cmd_t):
            i = np.searchsorted(series, chain[-1], side='left')
            if i >= len(series):
                break
            chain.append(series[i])
        if len(chain) == 5:
            rows.append(chain)
    if not rows:
        return empty
    arr = np.array(rows)
    out = {k: arr[:, i + 1] - arr[:, i] for i, k in enumerate(PIPELINE_HOPS)}
    out['total'] = arr[:, -1] - arr[:, 0]
    return out


def pipeline_latencies_s(data: TrialData) -> np.ndarray:
    """
    Image-to-command latencies (s) from the bag times: image -> its resulting cmd_vel.

    The total of :func:`pipeline_hops_s` (image, estimate, detected, goal,
    cmd_vel). Until 2026-12-14 this took the first cmd_vel after the estimate,
    which could be a controller timer tick still driving the previous goal.
    """
    return pipeline_hops_s(data)['total']


def topic_rates_hz(data: TrialData, duration_s: float) -> dict[str, float]:
    """Return messages per second of simulated time, per topic."""
    if duration_s <= 0:
        return dict.fromkeys(data.topic_counts, 0.0)
    return {k: round(v / duration_s, 3) for k, v in sorted(data.topic_counts.items())}


def trial_duration_s(data: TrialData) -> Optional[float]:
    """Return the trial's duration stored in the bag (None: not stored, or unreadable)."""
    try:
        value = float(data.custom_data.get(DURATION_KEY, 'nan'))
    except ValueError:
        return None
    return value if math.isfinite(value) and value > 0 else None


def compute_summary(data: TrialData) -> dict:
    """
    Compute every summary.json figure from the trial data.

    Keys: scenario, strategy, duration_s, visible_fraction, longest_loss_s,
    loss_periods, observer_distance_m, localization_rmse_m, tracking_rmse_m,
    detected_fraction, pipeline_latency_ms (p50/p95/count), topic_counts,
    topic_rates_hz. Figures that cannot be computed are null. The ground-truth
    figures cover the trial's stored duration from the first sample, when the bag
    holds it.
    """
    obs, tgt = data.observer_truth, data.target_truth
    t0 = min([s.t_s[0] for s in (obs, tgt) if len(s)], default=0.0)
    limit = trial_duration_s(data)
    if limit is not None:
        obs, tgt = obs.until(t0 + limit), tgt.until(t0 + limit)
    t1 = max([s.t_s[-1] for s in (obs, tgt) if len(s)], default=0.0)
    duration_s = float(t1 - t0)
    visible_fraction = longest = None
    periods: list[tuple[float, float]] = []
    if data.scenario is not None and len(tgt) and len(obs):
        t, vis = visibility_samples(data.scenario, obs, tgt)
        visible_fraction = float(np.mean(vis))
        periods = loss_periods(t, vis)
        longest = max((b - a for a, b in periods), default=0.0)
    distance = (float(np.sum(np.hypot(*np.diff(obs.xy, axis=0).T))) if len(obs) > 1 else 0.0)
    lat = pipeline_latencies_s(data)
    latency = None
    if len(lat):
        latency = {'p50': round(float(np.percentile(lat, 50)) * 1e3, 3),
                   'p95': round(float(np.percentile(lat, 95)) * 1e3, 3),
                   'count': int(len(lat))}
    det = data.detected[1]
    return {
        'scenario': data.scenario.name if data.scenario is not None else None,
        'strategy': data.strategy or None,
        'duration_s': round(duration_s, 3),
        'visible_fraction': _round(visible_fraction),
        'longest_loss_s': _round(longest),
        'loss_periods': [[round(a - t0, 3), round(b - t0, 3)] for a, b in periods],
        'observer_distance_m': round(distance, 3),
        'localization_rmse_m': _round(_rmse(data.observer_pose, obs)),
        'tracking_rmse_m': _round(_rmse(data.target_estimate, tgt)),
        'detected_fraction': _round(float(np.mean(det)) if len(det) else None),
        'pipeline_latency_ms': latency,
        'topic_counts': dict(sorted(data.topic_counts.items())),
        'topic_rates_hz': topic_rates_hz(data, duration_s),
    }


def _round(value: Optional[float], digits: int = 4) -> Optional[float]:
    return None if value is None else round(float(value), digits)
