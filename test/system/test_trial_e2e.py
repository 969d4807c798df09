"""
End to end: a short full trial over DDS, every node its own process.

It runs run_trial on an easy scenario (an open room, a slow target next to the
observer), then checks the bag (every topic at its rate, readable by rosbags
with the Jazzy type store and by the mcap library), the summary (the observer
moved, the target stayed visible at least VISIBLE_AT_LEAST of the time), and
that no process is left running. Skipped while a node executable is missing.
"""

import json
import os
import subprocess
import sys

import pytest
from tracker_planner.trial.bag import iter_raw, jazzy_typestore
from tracker_planner.trial.metrics import EXPECTED_TOPICS
from tracker_planner.trial.wiring import load_trial_config, missing_executables
import yaml

DURATION_S = 15.0
VISIBLE_AT_LEAST = 0.8
#: Nominal rate of each topic (Hz of simulated time, from the params files and the sim_node
#: overrides in config/trial.yaml: /clock 50 Hz, odometry and ground truth 25 Hz).
NOMINAL_HZ = {
    '/clock': 50.0, '/observer/odom': 25.0, '/target/odom': 25.0,
    '/observer/ground_truth': 25.0, '/target/ground_truth': 25.0,
    '/observer/camera/image_raw': 10.0, '/observer/camera/scan': 10.0,
    '/observer/drive/cmd_vel': 20.0, '/target/drive/cmd_vel': 20.0,
    '/observer/cmd_vel': 10.0, '/target/cmd_vel': 10.0,
    '/observer/pose': 10.0, '/target/estimate': 10.0, '/target/detected': 10.0,
    '/planner/goal': 2.0, '/planner/plan': 2.0, '/planner/score': 2.0,
    '/diagnostics': 2.0, '/gui/markers': 5.0,
}
#: Least share of the nominal rate. sim_node publishes /clock, odometry and ground
#: truth at most once per wall-clock tick, so on a loaded 2-core machine these come
#: at a fraction of nominal (17 of 50 Hz measured at load average 36); the camera
#: runs on simulated time and the rest follow it.
MIN_SHARE = {'/clock': 0.3, '/observer/odom': 0.25, '/target/odom': 0.25,
             '/observer/ground_truth': 0.25, '/target/ground_truth': 0.25,
             '/observer/drive/cmd_vel': 0.4, '/target/drive/cmd_vel': 0.4,
             '/observer/pose': 0.5}
MIN_RATE_HZ = {t: hz * MIN_SHARE.get(t, 0.7) for t, hz in NOMINAL_HZ.items()}

EASY = """
name: easy
workspace: [12.0, 9.0]
obstacles:
  - [[9.0, 6.5], [10.5, 6.5], [10.5, 7.5], [9.0, 7.5]]
landmarks:
  - {id: 1, position: [0.3, 0.3]}
  - {id: 2, position: [6.0, 0.3]}
  - {id: 3, position: [11.7, 0.3]}
  - {id: 4, position: [11.7, 4.5]}
  - {id: 5, position: [11.7, 8.7]}
  - {id: 6, position: [6.0, 8.7]}
  - {id: 7, position: [0.3, 8.7]}
  - {id: 8, position: [0.3, 4.5]}
observer: {start: [3.0, 3.0], radius: 0.25, max_speed: 0.6, heading: 0.0,
           max_accel: 0.8, max_turn_rate: 1.6}
target:
  radius: 0.25
  max_speed: 0.3
  max_accel: 0.8
  max_turn_rate: 1.6
  motion: {type: waypoints, speed: 0.3, points: [[4.5, 3.0], [7.5, 3.0], [7.5, 5.0]]}
sensor: {min_range: 0.3, max_range: 6.0}
stage_period: 0.5
stages: 60
"""


def _missing():
    return missing_executables(load_trial_config()['nodes'])


def _alive(pid):
    try:
        with open(f'/proc/{pid}/stat', encoding='utf-8') as stream:
            return stream.read().split(')')[-1].split()[0] != 'Z'
    except OSError:
        return False


def _run_trial(*args, timeout_s=150):
    env = dict(os.environ)
    env.pop('ROS_DOMAIN_ID', None)  # run_trial must pick its own
    return subprocess.run([sys.executable, '-m', 'tracker_planner.commands.run_trial', *args],
                          capture_output=True, text=True, timeout=timeout_s, env=env)


def test_existing_output_folder_is_refused_before_anything_starts(tmp_path):
    out = tmp_path / 'out'
    out.mkdir()
    (out / 'keep.txt').write_text('x')
    res = _run_trial('--out', str(out), timeout_s=60)
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and 'exists already' in lines[0] and '--overwrite' in lines[0]
    assert sorted(os.listdir(out)) == ['keep.txt']


def test_unwritable_output_folder_is_refused(tmp_path):
    res = _run_trial('--out', '/proc/no/such/trial', timeout_s=60)
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and 'not writable' in lines[0]


@pytest.mark.timeout(200)
def test_full_trial_records_every_topic_and_cleans_up(tmp_path):
    assert not _missing(), f'node executables missing: {_missing()}'
    scenario = tmp_path / 'easy.yaml'
    scenario.write_text(EASY)
    out = tmp_path / 'trial'
    res = _run_trial('--scenario', str(scenario), '--strategy', 'max_escape_time',
                     '--duration', str(DURATION_S), '--seed', '3', '--out', str(out))
    assert res.returncode == 0, res.stderr[-3000:]
    assert 'visible fraction' in res.stdout
    summary = json.loads((out / 'summary.json').read_text())
    assert (out / 'trial.png').read_bytes()[:4] == b'\x89PNG'

    # No process left behind: every pid run_trial started is gone.
    pids = summary['trial']['pids']
    assert len(pids) >= 11
    assert not [p for p in pids if _alive(p)]

    # Every topic at its rate (simulated time), in a rosbag2 v9 MCAP.
    # The bag covers the whole trial: sim_node starts paused, run_trial unpauses it once the
    # recorder subscribes to every topic, and sim_node then waits until each of its publishers
    # is matched in DDS with every subscription in the graph (the recorder's too) before the
    # first /clock. (Before that, late DDS matching cut 1-2 s off the start of the bag.)
    assert summary['duration_s'] >= DURATION_S - 0.5
    rates = summary['topic_rates_hz']
    slow = {t: rates.get(t, 0.0) for t, hz in MIN_RATE_HZ.items() if rates.get(t, 0.0) < hz}
    assert not slow, f'topics below their rate: {slow}'
    assert set(EXPECTED_TOPICS) <= set(rates)

    # The bag reads back through rosbags with the Jazzy type store ...
    from rosbags.rosbag2 import Reader
    store = jazzy_typestore()
    decoded = {}
    info = yaml.safe_load((out / 'bag' / 'metadata.yaml').read_text())
    info = info['rosbag2_bagfile_information']
    assert info['version'] == 9 and info['storage_identifier'] == 'mcap'
    assert info['message_count'] == sum(summary['topic_counts'].values())
    with Reader(out / 'bag') as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        for conn, _, raw in reader.messages():
            if conn.topic not in decoded:
                decoded[conn.topic] = store.deserialize_cdr(raw, conn.msgtype)
    assert set(EXPECTED_TOPICS) <= set(decoded)
    assert {t: types[t] for t in EXPECTED_TOPICS} == EXPECTED_TOPICS
    assert decoded['/observer/ground_truth'].header.frame_id == 'map'
    assert decoded['/observer/camera/image_raw'].encoding == 'rgb8'
    # ... and through the mcap library (iter_raw), with the same counts.
    counts = {}
    for topic, _, _, _ in iter_raw(out / 'bag'):
        counts[topic] = counts.get(topic, 0) + 1
    assert counts == summary['topic_counts']

    # The image -> cmd_vel chain ran under SCHED_RR where the system allows it, else
    # run_trial said why (and the nodes kept the normal scheduler).
    usage = summary['trial']['usage']
    chain = {n.fqn: n.rt_priority for n in load_trial_config()['nodes'] if n.rt_priority}
    if _realtime_allowed():
        assert 'SCHED_RR for' in res.stderr
        assert {f: usage[f]['rt_priority'] for f in chain if f in usage} == \
            {f: p for f, p in chain.items() if f in usage}
        assert all(usage[f]['rt_priority'] == 0 for f in usage if f not in chain)
    else:
        assert 'no real-time scheduling' in res.stderr

    # The observer moved and kept the target in sight on this easy scenario.
    assert summary['observer_distance_m'] > 0.5
    assert summary['visible_fraction'] >= VISIBLE_AT_LEAST
    assert summary['tracking_rmse_m'] is not None and summary['tracking_rmse_m'] < 1.0


def _realtime_allowed() -> bool:
    """Return True if this machine lets a process take SCHED_RR (tried in a child)."""
    probe = 'import os; os.sched_setscheduler(0, os.SCHED_RR, os.sched_param(14))'
    return subprocess.run([sys.executable, '-c', probe], capture_output=True).returncode == 0


def test_set_realtime_covers_every_thread_or_says_why():
    from tracker_planner.trial.realtime import set_normal as _set_normal, set_realtime
    assert 'cannot list its threads' in (set_realtime(2**22 + 12345, 5) or '')
    code = 'import threading, time; threading.Thread(target=time.sleep, args=(30,)).start(); ' \
           'print(1, flush=True); time.sleep(30)'
    child = subprocess.Popen([sys.executable, '-c', code], stdout=subprocess.PIPE, text=True)
    try:
        assert child.stdout.readline().strip() == '1'
        problem = set_realtime(child.pid, 7)
        tids = [int(t) for t in os.listdir(f'/proc/{child.pid}/task')]
        assert len(tids) >= 2
        policies = {os.sched_getscheduler(t) for t in tids}
        if problem is None:
            assert policies == {os.SCHED_RR}
            assert {os.sched_getparam(t).sched_priority for t in tids} == {7}
            _set_normal(child.pid)
            assert {os.sched_getscheduler(t) for t in tids} == {os.SCHED_OTHER}
        else:
            assert not _realtime_allowed() and policies == {os.SCHED_OTHER}
    finally:
        child.kill()
        child.wait()


MAP_FREE_DURATION_S = 8.0


@pytest.mark.timeout(200)
def test_map_free_trial_plans_and_keeps_clear_on_the_scan(tmp_path):
    """run_trial --map scan: planner and controller plan on the scan; the world is unchanged."""
    assert not _missing(), f'node executables missing: {_missing()}'
    scenario = tmp_path / 'easy.yaml'
    scenario.write_text(EASY)
    out = tmp_path / 'trial'
    res = _run_trial('--scenario', str(scenario), '--strategy', 'reach_guard', '--map', 'scan',
                     '--duration', str(MAP_FREE_DURATION_S), '--seed', '4', '--out', str(out))
    assert res.returncode == 0, res.stderr[-3000:]
    logs = out / 'logs'
    assert 'map scan' in (logs / 'planner_node.log').read_text()
    assert 'keep-clear on the scan' in (logs / 'controller_node.log').read_text()
    summary = json.loads((out / 'summary.json').read_text())
    assert summary['map'] == 'scan'
    # The map the observer built, rebuilt from the bag's scans and poses for trial.png:
    # it has seen free space, and some of the room is still unknown after 8 s.
    built = summary['observer_map']
    assert built['scans'] > 0.5 * 10.0 * MAP_FREE_DURATION_S
    assert 0.05 < built['known_free_fraction'] < 0.95
    assert (out / 'trial.png').read_bytes()[:4] == b'\x89PNG'
    # The observer moved on what it had seen and kept the slow target in sight.
    assert summary['observer_distance_m'] > 0.5
    assert summary['visible_fraction'] >= VISIBLE_AT_LEAST
    assert not [p for p in summary['trial']['pids'] if _alive(p)]
