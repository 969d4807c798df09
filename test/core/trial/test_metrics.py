"""Trial metrics recomputed from a synthetic bag with known answers."""

import json
import math

import numpy as np
import pytest
from tracker_planner.commands import trial_report
from tracker_planner.trial.bag import BagExistsError, jazzy_typestore, SplitBagWriter
from tracker_planner.trial.metrics import (compute_summary, DURATION_KEY, load_trial,
                                           loss_periods, pipeline_hops_s, SCENARIO_KEY,
                                           STRATEGY_KEY, TrialData)
import yaml

SCENARIO = {
    'name': 'wall', 'workspace': [10.0, 10.0],
    'obstacles': [[[4.0, 4.0], [6.0, 4.0], [6.0, 6.0], [4.0, 6.0]]],
    'observer': {'start': [1.0, 5.0], 'radius': 0.2, 'max_speed': 1.0},
    'target': {'start': [9.0, 1.0], 'radius': 0.2, 'max_speed': 1.0,
               'motion': {'type': 'random', 'seed': 1}},
    'sensor': {'min_range': 0.0, 'max_range': 20.0},
}
RATE_HZ = 10.0
N = 101  # 10 s


def _odom(store, t_s, x, y, frame='map'):
    m = store.types
    sec = int(t_s)
    stamp = m['builtin_interfaces/msg/Time'](sec=sec, nanosec=int(round((t_s - sec) * 1e9)))
    header = m['std_msgs/msg/Header'](stamp=stamp, frame_id=frame)
    pose = m['geometry_msgs/msg/Pose'](
        position=m['geometry_msgs/msg/Point'](x=x, y=y, z=0.0),
        orientation=m['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=0.0, w=1.0))
    cov = np.zeros(36)
    cov[0] = cov[7] = 0.04
    pwc = m['geometry_msgs/msg/PoseWithCovariance'](pose=pose, covariance=cov)
    vec = m['geometry_msgs/msg/Vector3'](x=0.0, y=0.0, z=0.0)
    twc = m['geometry_msgs/msg/TwistWithCovariance'](
        twist=m['geometry_msgs/msg/Twist'](linear=vec, angular=vec), covariance=np.zeros(36))
    return m['nav_msgs/msg/Odometry'](header=header, child_frame_id='base_link', pose=pwc,
                                      twist=twc)


@pytest.fixture
def bag(tmp_path):
    """Return a bag: fixed observer at (1, 5), target going up x = 9 from y = 1 to y = 9."""
    return _write_bag(tmp_path / 'bag')


def _write_bag(path, **custom):
    store = jazzy_typestore()
    text = yaml.safe_dump(SCENARIO)
    w = SplitBagWriter(path, split_period_s=0.05,
                       custom_data={SCENARIO_KEY: text, STRATEGY_KEY: 'test_strategy',
                                    **custom})
    odom = 'nav_msgs/msg/Odometry'
    for topic in ('/observer/ground_truth', '/target/ground_truth', '/target/estimate'):
        w.add_topic(topic, odom)
    w.add_topic('/observer/pose', 'geometry_msgs/msg/PoseWithCovarianceStamped')
    for i in range(N):
        t = 100.0 + i / RATE_HZ
        y = 1.0 + 8.0 * i / (N - 1)
        t_ns = int(t * 1e9)
        w.write('/observer/ground_truth', t_ns,
                store.serialize_cdr(_odom(store, t, 1.0 + 0.01 * i, 5.0), odom))
        w.write('/target/ground_truth', t_ns, store.serialize_cdr(_odom(store, t, 9.0, y), odom))
        w.write('/target/estimate', t_ns,
                store.serialize_cdr(_odom(store, t, 9.3, y + 0.4), odom))
        o = _odom(store, t, 1.0 + 0.01 * i, 5.1)
        pws = store.types['geometry_msgs/msg/PoseWithCovarianceStamped'](
            header=o.header, pose=o.pose)
        w.write('/observer/pose', t_ns,
                store.serialize_cdr(pws, 'geometry_msgs/msg/PoseWithCovarianceStamped'))
    w.close()
    return path


def _expected_visible(ox, y):
    # Brute force: does the segment (ox, 5)-(9, y) pass through the box (4, 6)^2?
    xs = np.linspace(4.0, 6.0, 2001)
    ys = 5.0 + (y - 5.0) * (xs - ox) / (9.0 - ox)
    return not np.any((ys > 4.0) & (ys < 6.0))


def test_summary_matches_known_geometry(bag):
    data = load_trial(bag)
    assert data.scenario is not None and data.scenario.name == 'wall'
    s = compute_summary(data)
    ys = 1.0 + 8.0 * np.arange(N) / (N - 1)
    vis = np.array([_expected_visible(1.0 + 0.01 * i, y) for i, y in enumerate(ys)])
    assert s['strategy'] == 'test_strategy'
    assert s['duration_s'] == pytest.approx(10.0, abs=1e-6)
    assert s['visible_fraction'] == pytest.approx(vis.mean(), abs=0.02)
    lost_t = np.arange(N)[~vis] / RATE_HZ
    assert s['longest_loss_s'] == pytest.approx(lost_t[-1] - lost_t[0] + 0.1, abs=0.21)
    assert s['observer_distance_m'] == pytest.approx(1.0, abs=1e-6)
    assert s['localization_rmse_m'] == pytest.approx(0.1, abs=1e-6)
    assert s['tracking_rmse_m'] == pytest.approx(0.5, abs=1e-6)
    assert s['topic_counts'] == {'/observer/ground_truth': N, '/observer/pose': N,
                                 '/target/estimate': N, '/target/ground_truth': N}
    assert s['topic_rates_hz']['/target/ground_truth'] == pytest.approx(10.1, abs=0.01)


def test_summary_covers_the_stored_trial_duration_only(tmp_path):
    # The bag runs 10 s; the trial lasted 6 s: samples after 6 s (the nodes' stop) don't count.
    s = compute_summary(load_trial(_write_bag(tmp_path / 'bag', **{DURATION_KEY: '6.0'})))
    ys = 1.0 + 8.0 * np.arange(N) / (N - 1)
    vis = np.array([_expected_visible(1.0 + 0.01 * i, y) for i, y in enumerate(ys)])[:61]
    assert s['duration_s'] == pytest.approx(6.0, abs=1e-6)
    assert s['visible_fraction'] == pytest.approx(vis.mean(), abs=0.02)
    assert s['observer_distance_m'] == pytest.approx(0.6, abs=1e-6)
    full = compute_summary(load_trial(_write_bag(tmp_path / 'other', **{DURATION_KEY: 'x'})))
    assert full['duration_s'] == pytest.approx(10.0, abs=1e-6)


def test_pipeline_latency_follows_image_estimate_detected_goal_cmd_vel():
    # Image at 0 s; its estimate at 0.010 s; detected 0.011; goal 0.030; cmd_vel at 0.035.
    # The cmd_vel timer tick at 0.020 s (before the goal) must not count as the result.
    data = TrialData(
        scenario=None, strategy='', observer_truth=None, target_truth=None,
        observer_pose=None, target_estimate=None, target_estimate_cov=np.zeros((0, 2, 2)),
        plans=[], detected=(np.zeros(0), np.zeros(0, bool)), topic_counts={}, topic_types={},
        bag_times_s={'/observer/camera/image_raw': np.array([100.0]),
                     '/target/estimate': np.array([100.005, 100.010]),
                     '/target/detected': np.array([100.011]),
                     '/planner/goal': np.array([100.030]),
                     '/observer/cmd_vel': np.array([100.020, 100.035])},
        image_stamps_s=np.array([7.0]), estimate_stamps_s=np.array([6.95, 7.0]),
        custom_data={})
    hops = pipeline_hops_s(data)
    assert hops['image_to_estimate'] == pytest.approx([0.010])
    assert hops['estimate_to_detected'] == pytest.approx([0.001])
    assert hops['detected_to_goal'] == pytest.approx([0.019])
    assert hops['goal_to_cmd_vel'] == pytest.approx([0.005])
    assert hops['total'] == pytest.approx([0.035])


def test_loss_periods():
    t = np.arange(6.0)
    assert loss_periods(t, np.array([1, 0, 0, 1, 0, 1], bool)) == [(1.0, 3.0), (4.0, 5.0)]
    assert loss_periods(t, np.ones(6, bool)) == []
    assert loss_periods(t, np.array([1, 1, 1, 1, 0, 0], bool)) == [(4.0, 5.0)]


def test_bag_is_never_overwritten(bag):
    with pytest.raises(BagExistsError):
        SplitBagWriter(bag)


def test_trial_report_writes_summary_and_png(bag, tmp_path, capsys):
    out = tmp_path / 'report'
    assert trial_report.main([str(bag), '--out', str(out)]) == 0
    summary = json.loads((out / 'summary.json').read_text())
    assert summary['scenario'] == 'wall'
    assert math.isfinite(summary['visible_fraction'])
    png = (out / 'trial.png').read_bytes()
    assert png[:8] == b'\x89PNG\r\n\x1a\n' and len(png) > 10_000
    assert 'visible fraction' in capsys.readouterr().out


def test_trial_report_rejects_non_bag(tmp_path, capsys):
    assert trial_report.main([str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and 'not a rosbag2 folder' in err[0]


def test_animation_writes_a_gif(bag, tmp_path):
    from tracker_planner.trial.plot import animate_trial
    path = animate_trial(load_trial(bag), tmp_path / 'trial.gif', n_frames=3)
    data = (tmp_path / 'trial.gif').read_bytes()
    assert path and data[:6] in (b'GIF89a', b'GIF87a') and data.count(b'\x2c') >= 3


def test_trial_report_takes_the_scenario_for_foreign_bags(tmp_path, capsys):
    store = jazzy_typestore()
    path = tmp_path / 'foreign'
    w = SplitBagWriter(path)  # like `ros2 bag record`: no custom_data
    odom = 'nav_msgs/msg/Odometry'
    for topic in ('/observer/ground_truth', '/target/ground_truth'):
        w.add_topic(topic, odom)
    for i in range(11):
        t = 5.0 + i * 0.1
        w.write('/observer/ground_truth', int(t * 1e9),
                store.serialize_cdr(_odom(store, t, 1.0, 5.0), odom))
        w.write('/target/ground_truth', int(t * 1e9),
                store.serialize_cdr(_odom(store, t, 9.0, 5.0), odom))
    w.close()
    scenario = tmp_path / 'wall.yaml'
    scenario.write_text(yaml.safe_dump(SCENARIO))
    assert trial_report.main([str(path), '--no-plot']) == 0
    assert json.loads((tmp_path / 'summary.json').read_text())['visible_fraction'] is None
    assert 'pass --scenario' in capsys.readouterr().err
    assert trial_report.main([str(path), '--no-plot', '--scenario', str(scenario)]) == 0
    summary = json.loads((tmp_path / 'summary.json').read_text())
    assert summary['scenario'] == 'wall' and summary['visible_fraction'] == 0.0  # box between
    assert summary['longest_loss_s'] == pytest.approx(1.0)
