"""
Shared matplotlib helpers (Agg backend) for every picture the package writes.

Only commands and reports import this module, never algorithm modules.  It
uses ``matplotlib.figure.Figure`` directly (no pyplot state, no GUI): saving a
PNG renders with the Agg backend, so it is safe in tests and headless runs.

Examples
--------
>>> from tracker_planner.plotting import new_figure, draw_scenario, save_figure
>>> fig, ax = new_figure(scenario)                          # doctest: +SKIP
>>> draw_scenario(ax, scenario)                             # doctest: +SKIP
>>> save_figure(fig, 'out/scene.png')                       # doctest: +SKIP

"""

from __future__ import annotations

import os
from typing import Optional

from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.patches import Circle, PathPatch, Rectangle
from matplotlib.path import Path
import shapely
from shapely.geometry import Polygon
from shapely.geometry.base import BaseGeometry
from tracker_planner.colours import landmark_code, OBSTACLE_RGB

OBSTACLE_COLOUR = tuple(c / 255 for c in OBSTACLE_RGB)
OBSERVER_COLOUR = '#2040d0'
TARGET_COLOUR = '#d02828'
VISIBLE_COLOUR = '#ffd84a'


def new_figure(scenario=None, width_in: float = 7.0) -> tuple[Figure, Axes]:
    """
    Return a new (Figure, Axes) sized to the scenario's aspect ratio.

    The axes use equal scaling; nothing is drawn yet.
    """
    height_in = width_in * 0.8
    if scenario is not None:
        ws = scenario.workspace
        height_in = max(2.0, min(3.0 * width_in, width_in * ws.height / ws.width + 0.6))
    fig = Figure(figsize=(width_in, height_in), dpi=100)
    ax = fig.add_subplot(1, 1, 1)
    ax.set_aspect('equal')
    return fig, ax


def _ring_path(geom: BaseGeometry) -> Optional[Path]:
    verts, codes = [], []
    for part in shapely.get_parts(geom):
        if not isinstance(part, Polygon) or part.is_empty:
            continue
        for ring in [part.exterior, *part.interiors]:
            xy = list(ring.coords)
            verts.extend(xy)
            codes.extend([Path.MOVETO] + [Path.LINETO] * (len(xy) - 2) + [Path.CLOSEPOLY])
    return Path(verts, codes) if verts else None


def draw_geometry(ax: Axes, geometry: BaseGeometry, **style) -> None:
    """
    Draw a shapely (multi)polygon, holes included, as one filled patch.

    ``style`` goes to ``matplotlib.patches.PathPatch`` (facecolor, alpha, ...).
    Non-polygonal parts are ignored.
    """
    path = _ring_path(geometry)
    if path is not None:
        style.setdefault('linewidth', 0.8)
        ax.add_patch(PathPatch(path, **style))


def draw_scenario(ax: Axes, scenario, *, starts: bool = True,
                  landmarks: bool = True) -> None:
    """
    Draw the workspace frame, the obstacles, the landmarks and (optionally) the starts.

    Sets the axis limits to the workspace with a small margin and labels the
    axes in scenario units.
    """
    ws = scenario.workspace
    ax.add_patch(Rectangle((0, 0), ws.width, ws.height, fill=False, edgecolor='black',
                           linewidth=1.5, zorder=3))
    for poly in ws.obstacles:
        draw_geometry(ax, Polygon(poly), facecolor=OBSTACLE_COLOUR, edgecolor='#444444',
                      zorder=2)
    size = max(ws.width, ws.height)
    if landmarks:
        for i, lm in enumerate(scenario.landmarks):
            top, _ = landmark_code(i)
            ax.add_patch(Circle(lm.position, max(lm.radius, 0.006 * size),
                                facecolor=tuple(c / 255 for c in top), edgecolor='black',
                                linewidth=0.5, zorder=4))
            ax.annotate(str(lm.id), lm.position, xytext=(3, 3), textcoords='offset points',
                        fontsize=7, zorder=4)
    if starts:
        for spec, colour, label in ((scenario.observer, OBSERVER_COLOUR, 'observer'),
                                    (scenario.target, TARGET_COLOUR, 'target')):
            if spec.start is not None:
                ax.add_patch(Circle(spec.start, max(spec.radius, 0.008 * size),
                                    facecolor=colour, edgecolor='black', linewidth=0.5,
                                    zorder=5, label=f'{label} start'))
    margin = 0.02 * size
    ax.set_xlim(-margin, ws.width + margin)
    ax.set_ylim(-margin, ws.height + margin)
    ax.set_aspect('equal')
    ax.set_xlabel('x')
    ax.set_ylabel('y')


def save_figure(fig: Figure, path: str | os.PathLike, dpi: int = 120) -> str:
    """
    Write the figure to ``path`` (format from the suffix, parent folders created).

    Returns the path written.  Raises OSError when it cannot be written.
    """
    path = os.fspath(path)
    folder = os.path.dirname(path)
    if folder:
        os.makedirs(folder, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    return path
