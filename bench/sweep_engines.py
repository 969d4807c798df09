"""
Trials per second of ``evaluate``'s two engines, local pool vs Ray, with 1 and 2 workers.

Each measurement is one ``evaluate --suite`` command, in a fresh process, as a user
runs it: a suite like the default one (the default room and two generated clutter
maps, two strategies, the random and waypoint targets, ``ideal`` perception), with
``--engine local --jobs J`` (one job: the trials in the process; two: a forkserver
pool) or ``--engine ray --jobs J`` (a private local Ray cluster of J CPUs, started and
stopped by the command). Every engine and worker count runs a sweep of n trials and
one of 2n, so that

- the end-to-end time of the n sweep is what a short evaluate costs (pool or cluster
  start-up, cold caches, included);
- the steady rate, n / (t_2n - t_n) trials per second, is what the rest of a long
  sweep runs at (the fixed costs cancel out): it gives the scaling efficiency,
  steady trials/s with two workers over twice that with one (same engine), and the
  fixed cost, t_n - n / steady.

Each command runs ``--repeat`` times (round after round), and its fastest run counts.
The per-trial results of the two engines are checked to be equal. Wall times on a
shared machine: the load average is printed with them.

Usage::

    python -m bench.sweep_engines            # n = 48 trials of 20 s
    python -m bench.sweep_engines --quick    # n = 12 trials of 5 s
"""

from __future__ import annotations

import argparse
import json
import math
import os
from pathlib import Path
import platform
import subprocess
import sys
import tempfile
import time

import yaml

REPO = Path(__file__).resolve().parent.parent


def write_suite(folder: Path, seeds: int, duration_s: float) -> Path:
    """Write the benchmark's suite (3 maps x 2 strategies x 2 behaviours x seeds)."""
    suite = {'name': 'sweep_engines', 'duration_s': duration_s, 'trials': seeds,
             'seed': 7100, 'strategies': ['chase', 'max_escape_time'],
             'behaviours': ['random', 'waypoints'],
             'scenarios': ['default', {'random_maps': {'count': 2, 'seed': 7100,
                                                       'style': 'clutter'}}]}
    path = folder / f'suite_{seeds}.yaml'
    path.write_text(yaml.safe_dump(suite), encoding='utf-8')
    return path


def run(suite: Path, engine: str, jobs: int, out: Path) -> tuple[float, list]:
    """Run one evaluate command; return its wall time and per-trial results."""
    cmd = [sys.executable, '-m', 'tracker_planner.commands.evaluate', '--suite', str(suite),
           '--perception', 'ideal', '--engine', engine, '--jobs', str(jobs), '--quiet',
           '--json', str(out)]
    t0 = time.monotonic()
    done = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=1800)
    wall_s = time.monotonic() - t0
    if done.returncode != 0:
        raise SystemExit(f'bench.sweep_engines: {" ".join(cmd[2:])} failed:\n{done.stderr}')
    return wall_s, json.loads(out.read_text(encoding='utf-8'))['trials']


def main(argv=None) -> int:
    """Measure and print the table."""
    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    p.add_argument('--quick', action='store_true', help='a short run (n = 12 trials of 5 s)')
    p.add_argument('--seeds', type=int, default=None,
                   help='seeds per map x behaviour in the n sweep (n = 12 x seeds)')
    p.add_argument('--duration', type=float, default=None, help='trial length (s)')
    p.add_argument('--repeat', type=int, default=None,
                   help='runs of each command, the fastest kept (default 2; quick 1)')
    args = p.parse_args(argv)
    seeds = args.seeds or (1 if args.quick else 4)
    duration = args.duration or (5.0 if args.quick else 20.0)
    repeat = args.repeat or (1 if args.quick else 2)
    n = 12 * seeds
    configs = [(engine, jobs) for engine in ('local', 'ray') for jobs in (1, 2)]
    best, trials = {}, {}
    load = [os.getloadavg()[0]]
    t_start = time.strftime('%Y-%m-%d %H:%M', time.gmtime())
    with tempfile.TemporaryDirectory(prefix='sweep_engines') as tmp:
        folder = Path(tmp)
        suites = {k: write_suite(folder, k * seeds, duration) for k in (1, 2)}
        # Round after round over every command, so that a burst of load elsewhere on
        # the machine slows one round of each rather than every run of one.
        for r in range(repeat):
            for engine, jobs in configs:
                for k, suite in suites.items():
                    wall_s, results = run(suite, engine, jobs, folder / 'out.json')
                    if trials.setdefault(k, results) != results:
                        raise SystemExit(f'bench.sweep_engines: {engine} x {jobs} gave '
                                         'other per-trial results than local x 1')
                    key = (engine, jobs, k)
                    best[key] = min(best.get(key, math.inf), wall_s)
                    load.append(os.getloadavg()[0])
                    sys.stderr.write(f'round {r + 1}: {engine} x {jobs}, {k}n: {wall_s:.1f} s, '
                                     f'load {load[-1]:.1f}\n')
    rows = []
    for engine, jobs in configs:
        t_n, t_2n = best[(engine, jobs, 1)], best[(engine, jobs, 2)]
        rows.append((engine, jobs, t_n, t_2n, n / max(t_2n - t_n, 1e-9)))
    print(f'{t_start}-{time.strftime("%H:%M UTC", time.gmtime())}; machine: '
          f'{platform.processor() or platform.machine()}, {os.cpu_count()} CPUs; load '
          f'average (1 min) {min(load):.1f}-{max(load):.1f}; n = {n} ideal trials of '
          f'{duration:g} s (3 maps x 2 strategies x 2 behaviours x {seeds} seeds), 2n '
          f'the same with twice the seeds; fastest of {repeat} runs; per-trial results '
          'equal across engines\n')
    print('| engine | workers | n sweep s (trials/s) | 2n sweep s | steady trials/s | '
          'fixed cost s | scaling efficiency |')
    print('|---|---|---|---|---|---|---|')
    steady = {}
    for engine, jobs, t_n, t_2n, rate in rows:
        # t_2n <= t_n: the n extra trials were lost in the noise (too short a sweep).
        ok = t_2n > t_n
        steady[(engine, jobs)] = rate if ok else None
        eff = ''
        if jobs == 2 and ok and steady[(engine, 1)]:
            eff = f'{100 * rate / (2 * steady[(engine, 1)]):.0f} %'
        cells = [f'{rate:.2f}', f'{t_n - n / rate:.1f}'] if ok else ['n/a', 'n/a']
        print(f'| {engine} | {jobs} | {t_n:.1f} ({n / t_n:.2f}) | {t_2n:.1f} | '
              f'{" | ".join(cells)} | {eff} |')
    return 0


if __name__ == '__main__':
    sys.exit(main())
