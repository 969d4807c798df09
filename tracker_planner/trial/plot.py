"""
The trial picture, like the paper's Figure 5 (a sequence of frames), plus an overview.

Left: the whole trial with obstacles, both ground-truth trajectories, sampled
lines of sight (green seen, red lost) and the target's path thickened in red
wherever visibility was lost. Right: frames at evenly spaced times with the
observer (black disk), its visible region and the target. Bottom: visibility
against time with the loss periods shaded.
"""

from __future__ import annotations

import os
from typing import Optional

from matplotlib.collections import LineCollection
from matplotlib.figure import Figure
from matplotlib.patches import Circle, Polygon as MplPolygon
import numpy as np
from tracker_planner.plotting import draw_scenario
from tracker_planner.trial.metrics import loss_periods, TrialData, visibility_samples
from tracker_planner.trial.view import visible_region_xy

SEEN = '#2a9d3a'
LOST = '#d62828'


def plot_trial(data: TrialData, path: str | os.PathLike, n_frames: int = 6,
               title: Optional[str] = None, observer_map=None) -> str:
    """
    Write the trial picture to ``path`` (PNG) and return the path.

    ``observer_map`` (an OccupancyGrid, map-free trials) is drawn under the overview:
    the space the observer saw free in white, surfaces it saw in dark grey, the
    space it never saw in light grey; the true obstacles are drawn on top.
    """
    sc = data.scenario
    obs, tgt = data.observer_truth, data.target_truth
    fig = Figure(figsize=(15.0, 7.5), dpi=100)
    grid = fig.add_gridspec(3, 5, height_ratios=[1, 1, 0.4],
                            width_ratios=[1.45, 1.45, 1, 1, 1])
    ax = fig.add_subplot(grid[0:2, 0:2])
    if sc is None or not len(obs) or not len(tgt):
        ax.text(0.5, 0.5, 'no scenario or no ground truth in the bag', ha='center',
                transform=ax.transAxes)
        return _save(fig, path)
    t, vis = visibility_samples(sc, obs, tgt)
    t0 = t[0]
    draw_scenario(ax, sc, starts=False)
    if observer_map is not None:
        _draw_observer_map(ax, observer_map)
    obs_at = obs.at(t)
    step = max(1, len(t) // 80)
    idx = np.arange(0, len(t), step)
    ax.add_collection(LineCollection(
        np.stack([obs_at[idx], tgt.xy[idx]], axis=1),
        colors=[SEEN if v else LOST for v in vis[idx]], linewidths=0.5, alpha=0.5, zorder=1))
    ax.plot(obs.xy[:, 0], obs.xy[:, 1], color='black', linewidth=1.5, label='observer')
    ax.plot(tgt.xy[:, 0], tgt.xy[:, 1], color='#1f5fbf', linewidth=1.5, label='target')
    lost_xy = np.where(~vis[:, None], tgt.xy, np.nan)
    ax.plot(lost_xy[:, 0], lost_xy[:, 1], color=LOST, linewidth=4, alpha=0.7,
            label='target unseen')
    if len(data.target_estimate):
        ax.plot(data.target_estimate.xy[:, 0], data.target_estimate.xy[:, 1], ':',
                color='#1f5fbf', linewidth=0.8, label='target estimate')
    ax.plot(*obs.xy[0], 'ko', markersize=5)
    ax.plot(*tgt.xy[0], 'o', color='#1f5fbf', markersize=5)
    ax.legend(loc='upper right', fontsize=7, framealpha=0.8)
    mode = ', map-free (the map it built)' if observer_map is not None else ''
    ax.set_title(title or f'{sc.name} / {data.strategy or "?"}{mode}: visible '
                 f'{100 * np.mean(vis):.0f}% of {t[-1] - t0:.0f} s', fontsize=10)

    frames = np.linspace(0, len(t) - 1, n_frames).astype(int)
    for k, i in enumerate(frames):
        fa = fig.add_subplot(grid[k // 3, 2 + k % 3])
        draw_scenario(fa, sc, starts=False, landmarks=False)
        region = visible_region_xy(sc, obs_at[i])
        fa.add_patch(MplPolygon(region, closed=True, facecolor='#ffd84a', alpha=0.45,
                                edgecolor='none', zorder=1))
        fa.plot(obs.at(t[:i + 1])[:, 0], obs.at(t[:i + 1])[:, 1], color='black',
                linewidth=0.8)
        fa.plot(tgt.xy[:i + 1, 0], tgt.xy[:i + 1, 1], color='#1f5fbf', linewidth=0.8)
        size = 0.02 * max(sc.workspace.width, sc.workspace.height)
        fa.add_patch(Circle(obs_at[i], max(sc.observer.radius, size), color='black', zorder=5))
        fa.add_patch(Circle(tgt.xy[i], max(sc.target.radius, size),
                            color=SEEN if vis[i] else LOST, zorder=5))
        fa.set_title(f't = {t[i] - t0:.1f} s', fontsize=8)
        fa.set_xlabel('')
        fa.set_ylabel('')
        fa.tick_params(labelsize=6)

    tl = fig.add_subplot(grid[2, :])
    tl.step(t - t0, vis.astype(float), where='post', color='black', linewidth=0.8)
    for a, b in loss_periods(t, vis):
        tl.axvspan(a - t0, b - t0, color=LOST, alpha=0.3, linewidth=0)
    tl.set_yticks([0, 1], ['lost', 'seen'])
    tl.set_xlim(0, max(t[-1] - t0, 1e-3))
    tl.set_xlabel('simulated time (s)')
    return _save(fig, path)


def _draw_observer_map(ax, grid) -> None:
    """Draw an OccupancyGrid: free white, occupied dark, unknown light grey."""
    kind = np.where(grid.known_free(), 0, np.where(grid.occupied(), 2, 1))
    colours = np.array([[1.0, 1.0, 1.0, 0.9], [0.72, 0.72, 0.72, 0.9], [0.2, 0.2, 0.2, 0.9]])
    g = grid.grid
    extent = (0, g.nx * g.resolution, 0, g.ny * g.resolution)
    ax.imshow(colours[kind], origin='lower', extent=extent, interpolation='nearest',
              zorder=0.5)
    ax.plot([], [], 's', color=colours[1], label='never seen (observer map)')
    ax.plot([], [], 's', color=colours[2], label='seen surface')


def _save(fig: Figure, path: str | os.PathLike) -> str:
    """Save with a fixed layout (tight_layout over eight axes takes seconds)."""
    fig.subplots_adjust(left=0.04, right=0.99, top=0.95, bottom=0.07, wspace=0.25,
                        hspace=0.3)
    folder = os.path.dirname(os.fspath(path))
    if folder:
        os.makedirs(folder, exist_ok=True)
    fig.savefig(os.fspath(path), dpi=100)
    return os.fspath(path)


def animate_trial(data: TrialData, path: str | os.PathLike, n_frames: int = 60,
                  frame_period_s: float = 0.15) -> Optional[str]:
    """
    Write an animated GIF of the trial (observer, visible region, target, trails).

    Returns the path, or None when the bag has no scenario or ground truth.
    Uses matplotlib's Pillow writer; ``n_frames`` evenly spaced samples.
    """
    from matplotlib.animation import PillowWriter
    sc = data.scenario
    obs, tgt = data.observer_truth, data.target_truth
    if sc is None or not len(obs) or not len(tgt):
        return None
    t, vis = visibility_samples(sc, obs, tgt)
    obs_at = obs.at(t)
    fig = Figure(figsize=(6.0, 6.0 * sc.workspace.height / sc.workspace.width + 0.4), dpi=80)
    ax = fig.add_subplot(1, 1, 1)
    fig.subplots_adjust(left=0.06, right=0.98, top=0.93, bottom=0.06)
    writer = PillowWriter(fps=max(1, int(round(1.0 / frame_period_s))))
    size = 0.02 * max(sc.workspace.width, sc.workspace.height)
    with writer.saving(fig, os.fspath(path), dpi=80):
        for i in np.linspace(0, len(t) - 1, n_frames).astype(int):
            ax.clear()
            draw_scenario(ax, sc, starts=False)
            ax.add_patch(MplPolygon(visible_region_xy(sc, obs_at[i]), closed=True,
                                    facecolor='#ffd84a', alpha=0.45, edgecolor='none',
                                    zorder=1))
            ax.plot(obs_at[:i + 1, 0], obs_at[:i + 1, 1], color='black', linewidth=1)
            ax.plot(tgt.xy[:i + 1, 0], tgt.xy[:i + 1, 1], color='#1f5fbf', linewidth=1)
            ax.add_patch(Circle(obs_at[i], max(sc.observer.radius, size), color='black',
                                zorder=5))
            ax.add_patch(Circle(tgt.xy[i], max(sc.target.radius, size),
                                color=SEEN if vis[i] else LOST, zorder=5))
            ax.set_title(f'{sc.name} / {data.strategy or "?"}  t = {t[i] - t[0]:.1f} s',
                         fontsize=9)
            writer.grab_frame()
    return os.fspath(path)
