"""
Seeded random cluttered maps for the strategy evaluation.

``random_map(seed, ...)`` places ``n_obstacles`` random convex polygons (rotated
rectangles and irregular 3-6-gons) in a ``width x height`` room, rejecting ones
that overlap (with a gap of at least ``min_gap_m`` so robots pass between them),
then picks an observer start and a target start that see each other at 1-3 m,
and a closed waypoint route for the target whose legs are free for its radius.
Everything is a function of the seed (``numpy.random.default_rng(seed)``).

``generate(style, seed, **opts)`` adds two structured layouts next to the convex
clutter (``style='clutter'`` = :func:`random_map`):

- ``rooms`` (:func:`rooms_map`): an ``nx x ny`` grid of rooms, 0.2 m walls, every
  interior wall piece pierced by one door (width ``door_m``), plus up to
  ``furniture`` small boxes per room.  A target at equal speed breaks line of sight
  by walking through a door; the observer must reach the door first.
- ``corridors`` (:func:`corridors_map`): an ``nx x ny`` grid of rectangular blocks
  (offices) with jittered sizes, separated by corridors ``corridor_m`` wide (range
  given), so the free space is a Manhattan network of T- and X-junctions where a
  target turning a corner is hidden at once.

All layouts keep the free space connected (every wall piece has a door; every
corridor stays open) and use the same start placement as :func:`random_map`.
"""

from __future__ import annotations

from dataclasses import replace
import math
from typing import Optional

import numpy as np
from shapely.geometry import LineString, Point, Polygon
from tracker_planner import geometry
from tracker_planner.scenario import GoalsMotion, Scenario, scenario_from_dict, Workspace


def _random_polygon(rng: np.random.Generator, centre, size: float) -> np.ndarray:
    if rng.random() < 0.5:
        w, h = size * rng.uniform(0.4, 1.0), size * rng.uniform(0.15, 0.6)
        ang = rng.uniform(0, math.pi)
        c, s = math.cos(ang), math.sin(ang)
        box = np.array([[-w, -h], [w, -h], [w, h], [-w, h]]) / 2
        pts = box @ np.array([[c, s], [-s, c]])
    else:
        k = int(rng.integers(3, 7))
        ang = np.sort(rng.uniform(0, 2 * math.pi, k))
        rad = size / 2 * rng.uniform(0.5, 1.0, k)
        pts = np.stack([rad * np.cos(ang), rad * np.sin(ang)], axis=1)
        pts = np.asarray(Polygon(pts).convex_hull.exterior.coords)[:-1]
    return np.round(pts + np.asarray(centre), 3)


def random_route(scenario: Scenario, rng: np.random.Generator, start, n_points: int = 6,
                 max_tries: int = 400) -> Optional[list[tuple[float, float]]]:
    """Return a closed waypoint route from ``start`` whose legs are free, or None."""
    ws = scenario.workspace
    r = scenario.target.radius + 0.05
    pts = [tuple(map(float, start))]
    for _ in range(max_tries):
        if len(pts) > n_points:
            break
        cand = rng.uniform([r, r], [ws.width - r, ws.height - r])
        ok = geometry.segments_free(scenario, r, np.array([pts[-1]]), cand[None])[0]
        if ok and math.dist(pts[-1], cand) > 1.0:
            pts.append((round(float(cand[0]), 3), round(float(cand[1]), 3)))
    if len(pts) < 3:
        return None
    back = geometry.segments_free(scenario, r, np.array([pts[-1]]), np.array([pts[0]]))[0]
    return pts + [pts[0]] if back else pts + pts[-2::-1]


def random_map(seed: int, width_m: float = 12.0, height_m: float = 9.0,
               n_obstacles: int = 8, size_m: float = 2.2, min_gap_m: float = 0.8,
               max_speed_mps: float = 0.5, max_range_m: float = 6.0,
               min_range_m: float = 0.3, radius_m: float = 0.25) -> Scenario:
    """
    Return a seeded random cluttered scenario (see module docstring).

    The target's motion is ``random`` with the given seed; the evaluator swaps in
    the behaviour it tests (the waypoint route is ``target.motion`` of
    :func:`random_map_route`).
    """
    rng = np.random.default_rng(seed)
    polys: list[Polygon] = []
    coords = []
    for _ in range(n_obstacles * 30):
        if len(polys) >= n_obstacles:
            break
        centre = rng.uniform([1.0, 1.0], [width_m - 1.0, height_m - 1.0])
        pts = _random_polygon(rng, centre, size_m * rng.uniform(0.5, 1.0))
        poly = Polygon(pts)
        if not poly.is_valid or poly.area < 0.05:
            continue
        if (pts.min() < 0.6 or pts[:, 0].max() > width_m - 0.6
                or pts[:, 1].max() > height_m - 0.6):
            continue
        if any(poly.distance(p) < min_gap_m for p in polys):
            continue
        polys.append(poly)
        coords.append(pts.tolist())
    return _finish(rng, f'random_{seed}', seed, width_m, height_m, coords, polys,
                   max_speed_mps, max_range_m, min_range_m, radius_m)


def _finish(rng: np.random.Generator, name: str, seed: int, width_m: float, height_m: float,
            coords: list, polys: list, max_speed_mps: float, max_range_m: float,
            min_range_m: float, radius_m: float) -> Scenario:
    """Return the scenario with observer/target starts that see each other at 1.2-2.5 m."""
    base = {'name': name, 'workspace': [width_m, height_m], 'obstacles': coords,
            'observer': {'start': None, 'radius': radius_m, 'max_speed': max_speed_mps,
                         'max_accel': 1.0, 'max_turn_rate': 2.0},
            'target': {'start': [width_m / 2, height_m / 2], 'radius': radius_m,
                       'max_speed': max_speed_mps, 'max_accel': 1.0, 'max_turn_rate': 2.0,
                       'motion': {'type': 'random', 'seed': int(seed)}},
            'sensor': {'min_range': min_range_m, 'max_range': max_range_m},
            'stage_period': 0.5, 'stages': 120}
    ws = Workspace(width_m, height_m, tuple(tuple(map(tuple, c)) for c in coords))
    union = geometry.grown_obstacles(ws, radius_m + 0.05)
    for _ in range(2000):
        o = rng.uniform([0.5, 0.5], [width_m - 0.5, height_m - 0.5])
        ang = rng.uniform(0, 2 * math.pi)
        t = o + rng.uniform(1.2, 2.5) * np.array([math.cos(ang), math.sin(ang)])
        inside = radius_m + 0.05 < t[0] < width_m - radius_m - 0.05 and \
            radius_m + 0.05 < t[1] < height_m - radius_m - 0.05
        if (not inside or union.intersects(Point(o)) or union.intersects(Point(t))
                or any(LineString([o, t]).intersects(p) for p in polys)):
            continue
        base['observer']['start'] = [round(float(o[0]), 3), round(float(o[1]), 3)]
        base['target']['start'] = [round(float(t[0]), 3), round(float(t[1]), 3)]
        base['observer']['heading'] = round(float(ang), 3)
        break
    return scenario_from_dict(base, f'<{name}>')


def _box(x0: float, y0: float, x1: float, y1: float) -> list[list[float]]:
    return [[round(x0, 3), round(y0, 3)], [round(x1, 3), round(y0, 3)],
            [round(x1, 3), round(y1, 3)], [round(x0, 3), round(y1, 3)]]


def rooms_map(seed: int, width_m: float = 12.0, height_m: float = 9.0, nx: int = 3,
              ny: int = 3, wall_m: float = 0.2, door_m: tuple = (0.9, 1.2),
              furniture: int = 2, max_speed_mps: float = 0.5, max_range_m: float = 6.0,
              min_range_m: float = 0.3, radius_m: float = 0.25) -> Scenario:
    """
    Return a seeded grid of rooms joined by doors (see module docstring).

    Each interior wall piece between two junctions has exactly one door of a width
    drawn from ``door_m`` (at least 0.35 m from the piece's ends); each room gets
    0..``furniture`` boxes (0.3-0.9 m) at least 0.8 m from walls and doors' axes.
    """
    rng = np.random.default_rng([seed, 3])
    xs = np.linspace(0.0, width_m, nx + 1)
    ys = np.linspace(0.0, height_m, ny + 1)
    h = wall_m / 2
    coords: list = []

    def pierce(lo: float, hi: float) -> list[tuple[float, float]]:
        w = float(rng.uniform(*door_m))
        d0 = float(rng.uniform(lo + 0.35, hi - 0.35 - w))
        return [(lo, d0), (d0 + w, hi)]

    for x in xs[1:-1]:
        for j in range(ny):
            # Vertical pieces run through the junctions (so no sight line slips
            # through a junction); horizontal ones end at the vertical walls.
            lo = ys[j] - (h if j > 0 else 0.0)
            hi = ys[j + 1] + (h if j < ny - 1 else 0.0)
            for a, b in pierce(lo, hi):
                coords.append(_box(x - h, a, x + h, b))
    for y in ys[1:-1]:
        for i in range(nx):
            lo = xs[i] + (h if i > 0 else 0.0)
            hi = xs[i + 1] - (h if i < nx - 1 else 0.0)
            for a, b in pierce(lo, hi):
                coords.append(_box(a, y - h, b, y + h))
    polys = [Polygon(c) for c in coords]
    for i in range(nx):
        for j in range(ny):
            for _ in range(int(rng.integers(0, furniture + 1))):
                for _ in range(30):
                    s = rng.uniform(0.3, 0.9, 2)
                    c = rng.uniform([xs[i] + 0.9 + s[0] / 2, ys[j] + 0.9 + s[1] / 2],
                                    [xs[i + 1] - 0.9 - s[0] / 2, ys[j + 1] - 0.9 - s[1] / 2])
                    box = _box(c[0] - s[0] / 2, c[1] - s[1] / 2, c[0] + s[0] / 2,
                               c[1] + s[1] / 2)
                    poly = Polygon(box)
                    if all(poly.distance(p) >= 0.8 for p in polys):
                        coords.append(box)
                        polys.append(poly)
                        break
    return _finish(rng, f'rooms_{seed}', seed, width_m, height_m, coords, polys,
                   max_speed_mps, max_range_m, min_range_m, radius_m)


def corridors_map(seed: int, width_m: float = 12.0, height_m: float = 9.0, nx: int = 4,
                  ny: int = 3, corridor_m: tuple = (0.9, 1.5), max_speed_mps: float = 0.5,
                  max_range_m: float = 6.0, min_range_m: float = 0.3,
                  radius_m: float = 0.25) -> Scenario:
    """
    Return a seeded office-block layout (see module docstring).

    The workspace is cut into ``nx x ny`` cells; each holds one rectangular block
    leaving half a corridor (width drawn from ``corridor_m``, per side) to the cell
    border (a whole one on the workspace border), so neighbouring blocks are
    0.9-1.5 m apart and every corridor is open.
    """
    rng = np.random.default_rng([seed, 5])
    xs = np.linspace(0.0, width_m, nx + 1)
    ys = np.linspace(0.0, height_m, ny + 1)
    coords: list = []
    for i in range(nx):
        for j in range(ny):
            g = rng.uniform(*corridor_m, 4) / 2
            # A side on the workspace border keeps a whole corridor to the wall.
            g *= np.array([1 + (i == 0), 1 + (j == 0), 1 + (i == nx - 1), 1 + (j == ny - 1)])
            coords.append(_box(xs[i] + g[0], ys[j] + g[1], xs[i + 1] - g[2], ys[j + 1] - g[3]))
    polys = [Polygon(c) for c in coords]
    return _finish(rng, f'corridors_{seed}', seed, width_m, height_m, coords, polys,
                   max_speed_mps, max_range_m, min_range_m, radius_m)


#: Map generators by style name (the suite's ``random_maps: {style: ...}``).
STYLES = {'clutter': random_map, 'rooms': rooms_map, 'corridors': corridors_map}


def generate(style: str, seed: int, **opts) -> Scenario:
    """
    Return the seeded map of ``style`` (a key of :data:`STYLES`); opts go to its generator.

    ``destinations=N`` (N >= 2) adds N destinations (:func:`random_destinations`) and
    makes the target goal-directed between them (``goals`` motion).
    """
    if style not in STYLES:
        raise ValueError(f'unknown map style {style!r} (known: {", ".join(STYLES)})')
    n_dest = opts.pop('destinations', 0)
    sc = STYLES[style](seed, **opts)
    if n_dest:
        if isinstance(n_dest, bool) or not isinstance(n_dest, int) or not 2 <= n_dest <= 50:
            raise ValueError(f'destinations: must be an int in [2, 50], got {n_dest!r}')
        pts = random_destinations(sc, seed, n_dest)
        sc = replace(sc, target=replace(sc.target, motion=GoalsMotion(
            destinations=tuple(pts), seed=int(seed))))
    return sc


def random_destinations(scenario: Scenario, seed: int, count: int = 5,
                        min_separation_m: float = 2.5,
                        clearance_m: float = 0.3) -> list[tuple[float, float]]:
    """
    Return ``count`` seeded destinations: free points reachable from the target's start.

    Each is free for the target's radius plus ``clearance_m`` and at least
    ``min_separation_m`` from the others (the separation shrinks when the map is too
    small for it); all lie in the target start's connected free space.
    """
    from tracker_planner.strategies.geodesic import destination_fields
    rng = np.random.default_rng([int(seed), 23])
    ws = scenario.workspace
    r = scenario.target.radius + clearance_m
    start = scenario.target.start or (ws.width / 2, ws.height / 2)
    gg, (reach,) = destination_fields(scenario, [start])
    out: list[tuple[float, float]] = []
    sep = min_separation_m
    for attempt in range(4000):
        if len(out) >= count:
            break
        if attempt and attempt % 1000 == 0:
            sep *= 0.6
        p = rng.uniform([r, r], [ws.width - r, ws.height - r])
        if not geometry.points_free(scenario, r, p[None])[0]:
            continue
        if not np.isfinite(gg.lookup(reach, p[None])[0]):
            continue
        if any(math.dist(p, q) < sep for q in out):
            continue
        out.append((round(float(p[0]), 3), round(float(p[1]), 3)))
    if len(out) < 2:
        raise ValueError(f'{scenario.name}: no room for {count} destinations')
    return out


def random_map_route(scenario: Scenario, seed: int) -> list[tuple[float, float]]:
    """Return a seeded closed waypoint route for the scenario's target (its start first)."""
    rng = np.random.default_rng([seed, 17])
    route = None
    for _ in range(10):
        route = random_route(scenario, rng, scenario.target.start)
        if route is not None:
            return route
    return [tuple(scenario.target.start)] * 2


def with_observers(scenario: Scenario, count: int, seed: int) -> Scenario:
    """
    Return the scenario with a team of ``count`` observers (``evaluate --observers``).

    The scenario's team is kept in order; it is cut to ``count`` or extended with copies
    of its last member (named ``observer_<k>``, k from 2) at seeded free starts: uniform
    in the workspace, clear of the obstacles by the robot's radius + 0.05 m and of the
    other robots by two radii + 0.1 m.  The same scenario and seed give the same team.
    """
    from dataclasses import replace
    from tracker_planner.scenario import ObserverSpec
    if count < 1:
        raise ValueError(f'a team needs at least one observer, got {count}')
    team = list(scenario.observers) or [ObserverSpec(name='observer',
                                                     **vars(scenario.observer))]
    team = team[:count]
    ws = scenario.workspace
    rng = np.random.default_rng([int(seed), 23])
    last = team[-1]
    union = geometry.grown_obstacles(ws, last.radius + 0.05)
    taken = [m.start for m in team if m.start is not None] + [scenario.target.start]
    names = {m.name for m in team}
    k = 2
    while len(team) < count:
        while f'observer_{k}' in names:
            k += 1
        for _ in range(5000):
            p = rng.uniform([last.radius + 0.05] * 2,
                            [ws.width - last.radius - 0.05, ws.height - last.radius - 0.05])
            if union.intersects(Point(p)):
                continue
            if all(math.dist(p, q) > 2 * last.radius + 0.1 for q in taken if q is not None):
                break
        else:
            raise ValueError(f'{scenario.name}: no free start for observer {len(team) + 1}')
        start = (round(float(p[0]), 3), round(float(p[1]), 3))
        team.append(replace(last, name=f'observer_{k}', start=start))
        names.add(f'observer_{k}')
        taken.append(start)
    return replace(scenario, observer=team[0], observers=tuple(team) if count > 1 else ())
