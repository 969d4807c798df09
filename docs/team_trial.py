"""
Draw one team trial (in process): every observer, the union of their views, who sees.

    python docs/team_trial.py [--style rooms] [--seed 97001] [--strategy team_cover]
                              [--observers 2] [--ratio 1.5] [--behaviour random]
                              [--duration 30] [--out docs/images/team_trial.png]

The map is generated fresh (``tracker_planner.mapgen``, the team suite's layout
options for the style); the trial runs in the ``ideal`` mode, with the extra observers
at free starts seeded by the trial and the target ``--ratio`` times faster than each
observer.  Prints the visible fraction (seen by at least one member) and each
member's own.
"""

import argparse

import numpy as np
from tracker_planner import mapgen
from tracker_planner.evaluation import IdealLoop, trial_strategy, TrialSpec
from tracker_planner.loop.planning import run_loop
from tracker_planner.trial.team_plot import plot_team_trial

#: The team suite's layout options per style (config/suites/team.yaml).
LAYOUTS = {'corridors': {}, 'clutter': {'n_obstacles': 24, 'size_m': 1.6, 'min_gap_m': 0.6},
           'rooms': {'nx': 4, 'ny': 3, 'furniture': 1}}


def main() -> None:
    """Run the trial and write the picture."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    p.add_argument('--style', default='rooms', choices=sorted(LAYOUTS))
    p.add_argument('--seed', type=int, default=97001)
    p.add_argument('--strategy', default='team_cover')
    p.add_argument('--observers', type=int, default=2)
    p.add_argument('--ratio', type=float, default=1.5)
    p.add_argument('--behaviour', default='random')
    p.add_argument('--duration', type=float, default=30.0)
    p.add_argument('--out', default='docs/images/team_trial.png')
    args = p.parse_args()
    sc = mapgen.generate(args.style, args.seed, **LAYOUTS[args.style])
    spec = TrialSpec(args.strategy, args.behaviour, sc, args.seed, duration_s=args.duration,
                     target_speed_ratio=args.ratio, observers=args.observers)
    loop = IdealLoop(spec, trial_strategy(spec))
    result = run_loop(loop.steps(), loop.planning)
    t = np.arange(len(loop.seen)) * loop.dt
    xy = np.asarray(loop.observer_xy, dtype=float).reshape(len(t), -1, 2)
    title = (f'{sc.name}, {result.label}, {args.behaviour} target {args.ratio:g}x faster: '
             f'seen by at least one {100 * result.visible_fraction:.0f}% of '
             f'{args.duration:g} s')
    plot_team_trial(loop.scenario, t, xy, loop.target_xy, loop.seen_by, args.out,
                    loop.members, title)
    each = np.mean(loop.seen_by, axis=0)
    print(f'{args.out}: {result.label} visible {100 * result.visible_fraction:.1f} % '
          f'(each member: {", ".join(f"{100 * v:.1f}" for v in each)} %)')


if __name__ == '__main__':
    main()
