"""
A picture of one intent_dp trial: the destination posterior and the predicted route.

Run: ``.venv/bin/python -m bench.intent_picture [--style corridors] [--seed 41000]
[--at 20] [--out docs/images/intent_trial.png]``

One goal-directed trial (ideal perception, target 1.3x faster than the observer, 60 s)
on a map generated fresh with ``mapgen``.  Left: the map, the destinations (the
disc's area is the posterior at time ``--at``), the target's and the observer's
tracks (crosses: target out of view), and at ``--at`` the predicted routes (width by
weight) and the DP's observer plan.  Right: the posterior of each destination over
time, the true destination shaded.
"""

from __future__ import annotations

import argparse

import numpy as np
from tracker_planner import mapgen
from tracker_planner.evaluation import (IdealLoop, trial_scenario, trial_strategy, TrialSpec,
                                        visible_pairs)

COLOURS = ('tab:blue', 'tab:orange', 'tab:green', 'tab:red', 'tab:purple', 'tab:brown')


def main(argv=None) -> int:
    """Run the trial and write the picture."""
    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    p.add_argument('--style', default='corridors')
    p.add_argument('--seed', type=int, default=41000)
    p.add_argument('--at', type=float, default=20.0, help='time of the snapshot (s)')
    p.add_argument('--duration', type=float, default=60.0)
    p.add_argument('--out', default='docs/images/intent_trial.png')
    args = p.parse_args(argv)
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    opts = {'rooms': {'nx': 4, 'ny': 3, 'furniture': 1}}.get(args.style, {})
    sc = mapgen.generate(args.style, args.seed, destinations=5, **opts)
    spec = TrialSpec('intent_dp', 'goals', sc, args.seed, duration_s=args.duration,
                     target_speed_ratio=1.3)
    truth: list = []
    log: list = []
    snap: dict = {}
    strategy = trial_strategy(spec)
    loop = IdealLoop(spec, strategy)
    steps, outcome = loop.steps(), None
    try:
        while True:      # the loop's decisions (run_loop), recording each stage's state
            outcome = loop.planning.answer(steps.send(outcome))
            t = loop.world.time_s
            o, g = loop.world.state('observer'), loop.world.state('target')
            log.append((t, o.position, g.position, strategy.intent.posterior.copy()))
            truth.append(loop.behaviour.dest)
            if not snap and t >= args.at and strategy.last_plan is not None:
                snap.update(t=t, pred=strategy.last_prediction, plan=strategy.last_plan.copy(),
                            post=strategy.intent.posterior.copy(), o=o.position, g=g.position)
    except StopIteration as stop:
        res = stop.value
    sc2 = trial_scenario(spec)
    t = np.array([r[0] for r in log])
    obs = np.array([r[1] for r in log])
    tgt = np.array([r[2] for r in log])
    post = np.array([r[3] for r in log])
    truth_arr = np.array(truth[:len(t)])
    vis = visible_pairs(sc2, obs, tgt)
    dest = np.array(sc2.destinations)
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(13, 4.8), gridspec_kw={'width_ratios': [1.25, 1]})
    for poly in sc2.obstacles:
        ax.fill(*np.array(poly).T, color='0.55', lw=0)
    ax.plot(*tgt.T, color='tab:red', lw=0.8, label='target')
    ax.plot(*tgt[~vis].T, 'x', color='tab:red', ms=3, label='target out of view')
    ax.plot(*obs.T, color='k', lw=0.8, label='observer')
    if snap:
        pred = snap['pred']
        w = pred.weights.sum(axis=0) / pred.weights.sum()
        for j in range(len(dest)):
            if w[j] > 0.02:
                ax.plot(*pred.routes[j].T, color=COLOURS[j], lw=1 + 6 * w[j], alpha=0.6,
                        solid_capstyle='round')
        ax.plot(*snap['plan'].T, 'o-', color='k', ms=2.5, lw=1.2,
                label=f'DP plan at {snap["t"]:.1f} s')
        ax.plot(*snap['g'], 'o', color='tab:red', ms=7)
        ax.plot(*snap['o'], 's', color='k', ms=6)
    p_at = snap['post'] if snap else post[-1]
    for j, d in enumerate(dest):
        ax.scatter(*d, s=60 + 900 * p_at[j], color=COLOURS[j], alpha=0.5, edgecolor='k', zorder=3)
        ax.text(d[0] + 0.2, d[1] + 0.2, f'{j}: {p_at[j]:.2f}', fontsize=8)
    ax.set_xlim(0, sc2.workspace.width)
    ax.set_ylim(0, sc2.workspace.height)
    ax.set_aspect('equal')
    ax.set_title(f'{sc2.name}: intent_dp, goal-directed target 1.3x faster, '
                 f'{100 * res.visible_fraction:.0f} % in view', fontsize=9)
    ax.legend(fontsize=7, loc='lower right')
    for j in range(len(dest)):
        bx.plot(t, post[:, j], color=COLOURS[j], lw=1.2, label=f'destination {j}')
        on = truth_arr == j
        bx.fill_between(t, 0, 1, where=on, color=COLOURS[j], alpha=0.12, step='post')
    bx.plot(t, post[:, -1], color='0.4', ls='--', lw=1, label='undirected')
    if snap:
        bx.axvline(snap['t'], color='k', lw=0.6)
    bx.set_xlabel('time (s)')
    bx.set_ylabel('posterior (shade: the true destination)')
    bx.set_ylim(0, 1)
    bx.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(args.out, dpi=100)
    print(f'wrote {args.out} (visible {res.visible_fraction:.3f})')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
