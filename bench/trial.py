"""
Trial pipeline figures (issue 7): make-trial wall time, pipeline latency, visibility per strategy.

    .venv/bin/python -m bench.trial [--duration S] [--strategies a,b,...] [--skip-make]

1. Wall time of ``make trial``'s command (``run_trial --out DIR --overwrite``,
   the default scenario, strategy and duration) from a prepared .venv.
2. Pipeline latency from that trial's bag (publish times, p50/p95) per hop:
   camera image -> the tracker's estimate stamped with it -> /target/detected
   -> the planner's /planner/goal -> the controller's /observer/cmd_vel.
3. The summary's visible_fraction for each strategy on the default scenario.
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


def _run(out: str, *extra: str) -> tuple[float, int, str]:
    t0 = time.monotonic()
    res = subprocess.run([os.path.join(sys.prefix, 'bin', 'run_trial'), '--out', out,
                          '--overwrite', *extra], capture_output=True, text=True)
    return time.monotonic() - t0, res.returncode, res.stderr


def _latency_parts(bag: str) -> dict:
    from tracker_planner.trial.metrics import load_trial, pipeline_hops_s
    hops = pipeline_hops_s(load_trial(bag))

    def pct(a):
        a = np.asarray(a) * 1e3
        return {'p50': round(float(np.percentile(a, 50)), 1),
                'p95': round(float(np.percentile(a, 95)), 1), 'n': int(len(a))} if len(a) else None
    return {f'{k}_ms': pct(v) for k, v in hops.items()}


def main() -> int:
    """Run the benchmark and print the figures as markdown."""
    parser = argparse.ArgumentParser(description='trial pipeline benchmark')
    parser.add_argument('--duration', type=float, default=None,
                        help='simulated seconds per strategy trial (default: trial.yaml)')
    parser.add_argument('--strategies', default=None,
                        help='comma-separated strategies (default: every registered one)')
    parser.add_argument('--skip-make', action='store_true', help='skip the make-trial timing')
    args = parser.parse_args()
    root = tempfile.mkdtemp(prefix='bench_trial_')
    rows = []
    if not args.skip_make:
        wall, code, err = _run(os.path.join(root, 'make'))
        summary = json.load(open(os.path.join(root, 'make', 'summary.json')))
        lat = _latency_parts(os.path.join(root, 'make', 'bag'))
        print(f'make trial (run_trial --out DIR --overwrite): {wall:.1f} s wall, exit {code}, '
              f'{summary["duration_s"]:.1f} s simulated, strategy {summary["strategy"]}, '
              f'visible {summary["visible_fraction"]}')
        print(f'pipeline latency: {json.dumps(lat)}')
        sys.stdout.flush()
    from tracker_planner.strategies import strategy_names
    names = args.strategies.split(',') if args.strategies else list(strategy_names())
    extra = ['--duration', str(args.duration)] if args.duration else []
    print('\n| strategy | visible_fraction | longest_loss_s | observer_distance_m | '
          'tracking_rmse_m | wall s |')
    print('|---|---|---|---|---|---|')
    for name in names:
        out = os.path.join(root, name)
        wall, code, err = _run(out, '--strategy', name, '--no-plot', *extra)
        try:
            s = json.load(open(os.path.join(out, 'summary.json')))
        except OSError:
            print(f'| {name} | failed (exit {code}): {err.strip().splitlines()[-1:]} | | | | |')
            continue
        rows.append(s)
        print(f'| {name} | {s["visible_fraction"]} | {s["longest_loss_s"]} | '
              f'{s["observer_distance_m"]} | {s["tracking_rmse_m"]} | {wall:.0f} |')
        sys.stdout.flush()
    return 0


if __name__ == '__main__':
    sys.exit(main())
