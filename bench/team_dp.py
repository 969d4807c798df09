"""
Benchmark of the team's joint-state DP over (o1, o2, t): time and memory against size.

Each size runs in its own process (so the peak RSS is that size's): the n x n room of
``bench.joint_dp`` (resolution 1, three obstacles) with two identical observers, stay +
8-neighbour moves for every player, then the game build (visibility of all node pairs),
the invariant set, eq. (6) stationary and eq. (5) stationary with its ties broken by
eq. (6) (what ``team_optimal`` solves; discount 0.95, value iteration to 1e-4, policy
extraction included).  The per-backup cost of the separable team min (A1 + A2 moves
per state) is compared with the plain min over all A1 x A2 joint actions (numpy, one
backup), which must agree.

Run: ``.venv/bin/python -m bench.team_dp [--sizes 10 12 15]``, or on a scenario:
``.venv/bin/python -m bench.team_dp --scenario NAME --resolutions 0.5``
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import resource
import subprocess
import sys
import time

from bench.joint_dp import room
import numpy as np


def joint_action_backup(game, m: np.ndarray, discount: float) -> np.ndarray:
    """Return the min over all (u1, u2) of c1 + c2 + discount * m(o1+u1, o2+u2, t)."""
    a, b = game.observers
    out = np.full(m.shape, np.inf, dtype=np.float32)
    for u1, u2 in itertools.product(range(len(a.offsets)), range(len(b.offsets))):
        n1, n2 = a.successors[:, u1], b.successors[:, u2]
        q = a.cost[u1] + b.cost[u2] + np.float32(discount) * m[np.maximum(n1, 0)][
            :, np.maximum(n2, 0)]
        ok = (n1 >= 0)[:, None, None] & (n2 >= 0)[None, :, None]
        np.minimum(out, np.where(ok, q, np.inf), out=out)
    return out


def run_one(n: int, scenario_name: str = '', resolution_m: float = 1.0) -> dict:
    """Measure one grid size, or ``scenario_name`` at ``resolution_m`` (in a child process)."""
    from tracker_planner.optimal.game import build_team_game, GameConfig
    from tracker_planner.optimal.solver import _target_reduce, invariant_set, solve, team_min
    config = GameConfig(resolution_m=1.0)
    if scenario_name:
        from tracker_planner.resources import resolve_scenario
        from tracker_planner.scenario import load_scenario
        scenario = load_scenario(resolve_scenario(scenario_name))
    else:
        scenario = room(n)

    def pair(scenario):
        return build_team_game(scenario, config, (scenario.observer, scenario.observer))

    tiny = pair(room(5))  # compile the kernels first
    solve(tiny, 'worst_case', horizon=2, tie_break=np.zeros(tiny.shape, np.float32))
    load0 = os.getloadavg()[0]
    t0 = time.perf_counter()
    c0 = time.process_time()
    config = GameConfig(resolution_m=resolution_m)
    game = pair(scenario)
    row = {'n': n, 'map': f'{scenario.name} h={resolution_m:g}' if scenario_name else
           f'{n}x{n}', 'joint_states': game.n_states, 'nodes': len(game.target.nodes),
           'build_s': time.perf_counter() - t0}
    t = time.perf_counter()
    inv = invariant_set(game)
    row.update(invariant_s=time.perf_counter() - t, invariant_iterations=inv[2],
               invariant_fraction=float(inv[0].mean()))
    t = time.perf_counter()
    expected = solve(game, 'expected', discount=0.95, invariant=inv[:2])
    row.update(expected_s=time.perf_counter() - t, expected_iterations=expected.iterations)
    t = time.perf_counter()
    worst = solve(game, 'worst_case', discount=0.95, invariant=inv[:2],
                  tie_break=expected.target_reduced)
    row.update(worst_case_s=time.perf_counter() - t, worst_case_iterations=worst.iterations)
    row['total_s'] = time.perf_counter() - t0
    row['cpu_total_s'] = time.process_time() - c0
    row['load_avg_1min'] = [load0, os.getloadavg()[0]]
    del expected, worst
    # Per-backup cost: separable team min against the min over all joint actions.
    m = np.random.default_rng(0).random(game.shape, dtype=np.float32)
    out, scratch = np.empty_like(m), np.empty_like(m)
    reps = 3
    t = time.perf_counter()
    for _ in range(reps):
        _target_reduce(m, game.tgt_next, 0, out)
        team_min(game.observers, m, 0.95, out, scratch)
    row['backup_separable_ms'] = 1e3 * (time.perf_counter() - t) / reps
    t = time.perf_counter()
    _target_reduce(m, game.tgt_next, 0, scratch)
    ref = joint_action_backup(game, m, 0.95)
    row['backup_joint_actions_ms'] = 1e3 * (time.perf_counter() - t)
    row['backups_agree'] = bool(np.allclose(ref, out, rtol=1e-6, atol=1e-6))
    row['peak_rss_mb'] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return row


def main(argv=None) -> int:
    """Run every size in a child process and print a markdown table."""
    p = argparse.ArgumentParser(prog='bench.team_dp')
    p.add_argument('--sizes', type=int, nargs='+', default=[10, 12, 15])
    p.add_argument('--scenario', default='', help='a scenario name or file instead of rooms')
    p.add_argument('--resolutions', type=float, nargs='+', default=[0.5],
                   help='grid resolutions (m) for --scenario')
    p.add_argument('--single', type=float, default=None, help=argparse.SUPPRESS)
    p.add_argument('--quick', action='store_true', help='sizes 6 and 8 only')
    args = p.parse_args(argv)
    if args.quick:
        args.sizes = [6, 8]
    if args.single is not None:
        if args.scenario:
            print(json.dumps(run_one(0, args.scenario, args.single)))
        else:
            print(json.dumps(run_one(int(args.single))))
        return 0
    rows = []
    runs = ([['--scenario', args.scenario, '--single', str(h)] for h in args.resolutions]
            if args.scenario else [['--single', str(n)] for n in args.sizes])
    for extra in runs:
        sys.stderr.write(f'bench.team_dp: {" ".join(extra)}, two observers ...\n')
        sys.stderr.flush()
        res = subprocess.run([sys.executable, '-m', 'bench.team_dp'] + extra,
                             capture_output=True, text=True)
        if res.returncode != 0:
            sys.stderr.write(res.stderr)
            return 1
        rows.append(json.loads(res.stdout.strip().splitlines()[-1]))
    print('| grid | joint states | build s | invariant set s (iters) | eq. (6) s (iters) | '
          'eq. (5) s (iters) | total s (CPU s) | backup separable / all (u1,u2) ms | '
          'peak RSS MB | load before-after |')
    print('|---|---|---|---|---|---|---|---|---|---|')
    for r in rows:
        print(f"| {r['map']} | {r['joint_states']:,} | {r['build_s']:.2f} | "
              f"{r['invariant_s']:.2f} ({r['invariant_iterations']}) | "
              f"{r['expected_s']:.2f} ({r['expected_iterations']}) | "
              f"{r['worst_case_s']:.2f} ({r['worst_case_iterations']}) | "
              f"{r['total_s']:.1f} ({r['cpu_total_s']:.1f}) | "
              f"{r['backup_separable_ms']:.0f} / {r['backup_joint_actions_ms']:.0f}"
              f"{'' if r['backups_agree'] else ' (DIFFER)'} | {r['peak_rss_mb']:.0f} | "
              f"{r['load_avg_1min'][0]:.1f}-{r['load_avg_1min'][1]:.1f} |")
    return 0


if __name__ == '__main__':
    sys.exit(main())
