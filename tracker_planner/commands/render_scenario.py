"""
render_scenario: draw a scenario and the exact region visible from a point.

Examples
--------
``render_scenario config/scenarios/default.yaml --out default.png``
``render_scenario default --point 6 4.5 --max-range inf --out centre.png``

"""

from __future__ import annotations

import argparse
import math
from typing import Optional, Sequence

from matplotlib.patches import Circle
import shapely
from tracker_planner import plotting
from tracker_planner.cli import ArgumentParser, command
from tracker_planner.errors import InputError
from tracker_planner.geometry import free_space, visibility_polygon
from tracker_planner.resources import resolve_scenario
from tracker_planner.scenario import load_scenario


def _range(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'not a number: {text!r}') from None
    if not value >= 0 or math.isnan(value):
        raise argparse.ArgumentTypeError(f'must be >= 0 (or inf), got {text!r}')
    return value


def _coordinate(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'not a number: {text!r}') from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f'must be finite, got {text!r}')
    return value


def _parser() -> ArgumentParser:
    p = ArgumentParser(prog='render_scenario', description=(
        'Draw a scenario (workspace, obstacles, landmarks, starts) and the exact '
        'visibility region seen from a point, to a PNG; print a one-line summary.'))
    p.add_argument('scenario', help='scenario YAML path, or a name under config/scenarios/')
    p.add_argument('--point', nargs=2, type=_coordinate, metavar=('X', 'Y'),
                   help='viewpoint (default: the observer start)')
    p.add_argument('--out', metavar='FILE.png', default=None,
                   help='output picture (default: <scenario name>_visibility.png)')
    p.add_argument('--max-range', type=_range, default=None, metavar='R',
                   help='sensor max range; "inf" for none (default: the scenario sensor)')
    p.add_argument('--min-range', type=_range, default=None, metavar='R',
                   help='sensor min range (default: the scenario sensor)')
    return p


@command
def main(argv: Optional[Sequence[str]] = None) -> int:
    """Run the command; returns the exit code (2 on bad input)."""
    args = _parser().parse_args(argv)
    scenario = load_scenario(resolve_scenario(args.scenario))
    ws = scenario.workspace
    if args.point is not None:
        point = (args.point[0], args.point[1])
        where = '--point'
    elif scenario.observer.start is not None:
        point = scenario.observer.start
        where = 'observer.start'
    else:
        raise InputError(f'{scenario.source}: observer.start is null: give --point X Y')
    if not ws.contains(point):
        raise InputError(f'{where} {point} lies outside the workspace '
                         f'[0,{ws.width:g}]x[0,{ws.height:g}]')
    free = free_space(ws)
    if not free.covers(shapely.Point(point)):
        raise InputError(f'{where} {point} lies inside an obstacle')
    min_range = scenario.sensor.min_range if args.min_range is None else args.min_range
    max_range = scenario.sensor.max_range if args.max_range is None else args.max_range
    if max_range <= min_range:
        raise InputError(f'--max-range ({max_range:g}) must exceed the min range '
                         f'({min_range:g})')
    out = f'{scenario.name}_visibility.png' if args.out is None else args.out
    if not out.lower().endswith('.png'):
        raise InputError(f'--out {out!r}: must be a .png file')

    region = visibility_polygon(scenario, point, min_range=min_range, max_range=max_range)
    vertices = int(shapely.get_num_coordinates(region)) - len(shapely.get_parts(region))
    share = region.area / free.area if free.area > 0 else 0.0

    fig, ax = plotting.new_figure(scenario)
    plotting.draw_scenario(ax, scenario)
    plotting.draw_geometry(ax, region, facecolor=plotting.VISIBLE_COLOUR, alpha=0.6,
                           edgecolor='#b08800', zorder=1)
    for radius in (min_range, max_range):
        if 0 < radius < math.inf:
            ax.add_patch(Circle(point, radius, fill=False, linestyle='--', linewidth=0.7,
                                edgecolor='#806000', zorder=1))
    ax.plot([point[0]], [point[1]], marker='*', markersize=12, color='black', zorder=6)
    ax.set_title(f'{scenario.name}: visible from ({point[0]:g}, {point[1]:g}): '
                 f'area {region.area:.4g} ({100 * share:.1f}% of free space)', fontsize=9)
    try:
        plotting.save_figure(fig, out)
    except OSError as exc:
        raise InputError(f'--out {out!r}: cannot write ({exc.strerror or exc})') from None
    print(f'{scenario.name}: from ({point[0]:g}, {point[1]:g}), ranges [{min_range:g}, '
          f'{max_range:g}]: visible area {region.area:.6g} ({100 * share:.1f}% of free '
          f'space {free.area:.6g}), {vertices} vertices, {len(shapely.get_parts(region))} '
          f'part(s) -> {out}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
