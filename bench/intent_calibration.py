"""
Calibration and speed of the intent model's destination posterior, on synthetic tracks.

Run: ``.venv/bin/python -m bench.intent_calibration [--maps N] [--seed S] [--duration T]
[--fit] [--markdown]``

Tracks: a goal-directed target (``goals`` motion, the simulator's behaviour at 1.3x
the observer's max speed, the default pause, heading noise and change-of-mind rate)
on ``N`` maps generated fresh with ``mapgen`` (clutter, rooms and corridors in turn,
five destinations each, map seeds from ``S``), sampled every stage (0.5 s) with
2 cm position noise.  The model sees the samples only; the truth (the destination
the behaviour is heading for) scores it:

- a reliability table over every (destination, sample): when the posterior says p,
  how often is that destination the true one;
- per leg (from each new destination the target draws), the seconds of track until
  the posterior on the true destination first reaches 0.9 (median over legs; legs
  that end first count as never).

``--fit`` grid-searches ``beta`` and ``tempering`` for the least log loss on these
tracks; fit on seeds that are not the ones reported (the figures in docs/strategies.md
were fitted on seeds 9000-9011 and reported on 9500+).
"""

from __future__ import annotations

import argparse
from dataclasses import replace
import math
import sys

import numpy as np
from tracker_planner import mapgen
from tracker_planner.intent import (expected_calibration_error, IntentConfig, IntentModel,
                                    reliability_table, time_to_confidence)

STYLES = (('clutter', {'n_obstacles': 24, 'size_m': 1.6, 'min_gap_m': 0.6}),
          ('rooms', {'nx': 4, 'ny': 3, 'furniture': 1}),
          ('corridors', {}))


def track_map(i: int, seed: int):
    """Return map i of the series from ``seed``: a style in turn, five destinations."""
    style, opts = STYLES[i % len(STYLES)]
    return mapgen.generate(style, seed + i, destinations=5, **opts)


def synthetic_track(scenario, seed: int, duration_s: float, ratio: float = 1.3,
                    sample_s: float = 0.5, noise_m: float = 0.02) -> dict:
    """
    Return one goal-directed track: times, observed positions, true destination, legs.

    The target runs the simulator's ``goals`` behaviour at ``ratio`` x the observer's
    max speed; ``legs`` are (start_s, end_s, destination) from the behaviour's draws.
    """
    from sim_world.behaviours import make_behaviour
    from sim_world.world import World
    vt = ratio * scenario.observer.max_speed
    motion = replace(scenario.target.motion, speed=vt)
    sc = replace(scenario, target=replace(scenario.target, max_speed=vt, motion=motion))
    world = World(sc, seed=seed)
    beh = make_behaviour(sc, seed=seed)
    rng = np.random.default_rng([seed, 5])
    dt = 0.1
    every = int(round(sample_s / dt))
    t, xy, truth = [], [], []
    for i in range(int(round(duration_s / dt))):
        g = world.state('target')
        world.command('target', *beh.command(world.time_s, g, world.state('observer')))
        if i % every == 0:
            t.append(world.time_s)
            xy.append(np.array(g.position) + noise_m * rng.standard_normal(2))
            truth.append(beh.dest)
        world.step(dt)
    hist = beh.history
    legs = [(a[0], b[0] if b is not None else duration_s, a[1])
            for a, b in zip(hist, hist[1:] + [None])]
    return {'scenario': sc, 't': np.array(t), 'xy': np.array(xy), 'truth': np.array(truth),
            'legs': legs}


def score(tracks, config: IntentConfig) -> dict:
    """Run the model on each track; return the reliability table, log loss and times to 0.9."""
    probs, hits, logloss, ttc = [], [], [], []
    for tr in tracks:
        model = IntentModel(tr['scenario'], config=config)
        post = np.array([model.update(p, t).copy() for t, p in zip(tr['t'], tr['xy'])])
        dest = post[:, :model.n]
        onehot = np.eye(model.n)[tr['truth']]
        probs.append(dest.ravel())
        hits.append(onehot.ravel())
        logloss.append(-np.log(np.maximum(dest[np.arange(len(dest)), tr['truth']], 1e-12)))
        p_true = dest[np.arange(len(dest)), tr['truth']]
        for start, end, _ in tr['legs']:
            if end - start >= 1.0:
                ttc.append(time_to_confidence(tr['t'], p_true, start, end))
    table = reliability_table(np.concatenate(probs), np.concatenate(hits))
    ttc = np.array(ttc)
    return {'table': table, 'ece': expected_calibration_error(table),
            'log_loss': float(np.mean(np.concatenate(logloss))),
            'ttc': ttc, 'ttc_median_s': float(np.median(ttc)) if len(ttc) else math.nan,
            'reached': float(np.mean(np.isfinite(ttc))) if len(ttc) else math.nan}


def tracks(n_maps: int, seed: int, duration_s: float) -> list:
    """Return one synthetic track per map of the series."""
    return [synthetic_track(track_map(i, seed), seed + i, duration_s) for i in range(n_maps)]


def markdown(result: dict) -> str:
    """Return the reliability table and the time-to-0.9 line as markdown."""
    lines = ['| posterior bin | samples | mean posterior | observed frequency |',
             '|---|---|---|---|']
    for lo, hi, n, m, f in result['table']:
        if n:
            lines.append(f'| {lo:.1f}-{hi:.1f} | {n} | {m:.3f} | {f:.3f} |')
    lines.append('')
    lines.append(f'Expected calibration error {result["ece"]:.3f}; log loss '
                 f'{result["log_loss"]:.3f}; time to 0.9 on the true destination: median '
                 f'{result["ttc_median_s"]:.1f} s over {len(result["ttc"])} legs '
                 f'({100 * result["reached"]:.0f} % of legs reach 0.9 before they end).')
    return '\n'.join(lines)


def main(argv=None) -> int:
    """Score (or fit) the intent model on fresh synthetic tracks."""
    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    p.add_argument('--maps', type=int, default=12)
    p.add_argument('--seed', type=int, default=9500)
    p.add_argument('--duration', type=float, default=90.0)
    p.add_argument('--fit', action='store_true')
    p.add_argument('--markdown', action='store_true')
    args = p.parse_args(argv)
    trs = tracks(args.maps, args.seed, args.duration)
    if args.fit:
        best = None
        for beta, eps in ((4.0, 0.1), (8.0, 0.1), (8.0, 0.2), (12.0, 0.2), (16.0, 0.3),
                          (12.0, 0.4), (20.0, 0.3)):
            for temp in (0.3, 0.5, 0.7, 1.0):
                r = score(trs, IntentConfig(beta=beta, tempering=temp, outlier_p=eps))
                print(f'beta {beta:4.1f} eps {eps:.1f} tempering {temp:.1f}: log loss '
                      f'{r["log_loss"]:.4f} '
                      f'ece {r["ece"]:.3f} ttc median {r["ttc_median_s"]:.1f} s', flush=True)
                if best is None or r['log_loss'] < best[0]:
                    best = (r['log_loss'], beta, temp)
        print(f'best: beta {best[1]} tempering {best[2]}')
        return 0
    r = score(trs, IntentConfig())
    print(markdown(r) if args.markdown else r)
    return 0


if __name__ == '__main__':
    sys.exit(main())
