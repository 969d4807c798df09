"""
Throughput of ``evaluate``'s two perception modes: simulated seconds per CPU-second.

Runs in-process trials (``tracker_planner.evaluation.run_trial``, one process, no pool)
of every strategy of the default suite on a few of its scenarios and behaviours, in
``camera`` mode (the nodes' own steps on their schedule: rendering, detection, the
localizer and tracker filters, a decision per image) and in ``ideal`` mode (ground
truth, a decision per stage period), and prints, per strategy and in all, the
simulated seconds per CPU-second of the process (``time.process_time``: the figure
that sets how long a suite takes on a given number of cores, whatever the load),
after a warm-up trial (numba kernels loaded, as in an evaluate worker).

Usage::

    python -m bench.evaluate_modes            # 9 strategies x 3 behaviours x 3 maps, 20 s
    python -m bench.evaluate_modes --quick    # 3 strategies x 1 behaviour x 1 map, 10 s
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time

from tracker_planner import mapgen
from tracker_planner.evaluation import BEHAVIOURS, run_trial, TrialSpec
from tracker_planner.resources import resolve_scenario
from tracker_planner.scenario import load_scenario

#: The default suite's strategies (config/suites/default.yaml).
STRATEGIES = ('chase', 'chase_near', 'max_probability', 'max_probability_heading',
              'max_escape_time', 'max_escape_time_geodesic', 'escape_lookahead',
              'visibility_chase', 'reach_guard')


def scenarios(quick: bool):
    """Return (label, Scenario) pairs: the default room and suite-like generated maps."""
    out = [('default', load_scenario(resolve_scenario('default')))]
    if not quick:
        out.append(('clutter_5000', mapgen.generate('clutter', 5000, n_obstacles=24,
                                                    size_m=1.6, min_gap_m=0.6)))
        out.append(('corridors_5000', mapgen.generate('corridors', 5000)))
    return out


def main(argv=None) -> int:
    """Measure and print the table."""
    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    p.add_argument('--quick', action='store_true', help='a short run (3 strategies, 1 map)')
    p.add_argument('--duration', type=float, default=None, help='trial length (s)')
    p.add_argument('--strategies', default=None, help='comma-separated (default: the suite)')
    args = p.parse_args(argv)
    duration = args.duration or (10.0 if args.quick else 20.0)
    strategies = args.strategies.split(',') if args.strategies else \
        (['chase', 'max_escape_time', 'reach_guard'] if args.quick else list(STRATEGIES))
    behaviours = ['waypoints'] if args.quick else list(BEHAVIOURS)
    rows = {}
    # Warm-up (numba kernels, imports), as an evaluate worker has after its first trial.
    warm = scenarios(True)[0][1]
    for mode in ('camera', 'ideal'):
        run_trial(TrialSpec('chase', 'waypoints', warm, 0, duration_s=1.0, perception=mode))
    for mode in ('camera', 'ideal'):
        for strategy in strategies:
            sim_s = cpu_s = 0.0
            for label, sc in scenarios(args.quick):
                for behaviour in behaviours:
                    spec = TrialSpec(strategy, behaviour, sc, 1, duration_s=duration,
                                     perception=mode, scenario_label=label)
                    t0 = time.process_time()
                    run_trial(spec)
                    cpu_s += time.process_time() - t0
                    sim_s += duration
            rows[(mode, strategy)] = (sim_s, cpu_s)
            sys.stderr.write(f'{mode} {strategy}: {sim_s / cpu_s:.1f} sim-s per CPU-s\n')
    print(f'machine: {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, '
          f'load {os.getloadavg()[0]:.1f}; {duration:g} s trials, '
          f'{len(scenarios(args.quick))} maps x {len(behaviours)} behaviours per strategy\n')
    print('| strategy | camera sim-s / CPU-s | ideal sim-s / CPU-s |')
    print('|---|---|---|')
    for strategy in strategies:
        cells = []
        for mode in ('camera', 'ideal'):
            sim_s, cpu_s = rows[(mode, strategy)]
            cells.append(f'{sim_s / cpu_s:.1f}')
        print(f'| {strategy} | {" | ".join(cells)} |')
    totals = []
    for mode in ('camera', 'ideal'):
        sim_s = sum(v[0] for k, v in rows.items() if k[0] == mode)
        cpu_s = sum(v[1] for k, v in rows.items() if k[0] == mode)
        totals.append(f'{sim_s / cpu_s:.1f}')
    print(f'| **all** | {" | ".join(totals)} |')
    return 0


if __name__ == '__main__':
    sys.exit(main())
