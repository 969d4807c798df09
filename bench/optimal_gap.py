"""
Gap to optimal: on-line strategies' visible fraction next to the optimal ones.

Reads the per-trial JSON of two ``evaluate`` runs over the same suite and seeds (one
with the on-line strategies, one with ``optimal_worst_case,optimal_expected``, or
``team_optimal`` for teams), pairs trials by (scenario, behaviour, seed) and prints a
markdown table: each strategy's mean visible fraction, the optimal strategies' on the
same trials, and the paired gap (best optimal per behaviour, minus the strategy) with
its 95% CI.  A one-observer row of a team suite is paired with the team's optimum on
the same trial (the gap a team of two closes).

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


def _label(r: dict) -> str:
    """Return a trial's strategy with its team size (``team_cover x2``), as evaluate does."""
    k = int(r.get('observers', 1) or 1)
    return r['strategy'] if k == 1 else f"{r['strategy']} x{k}"


def gap_table(online: list[dict], optimal: list[dict], names=None) -> str:
    """
    Return the markdown table (percent) from two lists of per-trial results.

    ``names``: the optimal strategies (columns), default those of ``optimal`` in order;
    the gap is to the best of them per behaviour.
    """
    names = tuple(names or dict.fromkeys(r['strategy'] for r in optimal))
    key = {(r['strategy'], r['behaviour'], r['scenario'], r['seed']): r['visible_fraction']
           for r in optimal}
    behaviours = list(dict.fromkeys(r['behaviour'] for r in online))
    strategies = list(dict.fromkeys(_label(r) for r in online))
    lines = ['| behaviour | strategy | n | visible % | '
             + ''.join(f'{n} % | ' for n in names) + 'gap to optimal (pp, 95% CI) |',
             '|---|---|---|---|' + '---|' * len(names) + '---|']
    for beh in behaviours:
        opt_means = {}
        for name in names:
            vals = [v for (s, b, _, _), v in key.items() if s == name and b == beh]
            opt_means[name] = np.mean(vals) if vals else -1.0
        best = max(names, key=lambda n: opt_means[n])
        for strat in strategies:
            rows = [r for r in online if _label(r) == strat and r['behaviour'] == beh]
            pairs = [[r['visible_fraction']] + [key.get((n, beh, r['scenario'], r['seed']))
                                                for n in names] for r in rows]
            pairs = [p for p in pairs if all(v is not None for v in p)]
            if not pairs:
                continue
            arr = 100.0 * np.array(pairs)
            gap = arr[:, 1 + names.index(best)] - arr[:, 0]
            lines.append(f'| {beh} | {strat} | {len(arr)} | {arr[:, 0].mean():.1f} | '
                         + ''.join(f'{arr[:, 1 + i].mean():.1f} | ' for i in range(len(names)))
                         + f'{gap.mean():+.1f} [{gap.mean() - _ci95(gap):+.1f}, '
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
                   help='evaluate --json of the optimal strategies (optimal_worst_case,'
                        'optimal_expected, or team_optimal)')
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
