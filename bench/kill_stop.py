"""
Kill-to-stop: SIGKILL a chain node mid-trial and measure how soon the observer rests.

Each round is one ``run_trial --respawn`` at real-time factor 1 (the DDS liveliness
lease is wall-clock time, so at factor 1 its 0.2 s are 0.2 simulated seconds). While
the observer drives (ground-truth speed >= 0.15 m/s) one node's process is killed
with SIGKILL, in the order of ``--schedule``; run_trial restarts it and the next kill
waits until the observer drives again (not for the tracker). The localizer is killed
last in a round (a restarted localizer starts from the scenario's start pose, and the
planner does not plan from its stale pose meanwhile).

- planner_node, localizer_node: the controller's liveliness-changed event (lease
  0.2 s) drops the input and engages the driver's stop lock: the driver brakes at
  its watchdog deceleration;
- controller_node: the driver's watchdog (the controller source's 0.2 s timeout);
- tracker_node: the planner counts the target as lost at once. Reported: the delay
  to its first decision planned from the target as lost, and how many decisions
  planned from it as seen before the restarted tracker existed (must be 0).

Kill-to-stop is in simulated time, from the kill (the last /clock sim_node sent
before it, by the DDS source timestamps, so the watcher's own delays under load do
not count) to the first ground-truth sample (25 Hz) below 0.02 m/s from which the
observer stays below that for 0.5 s (a restarted node drives it again later).
Prints min / median / p95 / max per node (the figures of docs/reliability.md), with
the machine's load. Run: ``.venv/bin/python -m bench.kill_stop --rounds 10``
(``--quick``: one round).
"""

from __future__ import annotations

import argparse
import json
import math
import os
from pathlib import Path
import platform
import random
import sys
import tempfile
import time

from tracker_planner.trial.faults import distribution, kill_round

SCHEDULE = ('planner_node', 'controller_node', 'planner_node', 'controller_node',
            'planner_node', 'controller_node', 'tracker_node', 'localizer_node')


#: Kills with the observer slower than this (it had just stopped) are counted apart.
MIN_KILL_SPEED_MPS = 0.1


def run_round(folder: Path, schedule, domain: str, duration_s: float,
              extra=()) -> list[dict]:
    """One run_trial --respawn with the kills of ``schedule``; return their records."""
    from tracker_planner.nodes.trial_monitor import FaultWatcher
    os.environ['ROS_DOMAIN_ID'] = domain
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    watcher = FaultWatcher('kill_stop_watcher')

    def report(rec):
        print(json.dumps({k: v for k, v in rec.items() if k != 'speeds'}), file=sys.stderr,
              flush=True)
    try:
        return kill_round(folder / 'trial', watcher, schedule, duration_s=duration_s,
                          domain_id=domain, report=report, extra=extra)
    finally:
        watcher.close()


def summary(records: list[dict]) -> dict:
    """Return the per-node distributions of the kill-to-stop delays (and the tracker's)."""
    out = {}
    for node in ('localizer_node', 'planner_node', 'controller_node', 'tracker_node'):
        ok = [r for r in records if r['node'] == node and 'error' not in r
              and r['v_kill_mps'] >= MIN_KILL_SPEED_MPS]
        if not ok:
            continue
        entry = {'stop_s': distribution([r['stop_s'] for r in ok]),
                 'rest_s': distribution([r.get('rest_s', math.nan) for r in ok]),
                 'not_held_to_budget': sum(1 for r in ok if not r.get('held_to_budget', True)),
                 'stop_wall_s': distribution([r.get('stop_wall_s', math.nan) for r in ok]),
                 'v_kill_mps': distribution([r['v_kill_mps'] for r in ok])}
        if node == 'tracker_node':
            entry['lost_decision_s'] = distribution([r['lost_decision_s'] for r in ok])
            entry['seen_before_restart'] = sum(r['seen_before_restart'] for r in ok)
        out[node] = entry
    out['errors'] = [r for r in records if 'error' in r]
    out['slow_at_kill'] = sum(1 for r in records if 'error' not in r
                              and r['v_kill_mps'] < MIN_KILL_SPEED_MPS)
    return out


def main(argv=None) -> int:
    """Parse arguments, run the rounds, print the distributions."""
    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    p.add_argument('--rounds', type=int, default=10,
                   help='trials (each kills the nodes of --schedule once, in order)')
    p.add_argument('--schedule', default=','.join(SCHEDULE),
                   help='comma-separated node names killed in each round, in order '
                        '(the last is not restarted before the round ends)')
    p.add_argument('--duration', type=float, default=300.0, help='trial length bound (s)')
    p.add_argument('--quick', action='store_true', help='one round')
    p.add_argument('--json', type=Path, help='write every kill record here')
    p.add_argument('--keep', type=Path, help='keep the trials (bags, logs) in this folder')
    p.add_argument('--config', type=Path, help='run_trial --config (default: trial.yaml)')
    args = p.parse_args(argv)
    schedule = [s for s in args.schedule.split(',') if s]
    rounds = 1 if args.quick else args.rounds
    domain = os.environ.get('ROS_DOMAIN_ID') or str(random.SystemRandom().randint(1, 101))
    records = []
    t0 = time.monotonic()
    load0 = os.getloadavg()
    with tempfile.TemporaryDirectory(prefix='kill_stop_') as tmp:
        if args.keep:
            args.keep.mkdir(parents=True, exist_ok=True)
            tmp = str(args.keep)
        for k in range(rounds):
            print(f'round {k + 1}/{rounds} ({time.monotonic() - t0:.0f} s)', file=sys.stderr,
                  flush=True)
            folder = Path(tmp) / f'round{k}'
            folder.mkdir()
            records += run_round(folder, schedule, domain, args.duration,
                                 ('--config', str(args.config)) if args.config else ())
            print(f'  {len(records)} kills so far; load {os.getloadavg()[0]:.1f}',
                  file=sys.stderr, flush=True)
    result = summary(records)
    result['machine'] = {'host': platform.node(), 'cpus': os.cpu_count(),
                         'load_before': load0, 'load_after': os.getloadavg(),
                         'date': time.strftime('%Y-%m-%d %H:%M'),
                         'wall_s': round(time.monotonic() - t0, 1)}
    if args.json:
        args.json.write_text(json.dumps(records, indent=1))
    for node, entry in result.items():
        if node in ('errors', 'machine', 'slow_at_kill'):
            continue
        d = entry['stop_s']
        line = (f'{node:16s} n={d["n"]:3d} kill-to-stop min {d["min"]:.3f} median '
                f'{d["median"]:.3f} p95 {d["p95"]:.3f} max {d["max"]:.3f} s (sim), speed at '
                f'kill median {entry["v_kill_mps"]["median"]:.2f} m/s')
        w = entry['stop_wall_s']
        if node != 'tracker_node':
            line += (f'; first at rest max {entry["rest_s"]["max"]:.3f} s, not held to 0.5 s '
                     f'{entry["not_held_to_budget"]}')
            line += (f'; wall: median {w["median"]:.3f} p95 {w["p95"]:.3f} max '
                     f'{w["max"]:.3f} s')
        if node == 'tracker_node':
            lost = entry['lost_decision_s']
            line += (f'; first lost decision median {lost["median"]:.3f} max '
                     f'{lost["max"]:.3f} s, seen decisions before the restart '
                     f'{entry["seen_before_restart"]}')
        print(line)
    print(json.dumps(result['machine']))
    if result['slow_at_kill']:
        print(f'{result["slow_at_kill"]} kills with the observer below '
              f'{MIN_KILL_SPEED_MPS} m/s at the kill: not counted')
    if result['errors']:
        print(f'{len(result["errors"])} kills could not be made: {result["errors"]}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
