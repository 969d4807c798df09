"""
Respawn: restart-to-first-goal of a SIGKILLed planner, over many kills, per DDS profile.

    .venv/bin/python -m bench.respawn [--kills N] [--profiles shipped,default]
                                      [--strategy NAME] [--rtf X] [--json FILE]

For each value of ``--profiles`` it runs one ``run_trial --respawn`` (the
default scenario) and, once the observer drives, SIGKILLs planner_node
``--kills`` times. After each kill run_trial restarts it; the figure is the
time from the restarted process's start (/proc starttime) to the DDS source
timestamp of its first /planner/goal (both wall clock), as
``test/system/test_faults.py`` measures it (when the listener matched the new
writer too late for its first goal, publication sequence number > 1, the
figure is the planner's own "first goal" log line). After that goal it waits for
tracking to resume (the target detected again, /target/detected true, or the
planner deciding on: three goals of the new process) and for 3 s of
simulated time before the next kill.

Profiles: ``shipped`` is config/fastdds.xml, which run_trial sets by default;
``default`` is Fast DDS's own discovery timing (FASTRTPS_DEFAULT_PROFILES_FILE
set to an XML file without a default participant profile).

Prints the distribution (min, p50, p90, max) per profile, with the load
average, and writes every figure as JSON with ``--json``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
from pathlib import Path
import random
import re
import signal
import subprocess
import sys
import tempfile
import threading
import time

import numpy as np

#: A profile file that changes nothing: one participant profile, not the default one (a file
#: without any profile makes Fast DDS log an error).
EMPTY_PROFILE = ('<?xml version="1.0" encoding="UTF-8" ?>\n<profiles xmlns='
                 '"http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">\n'
                 '  <participant profile_name="fast_dds_defaults"><rtps/></participant>\n'
                 '</profiles>\n')


def profile_env(profile: str, workdir: Path) -> dict[str, str]:
    """
    Return the Fast DDS profile variables of a trial with ``profile``.

    ``shipped``: none (run_trial sets config/fastdds.xml); ``default``: a file
    without a default participant profile in ``workdir`` (Fast DDS's own timing).
    """
    from tracker_planner.trial.wiring import DDS_PROFILE_VARS
    if profile == 'shipped':
        return {}
    if profile != 'default':
        raise SystemExit(f'DDS profile: expected shipped or default, got {profile!r}')
    empty = Path(workdir) / 'no_profile.xml'
    empty.write_text(EMPTY_PROFILE)
    return {var: str(empty) for var in DDS_PROFILE_VARS}


class Listener:
    """/planner/goal (with publish times), /target/detected and /clock in the trial's domain."""

    def __init__(self) -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from geometry_msgs.msg import PoseStamped
        from nav_msgs.msg import Odometry
        from rosgraph_msgs.msg import Clock
        from std_msgs.msg import Bool
        from tracker_planner.nodes.common import CLOCK_QOS, COMMAND_QOS, SENSOR_QOS
        self.rclpy = rclpy
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx)
        self.node = rclpy.create_node('respawn_bench', context=self.ctx)
        self.goal_pub_s: list[float] = []
        self.goal_seq: list[int] = []  # publication sequence numbers (1: a writer's first)
        self.detected: list[tuple[float, bool]] = []  # (wall receive s, data)
        self.clock_s = 0.0
        self.speed_mps = 0.0
        self.node.create_subscription(
            PoseStamped, '/planner/goal',
            lambda _m, info: (self.goal_pub_s.append(info['source_timestamp'] * 1e-9),
                              self.goal_seq.append(info.get('publication_sequence_number'))),
            COMMAND_QOS)
        self.node.create_subscription(
            Bool, '/target/detected',
            lambda m: self.detected.append((time.time(), bool(m.data))), COMMAND_QOS)
        self.node.create_subscription(
            Clock, '/clock', lambda m: setattr(self, 'clock_s', m.clock.sec
                                               + m.clock.nanosec * 1e-9), CLOCK_QOS)
        self.node.create_subscription(
            Odometry, '/observer/ground_truth',
            lambda m: setattr(self, 'speed_mps', abs(m.twist.twist.linear.x)), SENSOR_QOS)
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)

    def spin_until(self, done, timeout_s: float, alive) -> bool:
        """Spin until ``done()`` (True), the timeout or ``alive()`` False (False)."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline and alive():
            self.executor.spin_once(timeout_sec=0.05)
            if done():
                return True
        return False

    def close(self) -> None:
        """Shut the private context down."""
        self.executor.shutdown()
        self.node.destroy_node()
        self.rclpy.try_shutdown(context=self.ctx)


def _pct(values) -> dict:
    a = np.asarray([v for v in values if math.isfinite(v)], dtype=float)
    if not len(a):
        return {'n': 0}
    return {'n': int(len(a)), 'min': round(float(a.min()), 3),
            'p50': round(float(np.percentile(a, 50)), 3),
            'p90': round(float(np.percentile(a, 90)), 3), 'max': round(float(a.max()), 3)}


def _first_goal_log_s(log: Path) -> list[float]:
    """Return the wall times of planner_node's 'first goal' log lines, one per process."""
    try:
        text = log.read_text(encoding='utf-8', errors='replace')
    except OSError:
        return []
    return [float(m.group(1)) for m in
            re.finditer(r'^\[INFO\] \[(\d+\.\d+)\] \[planner_node\]: planner_node: first goal',
                        text, flags=re.M)]


def run_profile(profile: str, kills: int, strategy: str, rtf: float, workdir: Path) -> dict:
    """Run one respawn trial with ``kills`` planner kills; return its figures."""
    from tracker_planner.trial.processes import node_pids, start_wall_s
    from tracker_planner.trial.wiring import DDS_PROFILE_VARS
    env = {k: v for k, v in os.environ.items() if k not in DDS_PROFILE_VARS}
    env.update(profile_env(profile, workdir))
    domain = random.randint(1, 101)
    env['ROS_DOMAIN_ID'] = str(domain)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    # The listener, the measuring device, always discovers with the shipped profile, so it
    # misses none of a restarted planner's first goals (Fast DDS reads the profile file once
    # per process, at its first participant).
    os.environ.update({k: v for k, v in env.items()
                       if k in ('ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE')})
    from tracker_planner.trial.wiring import dds_env
    os.environ.update(dds_env({}))
    out = workdir / f'trial_{profile}'
    if out.exists():
        raise SystemExit(f'{out}: exists already')
    cmd = [os.path.join(sys.prefix, 'bin', 'run_trial'), '--out', str(out), '--respawn',
           '--no-plot', '--duration', '3600', '--real-time-factor', str(rtf),
           '--strategy', strategy, '--domain-id', str(domain)]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            env=env, start_new_session=True)
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(iter(proc.stderr.readline, '')),
                              daemon=True)
    reader.start()
    listener = Listener()
    alive = lambda: proc.poll() is None  # noqa: E731
    rows: list[dict] = []
    starts: list[float] = []
    load = [os.getloadavg()[0]]
    try:
        if not listener.spin_until(lambda: any('nodes are up' in ln for ln in lines), 180,
                                   alive):
            raise SystemExit('run_trial did not start:\n' + ''.join(lines[-20:]))
        listener.spin_until(lambda: listener.speed_mps >= 0.15, 60, alive)
        for k in range(kills):
            pids = node_pids(proc.pid, 'planner_node')
            if len(pids) != 1:
                raise SystemExit(f'planner_node processes: {pids}\n' + ''.join(lines[-20:]))
            kill_s = time.time()
            os.kill(pids[0], signal.SIGKILL)
            new: list[int] = []
            listener.spin_until(lambda: new.extend(
                p for p in node_pids(proc.pid, 'planner_node') if p != pids[0]) or new, 30,
                alive)
            if not new:
                raise SystemExit('planner_node was not restarted:\n' + ''.join(lines[-20:]))
            start_s = start_wall_s(new[0])
            starts.append(start_s)
            ok = listener.spin_until(
                lambda: any(p > start_s for p in listener.goal_pub_s), 30, alive)
            goals = [p for p in listener.goal_pub_s if p > start_s]
            first_s = goals[0] - start_s if ok else math.inf
            seq = listener.goal_seq[listener.goal_pub_s.index(goals[0])] if ok else None
            # Tracking resumes: the target seen again, or the planner deciding on (search).
            resumed = listener.spin_until(
                lambda: any(d and t > goals[0] for t, d in listener.detected)
                or len([p for p in listener.goal_pub_s if p > start_s]) >= 3, 30, alive)
            seen = any(d and t > goals[0] for t, d in listener.detected) if goals else False
            rows.append({'kill': k + 1, 'start_after_kill_s': round(start_s - kill_s, 3),
                         'first_received_s': round(first_s, 3), 'first_seq': seq,
                         'first_goal_s': round(first_s, 3), 'resumed': resumed,
                         'target_seen': seen, 'load': round(os.getloadavg()[0], 2)})
            print(f'{profile}: kill {k + 1}/{kills}: restarted {start_s - kill_s:.2f} s after '
                  f'the kill, first goal {first_s:.3f} s after its start, tracking resumed: '
                  f'{resumed} ({"target seen" if seen else "planner deciding"}), load '
                  f'{rows[-1]["load"]:.1f}', flush=True)
            t0 = listener.clock_s
            listener.spin_until(lambda: listener.clock_s - t0 >= 3.0, 30, alive)
        load.append(os.getloadavg()[0])
    finally:
        listener.close()
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGINT)
            try:
                proc.wait(timeout=60)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()
        reader.join(timeout=5)
    # Cross-check: the restarted planner's own log line for its first goal (wall clock, just
    # after the publish); a listener that matched late would see a later goal first.
    # The figure is the first goal's publish time: its source timestamp when the listener got
    # it (sequence number 1), else the log line (the listener matched the new writer late).
    logged = _first_goal_log_s(out / 'logs' / 'planner_node.log')[1:]
    for row, start_s, log_s in zip(rows, starts, logged):
        row['first_goal_logged_s'] = round(log_s - start_s, 3)
        if row['first_seq'] != 1:
            row['first_goal_s'] = row['first_goal_logged_s']
    return {'profile': profile, 'strategy': strategy, 'rtf': rtf, 'kills': rows,
            'first_goal_s': _pct(r['first_goal_s'] for r in rows),
            'first_received_s': _pct(r['first_received_s'] for r in rows),
            'missed_first': sum(r['first_seq'] != 1 for r in rows),
            'within_2s': sum(r['first_goal_s'] <= 2.0 for r in rows),
            'resumed': sum(r['resumed'] for r in rows),
            'load': [round(x, 2) for x in load]}


def main() -> int:
    """Run the benchmark (see the module docstring)."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    parser.add_argument('--kills', type=int, default=12, help='planner kills per profile')
    parser.add_argument('--profiles', default='shipped,default',
                        help='comma-separated: shipped (config/fastdds.xml), default')
    parser.add_argument('--strategy', default='reach_guard')
    parser.add_argument('--rtf', type=float, default=1.0, help='real-time factor')
    parser.add_argument('--json', default=None, help='write the figures here')
    parser.add_argument('--keep', default=None, metavar='DIR',
                        help='keep the trial folders (logs, bag) under DIR')
    parser.add_argument('--quick', action='store_true', help='3 kills, shipped profile only')
    args = parser.parse_args()
    if args.quick:
        args.kills, args.profiles = 3, 'shipped'
    profiles = args.profiles.split(',')
    results = []
    with tempfile.TemporaryDirectory(prefix='bench_respawn_') as tmp:
        if args.keep:
            tmp = args.keep
            Path(tmp).mkdir(parents=True, exist_ok=True)
        if len(profiles) == 1:
            results.append(run_profile(profiles[0], args.kills, args.strategy, args.rtf,
                                       Path(tmp)))
        else:  # one process per profile: Fast DDS loads its profile file once per process
            for profile in profiles:
                part = Path(tmp) / f'{profile}.json'
                subprocess.run([sys.executable, '-m', 'bench.respawn', '--profiles', profile,
                                '--kills', str(args.kills), '--strategy', args.strategy,
                                '--rtf', str(args.rtf), '--json', str(part)]
                               + (['--keep', args.keep] if args.keep else []), check=True)
                results += json.loads(part.read_text())
    print(f'\n{time.strftime("%Y-%m-%d %H:%M %Z")}, {os.cpu_count()} cores, '
          f'{args.strategy}, real-time factor {args.rtf:g}')
    print('| profile | kills | first goal after restart: min / p50 / p90 / max (s) '
          '| <= 2 s | listener missed the first goal (its first: max s) | tracking resumed '
          '| load |')
    print('|---|---|---|---|---|---|---|')
    for r in results:
        d = r['first_goal_s']
        print(f'| {r["profile"]} | {len(r["kills"])} | {d.get("min")} / {d.get("p50")} / '
              f'{d.get("p90")} / **{d.get("max")}** | {r["within_2s"]} of {len(r["kills"])} '
              f'| {r["missed_first"]} ({r["first_received_s"].get("max")}) | {r["resumed"]} '
              f'| {r["load"][0]:.1f}-{r["load"][-1]:.1f} |')
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=1))
    return 0


if __name__ == '__main__':
    sys.exit(main())
