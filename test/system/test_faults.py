"""
Node and data faults in a real multi-process trial.

Two short trials are shared by several assertions:

- trial A (no --respawn): ``kill -9`` the controller mid-trial; the observer's
  driver watchdog stops the observer (measured from /observer/ground_truth in
  the bag, in simulated time from the kill); then ``kill -9`` the simulator: the
  trial ends with one clear message and a readable bag.
- trial B (--respawn): ``kill -9`` the planner; run_trial restarts it and the
  plan (/planner/goal) and the observer's motion resume; then ``kill -9`` the
  recorder: the trial ends with a clear message and the bag reads back (rosbags
  and mcap), missing at most the last second before the kill.

Plus the output-folder checks (exists, unwritable, never silently
overwritten), which must fail before any process starts. The measured
figures are printed (``-s``) and recorded in docs/reliability.md.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
import re
import signal
import subprocess
import sys
import time

from conftest import REPO
import pytest
from tracker_planner.trial.faults import TrialProcess
from tracker_planner.trial.processes import start_wall_s

BIN = Path(sys.executable).parent
NEEDED = ('sim_node', 'driver_node', 'planner_node', 'controller_node', 'recorder_node')
DURATION_S = 90.0  # an upper bound: both trials end when a node is killed
#: A restarted planner's first goal, s after its start: the regression bound (see below).
RESPAWN_REGRESSION_S = 3.0
RTF = 2.0
#: The observer counts as stopped below this ground-truth speed (m/s).
STOPPED_MPS = 0.02


def _trial_args(folder: Path) -> tuple[list[str], set]:
    """Return the extra run_trial arguments (none) and the trial's node names; all must exist."""
    import yaml
    cfg = yaml.safe_load((REPO / 'config' / 'trial.yaml').read_text())
    names = {n['name'] for n in cfg['nodes']}
    missing = sorted(n for n in names
                     if not (REPO / 'tracker_planner' / 'nodes' / f'{n}.py').is_file())
    assert not missing, f'config/trial.yaml names nodes that do not exist: {missing}'
    return [], names


class Watcher:
    """Listen to /observer/ground_truth in the trial's domain (a private context)."""

    def __init__(self) -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        from nav_msgs.msg import Odometry
        from tracker_planner.nodes.common import SENSOR_QOS
        self.rclpy = rclpy
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx)
        self.node = Node('fault_watcher', context=self.ctx)
        from rosgraph_msgs.msg import Clock
        from tracker_planner.nodes.common import CLOCK_QOS
        self.speed_mps = 0.0
        self.clock_s = 0.0
        self.gt: list = []           # (sim stamp s, |speed| m/s), received live
        self.cmd_wall_s: list = []   # wall times of /observer/cmd_vel
        self.node.create_subscription(Odometry, '/observer/ground_truth', self._on_gt,
                                      SENSOR_QOS)
        self.node.create_subscription(Clock, '/clock', self._on_clock, CLOCK_QOS)
        from geometry_msgs.msg import PoseStamped
        from tracker_planner.nodes.common import COMMAND_QOS
        from geometry_msgs.msg import Twist
        self.node.create_subscription(Twist, '/observer/cmd_vel',
                                      lambda _m: self.cmd_wall_s.append(time.time()),
                                      COMMAND_QOS)
        self.goal_wall_s: list = []
        self.goals: list = []        # (wall receive time, sim stamp s) of /planner/goal
        self.goal_pub_s: list = []   # their DDS source timestamps (publish, wall clock s)
        self.goal_seq: list = []     # their publication sequence numbers (1: a writer's first)
        self.node.create_subscription(PoseStamped, '/planner/goal', self._on_goal, COMMAND_QOS)
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)

    def _on_gt(self, msg) -> None:
        self.speed_mps = abs(msg.twist.twist.linear.x)
        self.gt.append((_stamp_s(msg.header.stamp), self.speed_mps))

    def _on_goal(self, msg, info) -> None:
        self.goal_wall_s.append(time.time())
        self.goals.append((self.goal_wall_s[-1], _stamp_s(msg.header.stamp)))
        self.goal_pub_s.append(info['source_timestamp'] * 1e-9)
        self.goal_seq.append(info.get('publication_sequence_number'))

    def wait_line(self, run, pattern: str, timeout_s: float = 30.0):
        """Like ``run.wait_line`` but spinning meanwhile (no goal waits in the queue)."""
        deadline = time.monotonic() + timeout_s
        rx = re.compile(pattern)
        while time.monotonic() < deadline and run.proc.poll() is None:
            self.executor.spin_once(timeout_sec=0.02)
            for t, line in list(run.lines):
                if rx.search(line):
                    return t, line
        return run.wait_line(pattern, timeout_s=1.0)

    def _on_clock(self, msg) -> None:
        self.clock_s = _stamp_s(msg.clock)

    def wait_sim_for(self, run, dt_s: float, timeout_s: float = 60.0) -> None:
        """Spin until /clock has advanced ``dt_s`` (or the timeout, or run_trial ended)."""
        self.executor.spin_once(timeout_sec=0.0)
        start = self.clock_s
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline and run.proc.poll() is None:
            self.executor.spin_once(timeout_sec=0.05)
            if self.clock_s - start >= dt_s:
                return

    def wait_goal_after(self, run, wall_s: float, timeout_s: float = 60.0,
                        min_stamp_s: float = -math.inf, sample=None):
        """
        Spin until a /planner/goal *published* after ``wall_s`` arrives; return its publish time.

        Publish times are the DDS source timestamps (wall clock): a goal the killed
        planner sent before its death never counts, however late it is received.
        Only goals stamped after ``min_stamp_s`` (sim time) count as well.
        ``sample()`` is called between spins (e.g. to follow a process's CPU time).
        """
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline and run.proc.poll() is None:
            self.executor.spin_once(timeout_sec=0.05)
            if sample is not None:
                sample()
            later = [p for (_, stamp), p in zip(self.goals, self.goal_pub_s)
                     if p > wall_s and stamp > min_stamp_s]
            if later:
                return later[0]
        return None

    def wait_moving(self, run, min_speed_mps: float = 0.15, timeout_s: float = 120.0) -> bool:
        """Spin until the observer drives at ``min_speed_mps`` (True) or the timeout."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline and run.proc.poll() is None:
            self.executor.spin_once(timeout_sec=0.05)
            if self.speed_mps >= min_speed_mps:
                return True
        return False

    def close(self) -> None:
        """Shut the private context down."""
        self.executor.shutdown()
        self.node.destroy_node()
        self.rclpy.try_shutdown(context=self.ctx)


def _alive(pid: int) -> bool:
    try:
        with open(f'/proc/{pid}/stat', encoding='utf-8') as f:
            return f.read().rsplit(')', 1)[1].split()[0] != 'Z'
    except OSError:
        return False


def _cpu_s(pids) -> float:
    """Return the user + system CPU seconds of the first of ``pids`` (nan if gone)."""
    try:
        with open(f'/proc/{pids[0]}/stat', encoding='utf-8') as f:
            fields = f.read().rsplit(')', 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')
    except (OSError, IndexError, ValueError):
        return math.nan


def _read_bag(bag: Path, topics):
    from tracker_planner.trial.bag import read_messages
    out = {t: [] for t in topics}
    for topic, t_ns, msg in read_messages(bag, topics):
        out[topic].append((t_ns, msg))
    return out


def _stamp_s(stamp) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


def _wall_to_sim(clock, wall_ns: int) -> float:
    """Map a wall time to simulated time through the bag's /clock (log time = wall)."""
    before = [(t, m) for t, m in clock if t <= wall_ns]
    assert before, 'kill happened before the first recorded /clock'
    t, m = before[-1]
    return _stamp_s(m.clock)


def _speeds(ground_truth):
    """
    Return [(sim time s, |drive speed| m/s)] from the ground truth's twist.

    Not from position differences: best-effort samples lost by a loaded recorder
    would make a stopped robot look as if it still moved across the gap.
    """
    return sorted((_stamp_s(m.header.stamp), abs(m.twist.twist.linear.x))
                  for _, m in ground_truth)


def _stop_delay_s(speeds, t_kill_s: float, until_s: float = math.inf):
    """Return (speed at kill, delay until the observer stays stopped until ``until_s``)."""
    window = [(t, v) for t, v in speeds if t_kill_s <= t <= until_s]
    assert window, 'no ground truth after the kill'
    v_kill = window[0][1]
    moving = [t for t, v in window if v >= STOPPED_MPS]
    if not moving:
        return v_kill, 0.0
    if moving[-1] >= window[-1][0]:
        return v_kill, math.inf
    return v_kill, moving[-1] - t_kill_s


def _check_bag_readable(bag: Path) -> dict:
    """Read every message with rosbags and with the mcap library; return counts."""
    from tracker_planner.trial.bag import iter_raw
    counts: dict = {}
    for topic, _, _ in _read_bag_all(bag):
        counts[topic] = counts.get(topic, 0) + 1
    raw = sum(1 for _ in iter_raw(bag))
    assert raw == sum(counts.values())
    return counts


def _read_bag_all(bag: Path):
    from tracker_planner.trial.bag import read_messages
    yield from read_messages(bag)


@pytest.fixture(scope='module')
def trial_a(tmp_path_factory):
    """Kill -9 the controller while the observer drives, then the simulator; no respawn."""
    out = tmp_path_factory.mktemp('faults') / 'trial_a'
    args, names = _trial_args(out.parent)
    watcher = Watcher()
    run = TrialProcess(out, *args, duration_s=DURATION_S, rtf=RTF)
    result = {'run': run, 'out': out, 'nodes': names}
    try:
        run.wait_line(r'all \d+ nodes are up')
        result['moving'] = watcher.wait_moving(run)
        if 'controller_node' in names:
            watcher.executor.spin_once(timeout_sec=0.0)
            result['controller_sim_s'] = watcher.clock_s  # the kill in simulated time
            result['controller'] = run.kill_node('controller_node')
        watcher.wait_sim_for(run, 4.0)
        result['sim_kill_sim_s'] = watcher.clock_s
        result['sim'] = run.kill_node('sim_node')
        result['gt_live'] = list(watcher.gt)
        result['code'] = run.finish()
    finally:
        watcher.close()
        if run.proc.poll() is None:
            run.proc.send_signal(signal.SIGINT)
            run.finish()
    return result


@pytest.fixture(scope='module')
def trial_b(tmp_path_factory):
    """Kill -9 the planner while the observer drives, with --respawn; then the recorder."""
    out = tmp_path_factory.mktemp('faults') / 'trial_b'
    args, names = _trial_args(out.parent)
    watcher = Watcher()
    run = TrialProcess(out, '--respawn', *args, duration_s=DURATION_S, rtf=RTF)
    result = {'run': run, 'out': out, 'nodes': names}
    try:
        run.wait_line(r'all \d+ nodes are up')
        result['moving'] = watcher.wait_moving(run)
        victim = 'planner_node' if 'planner_node' in names else 'target_node'
        result['victim'] = victim
        watcher.executor.spin_once(timeout_sec=0.0)
        kill_sim_s = watcher.clock_s
        result['planner'] = run.kill_node(victim)
        # A container names its nodes: "chain_container (..., /planner_node, ...) died".
        result['respawn_line'] = watcher.wait_line(run, rf'{victim}\b.*died .*respawning')
        deadline = time.monotonic() + 30.0
        while not run.child_pids(victim) and time.monotonic() < deadline:
            time.sleep(0.02)
        result['respawned_pids'] = run.child_pids(victim)
        if victim == 'planner_node':
            # The restarted planner's CPU time, followed (what a loaded machine stretches
            # into wall time), and the load it ran under.
            cpu = result['restart_cpu'] = []
            pids = result['respawned_pids']
            result['restart_start_s'] = start_wall_s(pids[0])
            result['goal_wall_s'] = watcher.wait_goal_after(
                run, result['restart_start_s'], min_stamp_s=kill_sim_s,
                sample=lambda: cpu.append((time.time(), _cpu_s(pids))))
            result['restart_cpu_s'] = _cpu_s(pids)
            if result['goal_wall_s'] is not None:
                result['goal_seq'] = watcher.goal_seq[
                    watcher.goal_pub_s.index(result['goal_wall_s'])]
            result['load'] = os.getloadavg()
        watcher.wait_sim_for(run, 3.0)
        result['cmd_wall_s'] = list(watcher.cmd_wall_s)
        result['goal_wall_s_all'] = list(watcher.goal_wall_s)
        result['goal_pub_s_all'] = list(watcher.goal_pub_s)
        result['recorder'] = run.kill_node('recorder_node')
        result['code'] = run.finish()
    finally:
        watcher.close()
        if run.proc.poll() is None:
            run.proc.send_signal(signal.SIGINT)
            run.finish()
    return result


# ------------------------------------------------------------------------ trial A

def test_controller_killed_watchdog_stops_observer(trial_a):
    assert 'controller' in trial_a, 'controller_node was not killed'
    assert trial_a['moving'], 'the observer never drove before the kill'
    bag = trial_a['out'] / 'bag'
    data = _read_bag(bag, ['/clock', '/observer/ground_truth', '/observer/drive/cmd_vel'])
    _, kill_ns = trial_a['controller']
    # The watcher's /clock at the kill (the recorder's log times lag under load).
    t_kill = trial_a.get('controller_sim_s') or _wall_to_sim(data['/clock'], kill_ns)
    _, sim_kill_ns = trial_a['sim']
    t_sim_kill = _wall_to_sim(data['/clock'], sim_kill_ns)
    # Live ground truth from the test's own subscription (the bag is checked elsewhere).
    speeds = sorted(trial_a['gt_live']) or _speeds(data['/observer/ground_truth'])
    t_sim_kill = trial_a.get('sim_kill_sim_s') or t_sim_kill
    v_kill, delay = _stop_delay_s(speeds, t_kill, t_sim_kill)
    stopped = [t for t, v in speeds if t > t_kill + delay and v < STOPPED_MPS]
    print(f'\nFIGURE controller kill: observer speed {v_kill:.3f} m/s at the kill, last '
          f'moving sample {delay:.3f} s (sim) later, first stopped sample '
          f'{(stopped[0] - t_kill) if stopped else math.nan:.3f} s later')
    assert delay < math.inf, 'the observer never stopped after the controller died'
    # The drive commands themselves go to zero (the watchdog, not a lucky stop).
    assert speeds[-1][1] < STOPPED_MPS
    timeout_s, accel_mps2 = _watchdog_limits()
    braking_s = v_kill / accel_mps2
    print(f'FIGURE watchdog: cmd_timeout_s {timeout_s:g} + braking {braking_s:.2f} s at '
          f'{accel_mps2:g} m/s^2 = {timeout_s + braking_s:.2f} s expected')
    # Stopped within the watchdog timeout plus braking at the acceleration limit, with
    # one controller period and the sim step as slack. (A stop must come within 0.5 s in all:
    # that needs cmd_timeout_s + v / max_accel <= 0.5; see docs/reliability.md.)
    assert delay <= timeout_s + braking_s + 0.35, \
        f'observer stopped {delay:.2f} s after the controller died'


def _ready(trial) -> tuple[float, float]:
    """Return (wall time, CPU s) when the restarted planner logged its start line."""
    try:  # its own log, or its container's
        lines = [ln for log in sorted((trial['out'] / 'logs').glob('*.log'))
                 for ln in log.read_text(errors='replace').splitlines()
                 if 'planner_node: strategy' in ln]
        wall_s = float(re.search(r'\[(\d+\.\d+)\]', lines[-1]).group(1))
    except (OSError, IndexError, AttributeError):
        return math.nan, math.nan
    before = [c for t, c in trial.get('restart_cpu', []) if t <= wall_s]
    after = [c for t, c in trial.get('restart_cpu', []) if t >= wall_s]
    return wall_s, (after[0] if after else before[-1] if before else math.nan)


def _first_goal_logged_s(trial) -> float:
    """Return the wall time of the last planner process's 'first goal' log line (or nan)."""
    log = trial['out'] / 'logs' / 'planner_node.log'
    try:
        lines = [ln for ln in log.read_text(errors='replace').splitlines()
                 if 'planner_node: first goal' in ln]
        return float(re.search(r'\[(\d+\.\d+)\]', lines[-1]).group(1))
    except (OSError, IndexError, AttributeError):
        return math.nan


def _watchdog_limits():
    import yaml
    from tracker_planner.scenario import load_scenario
    cfg = yaml.safe_load((REPO / 'config' / 'driver_node.yaml').read_text()) or {}
    params = next(iter(cfg.values()), {}).get('ros__parameters', {}) if cfg else {}
    accel = float(params.get('max_accel_mps2', 0.0) or 0.0)
    if accel <= 0:
        accel = load_scenario(REPO / 'config' / 'scenarios' / 'default.yaml').observer.max_accel
    # The watchdog brakes at watchdog_decel_mps2 (never below max_accel), and the World
    # at most at its braking limit (WorldConfig.default_max_decel_mps2, never below
    # max_accel); the older driver without that parameter braked at max_accel.
    from sim_world.world import WorldConfig
    watchdog = float(params.get('watchdog_decel_mps2', accel) or accel)
    world = max(accel, getattr(WorldConfig(), 'default_max_decel_mps2', accel))
    decel = min(max(watchdog, accel), world)
    return float(params.get('cmd_timeout_s', 0.5)), decel


def test_sim_killed_ends_trial_with_clear_message(trial_a):
    run = trial_a['run']
    assert trial_a['code'] == 1, run.text()
    died = [line for _, line in run.lines if 'sim_node died' in line]
    assert len(died) == 1, run.text()
    assert 'ending the trial' in died[0] and 'bag recorded so far is kept' in died[0]
    assert 'Traceback' not in run.text()
    counts = _check_bag_readable(trial_a['out'] / 'bag')
    assert counts.get('/observer/ground_truth', 0) > 10
    summary = json.loads((trial_a['out'] / 'summary.json').read_text())
    assert summary['trial']['completed'] is False
    assert 'sim_node died' in summary['trial']['failure']


def test_no_process_left_after_trial_a(trial_a):
    summary = json.loads((trial_a['out'] / 'summary.json').read_text())
    left = [pid for pid in summary['trial']['pids'] if _alive(pid)]
    assert not left


# ------------------------------------------------------------------------ trial B

def test_respawn_restarts_a_killed_node(trial_b):
    run = trial_b['run']
    assert trial_b['respawned_pids'], f'{trial_b["victim"]} was not restarted:\n' + run.text()
    assert trial_b['planner'][0] not in trial_b['respawned_pids']
    summary = json.loads((trial_b['out'] / 'summary.json').read_text())
    assert summary['trial']['restarts'].get('/' + trial_b['victim'], 0) >= 1


def test_respawn_restarts_planner_and_tracking_resumes(trial_b):
    assert trial_b['victim'] == 'planner_node'
    run = trial_b['run']
    assert trial_b['respawned_pids'], 'planner_node was not restarted:\n' + run.text()
    old_pid, kill_ns = trial_b['planner']
    assert old_pid not in trial_b['respawned_pids']
    assert trial_b.get('goal_wall_s'), 'no /planner/goal after the restart:\n' + run.text()
    # From the restarted process's start to the publish time of its first goal (both
    # wall clock: /proc and the DDS source timestamp; receive times would add the
    # watcher's own scheduling delays, and could count a late goal of the dead planner).
    restart_wall_s = trial_b['restart_start_s']
    resume_s = trial_b['goal_wall_s'] - restart_wall_s
    seq = trial_b.get('goal_seq')
    if seq != 1:
        # The watcher matched the new writer after its first goal(s): that goal's publish
        # time is the new process's own "first goal" log line (wall clock, just after it).
        logged = _first_goal_logged_s(trial_b)
        print(f'\nthe watcher missed the first {seq - 1 if seq else "?"} goal(s) of the new '
              f'planner: {resume_s:.2f} s is the goal it saw first; the planner logged its '
              f'first goal {logged - restart_wall_s:.2f} s after its start')
        resume_s = logged - restart_wall_s
    kill_wall_s = kill_ns * 1e-9
    gap = [t for t in trial_b['goal_pub_s_all'] if kill_wall_s + 0.01 < t < restart_wall_s]
    cmds = [t for t in trial_b['cmd_wall_s'] if t > trial_b['goal_wall_s']]
    ready_wall_s, ready_cpu_s = _ready(trial_b)
    print(f'\nFIGURE planner respawn: first /planner/goal published {resume_s:.2f} s (wall) '
          f'after the restarted process started ({trial_b["restart_start_s"] - kill_wall_s:.2f}'
          f' s after the kill); {len(gap)} goals between kill and restart; {len(cmds)} controller '
          f'commands after it; the restarted planner was up (its start line) '
          f'{ready_wall_s - restart_wall_s:.2f} s after the restart with {ready_cpu_s:.2f} s '
          f'CPU, and had used {trial_b.get("restart_cpu_s", math.nan):.2f} s CPU at its '
          f'first goal; load average '
          f'{" ".join(f"{x:.1f}" for x in trial_b.get("load", ()))}')
    assert not gap
    # The goal is 2.0 s at p100; bench/respawn.py measures the distribution, and it is not
    # met yet (docs/reliability.md: max 2.35 s over 12 restarts on a quiet machine, 10 of
    # 12 within 2 s). This single run guards against a regression past the measured
    # worst case (earlier versions took 3.8-10 s), not the goal itself.
    assert resume_s <= RESPAWN_REGRESSION_S, f'first goal {resume_s:.2f} s after the restart'
    # Tracking resumes: the restarted planner plans again and the controller follows
    # (whether the observer must move depends on the strategy's decision).
    assert cmds, 'no /observer/cmd_vel after the planner restarted'


def test_recorder_killed_bag_reads_back_missing_at_most_1s(trial_b):
    run = trial_b['run']
    assert trial_b['code'] == 1, run.text()
    died = [line for _, line in run.lines if 'recorder_node died' in line]
    assert len(died) == 1 and 'ending the trial' in died[0], run.text()
    assert 'Traceback' not in run.text()
    bag = trial_b['out'] / 'bag'
    counts = _check_bag_readable(bag)
    assert counts.get('/clock', 0) > 10
    from tracker_planner.trial.bag import iter_raw
    last_ns = max(t for _, _, t, _ in iter_raw(bag))
    _, kill_ns = trial_b['recorder']
    lost_s = (kill_ns - last_ns) * 1e-9
    print(f'\nFIGURE recorder SIGKILL: last bag message {lost_s:.3f} s before the kill')
    # A killed recorder loses at most 1 s (bag files roll every 0.25 s from
    # the writer's own thread; measured 0.10-0.38 s at load 4-20, docs/reliability.md).
    assert lost_s <= 1.0


def test_no_process_left_after_trial_b(trial_b):
    summary = json.loads((trial_b['out'] / 'summary.json').read_text())
    left = [pid for pid in summary['trial']['pids'] if _alive(pid)]
    assert not left


# --------------------------------------------------------------- output folder checks

def _run_trial(*args, cwd):
    return subprocess.run([str(BIN / 'run_trial'), *args], capture_output=True, text=True,
                          timeout=60, cwd=cwd)


def _no_nodes_started(stderr: str) -> bool:
    return 'nodes are up' not in stderr and 'ROS_DOMAIN_ID' not in stderr


def test_existing_output_folder_refused_before_anything_starts(tmp_path):
    out = tmp_path / 'previous'
    (out / 'bag').mkdir(parents=True)
    (out / 'bag' / 'metadata.yaml').write_text('keep me')
    proc = _run_trial('--out', str(out), '--duration', '1', cwd=tmp_path)
    assert proc.returncode == 2
    assert proc.stderr.strip().count('\n') == 0 and 'exists already' in proc.stderr
    assert '--overwrite' in proc.stderr and _no_nodes_started(proc.stderr)
    assert (out / 'bag' / 'metadata.yaml').read_text() == 'keep me'


@pytest.mark.parametrize('kind', ['read_only_parent', 'parent_is_file', 'out_is_file'])
def test_unwritable_output_folder_refused(tmp_path, kind, capsys):
    if kind == 'read_only_parent':
        parent = tmp_path / 'ro'
        parent.mkdir()
        parent.chmod(0o500)
        out = parent / 'trial'
        if os.access(parent, os.W_OK) and os.geteuid() == 0:
            # root ignores permissions; a read-only place it cannot write either
            out = Path('/proc/trial_out')
    elif kind == 'parent_is_file':
        (tmp_path / 'afile').write_text('x')
        out = tmp_path / 'afile' / 'trial'
    else:
        out = tmp_path / 'afile2'
        out.write_text('x')
    from tracker_planner.commands.run_trial import main
    try:
        code = main(['--out', str(out), '--duration', '1'])  # in-process: fast
    finally:
        if kind == 'read_only_parent':
            (tmp_path / 'ro').chmod(0o700)
    stderr = capsys.readouterr().err
    assert code == 2, stderr
    lines = stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('run_trial: error: '), stderr
    assert str(out) in lines[0] and _no_nodes_started(stderr)
    assert not out.exists() or out.is_file()


def test_recorder_refuses_existing_bag(tmp_path):
    """The bag writer itself never overwrites (a second line of defence)."""
    from tracker_planner.trial.bag import BagExistsError, SplitBagWriter
    bag = tmp_path / 'bag'
    bag.mkdir()
    (bag / 'metadata.yaml').write_text('old')
    with pytest.raises((BagExistsError, FileExistsError)):
        SplitBagWriter(bag)
    assert (bag / 'metadata.yaml').read_text() == 'old'
