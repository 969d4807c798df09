"""
The picture of a team trial: every observer, the union of their views, who sees the target.

``plot_team_trial`` draws, from ground-truth samples (as the in-process loops record
them):

- the map with every member's path (one colour each) and the target's path, drawn
  in the colour of the member that sees it (the first of several), red where none does;
- ``n_frames`` snapshots with the union of the members' visibility regions
  (``geometry.visibility_polygon`` in the sensor's ranges), each member's own region
  outlined in its colour, and the target coloured as above;
- a timeline with one row per member (when it sees the target) and the team's row
  (seen by at least one).
"""

from __future__ import annotations

import os
from typing import Optional, Sequence

from matplotlib.collections import LineCollection
from matplotlib.figure import Figure
from matplotlib.patches import Circle
import numpy as np
from tracker_planner import geometry
from tracker_planner.plotting import draw_geometry, draw_scenario, save_figure

#: Member colours (cycled), and the target's colour where no member sees it.
MEMBER_COLOURS = ('#1b9e77', '#7570b3', '#d95f02', '#e7298a', '#66a61e', '#e6ab02')
NOBODY = '#d62728'


def _colour(i: int) -> str:
    return MEMBER_COLOURS[i % len(MEMBER_COLOURS)]


def plot_team_trial(scenario, t_s, observers_xy, target_xy, seen_by,
                    path: str | os.PathLike, names: Optional[Sequence[str]] = None,
                    title: str = '', n_frames: int = 4) -> str:
    """
    Write the picture of a team trial to ``path`` (PNG) and return the path.

    ``observers_xy`` (T, K, 2), ``target_xy`` (T, 2), ``seen_by`` (T, K) booleans at
    the times ``t_s`` (T,); ``names`` label the members.
    """
    t = np.asarray(t_s, dtype=float)
    oxy = np.asarray(observers_xy, dtype=float)
    txy = np.asarray(target_xy, dtype=float)
    seen = np.asarray(seen_by, dtype=bool)
    k = oxy.shape[1]
    names = list(names or [f'observer {i + 1}' for i in range(k)])
    who = np.where(seen.any(axis=1), seen.argmax(axis=1), -1)
    fig = Figure(figsize=(14.0, 7.5), dpi=100)
    grid = fig.add_gridspec(3, 4, height_ratios=[1, 1, 0.55], width_ratios=[1.5, 1.5, 1, 1])
    ax = fig.add_subplot(grid[0:2, 0:2])
    draw_scenario(ax, scenario, starts=False)
    for i in range(k):
        ax.plot(oxy[:, i, 0], oxy[:, i, 1], '--', color=_colour(i), linewidth=1.0,
                label=f'{names[i]} (path dashed)')
        ax.plot(*oxy[0, i], 'o', color=_colour(i), markersize=5)
    segs = np.stack([txy[:-1], txy[1:]], axis=1)
    cols = [_colour(w) if w >= 0 else NOBODY for w in who[:-1]]
    ax.add_collection(LineCollection(segs, colors='black', linewidths=4.0, zorder=3))
    ax.add_collection(LineCollection(segs, colors=cols, linewidths=2.6, zorder=4))
    ax.plot(*txy[0], 's', color='black', markersize=5, label='target start')
    ax.plot([], [], color=NOBODY, linewidth=2.2, label='target seen by nobody')
    ax.legend(loc='upper right', fontsize=7, framealpha=0.85)
    union = seen.any(axis=1)
    ax.set_title(title or f'{scenario.name}: target seen by at least one of {k} observers '
                 f'{100 * union.mean():.0f}% of {t[-1] - t[0]:.0f} s '
                 '(target path coloured by who sees it)', fontsize=9)
    sensor = scenario.sensor
    frames = np.linspace(0, len(t) - 1, n_frames + 2).astype(int)[1:-1]
    size = 0.02 * max(scenario.workspace.width, scenario.workspace.height)
    for n, i in enumerate(frames):
        fa = fig.add_subplot(grid[n // 2, 2 + n % 2])
        draw_scenario(fa, scenario, starts=False, landmarks=False)
        regions = [geometry.visibility_polygon(scenario, oxy[i, j], sensor.min_range,
                                               sensor.max_range) for j in range(k)]
        from shapely.ops import unary_union
        draw_geometry(fa, unary_union(regions), facecolor='#ffd84a', alpha=0.5,
                      edgecolor='none', zorder=1)
        for j, region in enumerate(regions):
            draw_geometry(fa, region, facecolor='none', edgecolor=_colour(j), linewidth=0.8,
                          zorder=2)
            fa.add_patch(Circle(oxy[i, j], max(scenario.team[j].radius, size),
                                color=_colour(j), zorder=5))
            fa.plot(oxy[:i + 1, j, 0], oxy[:i + 1, j, 1], color=_colour(j), linewidth=0.7)
        fa.add_patch(Circle(txy[i], max(scenario.target.radius, size), zorder=6,
                            color=_colour(who[i]) if who[i] >= 0 else NOBODY, ec='black'))
        fa.set_title(f't = {t[i] - t[0]:.1f} s: union of views (yellow)', fontsize=8)
        fa.set_xlabel('')
        fa.set_ylabel('')
        fa.tick_params(labelsize=6)
    tl = fig.add_subplot(grid[2, :])
    rows = [(names[j], seen[:, j], _colour(j)) for j in range(k)] + \
        [('team', union, 'black')]
    for r, (label, v, colour) in enumerate(rows):
        y = len(rows) - 1 - r
        tl.fill_between(t - t[0], y + 0.1, y + 0.9, where=v, step='post', color=colour,
                        linewidth=0)
        tl.fill_between(t - t[0], y + 0.1, y + 0.9, where=~v, step='post', color=NOBODY,
                        alpha=0.15 if r < k else 0.6, linewidth=0)
    tl.set_yticks([len(rows) - 1 - r + 0.5 for r in range(len(rows))],
                  [f'{label} sees' for label, _, _ in rows], fontsize=7)
    tl.set_xlim(0, max(t[-1] - t[0], 1e-3))
    tl.set_xlabel('simulated time (s)')
    return save_figure(fig, path)
