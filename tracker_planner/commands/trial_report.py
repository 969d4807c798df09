"""
trial_report BAG_DIR: recompute a trial's figures from its rosbag2 alone.

Writes summary.json and trial.png (default: next to the bag folder). Works on
bags recorded by run_trial, and on bags recorded elsewhere (``ros2 bag record``)
given ``--scenario``, since only the recorded topics are read.
"""

from __future__ import annotations

import os
import sys

from tracker_planner.cli import ArgumentParser, command
from tracker_planner.errors import InputError
from tracker_planner.resources import resolve_scenario
from tracker_planner.scenario import load_scenario


def build_parser() -> ArgumentParser:
    """Return the command-line parser."""
    parser = ArgumentParser(prog='trial_report', description=__doc__.split('\n')[1])
    parser.add_argument('bag', metavar='BAG_DIR', help='rosbag2 folder (metadata.yaml + files)')
    parser.add_argument('--out', metavar='DIR', default=None,
                        help='where summary.json and trial.png go (default: the folder '
                             'holding BAG_DIR)')
    parser.add_argument('--scenario', default=None,
                        help='scenario name or file, if the bag does not carry one')
    parser.add_argument('--strategy', default=None, help='strategy name to report')
    parser.add_argument('--no-plot', action='store_true', help='skip trial.png')
    parser.add_argument('--gif', action='store_true', help='also write an animated trial.gif')
    return parser


@command
def main(argv=None) -> int:
    """Run the command (see --help)."""
    args = build_parser().parse_args(argv)
    from tracker_planner.trial.report import format_summary, write_report
    bag = args.bag.rstrip('/') or '/'
    if not os.path.isdir(bag) or not os.path.isfile(os.path.join(bag, 'metadata.yaml')):
        raise InputError(f'{bag}: not a rosbag2 folder (no metadata.yaml)')
    scenario = load_scenario(resolve_scenario(args.scenario)) if args.scenario else None
    out = args.out or os.path.dirname(os.path.abspath(bag))
    sys.stderr.write(f'trial_report: reading {bag} ...\n')
    try:
        summary = write_report(bag, out, scenario=scenario, strategy=args.strategy,
                               plot=not args.no_plot, gif=args.gif)
    except FileNotFoundError as exc:  # e.g. a file listed in metadata.yaml is missing
        raise InputError(f'{bag}: unreadable bag ({exc})') from None
    except OSError as exc:
        raise InputError(f'{out}: cannot write the report ({exc})') from None
    except Exception as exc:  # noqa: B902 - a damaged bag is bad input, not a crash
        if type(exc).__module__.startswith(('rosbags', 'mcap', 'yaml')) \
                or isinstance(exc, (ValueError, KeyError)):
            raise InputError(f'{bag}: unreadable bag ({exc})') from None
        raise
    print(format_summary(summary))
    if summary.get('scenario') is None:
        sys.stderr.write('trial_report: no scenario in the bag; pass --scenario for the '
                         'visibility figures\n')
    print(f'wrote {os.path.join(out, "summary.json")}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
