"""
plan_offline: the optimal observer trajectory for a predictable target (paper Sec. 3).

Examples
--------
``plan_offline config/scenarios/fig2.yaml --json --plot fig2.png``
``plan_offline fig3a --resolution 0.5 --actions speeds --headings 32 --speeds 3``
``plan_offline fig2 --feasibility``

"""

from __future__ import annotations

import json
import math
import resource
import sys
import time
from typing import Optional, Sequence

from tracker_planner.cli import ArgumentParser, command, positive_float, positive_int
from tracker_planner.errors import InputError
from tracker_planner.offline import ACTION_SETS
from tracker_planner.resources import resolve_scenario
from tracker_planner.scenario import load_scenario


def _parser() -> ArgumentParser:
    p = ArgumentParser(prog='plan_offline', description=(
        'Compute the optimal observer motion for a predictable target by dynamic '
        'programming over a grid times the stages (LaValle et al. 1997, Sec. 3).'))
    p.add_argument('scenario', help='scenario YAML path, or a name under config/scenarios/')
    p.add_argument('--resolution', type=positive_float, default=1.0,
                   help='grid spacing H in scenario units (default 1.0)')
    p.add_argument('--actions', choices=ACTION_SETS, default='headings',
                   help='action set: stay or max speed in M headings (default), '
                        'S speed levels x M headings, or the 8 grid neighbours')
    p.add_argument('--headings', type=positive_int, default=16,
                   help='M, number of headings (default 16)')
    p.add_argument('--speeds', type=positive_int, default=3,
                   help='S, speed levels in (0, v_max] for --actions speeds (default 3)')
    p.add_argument('--feasibility', action='store_true',
                   help='backchain V_k and A_k: report whether the target can be kept in '
                        'view at every stage and from which initial positions')
    p.add_argument('--kernel', choices=('c', 'numba', 'numpy'), default='c',
                   help='DP kernel: c (compiled by setup.py; numba when it is not built), '
                        'numba, or numpy (the plain per-action baseline)')
    p.add_argument('--precision', choices=('float32', 'float64'), default='float32',
                   help='float type of the cost-to-go arrays (default float32)')
    p.add_argument('--json', action='store_true', help='print one JSON object on stdout')
    p.add_argument('--plot', metavar='OUT.png', help='write a Figure-2-like picture')
    return p


def result_dict(result, seconds_total: float, source: str) -> dict:
    """
    Return the JSON-ready summary of a result (the documented keys, plus extras).

    ``seconds_total`` is the command's wall time from entering main (loading,
    JIT cache load, planning, plot); ``seconds_plan`` the planning alone;
    every ``seconds_<phase>`` has a ``cpu_seconds_<phase>`` twin (CPU time of
    this process, the fair measure on a shared machine);
    ``cpu_seconds_process`` includes the interpreter and imports.
    """
    def pts(arr):
        return None if arr is None else [[round(float(x), 6), round(float(y), 6)]
                                         for x, y in arr]

    def num(x):
        return None if x is None or not math.isfinite(x) else round(float(x), 6)

    r = result
    cfg = r.config
    out = {
        'scenario': source,
        'scenario_name': r.scenario.name,
        'stages': r.scenario.stages,
        'grid': [r.grid.nx, r.grid.ny],
        'resolution': cfg.resolution,
        'action_set': cfg.actions,
        'actions': r.actions.count,
        'headings': cfg.headings if cfg.actions != 'grid8' else None,
        'speeds': cfg.speeds if cfg.actions == 'speeds' else None,
        'mode': 'feasibility' if cfg.feasibility else 'optimal',
        'precision': cfg.precision,
        'kernel': r.kernel_used or cfg.kernel,
        'loss': num(r.loss),
        'loss_grid': num(r.loss_grid),
        'motion_loss': num(r.motion_loss),
        'visibility_loss': num(r.visibility_loss),
        'lost_stages': list(r.lost_stages),
        'lost_stage_count': len(r.lost_stages),
        'observer_distance': num(r.observer_distance),
        'initial_position': None if r.observer_path is None else pts(r.observer_path[:1])[0],
        'observer_path': pts(r.observer_path),
        'fallback_stages': list(r.fallback_stages),
        'stationary_lost_stages': r.stationary_lost,
    }
    if cfg.feasibility:
        fi = r.feasible_initial
        out['feasible'] = r.feasible
        out['feasible_initial_nodes'] = int(fi.sum())
        out['feasible_initial_area'] = round(float(fi.sum()) * cfg.resolution ** 2, 6)
    for key, value in r.seconds.items():
        out[key.replace('seconds_total', 'seconds_plan')] = round(value, 4)
    out['seconds_total'] = round(seconds_total, 4)
    out['cpu_seconds_process'] = round(time.process_time(), 4)
    out['peak_memory_mb'] = round(r.peak_memory_mb, 2)
    out['max_rss_mb'] = round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1)
    return out


def plot_result(result, path: str) -> str:
    """
    Write a picture like the paper's Figure 2 and return its path.

    Obstacles, target positions (black dots), observer positions (white dots),
    the line of sight at every stage (red dashed where the target is lost, with
    a red cross on the target) and, in feasibility mode, the feasible initial set.
    """
    import numpy as np
    from tracker_planner.plotting import draw_scenario, new_figure, save_figure
    r = result
    fig, ax = new_figure(r.scenario, width_in=7.0)
    draw_scenario(ax, r.scenario, starts=False)
    if r.feasible_initial is not None and r.feasible_initial.any():
        ext = (0, r.grid.nx * r.grid.resolution, 0, r.grid.ny * r.grid.resolution)
        ax.imshow(np.where(r.feasible_initial, 1.0, np.nan), origin='lower', extent=ext,
                  cmap='Greens', vmin=0, vmax=1.5, alpha=0.5, zorder=1)
    tgt = r.target_path
    obs = r.observer_path
    if obs is not None:
        for k in range(len(tgt)):
            lost = not r.visible[k]
            ax.plot([obs[k, 0], tgt[k, 0]], [obs[k, 1], tgt[k, 1]],
                    color='#d02828' if lost else '#9a9a9a', linewidth=0.6 if lost else 0.4,
                    linestyle='--' if lost else '-', zorder=3)
    ax.plot(tgt[:, 0], tgt[:, 1], 'o', markersize=3.2, color='black', zorder=5,
            label='target')
    if obs is not None:
        ax.plot(obs[:, 0], obs[:, 1], 'o', markersize=4.0, markerfacecolor='white',
                markeredgecolor='black', markeredgewidth=0.7, zorder=6, label='observer')
        ax.plot(obs[0, 0], obs[0, 1], 's', markersize=6, markerfacecolor='white',
                markeredgecolor='#2040d0', markeredgewidth=1.2, zorder=7,
                label='observer start')
        lost = np.flatnonzero(~r.visible)
        if len(lost):
            ax.plot(tgt[lost, 0], tgt[lost, 1], 'x', color='#d02828', markersize=8,
                    markeredgewidth=1.6, zorder=8, label=f'lost ({len(lost)} stages)')
        title = (f'{r.scenario.name}: loss {r.loss:g}, lost {len(lost)} of {len(tgt)} stages, '
                 f'observer distance {r.observer_distance:.1f}')
    else:
        title = f'{r.scenario.name}: no trajectory keeps the target in view'
    cfg = r.config
    ax.set_title(f'{title}\nH={cfg.resolution:g}, {r.actions.count} actions ({cfg.actions})',
                 fontsize=9)
    ax.legend(loc='upper right', fontsize=7, framealpha=0.85)
    return save_figure(fig, path)


def _summary(d: dict) -> str:
    lines = [f'{d["scenario_name"]}: grid {d["grid"][0]} x {d["grid"][1]} (H={d["resolution"]:g}),'
             f' {d["actions"]} actions ({d["action_set"]}), {d["stages"]} stages']
    if d['mode'] == 'feasibility':
        lines.append(f'feasible: {d["feasible"]} ({d["feasible_initial_nodes"]} feasible '
                     f'initial nodes, area {d["feasible_initial_area"]:g})')
    if d['observer_path'] is not None:
        lines.append(f'loss {d["loss"]:g} (motion {d["motion_loss"]:g}, visibility '
                     f'{d["visibility_loss"]:g}; grid estimate {d["loss_grid"]}), '
                     f'lost stages {d["lost_stages"] or "none"}')
        lines.append(f'observer distance {d["observer_distance"]:.2f}, start '
                     f'{d["initial_position"]}; standing still loses at least '
                     f'{d["stationary_lost_stages"]} stages')
    lines.append(f'time: visibility {d["seconds_visibility"]:.3f} s, dp {d["seconds_dp"]:.3f}'
                 f' s, total {d["seconds_total"]:.3f} s; peak memory {d["peak_memory_mb"]:.1f} MB')
    return '\n'.join(lines)


@command
def main(argv: Optional[Sequence[str]] = None) -> int:
    """Run the command; returns the exit code (2 on bad input)."""
    t0 = time.perf_counter()
    args = _parser().parse_args(argv)
    path = resolve_scenario(args.scenario)
    scenario = load_scenario(path)
    # the planner (and numba) load only once the arguments and scenario are good
    from tracker_planner.offline.dp import OfflineConfig, plan_offline
    config = OfflineConfig(resolution=args.resolution, actions=args.actions,
                           headings=args.headings, speeds=args.speeds,
                           feasibility=args.feasibility, kernel=args.kernel,
                           precision=args.precision)

    def progress(msg: str) -> None:
        sys.stderr.write(f'plan_offline: {msg}\n')
        sys.stderr.flush()

    result = plan_offline(scenario, config, progress=progress)
    if args.plot:
        try:
            plot_result(result, args.plot)
        except OSError as exc:
            raise InputError(f'--plot: cannot write {args.plot}: {exc.strerror or exc}') \
                from None
        progress(f'wrote {args.plot}')
    out = result_dict(result, time.perf_counter() - t0, str(path))
    if args.json:
        sys.stdout.write(json.dumps(out) + '\n')
    else:
        sys.stdout.write(_summary(out) + '\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
