"""
solve_optimal: optimal strategies under uncertainty by joint-state DP (paper Sec. 4.1).

Solves eq. (5) (worst case) and/or eq. (6) (expected loss, uniform target moves) over
the joint state (observer node, target node) of a scenario, prints a JSON summary on
stdout, writes each policy as ``<out>_<model>.npz`` (read by the ``optimal_*``
strategies through their ``policy_file`` parameter) and a picture ``<out>.png`` of the
invariant set and the value.

Examples
--------
``solve_optimal default``
``solve_optimal default --resolution 0.5 --model worst_case --out /tmp/opt``
``solve_optimal default --horizon 20 --model expected``

"""

from __future__ import annotations

import json
import math
import os
import resource
import sys
import time
from typing import Optional, Sequence

import numpy as np
from tracker_planner.cli import ArgumentParser, command, positive_float, positive_int
from tracker_planner.errors import InputError
from tracker_planner.optimal.game import build_game, GameConfig
from tracker_planner.optimal.policy import PolicyTable
from tracker_planner.optimal.solver import EXPECTED, solve, WORST
from tracker_planner.optimal.strategies import auto_resolution_m
from tracker_planner.resources import resolve_scenario
from tracker_planner.scenario import load_scenario

#: Largest grid before the joint game (nodes squared states) cannot fit in memory.
MAX_GRID_NODES = 10_000


def _parser() -> ArgumentParser:
    p = ArgumentParser(prog='solve_optimal', description=(
        'Solve the optimal worst-case (eq. 5) and expected-loss (eq. 6) strategies over '
        'the joint observer-target state on a coarse grid (LaValle et al. 1997, Sec. 4.1).'))
    p.add_argument('scenario', help='scenario YAML path, or a name under config/scenarios/')
    p.add_argument('--resolution', type=positive_float, default=None,
                   help='grid spacing in scenario units (default: about 768 nodes)')
    p.add_argument('--model', choices=(WORST, EXPECTED, 'both'), default='both',
                   help='which equation to solve (default both)')
    p.add_argument('--horizon', type=positive_int, default=None,
                   help='K stages without discount (default: the discounted stationary '
                        'problem)')
    p.add_argument('--discount', type=float, default=0.95,
                   help='discount of the stationary problem, in (0, 1) (default 0.95)')
    p.add_argument('--motion-cost', type=float, default=0.0,
                   help='loss per observer move, added to 1 per stage out of view (default 0)')
    p.add_argument('--metric', choices=('chebyshev', 'euclidean'), default='chebyshev',
                   help='move sets: chebyshev (stay + 8 neighbours per cell of reach) or '
                        'euclidean (speed disk)')
    p.add_argument('--stage-period', type=positive_float, default=None,
                   help='seconds per game stage (default: resolution / target max speed)')
    p.add_argument('--out', default=None,
                   help='output prefix (default optimal_<scenario name>)')
    p.add_argument('--no-plot', action='store_true', help='do not write the PNG')
    return p


def _progress(model: str, it: int, residual: float) -> None:
    if it % 25 == 0:
        sys.stderr.write(f'solve_optimal: {model}: iteration {it}, change {residual:.2e}\n')


def _plot(path: str, scenario, game, tables: dict) -> str:
    from tracker_planner.plotting import draw_scenario, new_figure, save_figure
    first = next(iter(tables.values()))
    start_o = scenario.observer.start or tuple(game.obs_xy[0])
    _, t0 = first.snap(start_o, scenario.target.start)
    panels = [(m, tables[m]) for m in (WORST, EXPECTED) if m in tables] + [('keepable', first)]
    fig, _ = new_figure(scenario)
    fig.clear()
    ws = scenario.workspace
    fig.set_size_inches(5.0 * len(panels), 5.0 * ws.height / ws.width + 1.2)
    h = game.resolution_m
    extent = (0, game.nx * h, 0, game.ny * h)
    for k, (name, tab) in enumerate(panels):
        ax = fig.add_subplot(1, len(panels), k + 1)
        img = np.full(game.ny * game.nx, np.nan)
        if name == 'keepable':
            img[game.tgt_nodes] = tab.invariant.mean(axis=0)
            title = ('fraction of observer nodes from which a target here\n'
                     'can be kept in view forever (invariant set)')
            im = ax.imshow(img.reshape(game.ny, game.nx), origin='lower', extent=extent,
                           cmap='viridis', vmin=0, vmax=max(1e-9, np.nanmax(img)))
        else:
            img[game.obs_nodes] = tab.value[:, t0]
            title = (f'{name} value by observer node, target at start\n'
                     f'(hatched: invariant set)')
            im = ax.imshow(img.reshape(game.ny, game.nx), origin='lower', extent=extent,
                           cmap='magma_r')
            inv = np.zeros(game.ny * game.nx)
            inv[game.obs_nodes] = tab.invariant[:, t0]
            if inv.any():
                ax.contourf(inv.reshape(game.ny, game.nx), levels=[0.5, 1.5], hatches=['//'],
                            colors='none', extent=extent, origin='lower')
        fig.colorbar(im, ax=ax, fraction=0.04)
        draw_scenario(ax, scenario)
        ax.set_title(title, fontsize=8)
    return save_figure(fig, path)


@command
def main(argv: Optional[Sequence[str]] = None) -> int:
    """Run the command (see the module docstring)."""
    args = _parser().parse_args(argv)
    if not 0.0 < args.discount < 1.0:
        raise InputError(f'--discount must be in (0, 1), got {args.discount}')
    if not (args.motion_cost >= 0 and math.isfinite(args.motion_cost)):
        raise InputError(f'--motion-cost must be a finite number >= 0, got {args.motion_cost}')
    scenario = load_scenario(resolve_scenario(args.scenario))
    h = args.resolution or auto_resolution_m(scenario)
    ws = scenario.workspace
    cells = math.ceil(ws.width / h) * math.ceil(ws.height / h)
    if cells > MAX_GRID_NODES:  # the joint game has cells**2 states
        raise InputError(f'--resolution {h:g}: {cells} grid nodes is too many (at most '
                         f'{MAX_GRID_NODES}); use a coarser --resolution')
    config = GameConfig(resolution_m=h, stage_period_s=args.stage_period, metric=args.metric,
                        motion_cost=args.motion_cost, motion=scenario.loss.motion)
    t0 = time.perf_counter()
    sys.stderr.write(f'solve_optimal: building the joint game at resolution {h:g}\n')
    game = build_game(scenario, config)
    t_build = time.perf_counter() - t0
    sys.stderr.write(f'solve_optimal: {game.n_states} joint states '
                     f'({len(game.obs_nodes)} x {len(game.tgt_nodes)})\n')
    models = (EXPECTED, WORST) if args.model == 'both' else (args.model,)
    out = args.out or f'optimal_{scenario.name}'
    if os.path.dirname(out):
        try:
            os.makedirs(os.path.dirname(out), exist_ok=True)
        except OSError as exc:
            raise InputError(f'--out: cannot create {os.path.dirname(out)} '
                             f'({exc.strerror})') from None
    tables, results = {}, {}
    expected_m = None
    for model in models:
        t1 = time.perf_counter()
        tie_break = None
        if model == WORST:
            # Worst-case ties go to the least expected loss (as the strategies do).
            if expected_m is None:
                expected_m = solve(game, EXPECTED, horizon=args.horizon,
                                   discount=args.discount).target_reduced
            tie_break = expected_m
        sol = solve(game, model, horizon=args.horizon, discount=args.discount,
                    tie_break=tie_break, progress=_progress)
        if model == EXPECTED:
            expected_m = sol.target_reduced
        seconds = time.perf_counter() - t1
        table = PolicyTable.from_solution(game, sol, {'scenario': scenario.name,
                                                      'source': scenario.source,
                                                      'config': config.__dict__})
        try:
            path = table.save(f'{out}_{model}.npz')
        except OSError as exc:
            raise InputError(f'--out: cannot write {out}_{model}.npz ({exc.strerror})') from None
        tables[model] = table
        results[model] = dict(sol.summary(), seconds=round(seconds, 3), policy_file=path)
    summary = {'scenario': scenario.name, 'game': game.summary(),
               'seconds_build': round(t_build, 3), 'models': results,
               'peak_rss_mb': round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1)}
    if not args.no_plot:
        try:
            summary['plot'] = _plot(f'{out}.png', scenario, game, tables)
        except OSError as exc:
            raise InputError(f'--out: cannot write {out}.png ({exc.strerror})') from None
    print(json.dumps(summary, indent=2))
    return 0
