"""Turn a trial bag into summary.json and trial.png (shared by run_trial and trial_report)."""

from __future__ import annotations

import json
import os
from typing import Optional

from tracker_planner.scenario import Scenario
from tracker_planner.trial.metrics import compute_summary, load_trial


def write_report(bag_dir: str | os.PathLike, out_dir: str | os.PathLike,
                 scenario: Optional[Scenario] = None, strategy: Optional[str] = None,
                 plot: bool = True, gif: bool = False, map_mode: str = 'known') -> dict:
    """
    Recompute the summary from the bag alone and write summary.json (and trial.png).

    Returns the summary dict. ``scenario``/``strategy`` fill in what the bag
    does not carry (bags recorded with ``ros2 bag record``). With ``map_mode``
    ``scan`` the map the observer built is rebuilt from the bag's scans
    (``observer_map`` in the summary, and under the trajectories in trial.png).
    """
    data = load_trial(bag_dir, scenario)
    if strategy:
        data.strategy = strategy
    summary = compute_summary(data)
    summary['map'] = map_mode
    built = None
    if map_mode == 'scan' and data.scenario is not None:
        from tracker_planner.trial.observer_map import map_summary, rebuild_observer_map
        model, scans = rebuild_observer_map(bag_dir, data, data.scenario)
        summary['observer_map'] = map_summary(model, scans)
        built = model.grid
    team = None
    if data.scenario is not None and data.scenario.team_names != ('observer',):
        team = _team_summary(bag_dir, data)
        summary['team'] = team[0]
    os.makedirs(out_dir, exist_ok=True)
    summary['bag'] = os.path.abspath(bag_dir)
    with open(os.path.join(out_dir, 'summary.json'), 'w', encoding='utf-8') as stream:
        json.dump(summary, stream, indent=2)
        stream.write('\n')
    if plot and team is not None:
        from tracker_planner.trial.team_plot import plot_team_trial
        _, t, xy, seen = team
        plot_team_trial(data.scenario, t, xy, data.target_truth.xy, seen,
                        os.path.join(out_dir, 'trial.png'), names=data.scenario.team_names)
    elif plot:
        from tracker_planner.trial.plot import plot_trial
        plot_trial(data, os.path.join(out_dir, 'trial.png'), observer_map=built)
    if gif:
        from tracker_planner.trial.plot import animate_trial
        animate_trial(data, os.path.join(out_dir, 'trial.gif'))
    return summary


def _team_summary(bag_dir, data):
    """
    Return a team trial's block (and its picture's samples): who sees the target.

    ``members``, the share of the target's ground-truth samples each member sees and
    the team's (``visible_fraction``: at least one member sees it); the single-observer
    figures of the summary are the first member's.
    """
    import numpy as np
    from tracker_planner.trial.metrics import load_team_truth, team_visibility
    sc = data.scenario
    members = load_team_truth(bag_dir, sc)
    t, seen = team_visibility(sc, members, data.target_truth)
    block = {'members': list(sc.team_names),
             'visible_fraction': round(float(seen.any(axis=1).mean()), 4) if len(t) else None,
             'seen_by_fraction': {n: round(float(seen[:, j].mean()), 4) if len(t) else None
                                  for j, n in enumerate(sc.team_names)}}
    xy = np.stack([m.at(t) for m in members], axis=1) if len(t) else np.zeros((0, 0, 2))
    return block, t, xy, seen


def format_summary(summary: dict) -> str:
    """Return a short human-readable block of the main figures."""
    def fmt(value, unit='', scale=1.0, digits=2):
        if value is None:
            return 'n/a'
        return f'{value * scale:.{digits}f}{unit}'

    lat = summary.get('pipeline_latency_ms') or {}
    team = summary.get('team') or {}
    lines = [
        f"scenario             {summary.get('scenario')}",
        f"strategy             {summary.get('strategy')}",
        f"duration             {fmt(summary.get('duration_s'), ' s', digits=1)}",
        f"visible fraction     {fmt(summary.get('visible_fraction'), ' %', 100.0, 1)}",
        f"longest loss         {fmt(summary.get('longest_loss_s'), ' s')}",
        f"observer distance    {fmt(summary.get('observer_distance_m'), ' m')}",
        f"localization RMSE    {fmt(summary.get('localization_rmse_m'), ' m', digits=3)}",
        f"tracking RMSE        {fmt(summary.get('tracking_rmse_m'), ' m', digits=3)}",
        f"pipeline latency p95 {fmt(lat.get('p95'), ' ms', digits=1)}",
        *([f"team visible         {fmt(team.get('visible_fraction'), ' %', 100.0, 1)} (seen by "
           + ', '.join(f'{n} {fmt(v, " %", 100.0, 1)}'
                       for n, v in (team.get('seen_by_fraction') or {}).items()) + ')']
          if team else []),
        'messages             ' + ', '.join(
            f'{k} {v}' for k, v in sorted((summary.get('topic_counts') or {}).items())),
    ]
    return '\n'.join(lines)
