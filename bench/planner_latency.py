"""
Decision latency of the on-line strategies: p50/p99 for 64 moves + stay.

Run: ``.venv/bin/python -m bench.planner_latency [--decisions N] [--repeat R]
[--strategies a,b]``

On the default scenario, N (observer, target) pairs are drawn with a seeded
generator: both free, the target visible from the observer at 0.8-3 m, a random
target velocity.  Each strategy (16 headings x 4 speeds = 64 moves, plus stay)
decides on every pair after one warm-up call; we report wall-clock and
thread-CPU percentiles (the CPU figure is what the strategy costs on a loaded
machine).  Baseline in the same run: ``candidate_actions`` alone (the 65
collision checks every strategy starts with).

Every pair is decided in R passes (default 3) with the geodesic field caches
cleared before each decision (cold: no cached Dijkstra field helps).  The main
columns take, per pair, the least time over the passes: on a shared VM a single
decision's CPU time also carries other jobs' interference (cache refills, steal
time), which made the single-pass p99 swing 3-19 ms between identical runs.  The
last column is the p99 of the first pass alone, for comparison.

``--replans SUITE`` measures ``intent_dp`` instead: its replans (the receding-horizon
DP on the predicted route, ``IntentDP.plan``) in goal-directed trials (ideal
perception, the suite's target speed ratio, 40 s) on the suite's maps; it reports
the wall-clock and thread-CPU percentiles of the replans and of all its decisions.

``--map scan`` measures map-free decisions instead (``tracker_planner.mapfree``),
whose cost depends on the map the scans have built so far, so the decisions are
those of closed-loop trials (camera mode, as the nodes run them) on freshly
generated maps: every decision is timed with the scan model's update it
includes (the scans since the last decision integrated into the grid, and, at
most every ``map_period_s``, the planning map rebuilt), in thread CPU time.
Reported: p50/p99/max over all decisions, the share of decisions that rebuilt
the map, and the p99 of the others.
"""

from __future__ import annotations

import argparse
import math
import os
import time

import numpy as np
from tracker_planner import geometry as geo
from tracker_planner.geometry import kernels
from tracker_planner.resources import resolve_scenario
from tracker_planner.scenario import load_scenario
from tracker_planner.strategies import (candidate_actions, make_strategy, ObserverState,
                                        TargetBelief)
from tracker_planner.strategies.geodesic import clear_field_caches

DEFAULT = ('chase', 'max_probability', 'max_probability_heading', 'max_probability_cartesian',
           'max_escape_time', 'max_escape_time_geodesic', 'escape_lookahead', 'visibility_chase')


def _pairs(sc, n, rng):
    out = []
    while len(out) < n:
        o = rng.uniform([0.5, 0.5], [sc.workspace.width - 0.5, sc.workspace.height - 0.5])
        ang = rng.uniform(0, 2 * math.pi)
        t = o + rng.uniform(0.8, 3.0) * np.array([math.cos(ang), math.sin(ang)])
        pts = np.array([o, t])
        if not geo.segments_free(sc, sc.observer.radius, pts, pts).all():
            continue
        if not geo.visible_from(sc, o[None], t[None])[0, 0]:
            continue
        v = rng.normal(0, 0.3, 2)
        out.append((ObserverState(tuple(o), ang), TargetBelief(tuple(t), tuple(v))))
    return out


def _measure(fn, pairs, repeat):
    wall = np.zeros((repeat, len(pairs)))
    cpu = np.zeros((repeat, len(pairs)))
    for r in range(repeat):
        for i, (o, b) in enumerate(pairs):
            clear_field_caches()
            w0, c0 = time.perf_counter(), time.thread_time()
            fn(o, b)
            cpu[r, i] = time.thread_time() - c0
            wall[r, i] = time.perf_counter() - w0
    w, c = wall.min(axis=0) * 1e3, cpu.min(axis=0) * 1e3
    return np.percentile(w, 50), np.percentile(w, 99), np.percentile(c, 50), \
        np.percentile(c, 99), np.percentile(cpu[0] * 1e3, 99)


def replans(suite_path: str, n_maps: int, duration_s: float) -> None:
    """Print the latency of intent_dp's replans in goal-directed trials on a suite's maps."""
    from tracker_planner.commands.evaluate import load_suite
    from tracker_planner.evaluation import run_trial, TrialSpec
    from tracker_planner.strategies.intent_dp import IntentDP
    suite = load_suite(suite_path)
    wall, cpu = [], []
    plan = IntentDP.plan

    def timed(self, *args, **kwargs):
        w0, c0 = time.perf_counter(), time.thread_time()
        try:
            return plan(self, *args, **kwargs)
        finally:
            if self.replans > 0 and (time.perf_counter() - w0) < 30:
                wall.append(time.perf_counter() - w0)
                cpu.append(time.thread_time() - c0)

    IntentDP.plan = timed
    decisions = []
    try:
        for i, (label, sc) in enumerate(suite['scenarios'][:n_maps]):
            spec = TrialSpec('intent_dp', 'goals', sc, suite['seed'] + 1000 * i,
                             duration_s=duration_s,
                             target_speed_ratio=suite['target_speed_ratio'],
                             scenario_label=label)
            n0 = len(wall)
            res = run_trial(spec, clock=time.perf_counter)
            # the warm-up's plan is not a replan of the trial
            del wall[n0:n0 + 1], cpu[n0:n0 + 1]
            decisions.extend(res.decision_times_s)
            print(f'{label}: {len(wall) - n0} replans, visible {res.visible_fraction:.3f}',
                  flush=True)
    finally:
        IntentDP.plan = plan
    w, c, d = (np.array(x) * 1e3 for x in (wall, cpu, decisions))
    print(f'suite {suite["name"]}, {n_maps} maps x {duration_s:g} s, {len(w)} replans, '
          f'{len(d)} decisions; load average {os.getloadavg()[0]:.1f}')
    print('| intent_dp | n | wall p50 ms | wall p99 ms | wall max ms | CPU p50 ms | '
          'CPU p99 ms | CPU max ms |')
    print('|---|---|---|---|---|---|---|---|')
    print(f'| replans | {len(w)} | {np.percentile(w, 50):.1f} | {np.percentile(w, 99):.1f} | '
          f'{w.max():.1f} | {np.percentile(c, 50):.1f} | {np.percentile(c, 99):.1f} | '
          f'{c.max():.1f} |')
    print(f'| all decisions (wall) | {len(d)} | {np.percentile(d, 50):.1f} | '
          f'{np.percentile(d, 99):.1f} | {d.max():.1f} | | | |')


def map_free(strategies, n_maps: int, duration_s: float, seed: int) -> None:
    """Print the map-free decision latencies of closed-loop trials (module docstring)."""
    from tracker_planner import mapgen
    from tracker_planner.evaluation import trial_scenario, TrialSpec
    from tracker_planner.loop.system import make_system
    styles = ('corridors', 'clutter', 'rooms')
    print(f'map-free: {n_maps} fresh maps ({", ".join(styles)}, seeds {seed}..), random '
          f'target, {duration_s:g} s camera-mode trials; load average '
          f'{os.getloadavg()[0]:.1f}')
    print('| strategy | decisions | CPU p50 ms | CPU p99 ms | CPU max ms | map rebuilt in | '
          'CPU p99 ms, no rebuild | rebuild p50 ms |')
    print('|---|---|---|---|---|---|---|---|')
    for name in strategies:
        times, rebuilt = [], []
        for k in range(n_maps):
            sc = mapgen.generate(styles[k % len(styles)], seed + k)
            sc = trial_scenario(TrialSpec(name, 'random', sc, seed + k))
            system = make_system(sc, name, seed + k, map_mode='scan')
            strategy = system.planning.strategy
            decide = strategy.decide

            def timed(observer, belief, time_s, decide=decide, strategy=strategy):
                before = strategy.model.refreshed_s
                c0 = time.thread_time()
                out = decide(observer, belief, time_s)
                times.append(time.thread_time() - c0)
                rebuilt.append(strategy.model.refreshed_s != before)
                return out

            strategy.decide = timed
            system.run(duration_s)
        t, r = np.array(times) * 1e3, np.array(rebuilt)
        rest = t[~r] if (~r).any() else np.array([np.nan])
        print(f'| {name} | {len(t)} | {np.percentile(t, 50):.2f} | {np.percentile(t, 99):.2f} '
              f'| {t.max():.2f} | {100 * r.mean():.0f} % | {np.percentile(rest, 99):.2f} | '
              f'{np.percentile(t[r], 50) if r.any() else math.nan:.2f} |', flush=True)


def main() -> None:
    """Print a markdown table of decision latencies."""
    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    p.add_argument('--decisions', type=int, default=300)
    p.add_argument('--strategies', default=','.join(DEFAULT))
    p.add_argument('--scenario', default='default')
    p.add_argument('--repeat', type=int, default=3,
                   help='passes per pair; the least time per pair is reported (default 3)')
    p.add_argument('--quick', action='store_true', help='30 decisions, 1 pass')
    p.add_argument('--replans', metavar='SUITE',
                   help="intent_dp's replans in goal-directed trials on the suite's maps")
    p.add_argument('--map', choices=('known', 'scan'), default='known',
                   help='scan: map-free decisions in closed-loop trials (module docstring)')
    p.add_argument('--maps', type=int, default=None,
                   help='maps: of the suite with --replans (default 8), fresh with --map scan '
                        '(default 6)')
    p.add_argument('--duration', type=float, default=None,
                   help='trial duration in s: --replans (default 40), --map scan (default 20)')
    p.add_argument('--seed', type=int, default=7300,
                   help='--map scan: first map seed (default 7300)')
    args = p.parse_args()
    if args.replans:
        kernels.load(('geometry', 'csgraph'))
        replans(args.replans, args.maps or 8, args.duration or 40.0)
        return
    if args.map == 'scan':
        kernels.load(('geometry', 'csgraph'))
        names = args.strategies.split(',') if args.strategies != ','.join(DEFAULT) else \
            ['reach_guard', 'escape_tree', 'chase']
        map_free(names, args.maps or 6, args.duration or 20.0, args.seed)
        return
    if args.quick:
        args.decisions, args.repeat = 30, 1
    # the kernels the planner node preloads (preload_kernels), so small questions too
    # take the compiled path, as in the node
    kernels.load(('geometry', 'csgraph'))
    sc = load_scenario(resolve_scenario(args.scenario))
    pairs = _pairs(sc, args.decisions, np.random.default_rng(6))
    print(f'scenario {sc.name}, {args.decisions} decisions x {args.repeat} passes (least '
          f'per pair), 16 headings x 4 speeds + stay; load average {os.getloadavg()[0]:.1f}')
    print('| strategy | wall p50 ms | wall p99 ms | CPU p50 ms | CPU p99 ms | '
          'CPU p99 ms, 1 pass |')
    print('|---|---|---|---|---|---|')
    base = _measure(lambda o, b: candidate_actions(sc, o), [pairs[0]] + pairs, args.repeat)
    print('| (baseline: candidate_actions) | ' + ' | '.join(f'{x:.2f}' for x in base) + ' |')
    for name in args.strategies.split(','):
        s = make_strategy(name, sc, n_headings=16, n_speeds=4)
        s.decide(*pairs[0], 0.0)
        assert len(s.candidates(pairs[0][0])) <= 65
        row = _measure(lambda o, b: s.decide(o, b, 0.0), pairs, args.repeat)
        print(f'| {name} | ' + ' | '.join(f'{x:.2f}' for x in row) + ' |', flush=True)


if __name__ == '__main__':
    main()
