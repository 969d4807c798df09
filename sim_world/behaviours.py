"""
Target behaviours: map (time, target state, observer state) to a drive command.

``make_behaviour(scenario, motion=None, seed=0)`` returns an object with
``command(time_s, target_state, observer_state) -> (speed_mps, steer_rate_radps)``
for the scenario's ``target.motion`` (or the given ``motion``):

- ``waypoints``: tracks *exactly* the schedule the offline planner assumes: the
  reference point at arc length ``speed * t`` along the polyline
  (``WaypointMotion.position_at_time``), with a previewed feed-forward velocity and
  a position feedback; it steers up to the robot's full turn rate. The polyline is
  assumed free (it is the scenario's promise), so no avoidance here.
- ``random``: bounded speed; every ``turn_period`` s the desired heading changes
  by a seeded uniform draw in [-max_turn, max_turn]; a look-ahead avoidance picks
  the free heading closest to the desired one.
- ``evasive``: uses the observer's true pose: when the observer can see the
  target it heads for the nearest hiding spot (a point just behind an obstacle
  corner, as seen from the observer, that the observer cannot see), with the
  same look-ahead avoidance; when hidden it stops (the paper's reactive target
  that "attempts to avoid being observed").
- ``goals``: travels between the scenario's destinations along shortest free paths
  (descending the destination's geodesic distance field, ``strategies.geodesic``, for
  the target's radius plus a clearance), with an Ornstein-Uhlenbeck heading noise of
  std ``heading_noise``; rests ``pause_s`` at each destination and then draws another
  one; mid-route it draws a new destination with probability ``change_of_mind_p`` per
  second (a change of mind). Seeded with ``motion.seed`` and the trial's seed.
- ``teleop``: not a behaviour (a person drives the target's driver); raises ValueError.

Each call costs well under a millisecond; behaviours are deterministic for a seed.
"""

from __future__ import annotations

import math
from typing import Optional

import numpy as np
from tracker_planner import geometry
from tracker_planner.pose import wrap_angle
from tracker_planner.scenario import (EvasiveMotion, GoalsMotion, Motion, RandomMotion,
                                      Scenario, TeleopMotion, WaypointMotion)
from tracker_planner.strategies.geodesic import descent_heading, destination_fields

Command = tuple[float, float]

#: Candidate heading offsets tried by the look-ahead avoidance (rad).
_N_CANDIDATES = 24


class _Avoider:
    """Look-ahead obstacle avoidance shared by the random and evasive behaviours."""

    def __init__(self, scenario: Scenario, lookahead_m: float = 0.8,
                 margin_m: float = 0.08) -> None:
        obs = geometry.obstacles(scenario)
        self.edges_a, self.edges_b = obs.seg_a, obs.seg_b
        self.radius = scenario.target.radius
        self.lookahead = lookahead_m
        self.margin = margin_m
        self.offsets = np.linspace(-math.pi, math.pi, _N_CANDIDATES, endpoint=False)

    def free_distance(self, x: float, y: float, headings: np.ndarray) -> np.ndarray:
        """Free travel (m) along each heading for the robot's whole width (3 rays)."""
        dirs = np.stack([np.cos(headings), np.sin(headings)], axis=1)
        normal = np.stack([-dirs[:, 1], dirs[:, 0]], axis=1)
        w = self.radius + self.margin
        origin = np.array([x, y])
        # Centre ray plus two flank rays just inside the robot's (grown) width.
        starts = np.concatenate([origin + k * 0.9 * w * normal for k in (-1.0, 0.0, 1.0)])
        t, _ = geometry.cast(starts, np.tile(dirs, (3, 1)), math.inf, self.edges_a,
                             self.edges_b)
        return t.reshape(3, -1).min(axis=0) - w

    def choose(self, x: float, y: float, desired: float) -> tuple[float, float]:
        """
        Return (heading, free distance): the free heading closest to ``desired``.

        A heading is free when the robot can travel ``lookahead_m`` along it; if
        none is, the one with the most room is returned.
        """
        first = self.free_distance(x, y, np.array([desired]))[0]
        if first >= self.lookahead:
            return desired, float(first)
        headings = np.concatenate([[desired], desired + self.offsets[1:]])
        free = self.free_distance(x, y, headings)
        ok = free >= self.lookahead
        if ok.any():
            dev = np.abs((headings - desired + np.pi) % (2 * np.pi) - np.pi)
            dev[~ok] = np.inf
            i = int(np.argmin(dev))
        else:
            i = int(np.argmax(free))
        return float(headings[i]), float(free[i])


def _steer_toward(heading_rad: float, desired_rad: float, max_turn_rate: float,
                  gain: float = 4.0) -> tuple[float, float]:
    """Return (steer rate, heading error) steering proportionally toward desired."""
    err = wrap_angle(desired_rad - heading_rad)
    rate = max(-max_turn_rate, min(max_turn_rate, gain * err))
    return rate, err


def _turn_limit(scenario: Scenario) -> float:
    rate = scenario.target.max_turn_rate
    return rate if math.isfinite(rate) else 2.0


class WaypointBehaviour:
    """
    Follow ``WaypointMotion.position_at_time(t)`` (the offline planner's schedule).

    Command: desired velocity = the mean reference velocity over the next
    ``preview_s`` (so turns start just before a corner, halving the corner error
    a turn-rate limit causes) + ``gain_per_s`` times the position error; speed =
    its norm (capped at max_speed and reduced by the heading error's cosine),
    steering toward its direction with gain 8/s up to the turn-rate limit.
    Default room, 90 deg corners, 1.6 rad/s limit: mean error 3 mm at 0.3 m/s
    (max 6 cm at the corners), 1 cm at 0.4 m/s = max_speed (max 13 cm).
    """

    def __init__(self, scenario: Scenario, motion: WaypointMotion,
                 gain_per_s: float = 2.0, preview_s: float = 0.6) -> None:
        self.motion = motion
        self.preview_s = preview_s
        self.max_speed = scenario.target.max_speed
        self.max_turn_rate = _turn_limit(scenario)
        self.gain = gain_per_s

    def reference(self, time_s: float) -> tuple[float, float]:
        """Return the scheduled target position at time_s."""
        return self.motion.position_at_time(time_s)

    def command(self, time_s: float, target_state, observer_state=None) -> Command:
        """Return (speed_mps, steer_rate_radps) tracking the scheduled position."""
        ref = np.array(self.motion.position_at_time(time_s))
        ahead = np.array(self.motion.position_at_time(time_s + self.preview_s))
        v_ff = (ahead - ref) / self.preview_s  # the mean reference velocity ahead
        pos = np.array([target_state.x_m, target_state.y_m])
        v = v_ff + self.gain * (ref - pos)
        speed = float(np.hypot(v[0], v[1]))
        if speed < 1e-6:
            return 0.0, 0.0
        desired = math.atan2(v[1], v[0])
        rate, err = _steer_toward(target_state.steer_rad, desired, self.max_turn_rate, 8.0)
        speed = min(speed, self.max_speed) * max(0.0, math.cos(err))
        return speed, rate


class RandomBehaviour:
    """Bounded speed with seeded random heading changes every turn_period s."""

    def __init__(self, scenario: Scenario, motion: RandomMotion, seed: int = 0) -> None:
        self.speed = min(motion.speed if motion.speed is not None else scenario.target.max_speed,
                         scenario.target.max_speed)
        self.period = motion.turn_period
        self.max_turn = motion.max_turn
        self.rng = np.random.default_rng([int(motion.seed), int(seed)])
        self.max_turn_rate = _turn_limit(scenario)
        self.avoid = _Avoider(scenario)
        self.desired: Optional[float] = None
        self.next_turn_s = 0.0

    def command(self, time_s: float, target_state, observer_state=None) -> Command:
        """Return (speed_mps, steer_rate_radps); deterministic for the seed and inputs."""
        if self.desired is None:
            self.desired = target_state.steer_rad
            self.next_turn_s = time_s + self.period
        while time_s >= self.next_turn_s:
            self.desired = wrap_angle(self.desired
                                      + self.rng.uniform(-self.max_turn, self.max_turn))
            self.next_turn_s += self.period
        heading, free = self.avoid.choose(target_state.x_m, target_state.y_m, self.desired)
        if heading != self.desired:
            self.desired = heading  # adopt the free direction so it does not flip back
        rate, err = _steer_toward(target_state.steer_rad, heading, self.max_turn_rate)
        room = max(0.0, min(1.0, free / self.avoid.lookahead))
        speed = self.speed * max(0.0, math.cos(err)) * max(room, 0.2 if free > 0 else 0.0)
        return speed, rate


class EvasiveBehaviour:
    """
    Slip behind the nearest occluding obstacle as seen from the observer's true pose.

    Hiding spots: each obstacle vertex pushed outward by ``radius + clearance``
    along its bisector, plus ``shadow_m`` further away from the observer.
    A spot counts when the observer-spot segment crosses an obstacle edge (or
    the spot lies beyond the sensor's max range) and it is free with clearance.
    The spots are recomputed when the observer moved more than ``recompute_m``.
    """

    def __init__(self, scenario: Scenario, motion: EvasiveMotion,
                 clearance_m: float = 0.15, shadow_m: float = 0.6,
                 recompute_m: float = 0.1) -> None:
        self.scenario = scenario
        self.speed = min(motion.speed if motion.speed is not None else scenario.target.max_speed,
                         scenario.target.max_speed)
        self.max_turn_rate = _turn_limit(scenario)
        self.avoid = _Avoider(scenario)
        self.max_range = scenario.sensor.max_range
        r = scenario.target.radius + clearance_m
        self.clear = r
        self.shadow = shadow_m
        base, normals = [], []
        for poly in scenario.obstacles:
            pts = np.asarray(poly, dtype=float)
            centre = pts.mean(axis=0)
            for p in pts:
                out = p - centre
                out /= max(np.hypot(*out), 1e-9)
                base.append(p + r * out)
                normals.append(out)
        self.corners = np.array(base).reshape(-1, 2)
        self.goal: Optional[np.ndarray] = None
        self.recompute_m = recompute_m
        self._spots_for: Optional[np.ndarray] = None
        self._spots = np.zeros((0, 2))

    def visible(self, observer_xy: np.ndarray, points: np.ndarray) -> np.ndarray:
        """Return bool (N,): points the observer sees (``geometry.visible_mask``, in range)."""
        return geometry.visible_mask(self.scenario, observer_xy, points,
                                     max_range=self.max_range)

    def hiding_spots(self, observer_xy: np.ndarray) -> np.ndarray:
        """Return (M, 2) candidate spots hidden from the observer and free with clearance."""
        if self.corners.shape[0] == 0:
            return np.zeros((0, 2))
        away = self.corners - observer_xy
        away /= np.maximum(np.hypot(*away.T), 1e-9)[:, None]
        cand = np.concatenate([self.corners + self.shadow * away,
                               self.corners + 2.0 * self.shadow * away])
        ws = self.scenario.workspace
        r = self.clear
        inside = ((cand[:, 0] > r) & (cand[:, 0] < ws.width - r)
                  & (cand[:, 1] > r) & (cand[:, 1] < ws.height - r))
        cand = cand[inside]
        if cand.shape[0] == 0:
            return cand
        cand = cand[geometry.points_free(self.scenario, r, cand)]
        return cand[~self.visible(observer_xy, cand)]

    def command(self, time_s: float, target_state, observer_state) -> Command:
        """Return (speed_mps, steer_rate_radps): run for cover when seen, else stay."""
        me = np.array([target_state.x_m, target_state.y_m])
        obs = np.array([observer_state.x_m, observer_state.y_m])
        if not self.visible(obs, me[None])[0]:
            self.goal = None
            return 0.0, 0.0
        if self._spots_for is None or np.hypot(*(obs - self._spots_for)) > self.recompute_m:
            self._spots = self.hiding_spots(obs)
            self._spots_for = obs
        spots = self._spots
        if spots.shape[0] == 0:
            away = me - obs
            desired = math.atan2(away[1], away[0])
        else:
            d = np.hypot(*(spots - me).T)
            self.goal = spots[int(np.argmin(d))]
            desired = math.atan2(self.goal[1] - me[1], self.goal[0] - me[0])
        heading, free = self.avoid.choose(me[0], me[1], desired)
        rate, err = _steer_toward(target_state.steer_rad, heading, self.max_turn_rate)
        room = max(0.2, min(1.0, free / self.avoid.lookahead)) if free > 0 else 0.0
        return self.speed * max(0.0, math.cos(err)) * room, rate


class GoalsBehaviour:
    """Shortest free paths between destinations, with noise, pauses and changes of mind."""

    def __init__(self, scenario: Scenario, motion: GoalsMotion, seed: int = 0,
                 arrive_m: float = 0.3, noise_tau_s: float = 1.0) -> None:
        self.speed = min(motion.speed if motion.speed is not None else scenario.target.max_speed,
                         scenario.target.max_speed)
        self.motion = motion
        self.dest_xy = np.asarray(motion.destinations, dtype=float)
        self.rng = np.random.default_rng([int(motion.seed), int(seed), 17])
        self.max_turn_rate = _turn_limit(scenario)
        self.avoid = _Avoider(scenario)
        self.gg, self.fields = destination_fields(scenario, motion.destinations)
        self.arrive_m = arrive_m
        self.tau = noise_tau_s
        self.dest: Optional[int] = None
        self.pause_until_s = -math.inf
        self.noise_rad = 0.0
        self.last_t: Optional[float] = None
        #: (time_s, destination index) each time a destination was drawn.
        self.history: list[tuple[float, int]] = []

    def _draw(self, time_s: float, exclude: Optional[int]) -> None:
        n = len(self.dest_xy)
        choices = [i for i in range(n) if i != exclude]
        self.dest = int(self.rng.choice(choices))
        self.history.append((time_s, self.dest))

    def command(self, time_s: float, target_state, observer_state=None) -> Command:
        """Return (speed_mps, steer_rate_radps); deterministic for the seed and inputs."""
        x, y = target_state.x_m, target_state.y_m
        dt = 0.0 if self.last_t is None else max(0.0, time_s - self.last_t)
        self.last_t = time_s
        if self.dest is None:
            here = np.hypot(*(self.dest_xy - (x, y)).T)
            self._draw(time_s, int(np.argmin(here)) if here.min() < self.arrive_m else None)
        if time_s < self.pause_until_s:
            return 0.0, 0.0
        if dt > 0 and self.rng.random() < 1.0 - (1.0 - self.motion.change_of_mind_p) ** dt:
            self._draw(time_s, self.dest)  # a change of mind
        if math.hypot(*(self.dest_xy[self.dest] - (x, y))) < self.arrive_m:
            self.pause_until_s = time_s + self.motion.pause_s
            self._draw(time_s, self.dest)
            return 0.0, 0.0
        sigma = self.motion.heading_noise
        if dt > 0 and sigma > 0:  # Ornstein-Uhlenbeck: stationary std sigma, time constant tau
            a = math.exp(-dt / self.tau)
            self.noise_rad = a * self.noise_rad + sigma * math.sqrt(1 - a * a) \
                * float(self.rng.standard_normal())
        desired = descent_heading(self.gg, self.fields[self.dest], x, y)
        if desired is None:
            gx, gy = self.dest_xy[self.dest]
            desired = math.atan2(gy - y, gx - x)
        heading, free = self.avoid.choose(x, y, wrap_angle(desired + self.noise_rad))
        rate, err = _steer_toward(target_state.steer_rad, heading, self.max_turn_rate)
        room = max(0.2, min(1.0, free / self.avoid.lookahead)) if free > 0 else 0.0
        return self.speed * max(0.0, math.cos(err)) * room, rate


def make_behaviour(scenario: Scenario, motion: Optional[Motion] = None, seed: int = 0):
    """
    Build the target behaviour for ``motion`` (default: ``scenario.target.motion``).

    Raises ValueError for ``teleop`` (a person drives; nothing to compute).
    """
    motion = motion if motion is not None else scenario.target.motion
    if isinstance(motion, WaypointMotion):
        return WaypointBehaviour(scenario, motion)
    if isinstance(motion, RandomMotion):
        return RandomBehaviour(scenario, motion, seed)
    if isinstance(motion, EvasiveMotion):
        return EvasiveBehaviour(scenario, motion)
    if isinstance(motion, GoalsMotion):
        return GoalsBehaviour(scenario, motion, seed)
    if isinstance(motion, TeleopMotion):
        raise ValueError('teleop motion has no behaviour: a person drives the target')
    raise ValueError(f'unknown motion {motion!r}')
