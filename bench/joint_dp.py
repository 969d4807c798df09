"""
Benchmark of the joint-state DP: time and memory against the grid size.

Each size runs in its own process (so the peak RSS is that size's): an n x n room
(n units, resolution 1, a few obstacles), stay + 8-neighbour moves for both players,
then the game build (visibility of all node pairs), eq. (5) stationary (discount
0.95, value iteration to 1e-4), eq. (6) stationary, and the invariant set.  A plain
numpy gather kernel of the same backup, timed over a few iterations in the same
process, is the baseline.

Run: ``.venv/bin/python -m bench.joint_dp [--sizes 8 16 24 32]``
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time

import numpy as np


def room(n: int):
    """Return an n x n scenario with three obstacles (about 6 % of the area)."""
    from tracker_planner.scenario import scenario_from_dict
    a, b, c = round(0.25 * n), round(0.5 * n), round(0.75 * n)
    w = max(1, round(0.08 * n))
    obstacles = [[[a, a], [a + w, a], [a + w, b], [a, b]],
                 [[b, c], [c, c], [c, c + w], [b, c + w]],
                 [[c - w, a - w // 2], [c, a - w // 2], [c, a + w], [c - w, a + w]]]
    return scenario_from_dict({
        'name': f'room{n}', 'workspace': [float(n), float(n)], 'obstacles': obstacles,
        'observer': {'start': [0.5, 0.5], 'max_speed': 1.0},
        'target': {'start': [n - 0.5, n - 0.5], 'max_speed': 1.0,
                   'motion': {'type': 'evasive'}}})


def numpy_backup(game, v: np.ndarray, mode: str) -> np.ndarray:
    """One backup of eq. (5)/(6) with numpy gathers (baseline); invalid moves -> stay."""
    tn = np.where(game.tgt_next >= 0, game.tgt_next, np.arange(len(game.tgt_nodes))[:, None])
    on = np.where(game.obs_next >= 0, game.obs_next, np.arange(len(game.obs_nodes))[:, None])
    if mode == 'worst_case':
        m = v[:, tn[:, 0]]
        for a in range(1, tn.shape[1]):
            np.maximum(m, v[:, tn[:, a]], out=m)
    else:
        valid = (game.tgt_next >= 0).astype(np.float32)
        m = np.zeros_like(v)
        for a in range(tn.shape[1]):
            m += v[:, tn[:, a]] * valid[:, a]
        m /= valid.sum(axis=1)
    out = game.obs_cost[0] + 0.95 * m[on[:, 0]]
    for u in range(1, on.shape[1]):
        np.minimum(out, game.obs_cost[u] + 0.95 * m[on[:, u]], out=out)
    return out + game.stage_loss


def run_one(n: int) -> dict:
    """Measure one grid size (called in a child process)."""
    from tracker_planner.optimal.game import build_game, GameConfig
    from tracker_planner.optimal.solver import _target_reduce, team_min
    from tracker_planner.optimal.solver import invariant_set, solve
    scenario = room(n)
    # Compile the kernels on a tiny game first so compile time is not counted.
    tiny = build_game(room(6), GameConfig(resolution_m=1.0))
    solve(tiny, 'worst_case', horizon=2)
    solve(tiny, 'expected', horizon=2)
    t, c = time.perf_counter(), time.process_time()
    game = build_game(scenario, GameConfig(resolution_m=1.0))
    t_build = time.perf_counter() - t
    row = {'n': n, 'joint_states': game.n_states, 'nodes': len(game.obs_nodes),
           'build_s': t_build}
    for model in ('worst_case', 'expected'):
        t = time.perf_counter()
        sol = solve(game, model, discount=0.95)
        row[f'{model}_s'] = time.perf_counter() - t
        row['cpu_total_s'] = time.process_time() - c
        row[f'{model}_iterations'] = sol.iterations
    t = time.perf_counter()
    inv, _, iters = invariant_set(game)
    row['invariant_s'] = time.perf_counter() - t
    row['invariant_iterations'] = iters
    row['invariant_fraction'] = float(inv.mean())
    # Per-backup cost: compiled kernels vs the numpy baseline, same inputs.
    v = np.random.default_rng(0).random(game.stage_loss.shape, dtype=np.float32)
    m, out = np.empty_like(v), np.empty_like(v)
    reps = 5
    t = time.perf_counter()
    for _ in range(reps):
        _target_reduce(v, game.tgt_next, 0, m)
        team_min(game.observers, m, 0.95, out)
        out += game.stage_loss
    row['backup_numba_ms'] = 1e3 * (time.perf_counter() - t) / reps
    t = time.perf_counter()
    for _ in range(reps):
        ref = numpy_backup(game, v, 'worst_case')
    row['backup_numpy_ms'] = 1e3 * (time.perf_counter() - t) / reps
    row['kernels_agree'] = bool(np.allclose(ref, out, atol=1e-5))
    row['load_avg_1min'] = os.getloadavg()[0]
    row['total_s'] = t_build + row['worst_case_s'] + row['expected_s']
    row['peak_rss_mb'] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return row


def main(argv=None) -> int:
    """Run every size in a child process and print a markdown table."""
    p = argparse.ArgumentParser(prog='bench.joint_dp')
    p.add_argument('--sizes', type=int, nargs='+', default=[8, 12, 16, 24, 32])
    p.add_argument('--single', type=int, default=None, help=argparse.SUPPRESS)
    p.add_argument('--quick', action='store_true', help='sizes 8 and 12 only')
    args = p.parse_args(argv)
    if args.quick:
        args.sizes = [8, 12]
    if args.single is not None:
        print(json.dumps(run_one(args.single)))
        return 0
    rows = []
    for n in args.sizes:
        sys.stderr.write(f'bench.joint_dp: {n} x {n} ...\n')
        res = subprocess.run([sys.executable, '-m', 'bench.joint_dp', '--single', str(n)],
                             capture_output=True, text=True, check=True)
        rows.append(json.loads(res.stdout.strip().splitlines()[-1]))
    print('| grid | joint states | build (vis.) s | eq. (5) s (iters) | eq. (6) s (iters) | '
          'invariant set s (iters) | total s (CPU s) | backup numba / numpy ms | peak RSS MB | '
          'load |')
    print('|---|---|---|---|---|---|---|---|---|---|')
    for r in rows:
        print(f"| {r['n']}x{r['n']} | {r['joint_states']:,} | {r['build_s']:.2f} | "
              f"{r['worst_case_s']:.2f} ({r['worst_case_iterations']}) | "
              f"{r['expected_s']:.2f} ({r['expected_iterations']}) | "
              f"{r['invariant_s']:.2f} ({r['invariant_iterations']}) | "
              f"{r['total_s']:.1f} ({r['cpu_total_s']:.1f}) | "
              f"{r['backup_numba_ms']:.1f} / {r['backup_numpy_ms']:.1f}"
              f"{'' if r['kernels_agree'] else ' (DIFFER)'} | {r['peak_rss_mb']:.0f} | "
              f"{r['load_avg_1min']:.1f} |")
    return 0


if __name__ == '__main__':
    sys.exit(main())
