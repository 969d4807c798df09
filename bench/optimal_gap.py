"""
Gap to optimal: on-line strategies' visible fraction next to the optimal ones.

Reads the per-trial JSON of two ``evaluate`` runs over the same suite and seeds (one
with the on-line strategies, one with ``optimal_worst_case,optimal_expected``), pairs
trials by (scenario, behaviour, seed) and prints a markdown table: each strategy's mean
visible fraction, the optimal strategies' on the same trials, and the paired gap
(best optimal of the two per behaviour, minus the strategy) with its 95% CI.

Run::

    evaluate --suite S --json online.json
    evaluate --suite S --strategies optimal_worst_case,optimal_expected --json optimal.json
    .venv/bin/python -m bench.optimal_gap online.json optimal.json
"""

from __future__ import annotations

import argparse
import json
import math
import sys

import numpy as np

OPTIMAL = ('optimal_worst_case', 'optimal_expected')


def _ci95(x: np.ndarray) -> float:
    if len(x) < 2:
        return float('nan')
    from scipy import stats
    return float(stats.t.ppf(0.975, len(x) - 1) * x.std(ddof=1) / math.sqrt(len(x)))


def gap_table(online: list[dict], optimal: list[dict]) -> str:
    """Return the markdown table (percent) from two lists of per-trial results."""
    key = {(r['strategy'], r['behaviour'], r['scenario'], r['seed']): r['visible_fraction']
           for r in optimal}
    behaviours = list(dict.fromkeys(r['behaviour'] for r in online))
    strategies = list(dict.fromkeys(r['strategy'] for r in online))
    lines = ['| behaviour | strategy | n | visible % | optimal_worst_case % | '
             'optimal_expected % | gap to optimal (pp, 95% CI) |', '|---|---|---|---|---|---|---|']
    for beh in behaviours:
        opt_means = {}
        for name in OPTIMAL:
            vals = [v for (s, b, _, _), v in key.items() if s == name and b == beh]
            opt_means[name] = np.mean(vals) if vals else -1.0
        best = max(OPTIMAL, key=lambda n: opt_means[n])
        for strat in strategies:
            rows = [r for r in online if r['strategy'] == strat and r['behaviour'] == beh]
            pairs = [(r['visible_fraction'], key.get((OPTIMAL[0], beh, r['scenario'], r['seed'])),
                      key.get((OPTIMAL[1], beh, r['scenario'], r['seed']))) for r in rows]
            pairs = [p for p in pairs if p[1] is not None and p[2] is not None]
            if not pairs:
                continue
            arr = 100.0 * np.array(pairs)
            gap = arr[:, 1 + OPTIMAL.index(best)] - arr[:, 0]
            lines.append(f'| {beh} | {strat} | {len(arr)} | {arr[:, 0].mean():.1f} | '
                         f'{arr[:, 1].mean():.1f} | {arr[:, 2].mean():.1f} | '
                         f'{gap.mean():+.1f} [{gap.mean() - _ci95(gap):+.1f}, '
                         f'{gap.mean() + _ci95(gap):+.1f}] |')
    return '\n'.join(lines)


#: --quick: both evaluate runs on one small map, one seed, short trials.
QUICK_ARGS = ('default', '--behaviours', 'random', '--trials', '1', '--duration', '10',
              '--jobs', '1', '--quiet')


def _quick_runs(folder: str) -> tuple[str, str]:
    """Run evaluate twice (chase, then the optimal strategies); return the two JSON paths."""
    import os
    import subprocess
    paths = []
    for label, strategies in (('online', 'chase'), ('optimal', ','.join(OPTIMAL))):
        path = os.path.join(folder, f'{label}.json')
        cmd = [os.path.join(os.path.dirname(sys.executable), 'evaluate'), *QUICK_ARGS,
               '--strategies', strategies, '--json', path]
        sys.stderr.write('bench.optimal_gap: ' + ' '.join(cmd[1:]) + '\n')
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
        paths.append(path)
    return paths[0], paths[1]


def main(argv=None) -> int:
    """Print the gap table of two evaluate JSON files (or of a quick pair of runs)."""
    p = argparse.ArgumentParser(prog='bench.optimal_gap')
    p.add_argument('online', nargs='?', help='evaluate --json of the on-line strategies')
    p.add_argument('optimal', nargs='?',
                   help='evaluate --json of optimal_worst_case,optimal_expected')
    p.add_argument('--quick', action='store_true',
                   help='instead: run both evaluates on the default map (random target, one '
                        '10 s trial, chase) and print their table')
    args = p.parse_args(argv)
    if args.quick == bool(args.online and args.optimal):
        p.error('give the two evaluate JSON files, or --quick')
    import tempfile
    folder = tempfile.TemporaryDirectory(prefix='optimal_gap_')
    online, optimal = _quick_runs(folder.name) if args.quick else (args.online, args.optimal)
    trials = []
    for path in (online, optimal):
        with open(path, encoding='utf-8') as f:
            trials.append(json.load(f)['trials'])
    folder.cleanup()
    print(gap_table(*trials))
    return 0


if __name__ == '__main__':
    sys.exit(main())
