"""
Trial pipeline figures: make-trial wall time, pipeline latency, visibility per strategy.

    .venv/bin/python -m bench.trial [--duration S] [--strategies a,b,...] [--skip-make]
                                    [--executors events,single] [--realtime on,off]
                                    [--containers on,off] [--group-nice on,off]
                                    [--chain-slice-ms 0,0.3] [--dds-profiles shipped,default]
                                    [--repeat N] [--bag DIR]

1. Wall time of ``make trial``'s command (``run_trial --out DIR --overwrite``,
   the default scenario, strategy and duration) from a prepared .venv, once per
   executor of ``--executors`` (``TRACKER_PLANNER_EXECUTOR``: ``events`` is the
   default, ``single`` rclpy's Python SingleThreadedExecutor), with the 1-minute
   load average before and after; and once per ``--realtime`` value (``on``: the
   chain nodes under SCHED_RR as config/trial.yaml says, ``off``: run_trial
   --no-realtime), so both are measured in the same run, on the same machine state;
   and once per ``--containers`` value (``on``: run_trial --containers, the chain
   nodes in one node_container process; ``off``: --no-containers, a process per
   node); and once per ``--group-nice`` value (``off``: config/trial.yaml with
   ``group_nice: false``, the niceness on the node processes only, which
   autogroup scheduling ignores); and once per ``--chain-slice-ms`` value (the
   EEVDF slice request of the chain nodes, trial.yaml ``chain_slice_ms``; 0:
   the default slice); and once per ``--dds-profiles`` value (``shipped``:
   config/fastdds.xml, which run_trial sets; ``default``: Fast DDS's own
   discovery timing). ``--repeat N`` runs the whole set N times, interleaved (a shared,
   noisy machine drifts: each variant then sees every state of it).
2. Pipeline latency from that trial's bag (publish times, p50/p95) per hop:
   camera image -> the tracker's estimate stamped with it -> /target/detected
   -> the planner's /planner/goal -> the controller's /observer/cmd_vel; the
   planner's slowest decisions (/diagnostics).
3. CPU evidence: per node over the simulated run (summary.json ``run_usage``:
   CPU s, run-queue wait s, mean wait per timeslice), and the *work* of each hop
   replayed in this process on the bag's own messages (CPU time of
   deserialising, computing and serialising, as the node does): work against
   the hop's latency is what the hop spent waiting for a CPU.
4. The summary's visible_fraction and latency for each strategy on the default
   scenario (``--duration`` simulated seconds each).

``--bag DIR`` only analyses an existing trial folder (2 and 3).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

import numpy as np


def _load() -> str:
    return '%.1f' % os.getloadavg()[0]


def _run(out: str, *extra: str, executor: str = '',
         profile: str = 'shipped') -> tuple[float, int, str, str]:
    from bench.respawn import profile_env
    from tracker_planner.trial.wiring import DDS_PROFILE_VARS
    env = {k: v for k, v in os.environ.items() if k not in DDS_PROFILE_VARS}
    env.update(profile_env(profile, os.path.dirname(os.path.abspath(out))))
    if executor:
        env['TRACKER_PLANNER_EXECUTOR'] = executor
    load0 = _load()
    t0 = time.monotonic()
    res = subprocess.run([os.path.join(sys.prefix, 'bin', 'run_trial'), '--out', out,
                          '--overwrite', *extra], capture_output=True, text=True, env=env)
    return time.monotonic() - t0, res.returncode, res.stderr, f'{load0}-{_load()}'


def _pct(a) -> dict | None:
    a = np.asarray(a, dtype=float) * 1e3
    if not len(a):
        return None
    return {'p50': round(float(np.percentile(a, 50)), 1),
            'p95': round(float(np.percentile(a, 95)), 1), 'n': int(len(a))}


def _latency_parts(bag: str) -> dict:
    from tracker_planner.trial.metrics import load_trial, pipeline_hops_s
    hops = pipeline_hops_s(load_trial(bag))
    return {f'{k}_ms': _pct(v) for k, v in hops.items()}


def _slow_decisions(bag: str, limit_ms: float = 500.0) -> list[tuple[float, float]]:
    """Return (sim time s, decision ms) of planner decisions slower than ``limit_ms``."""
    from tracker_planner.trial.bag import read_messages
    out = []
    for _, _, msg in read_messages(bag, topics=['/diagnostics']):
        for status in msg.status:
            kv = {v.key: v.value for v in status.values}
            ms = float(kv.get('decision_time_ms', 0.0))
            if ms > limit_ms:
                out.append((round(msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9, 2),
                            round(ms)))
    return out


def work_per_hop(bag: str, strategy: str, scenario_name: str = 'default') -> dict:
    """
    Replay each hop's work on the bag's messages in this process; CPU ms per message.

    tracker (image + scan -> estimate): deserialise both, image_from_ros,
    scan_from_ros, detect, TargetTracker.step, track_to_ros, serialise.
    planner (detected -> goal): deserialise pose and estimate, the strategy's
    decide (warmed up first, as planner_node does), goal/path to ROS, serialise.
    controller (goal -> cmd_vel): deserialise the goal, follow_goal, serialise.
    Times are ``time.thread_time`` (CPU of this thread): no waiting is counted.
    """
    from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped
    from msg_adapters.perception import (image_from_ros, pose_belief_from_ros, scan_from_ros,
                                         track_to_ros)
    from msg_adapters.planning import (belief_from_ros, goal_from_ros, goal_to_ros,
                                       observer_from_ros, path_to_ros)
    from msg_adapters.sim import drive_command_to_ros
    from nav_msgs.msg import Odometry
    from rclpy.serialization import deserialize_message, serialize_message
    from sensor_msgs.msg import Image, LaserScan
    from tracker_planner.control import ControlConfig, DriveState, follow_goal
    from tracker_planner.perception.detection import detect
    from tracker_planner.perception.pipeline import PerceptionMap
    from tracker_planner.perception.target_tracker import TargetTracker, TrackerConfig
    from tracker_planner.resources import resolve_scenario
    from tracker_planner.scenario import load_scenario
    from tracker_planner.strategies import make_strategy, ObserverState, TargetBelief
    from tracker_planner.trial.bag import iter_raw

    scenario = load_scenario(resolve_scenario(scenario_name))
    pmap = PerceptionMap.from_scenario(scenario)
    tracker = TargetTracker(TrackerConfig(target_radius_m=pmap.target_radius_m))
    radii = pmap.radii_by_label()
    strategy = make_strategy(strategy, scenario, n_headings=16, n_speeds=4)
    obs0 = scenario.observer.start
    strategy.decide(ObserverState(obs0), TargetBelief(scenario.target.start or obs0), 0.0)
    strategy.reset()
    ctrl = ControlConfig.for_scenario(scenario)
    follow_goal(ctrl, DriveState(obs0[0], obs0[1], 0.0, 0.1), (obs0[0] + 1, obs0[1]), 0.0,
                0.1, scenario)
    work: dict[str, list[float]] = {'tracker': [], 'planner': [], 'controller': []}
    pose_raw = est_raw = image_raw = None
    pose = None
    clock = time.thread_time
    for topic, _, _, raw in iter_raw(bag, ['/observer/pose', '/target/estimate',
                                           '/observer/camera/image_raw',
                                           '/observer/camera/scan', '/target/detected',
                                           '/planner/goal']):
        if topic == '/observer/pose':
            pose_raw = raw
            pose = pose_belief_from_ros(deserialize_message(raw, PoseWithCovarianceStamped))
        elif topic == '/target/estimate':
            est_raw = raw
        elif topic == '/observer/camera/image_raw':
            image_raw = raw
        elif topic == '/observer/camera/scan' and image_raw is not None and pose is not None:
            c0 = clock()
            img_msg = deserialize_message(image_raw, Image)
            scan_msg = deserialize_message(raw, LaserScan)
            image = image_from_ros(img_msg)
            ranges = scan_from_ros(scan_msg, image.shape[1])
            t_s = img_msg.header.stamp.sec + img_msg.header.stamp.nanosec * 1e-9
            if tracker.state is None or t_s >= tracker.state.t_s:
                state = tracker.step(t_s, detect(image, ranges, radii_m=radii),
                                     np.asarray(pose.mean), pose.cov_array())
                if state is not None:
                    serialize_message(track_to_ros(state))
            work['tracker'].append(clock() - c0)
            image_raw = None
        elif topic == '/target/detected' and pose_raw is not None and est_raw is not None:
            c0 = clock()
            observer = observer_from_ros(deserialize_message(pose_raw, PoseWithCovarianceStamped))
            est = deserialize_message(est_raw, Odometry)
            belief = belief_from_ros(est)
            now = est.header.stamp.sec + est.header.stamp.nanosec * 1e-9
            try:
                decision = strategy.decide(observer, belief, now)
            except (ValueError, FloatingPointError, IndexError):
                continue
            serialize_message(goal_to_ros(decision, now))
            serialize_message(path_to_ros(decision.path, now))
            work['planner'].append(clock() - c0)
        elif topic == '/planner/goal' and pose is not None:
            c0 = clock()
            _, goal, _ = goal_from_ros(deserialize_message(raw, PoseStamped))
            x, y, yaw = pose.mean
            cmd = follow_goal(ctrl, DriveState(float(x), float(y), float(yaw), 0.2), goal,
                              0.0, 0.05, scenario)
            serialize_message(drive_command_to_ros(*cmd))
            work['controller'].append(clock() - c0)
    return {k: _pct(v) for k, v in work.items()}


def _usage_table(summary: dict) -> list[str]:
    usage = summary.get('trial', {}).get('run_usage', {})
    if not usage:
        return []
    rows = sorted(usage.items(), key=lambda kv: -kv[1].get('cpu_s', 0.0))
    total = {k: sum(r.get(k, 0.0) for _, r in rows) for k in ('cpu_s', 'runq_wait_s')}
    out = ['| node | CPU s | run-queue wait s | mean wait per slice ms |', '|---|---|---|---|']
    out += [f'| {n} | {r.get("cpu_s")} | {r.get("runq_wait_s")} | {r.get("wait_per_slice_ms")} |'
            for n, r in rows]
    out.append(f'| all | {total["cpu_s"]:.2f} | {total["runq_wait_s"]:.2f} | |')
    return out


def _trial_config(root: str, group_nice: bool, slice_ms) -> str:
    """Write config/trial.yaml with these settings (None: as it is) into ``root``."""
    import yaml
    from tracker_planner.resources import config_path
    with open(config_path('trial.yaml'), encoding='utf-8') as stream:
        cfg = yaml.safe_load(stream)
    cfg['group_nice'] = bool(group_nice)
    if slice_ms is not None:
        cfg['chain_slice_ms'] = float(slice_ms)
    path = os.path.join(root, f'trial_gn{int(group_nice)}_sl{slice_ms}.yaml')
    with open(path, 'w', encoding='utf-8') as stream:
        yaml.safe_dump(cfg, stream)
    return path


def _cpu_total(folder: str):
    usage = json.load(open(os.path.join(folder, 'summary.json'))).get('trial', {}).get(
        'run_usage', {})
    return round(sum(r.get('cpu_s', 0.0) for r in usage.values()), 1) if usage else None


def analyse(folder: str, label: str = '') -> None:
    """Print latency per hop, slow decisions, run-phase CPU and work per hop of a trial."""
    summary = json.load(open(os.path.join(folder, 'summary.json')))
    bag = os.path.join(folder, 'bag')
    print(f'\n### {label or folder}: {summary["strategy"]}, '
          f'{summary["duration_s"]:.1f} s simulated, visible {summary["visible_fraction"]}')
    print(f'pipeline latency (ms, from the bag): {json.dumps(_latency_parts(bag))}')
    print(f'planner decisions > 0.5 s (sim s, ms): {_slow_decisions(bag)}')
    for line in _usage_table(summary):
        print(line)
    print('work per hop replayed in-process (CPU ms): '
          + json.dumps(work_per_hop(bag, summary['strategy'])))
    sys.stdout.flush()


def main() -> int:
    """Run the benchmark and print the figures as markdown."""
    parser = argparse.ArgumentParser(description='trial pipeline benchmark')
    parser.add_argument('--duration', type=float, default=None,
                        help='simulated seconds per strategy trial (default: trial.yaml)')
    parser.add_argument('--strategies', default=None,
                        help='comma-separated strategies (default: every registered one; '
                             '"none" for no strategy table)')
    parser.add_argument('--skip-make', action='store_true', help='skip the make-trial timing')
    parser.add_argument('--executors', default='events',
                        help='comma-separated TRACKER_PLANNER_EXECUTOR values for the '
                             'make-trial runs (events, single)')
    parser.add_argument('--realtime', default='on,off',
                        help='comma-separated on/off: make-trial runs with the chain under '
                             'SCHED_RR (on) and without (off, run_trial --no-realtime)')
    parser.add_argument('--containers', default=None,
                        help='comma-separated on/off: make-trial runs with the chain nodes in '
                             'one process (on, run_trial --containers) and a process per node '
                             '(off, --no-containers); default: config/trial.yaml containers')
    parser.add_argument('--group-nice', default='off',
                        help='comma-separated on/off: niceness on the session '
                             'autogroup too (on) or on the processes only (off, as '
                             'config/trial.yaml)')
    parser.add_argument('--chain-slice-ms', default=None, metavar='LIST',
                        help='comma-separated EEVDF slice requests (ms) of the chain nodes '
                             '(trial.yaml chain_slice_ms; 0: the default slice); default: '
                             'trial.yaml')
    parser.add_argument('--repeat', type=int, default=1, metavar='N',
                        help='run the make-trial variants N times, interleaved')
    parser.add_argument('--dds-profiles', default='shipped',
                        help='comma-separated: make-trial runs with config/fastdds.xml '
                             '(shipped) and with Fast DDS defaults (default)')
    parser.add_argument('--bag', default=None, metavar='DIR',
                        help='only analyse this trial folder (summary.json + bag/)')
    parser.add_argument('--quick', action='store_true',
                        help='one make-trial run (events executor, realtime on), no '
                             'strategy table')
    args = parser.parse_args()
    if args.containers is None:
        from tracker_planner.trial.wiring import load_trial_config
        args.containers = 'on' if load_trial_config().get('containers') else 'off'
    if args.quick:
        args.executors, args.realtime, args.strategies = 'events', 'on', 'none'
    if args.bag:
        analyse(args.bag)
        return 0
    root = tempfile.mkdtemp(prefix='bench_trial_')
    print(f'# bench.trial, {time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())}, '
          f'{os.cpu_count()} CPUs, load {_load()}, output {root}')
    if not args.skip_make:
        for flag, text in (('realtime', args.realtime), ('containers', args.containers),
                           ('group-nice', args.group_nice)):
            bad = [v for v in text.split(',') if v not in ('on', 'off')]
            if bad:
                print(f'--{flag}: expected on or off, got {bad[0]!r}', file=sys.stderr)
                return 2
        slices = [float(v) for v in (args.chain_slice_ms or '').split(',') if v] or [None]
        variants = [(ex, rt, co, gn, sl, dds) for ex in args.executors.split(',')
                    for rt in args.realtime.split(',') for co in args.containers.split(',')
                    for gn in args.group_nice.split(',') for sl in slices
                    for dds in args.dds_profiles.split(',')]
        rows = []
        for rep in range(args.repeat):
            for ex, rt, co, gn, sl, dds in variants:
                label = (f'executor {ex}, realtime {rt}, containers {co}, group nice {gn}'
                         + ('' if sl is None else f', chain slice {sl:g} ms')
                         + f', DDS profile {dds}')
                out = os.path.join(root, f'make_{ex}_rt{rt}_co{co}_gn{gn}_sl{sl}_{dds}_{rep}')
                extra = ((() if rt == 'on' else ('--no-realtime',))
                         + (('--containers',) if co == 'on' else ('--no-containers',))
                         + ('--config', _trial_config(root, gn == 'on', sl)))
                wall, code, err, load = _run(out, *extra, executor=ex, profile=dds)
                if not os.path.isfile(os.path.join(out, 'summary.json')):
                    print(f'make trial ({label}) failed (exit {code}): {err.strip()[-500:]}')
                    continue
                rt_note = [ln for ln in err.splitlines() if 'SCHED_RR' in ln or 'real-time' in ln]
                shown = ' '.join(('run_trial --out DIR --overwrite',) + extra)
                print(f'\nmake trial ({shown}, {label}, run {rep + 1}): {wall:.1f} s wall, '
                      f'exit {code}, load {load}'
                      + (f'\n{rt_note[0].strip()}' if rt_note else ''))
                analyse(out, f'make trial, {label}, run {rep + 1}')
                total = _latency_parts(os.path.join(out, 'bag')).get('total_ms') or {}
                rows.append((label, rep + 1, load, wall, total.get('p50'), total.get('p95'),
                             _cpu_total(out)))
        if rows:
            print('\n| variant | run | load | make trial wall s | total p50 / p95 ms | '
                  'CPU s, all nodes, run |')
            print('|---|---|---|---|---|---|')
            for label, rep, load, wall, p50, p95, cpu in rows:
                print(f'| {label} | {rep} | {load} | {wall:.1f} | {p50} / {p95} | {cpu} |')
    from tracker_planner.strategies import strategy_names
    if args.strategies == 'none':
        return 0
    names = args.strategies.split(',') if args.strategies else list(strategy_names())
    extra = ['--duration', str(args.duration)] if args.duration else []
    print('\n| strategy | visible_fraction | longest_loss_s | observer_distance_m | '
          'tracking_rmse_m | latency p50 / p95 ms | wall s | load |')
    print('|---|---|---|---|---|---|---|---|')
    from tracker_planner.resources import resolve_scenario
    from tracker_planner.scenario import load_scenario
    default = load_scenario(resolve_scenario('default'))
    for name in names:
        if name == 'offline' and default.target.motion.type != 'waypoints':
            print(f'| {name} | n/a: plans for a predictable (waypoints) target; the default '
                  f'one is {default.target.motion.type} | | | | | | |')
            continue
        out = os.path.join(root, name)
        wall, code, err, load = _run(out, '--strategy', name, '--no-plot', *extra)
        try:
            s = json.load(open(os.path.join(out, 'summary.json')))
        except OSError:
            print(f'| {name} | failed (exit {code}): {err.strip().splitlines()[-1:]} '
                  '| | | | | | |')
            continue
        total = _latency_parts(os.path.join(out, 'bag')).get('total_ms') or {}
        print(f'| {name} | {s["visible_fraction"]} | {s["longest_loss_s"]} | '
              f'{s["observer_distance_m"]} | {s["tracking_rmse_m"]} | '
              f'{total.get("p50")} / {total.get("p95")} | {wall:.0f} | {load} |')
        sys.stdout.flush()
    return 0


if __name__ == '__main__':
    sys.exit(main())
