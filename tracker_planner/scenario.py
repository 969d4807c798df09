"""
Scenario model: YAML scenario files loaded into frozen dataclasses.

The schema (a contract other tools rely on; later work extends it with
optional keys only)::

    name: fig2
    workspace: [100.0, 100.0]        # width, height: the workspace is [0,w] x [0,h]
    obstacles:                       # simple polygons; each blocks motion and sight
      - [[20, 30], [40, 30], [40, 45], [20, 45]]
    landmarks:                       # optional posts the camera can see
      - {id: 1, position: [5.0, 5.0]}
    observer: {start: [10.0, 90.0], radius: 0.0, max_speed: 3.0}  # start may be null
    target:
      radius: 0.0
      max_speed: 3.0
      motion: {type: waypoints, speed: 3.0, points: [[5, 95], [50, 95], [50, 50]]}
      # or {type: random, seed: 7} | {type: evasive} | {type: teleop}
    sensor: {min_range: 0.0, max_range: .inf}
    stage_period: 1.0                # seconds per stage
    stages: 105                      # K; the state at stage K+1 is the final one
    loss: {visibility_penalty: 500, motion: binary, distance_band: null}

Lengths are in scenario units: metres for the simulator, the paper's abstract
units for the Figure 2/3 reproductions.  Angles are radians, times seconds.

Optional extensions (all with defaults):

- ``observer``/``target``: ``heading`` (initial yaw, rad), ``max_accel`` (units/s^2),
  ``max_turn_rate`` (steering rate, rad/s); ``target.start`` (required unless the
  motion is ``waypoints``, whose first point is the start).
- ``observers``: a team instead of the single ``observer`` (one or the other), a list
  of robots as ``observer`` plus a unique ``name`` and an optional own ``sensor``
  (else the shared one)::

      observers:
        - {name: scout, start: [1.0, 1.0], radius: 0.2, max_speed: 1.0}
        - {name: guard, start: [9.0, 1.0], radius: 0.2, max_speed: 0.8,
           sensor: {max_range: 6.0}}

  ``Scenario.observer`` is then the first member, ``Scenario.team`` the whole team
  (for a single ``observer`` a team of one) and ``Scenario.member(i)`` the scenario
  as member i sees it.
- ``landmarks[*].radius`` (post radius, default 0.1).
- ``sensor.fov`` (field of view in rad, default 2*pi: omnidirectional).
- ``motion`` ``random``: ``speed`` (default max_speed), ``turn_period`` (s between
  heading changes, default 2.0), ``max_turn`` (largest heading change, rad,
  default pi/2); ``evasive``: ``speed`` (default max_speed); ``waypoints``:
  ``loop`` (restart from the first point at the end, default false).
- ``motion`` ``goals`` (a goal-directed target): ``destinations`` (required, at least
  two free points: places on the map, known to the observer, between which the target
  travels along shortest free paths), ``speed`` (default max_speed), ``pause_s``
  (rest at each destination, default 2.0), ``change_of_mind_p`` (chance per second
  of drawing a new destination mid-route, default 0.02), ``heading_noise`` (std of
  the heading noise, rad, default 0.2), ``seed`` (default 0).  The route and the
  current destination are not known to the observer.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
import math
import os
from typing import Any, Optional

import numpy as np
from tracker_planner.errors import ScenarioError
import yaml

Point = tuple[float, float]
PolygonCoords = tuple[Point, ...]


@dataclass(frozen=True)
class Workspace:
    """The rectangle [0, width] x [0, height] and its obstacles (simple polygons)."""

    width: float
    height: float
    obstacles: tuple[PolygonCoords, ...] = ()

    def contains(self, point: Point) -> bool:
        """Return True when the point lies in the closed workspace rectangle."""
        return 0.0 <= point[0] <= self.width and 0.0 <= point[1] <= self.height


@dataclass(frozen=True)
class Landmark:
    """A landmark post at a known map position."""

    id: int  # noqa: A003 - the schema's key
    position: Point
    radius: float = 0.1


@dataclass(frozen=True)
class RobotSpec:
    """A round robot: its start, size and motion limits."""

    start: Optional[Point]
    radius: float
    max_speed: float
    heading: float = 0.0
    max_accel: float = math.inf
    max_turn_rate: float = math.inf


@dataclass(frozen=True)
class ObserverSpec(RobotSpec):
    """
    One member of an observer team: a named robot, with its own sensor or the shared one.

    ``sensor`` None means the scenario's ``sensor``.
    """

    name: str = 'observer'
    sensor: Optional['SensorSpec'] = None


@dataclass(frozen=True)
class WaypointMotion:
    """A predictable target moving at constant speed along a polyline."""

    speed: float
    points: tuple[Point, ...]
    loop: bool = False
    type: str = 'waypoints'  # noqa: A003 - the schema's key

    def position_at_distance(self, s: float) -> Point:
        """Point at arc length s along the polyline, held at its end (or looped)."""
        pts = np.asarray(self.points, dtype=float)
        if len(pts) == 1:
            return (float(pts[0, 0]), float(pts[0, 1]))
        seg = np.hypot(*np.diff(pts, axis=0).T)
        total = float(seg.sum())
        if total <= 0.0:
            return (float(pts[0, 0]), float(pts[0, 1]))
        s = max(0.0, s)
        s = math.fmod(s, total) if self.loop else min(s, total)
        cum = np.concatenate([[0.0], np.cumsum(seg)])
        i = int(min(np.searchsorted(cum, s, side='right') - 1, len(seg) - 1))
        f = 0.0 if seg[i] == 0 else (s - cum[i]) / seg[i]
        p = pts[i] + f * (pts[i + 1] - pts[i])
        return (float(p[0]), float(p[1]))

    def position_at_time(self, t_s: float) -> Point:
        """Point reached t_s seconds after the start."""
        return self.position_at_distance(self.speed * t_s)


@dataclass(frozen=True)
class RandomMotion:
    """Bounded speed with random heading changes, seeded."""

    seed: int = 0
    speed: Optional[float] = None
    turn_period: float = 2.0
    max_turn: float = math.pi / 2
    type: str = 'random'  # noqa: A003 - the schema's key


@dataclass(frozen=True)
class EvasiveMotion:
    """A reactive target that slips behind the nearest occluding obstacle."""

    speed: Optional[float] = None
    type: str = 'evasive'  # noqa: A003 - the schema's key


@dataclass(frozen=True)
class TeleopMotion:
    """A target driven by a person (or a script) through cmd_vel."""

    type: str = 'teleop'  # noqa: A003 - the schema's key


@dataclass(frozen=True)
class GoalsMotion:
    """A goal-directed target: shortest free paths between known destinations, seeded."""

    destinations: tuple[Point, ...]
    speed: Optional[float] = None
    pause_s: float = 2.0
    change_of_mind_p: float = 0.02
    heading_noise: float = 0.2
    seed: int = 0
    type: str = 'goals'  # noqa: A003 - the schema's key


Motion = WaypointMotion | RandomMotion | EvasiveMotion | TeleopMotion | GoalsMotion


@dataclass(frozen=True)
class TargetSpec(RobotSpec):
    """The target robot and its motion model."""

    motion: Motion = field(default_factory=TeleopMotion)


@dataclass(frozen=True)
class SensorSpec:
    """Sensor ranges (and field of view) that define visibility."""

    min_range: float = 0.0
    max_range: float = math.inf
    fov: float = 2 * math.pi


@dataclass(frozen=True)
class LossSpec:
    """Loss functional of eq. (1): visibility penalty and motion cost."""

    visibility_penalty: float = 1.0
    motion: str = 'binary'
    distance_band: Optional[tuple[float, float]] = None


@dataclass(frozen=True)
class Scenario:
    """
    A whole scenario as loaded from YAML.

    ``source`` is the file it came from (empty for scenarios built in code).
    """

    name: str
    workspace: Workspace
    landmarks: tuple[Landmark, ...]
    observer: RobotSpec
    target: TargetSpec
    sensor: SensorSpec
    stage_period: float
    stages: int
    loss: LossSpec
    source: str = ''
    #: The observer team (``observers:``); empty for a single ``observer:``.
    observers: tuple[ObserverSpec, ...] = ()

    @property
    def team(self) -> tuple[RobotSpec, ...]:
        """Return the observer team: the ``observers:`` list, else the single observer."""
        return self.observers if self.observers else (self.observer,)

    @property
    def team_names(self) -> tuple[str, ...]:
        """Return the members' names (``observer`` for a single observer)."""
        return tuple(getattr(m, 'name', 'observer') for m in self.team)

    def member(self, index: int) -> 'Scenario':
        """
        Return the scenario as member ``index`` sees it: that member as ``observer``.

        Its own sensor (when it has one) replaces the shared one; the team is kept, so
        the view still knows its team mates.  A single-observer scenario is its own view.
        """
        if not self.observers:
            if index != 0:
                raise IndexError(f'{self.name}: no observer {index} in a team of one')
            return self
        spec = self.observers[index]
        return replace(self, observer=spec, sensor=spec.sensor or self.sensor)
    #: Destinations kept with the map when the target's motion is not ``goals``
    #: (an evaluation that swaps the behaviour; the observer still knows them).
    map_destinations: tuple[Point, ...] = ()

    @property
    def obstacles(self) -> tuple[PolygonCoords, ...]:
        """Return the workspace's obstacle polygons."""
        return self.workspace.obstacles

    @property
    def destinations(self) -> tuple[Point, ...]:
        """Return the places a goal-directed target heads for, known to the observer."""
        motion = self.target.motion
        return motion.destinations if isinstance(motion, GoalsMotion) else self.map_destinations

    def target_stage_positions(self) -> np.ndarray:
        """
        Target positions at stages k = 1..K+1, shape (K+1, 2).

        Only defined for ``waypoints`` motion: at stage k the target is at arc
        length (k-1)*speed*stage_period along the polyline, held at its end.
        """
        motion = self.target.motion
        if not isinstance(motion, WaypointMotion):
            raise ScenarioError(self.source or self.name, 'target.motion.type',
                                f'a predictable (waypoints) target is needed, got {motion.type}')
        return np.array([motion.position_at_distance(k * motion.speed * self.stage_period)
                         for k in range(self.stages + 1)])


# --------------------------------------------------------------------------- loading

_TOP_KEYS = {'name': True, 'workspace': True, 'obstacles': False, 'landmarks': False,
             'observer': False, 'observers': False, 'target': True, 'sensor': False,
             'stage_period': False,
             'stages': False, 'loss': False}


class _Reader:
    """Typed accessors that raise ScenarioError naming the file and field."""

    def __init__(self, path: str) -> None:
        self.path = path

    def fail(self, fld: str, problem: str) -> None:
        raise ScenarioError(self.path, fld, problem)

    def mapping(self, value: Any, fld: str, allowed: dict[str, bool]) -> dict:
        if not isinstance(value, dict):
            self.fail(fld, f'must be a mapping, got {_kind(value)}')
        for key in value:
            if not isinstance(key, str) or key not in allowed:
                known = ', '.join(sorted(allowed))
                name = key if isinstance(key, str) and key.isprintable() else _short(key)
                self.fail(_join(fld, name), f'unknown key (known keys: {known})')
        for key, required in allowed.items():
            if required and key not in value:
                self.fail(_join(fld, key), 'missing required key')
        return value

    def number(self, value: Any, fld: str, *, minimum: Optional[float] = None,
               strict: bool = False, allow_inf: bool = False,
               maximum: float = 1e9) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            self.fail(fld, f'must be a number, got {_kind(value)}')
        try:
            x = float(value)
        except OverflowError:  # an int beyond float range
            x = math.inf if value > 0 else -math.inf
        if math.isnan(x):
            self.fail(fld, 'must be a number, got NaN')
        if math.isinf(x) and not (allow_inf and x > 0):
            self.fail(fld, f'must be finite, got {x}')
        if minimum is not None:
            if strict and not x > minimum:
                self.fail(fld, f'must be > {minimum:g}, got {x:g}')
            if not strict and not x >= minimum:
                self.fail(fld, f'must be >= {minimum:g}, got {x:g}')
        if math.isfinite(x) and abs(x) > maximum:
            self.fail(fld, f'must be at most {maximum:g} in magnitude, got {x:g}')
        return x

    def integer(self, value: Any, fld: str, minimum: int, maximum: int) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            self.fail(fld, f'must be an integer, got {_kind(value)}')
        if not minimum <= value <= maximum:
            self.fail(fld, f'must be in [{minimum}, {maximum}], got {_short(value)}')
        return int(value)

    def point(self, value: Any, fld: str) -> Point:
        if not isinstance(value, (list, tuple)) or len(value) != 2:
            self.fail(fld, f'must be a point [x, y], got {_short(value)}')
        return (self.number(value[0], f'{fld}[0]'), self.number(value[1], f'{fld}[1]'))

    def points(self, value: Any, fld: str, min_count: int) -> tuple[Point, ...]:
        if not isinstance(value, (list, tuple)) or len(value) < min_count:
            self.fail(fld, f'must be a list of at least {min_count} points, got {_short(value)}')
        return tuple(self.point(p, f'{fld}[{i}]') for i, p in enumerate(value))


def _kind(value: Any) -> str:
    if value is None:
        return 'null'
    names = {dict: 'a mapping', list: 'a list', str: f'the string {value!r}'[:60],
             bool: f'the boolean {value}'}
    return names.get(type(value), f'{type(value).__name__} {value!r}'[:60])


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + '...'


def _join(prefix: str, key: str) -> str:
    return f'{prefix}.{key}' if prefix else key


def load_scenario(path: str | os.PathLike) -> Scenario:
    """
    Load and validate a scenario YAML file.

    Raises
    ------
    ScenarioError
        With a message ``<file>: <field>: <problem>`` for any bad input:
        unreadable or malformed YAML, missing or unknown keys, wrong types,
        NaN or infinite numbers, negative speeds, non-simple polygons,
        obstacles outside the workspace, starts or waypoints inside obstacles.

    """
    path = os.fspath(path)
    try:
        with open(path, encoding='utf-8') as stream:
            text = stream.read()
    except (OSError, UnicodeDecodeError) as exc:
        reason = getattr(exc, 'strerror', None) or exc
        problem = f'cannot read file ({type(exc).__name__}: {reason})'
        raise ScenarioError(path, '', problem) from None
    return scenario_from_text(text, path)


def scenario_from_text(text: str, path: str = '<string>') -> Scenario:
    """Parse and validate scenario YAML text; ``path`` names it in errors."""
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, 'problem_mark', None)
        where = f'line {mark.line + 1}, column {mark.column + 1}' if mark else 'YAML'
        problem = getattr(exc, 'problem', None) or 'malformed YAML'
        raise ScenarioError(path, '', f'malformed YAML at {where}: {problem}') from None
    except (RecursionError, ValueError, TypeError) as exc:
        raise ScenarioError(path, '', f'malformed YAML: {exc}') from None
    return scenario_from_dict(data, path)


def scenario_from_dict(data: Any, path: str = '<dict>') -> Scenario:
    """Validate an already parsed mapping into a Scenario."""
    r = _Reader(path)
    r.mapping(data, '', _TOP_KEYS)
    name = data['name']
    if not isinstance(name, str) or not name.strip():
        r.fail('name', f'must be a non-empty string, got {_kind(name)}')

    ws = data['workspace']
    if not isinstance(ws, (list, tuple)) or len(ws) != 2:
        r.fail('workspace', f'must be [width, height], got {_short(ws)}')
    width = r.number(ws[0], 'workspace[0]', minimum=0.0, strict=True)
    height = r.number(ws[1], 'workspace[1]', minimum=0.0, strict=True)

    obstacles = _load_obstacles(r, data.get('obstacles') or [], width, height)
    workspace = Workspace(width, height, obstacles)
    blocked = _obstacle_union(obstacles)

    landmarks = _load_landmarks(r, data.get('landmarks') or [], workspace)
    team = _load_team(r, data, workspace, blocked)
    if team:
        observer = team[0]
    else:
        observer = _load_robot(r, data['observer'], 'observer', workspace, blocked)
    target = _load_target(r, data['target'], workspace, blocked)

    s = r.mapping(data.get('sensor') or {}, 'sensor', _SENSOR_KEYS)
    sensor = _load_sensor(r, s, 'sensor')

    stage_period = r.number(data.get('stage_period', 1.0), 'stage_period',
                            minimum=0.0, strict=True)
    stages = r.integer(data.get('stages', 100), 'stages', 1, 1_000_000)
    loss = _load_loss(r, data.get('loss') or {})
    return Scenario(name=name, workspace=workspace, landmarks=landmarks, observer=observer,
                    target=target, sensor=sensor, stage_period=stage_period, stages=stages,
                    loss=loss, source=path, observers=team)


def _load_sensor(r: _Reader, s: dict, fld: str) -> SensorSpec:
    sensor = SensorSpec(
        min_range=r.number(s.get('min_range', 0.0), f'{fld}.min_range', minimum=0.0),
        max_range=r.number(s.get('max_range', math.inf), f'{fld}.max_range',
                           minimum=0.0, strict=True, allow_inf=True),
        fov=r.number(s.get('fov', 2 * math.pi), f'{fld}.fov', minimum=0.0, strict=True))
    if sensor.max_range <= sensor.min_range:
        r.fail(f'{fld}.max_range', f'must exceed {fld}.min_range ({sensor.min_range:g})')
    if sensor.fov > 2 * math.pi + 1e-9:
        r.fail(f'{fld}.fov', f'must be at most 2*pi, got {sensor.fov:g}')
    return sensor


_SENSOR_KEYS = {'min_range': False, 'max_range': False, 'fov': False}


def _load_team(r: _Reader, data: dict, workspace: Workspace, blocked):
    """Return the ``observers:`` team (empty for a single ``observer:``)."""
    if 'observer' in data and 'observers' in data:
        r.fail('observers', 'give either observer (one) or observers (a team), not both')
    if 'observers' not in data:
        if 'observer' not in data:
            r.fail('observer', 'missing required key (or give an observers list)')
        return ()
    raw = data['observers']
    if not isinstance(raw, list) or not raw:
        r.fail('observers', f'must be a non-empty list of observers, got {_short(raw)}')
    out, names = [], set()
    for i, item in enumerate(raw):
        fld = f'observers[{i}]'
        r.mapping(item, fld, dict(_ROBOT_KEYS, name=True, sensor=False))
        name = item['name']
        if not isinstance(name, str) or not name.isidentifier():
            r.fail(f'{fld}.name', f'must be a name of letters, digits and _, got {_kind(name)}')
        if name in names or name == 'target':
            r.fail(f'{fld}.name', f'duplicate or reserved name {name!r}')
        names.add(name)
        sensor = None
        if item.get('sensor') is not None:
            sensor = _load_sensor(r, r.mapping(item['sensor'], f'{fld}.sensor', _SENSOR_KEYS),
                                  f'{fld}.sensor')
        out.append(ObserverSpec(name=name, sensor=sensor,
                                **_robot_fields(r, item, fld, workspace, blocked)))
    return tuple(out)


def _load_obstacles(r: _Reader, raw: Any, width: float, height: float):
    from shapely.geometry import Polygon, box
    if not isinstance(raw, list):
        r.fail('obstacles', f'must be a list of polygons, got {_kind(raw)}')
    room = box(0.0, 0.0, width, height)
    out = []
    for i, poly in enumerate(raw):
        fld = f'obstacles[{i}]'
        pts = r.points(poly, fld, 3)
        if len(pts) > 1 and pts[0] == pts[-1]:
            pts = pts[:-1]
        if len(set(pts)) < 3:
            r.fail(fld, 'degenerate polygon: needs at least 3 distinct vertices')
        shape = Polygon(pts)
        if shape.convex_hull.area <= 1e-12 * max(1.0, width * height):
            r.fail(fld, 'degenerate polygon: zero area (its vertices are collinear)')
        if not shape.is_valid or not shape.exterior.is_simple:
            r.fail(fld, 'not a simple polygon (its edges cross or touch)')
        if not room.buffer(1e-9 * max(width, height)).contains(shape):
            r.fail(fld, f'lies (partly) outside the workspace [0,{width:g}]x[0,{height:g}]')
        out.append(pts)
    return tuple(out)


def _obstacle_union(obstacles):
    from shapely.geometry import Polygon
    from shapely.ops import unary_union
    if not obstacles:
        return None
    return unary_union([Polygon(p) for p in obstacles])


def _check_free(r: _Reader, point: Point, fld: str, workspace: Workspace, blocked) -> None:
    from shapely.geometry import Point as ShPoint
    if not workspace.contains(point):
        r.fail(fld, f'{point} lies outside the workspace '
               f'[0,{workspace.width:g}]x[0,{workspace.height:g}]')
    if blocked is not None and blocked.contains(ShPoint(point)):
        r.fail(fld, f'{point} lies inside an obstacle')


def _load_landmarks(r: _Reader, raw: Any, workspace: Workspace):
    if not isinstance(raw, list):
        r.fail('landmarks', f'must be a list, got {_kind(raw)}')
    out, seen = [], set()
    for i, item in enumerate(raw):
        fld = f'landmarks[{i}]'
        r.mapping(item, fld, {'id': True, 'position': True, 'radius': False})
        lid = r.integer(item['id'], f'{fld}.id', 0, 1_000_000)
        if lid in seen:
            r.fail(f'{fld}.id', f'duplicate landmark id {lid}')
        seen.add(lid)
        pos = r.point(item['position'], f'{fld}.position')
        if not workspace.contains(pos):
            r.fail(f'{fld}.position', f'{pos} lies outside the workspace')
        radius = r.number(item.get('radius', 0.1), f'{fld}.radius', minimum=0.0, strict=True)
        out.append(Landmark(lid, pos, radius))
    return tuple(out)


_ROBOT_KEYS = {'start': False, 'radius': False, 'max_speed': True, 'heading': False,
               'max_accel': False, 'max_turn_rate': False}


def _robot_fields(r: _Reader, raw: dict, fld: str, workspace: Workspace, blocked) -> dict:
    start = raw.get('start')
    if start is not None:
        start = r.point(start, f'{fld}.start')
        _check_free(r, start, f'{fld}.start', workspace, blocked)
    return {
        'start': start,
        'radius': r.number(raw.get('radius', 0.0), f'{fld}.radius', minimum=0.0),
        'max_speed': r.number(raw['max_speed'], f'{fld}.max_speed', minimum=0.0),
        'heading': r.number(raw.get('heading', 0.0), f'{fld}.heading', maximum=1e3),
        'max_accel': r.number(raw.get('max_accel', math.inf), f'{fld}.max_accel',
                              minimum=0.0, strict=True, allow_inf=True),
        'max_turn_rate': r.number(raw.get('max_turn_rate', math.inf),
                                  f'{fld}.max_turn_rate',
                                  minimum=0.0, strict=True, allow_inf=True)}


def _load_robot(r: _Reader, raw: Any, fld: str, workspace: Workspace, blocked) -> RobotSpec:
    r.mapping(raw, fld, _ROBOT_KEYS)
    return RobotSpec(**_robot_fields(r, raw, fld, workspace, blocked))


def _load_target(r: _Reader, raw: Any, workspace: Workspace, blocked) -> TargetSpec:
    r.mapping(raw, 'target', dict(_ROBOT_KEYS, motion=True))
    fields = _robot_fields(r, raw, 'target', workspace, blocked)
    motion = _load_motion(r, raw['motion'], workspace, blocked)
    if fields['start'] is None:
        if isinstance(motion, WaypointMotion):
            fields['start'] = motion.points[0]
        else:
            r.fail('target.start', f'required for {motion.type} motion')
    return TargetSpec(motion=motion, **fields)


def _load_motion(r: _Reader, raw: Any, workspace: Workspace, blocked) -> Motion:
    fld = 'target.motion'
    if not isinstance(raw, dict):
        r.fail(fld, f'must be a mapping with a type, got {_kind(raw)}')
    kind = raw.get('type')
    allowed = {
        'waypoints': {'type': True, 'speed': True, 'points': True, 'loop': False},
        'random': {'type': True, 'seed': False, 'speed': False, 'turn_period': False,
                   'max_turn': False},
        'evasive': {'type': True, 'speed': False},
        'teleop': {'type': True},
        'goals': {'type': True, 'destinations': True, 'speed': False, 'pause_s': False,
                  'change_of_mind_p': False, 'heading_noise': False, 'seed': False},
    }
    if not isinstance(kind, str) or kind not in allowed:
        r.fail(f'{fld}.type', f'must be one of {", ".join(allowed)}, got {_short(kind)}')
    r.mapping(raw, fld, allowed[kind])
    if kind == 'waypoints':
        pts = r.points(raw['points'], f'{fld}.points', 1)
        for i, p in enumerate(pts):
            _check_free(r, p, f'{fld}.points[{i}]', workspace, blocked)
        loop = raw.get('loop', False)
        if not isinstance(loop, bool):
            r.fail(f'{fld}.loop', f'must be true or false, got {_kind(loop)}')
        return WaypointMotion(speed=r.number(raw['speed'], f'{fld}.speed', minimum=0.0),
                              points=pts, loop=loop)
    speed = raw.get('speed')
    if speed is not None:
        speed = r.number(speed, f'{fld}.speed', minimum=0.0)
    if kind == 'random':
        return RandomMotion(
            seed=r.integer(raw.get('seed', 0), f'{fld}.seed', 0, 2**63 - 1), speed=speed,
            turn_period=r.number(raw.get('turn_period', 2.0), f'{fld}.turn_period',
                                 minimum=0.0, strict=True),
            max_turn=r.number(raw.get('max_turn', math.pi / 2), f'{fld}.max_turn',
                              minimum=0.0, maximum=2 * math.pi))
    if kind == 'evasive':
        return EvasiveMotion(speed=speed)
    if kind == 'goals':
        pts = r.points(raw['destinations'], f'{fld}.destinations', 2)
        for i, p in enumerate(pts):
            _check_free(r, p, f'{fld}.destinations[{i}]', workspace, blocked)
        if len(set(pts)) < 2:
            r.fail(f'{fld}.destinations', 'needs at least 2 distinct points')
        return GoalsMotion(
            destinations=pts, speed=speed,
            pause_s=r.number(raw.get('pause_s', 2.0), f'{fld}.pause_s', minimum=0.0,
                             maximum=1e6),
            change_of_mind_p=r.number(raw.get('change_of_mind_p', 0.02),
                                      f'{fld}.change_of_mind_p', minimum=0.0, maximum=1.0),
            heading_noise=r.number(raw.get('heading_noise', 0.2), f'{fld}.heading_noise',
                                   minimum=0.0, maximum=math.pi),
            seed=r.integer(raw.get('seed', 0), f'{fld}.seed', 0, 2**63 - 1))
    return TeleopMotion()


def _load_loss(r: _Reader, raw: Any) -> LossSpec:
    r.mapping(raw, 'loss', {'visibility_penalty': False, 'motion': False,
                            'distance_band': False})
    motion = raw.get('motion', 'binary')
    if motion not in ('binary', 'proportional'):
        r.fail('loss.motion', f'must be binary or proportional, got {_short(motion)}')
    band = raw.get('distance_band')
    if band is not None:
        if not isinstance(band, (list, tuple)) or len(band) != 2:
            r.fail('loss.distance_band', f'must be null or [near, far], got {_short(band)}')
        near = r.number(band[0], 'loss.distance_band[0]', minimum=0.0)
        far = r.number(band[1], 'loss.distance_band[1]', minimum=0.0, allow_inf=True)
        if far <= near:
            r.fail('loss.distance_band', f'far ({far:g}) must exceed near ({near:g})')
        band = (near, far)
    return LossSpec(
        visibility_penalty=r.number(raw.get('visibility_penalty', 1.0),
                                    'loss.visibility_penalty', minimum=0.0),
        motion=motion, distance_band=band)
