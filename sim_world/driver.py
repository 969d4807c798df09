"""
The core of ``driver_node`` (the paper's control driver): command arbitration and limits.

``CommandMux`` arbitrates named velocity-command sources in the style of twist_mux:
each source has a priority and a timeout, and the driver follows the
highest-priority source whose latest command is younger than its timeout (for
example teleop > calibration > controller). A ``CommandLock`` (twist_mux's locks)
has a priority too: while engaged it blocks every source of lower priority.
``DriveLimiter`` turns the chosen (speed, steer rate) into a limited one: speed
within +-max_speed, changing by at most max_accel per second, steer rate within
+-max_steer_rate. ``Driver`` joins the two, with the watchdog: when no source is
alive and unblocked the target is a stop,
braked at ``watchdog_decel_mps2`` (an emergency stop, allowed to exceed the normal
ramp limit; the World brakes at up to ``WorldConfig.default_max_decel_mps2``).

Commanded slow-downs keep the normal ``max_accel`` ramp on purpose: the
controller (``tracker_planner.control``) plans its stops with max_accel, and a
live controller that wants to stop sooner can say so; only a silent one needs the
emergency brake. A hand-over between sources ramps the same way. A controller
that lost one of its inputs (its planner or its localizer died) cannot be trusted
to plan that stop: it engages its lock instead, and with nothing above the lock
alive the watchdog brake applies at once (4 m/s^2: 0.15 s from 0.6 m/s, where
the 0.8 m/s^2 ramp takes 0.75 s). The defaults
(controller timeout 0.2 s, 4 m/s^2) stop a robot from the 0.6 m/s top speed
0.2 + 0.6 / 4 = 0.35 s after its last command, plus up to one driver period
(0.05 s) until the timeout is noticed and a few ms of transport: inside the 0.5 s
stop requirement. (With 3 m/s^2 the worst case, 0.45 s + transport, measured
0.46 s through sim_node, left no margin.)
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import NamedTuple, Optional, Sequence

from tracker_planner.settings import setting


@dataclass(frozen=True)
class DriveLimits:
    """
    Limits of one robot's drive (+inf means unlimited).

    ``watchdog_decel_mps2`` is the braking deceleration once every command source
    is silent; the effective value is never below ``max_accel_mps2``.
    """

    max_speed_mps: float
    max_accel_mps2: float = setting(math.inf, 'Acceleration limit (m/s^2).')
    max_steer_rate_radps: float = setting(math.inf, 'Steering-rate limit (rad/s).')
    watchdog_decel_mps2: float = setting(
        4.0, 'Braking deceleration (m/s^2) once every command source is silent; may exceed '
        'the normal ramp limit, never below max_accel_mps2.')


@dataclass(frozen=True)
class CommandSource:
    """
    One named velocity-command source of the driver.

    ``topic`` is where its commands come from (relative names resolve in the
    driver's namespace); a higher ``priority`` wins; the source is alive while its
    latest command is at most ``timeout_s`` old.
    """

    name: str
    topic: str
    priority: int
    timeout_s: float = 0.2

    def __post_init__(self) -> None:
        """Refuse an empty name or topic and a timeout that is not finite and > 0."""
        if not self.name or not self.topic:
            raise ValueError(f'command source {self.name!r}: name and topic must be set')
        if not (math.isfinite(self.timeout_s) and self.timeout_s > 0):
            raise ValueError(f'command source {self.name!r}: timeout_s ({self.timeout_s}) '
                             'must be finite and > 0')


@dataclass(frozen=True)
class CommandLock:
    """
    One named lock of the driver (twist_mux style): engaged, it blocks lower priorities.

    ``topic`` carries its state (std_msgs/Bool, True = engaged). While engaged, every
    command source whose priority is below ``priority`` is ignored. ``timeout_s`` is
    an optional heartbeat: 0 means none (the latest state holds until the next one);
    with ``timeout_s`` > 0 the lock is also engaged while its latest state is older
    than that, or from the future, or none came yet (a silent lock fails safe).
    """

    name: str
    topic: str
    priority: int
    timeout_s: float = 0.0

    def __post_init__(self) -> None:
        """Refuse an empty name or topic and a heartbeat that is not finite and >= 0."""
        if not self.name or not self.topic:
            raise ValueError(f'command lock {self.name!r}: name and topic must be set')
        if not (math.isfinite(self.timeout_s) and self.timeout_s >= 0):
            raise ValueError(f'command lock {self.name!r}: timeout_s ({self.timeout_s}) '
                             'must be finite and >= 0 (0: no heartbeat)')


class LockStatus(NamedTuple):
    """One lock's state at a time: the age of its latest state (inf: none yet)."""

    lock: CommandLock
    age_s: float
    engaged: bool


class Selection(NamedTuple):
    """The command a CommandMux chose: its source and the (speed, steer rate) asked."""

    source: CommandSource
    speed_mps: float
    steer_rate_radps: float


class SourceStatus(NamedTuple):
    """One source's state at a time: the age of its latest command (inf: none yet)."""

    source: CommandSource
    age_s: float
    alive: bool


class CommandMux:
    """
    Highest-priority-alive arbitration of named command sources (twist_mux style).

    Guarantees: ``select(t)`` returns the latest command of the alive source with
    the highest priority that no engaged lock blocks (a lock blocks every source of
    lower priority than its own), or None when there is none. A source is alive at t when
    it offered a command at t0 with 0 <= t - t0 <= its timeout_s: a command from
    the future (the clock jumped back, e.g. a restarted simulation) is stale, so a
    reset clock brakes instead of following an old command for a long time.
    Only finite commands are taken (``offer`` raises ValueError otherwise), so a bad
    message never makes a source alive.
    """

    def __init__(self, sources: Sequence[CommandSource],
                 locks: Sequence[CommandLock] = ()) -> None:
        sources, locks = tuple(sources), tuple(locks)
        if not sources:
            raise ValueError('command sources: at least one is needed')
        for field in ('name', 'topic', 'priority'):
            values = [getattr(s, field) for s in sources]
            dup = sorted({str(v) for v in values if values.count(v) > 1})
            if dup:
                raise ValueError(f'command sources: {field} {", ".join(dup)} given twice')
        # Names and topics are one namespace (status keys, subscriptions); a lock at a
        # source's priority would leave open whether it blocks that source.
        for field in ('name', 'topic', 'priority'):
            values = [getattr(s, field) for s in sources + locks]
            dup = sorted({str(getattr(k, field)) for k in locks
                          if values.count(getattr(k, field)) > 1})
            if dup:
                raise ValueError(f'command locks: {field} {", ".join(dup)} given twice '
                                 '(locks and sources share names, topics and priorities)')
        #: Highest priority first.
        self.sources = tuple(sorted(sources, key=lambda s: -s.priority))
        #: Highest priority first.
        self.locks = tuple(sorted(locks, key=lambda k: -k.priority))
        self._by_name = {s.name: s for s in sources}
        self._locks = {k.name: k for k in locks}
        self._latest: dict[str, tuple[float, float, float]] = {}
        self._lock_state: dict[str, tuple[float, bool]] = {}

    def source(self, name: str) -> CommandSource:
        """Return the source called ``name`` (KeyError naming it otherwise)."""
        try:
            return self._by_name[name]
        except KeyError:
            raise KeyError(f'no command source {name!r}') from None

    def offer(self, name: str, t_s: float, speed_mps: float, steer_rate_radps: float) -> None:
        """Store source ``name``'s command received at t_s (ValueError if not finite)."""
        self.source(name)
        values = (float(t_s), float(speed_mps), float(steer_rate_radps))
        if not all(math.isfinite(v) for v in values):
            raise ValueError(f'command source {name!r}: non-finite command {values}')
        self._latest[name] = values

    def age_s(self, name: str, t_s: float) -> float:
        """Return the age of source ``name``'s latest command at t_s (inf: none yet)."""
        latest = self._latest.get(self.source(name).name)
        return math.inf if latest is None else t_s - latest[0]

    def alive(self, name: str, t_s: float) -> bool:
        """Return True when source ``name``'s latest command is fresh at t_s."""
        age = self.age_s(name, t_s)
        return 0.0 <= age <= self.source(name).timeout_s

    def lock(self, name: str) -> CommandLock:
        """Return the lock called ``name`` (KeyError naming it otherwise)."""
        try:
            return self._locks[name]
        except KeyError:
            raise KeyError(f'no command lock {name!r}') from None

    def set_lock(self, name: str, t_s: float, engaged: bool) -> None:
        """Store lock ``name``'s state received at t_s (ValueError if t_s is not finite)."""
        self.lock(name)
        if not math.isfinite(t_s):
            raise ValueError(f'command lock {name!r}: non-finite time {t_s}')
        self._lock_state[name] = (float(t_s), bool(engaged))

    def lock_age_s(self, name: str, t_s: float) -> float:
        """Return the age of lock ``name``'s latest state at t_s (inf: none yet)."""
        latest = self._lock_state.get(self.lock(name).name)
        return math.inf if latest is None else t_s - latest[0]

    def engaged(self, name: str, t_s: float) -> bool:
        """Return True when lock ``name`` is engaged at t_s (see CommandLock)."""
        lock = self.lock(name)
        state = self._lock_state.get(name)
        if lock.timeout_s > 0 and not 0.0 <= self.lock_age_s(name, t_s) <= lock.timeout_s:
            return True
        return state is not None and state[1]

    def engaged_lock(self, t_s: float) -> Optional[CommandLock]:
        """Return the engaged lock of highest priority at t_s, or None."""
        return next((k for k in self.locks if self.engaged(k.name, t_s)), None)

    def select(self, t_s: float) -> Optional[Selection]:
        """Return the highest-priority alive unblocked source's command, or None."""
        lock = self.engaged_lock(t_s)
        floor = -math.inf if lock is None else lock.priority
        for source in self.sources:
            if source.priority < floor:
                break
            if self.alive(source.name, t_s):
                _, speed, rate = self._latest[source.name]
                return Selection(source, speed, rate)
        return None

    def status(self, t_s: float) -> tuple[SourceStatus, ...]:
        """Return every source's status at t_s, highest priority first."""
        return tuple(SourceStatus(s, self.age_s(s.name, t_s), self.alive(s.name, t_s))
                     for s in self.sources)

    def lock_status(self, t_s: float) -> tuple[LockStatus, ...]:
        """Return every lock's status at t_s, highest priority first."""
        return tuple(LockStatus(k, self.lock_age_s(k.name, t_s), self.engaged(k.name, t_s))
                     for k in self.locks)


class DriveLimiter:
    """
    Rate and magnitude limiter with an emergency brake.

    ``update(t_s, command)`` is called periodically with the current time and
    the requested (speed, steer rate), or None for a stop by the watchdog.
    Guarantees: |speed| <= max_speed, |speed change| <= max_accel * (t - t_prev)
    while a command is followed, |steer rate| <= max_steer_rate, and for None a
    target of (0, 0) reached at max(watchdog_decel, max_accel) * (t - t_prev) per
    update, never past zero. A time that goes back counts as no time passed.
    """

    def __init__(self, limits: DriveLimits) -> None:
        self.limits = limits
        self.speed_mps = 0.0
        self.steer_rate_radps = 0.0
        self._t: Optional[float] = None

    def update(self, t_s: float,
               command: Optional[tuple[float, float]]) -> tuple[float, float]:
        """Advance to t_s toward ``command`` (None: brake) and return the limited one."""
        lim = self.limits
        dt = 0.0 if self._t is None else max(0.0, t_s - self._t)
        self._t = t_s
        if command is None:
            # Emergency stop: brake toward zero, possibly harder than the ramp limit.
            step = max(lim.watchdog_decel_mps2, lim.max_accel_mps2) * dt
            self.speed_mps -= min(max(self.speed_mps, -step), step)
            self.steer_rate_radps = 0.0
            return self.speed_mps, self.steer_rate_radps
        v_req, w_req = float(command[0]), float(command[1])
        v_req = min(max(v_req, -lim.max_speed_mps), lim.max_speed_mps)
        step = lim.max_accel_mps2 * dt
        self.speed_mps += min(max(v_req - self.speed_mps, -step), step)
        self.steer_rate_radps = min(max(w_req, -lim.max_steer_rate_radps),
                                    lim.max_steer_rate_radps)
        return self.speed_mps, self.steer_rate_radps


class DriveOutput(NamedTuple):
    """One driver update: the limited command and the source followed (None: watchdog)."""

    speed_mps: float
    steer_rate_radps: float
    active: Optional[str]


class Driver:
    """
    A robot's driver: a CommandMux feeding a DriveLimiter, braking when all are silent.

    ``offer`` stores a source's command and ``set_lock`` a lock's state;
    ``update(t)`` follows the highest-priority alive source that no lock blocks
    through the limits, or brakes at the watchdog deceleration when there is none
    (an engaged lock with nothing alive above it: the emergency brake at once).
    """

    def __init__(self, limits: DriveLimits, sources: Sequence[CommandSource],
                 locks: Sequence[CommandLock] = ()) -> None:
        self.mux = CommandMux(sources, locks)
        self.limiter = DriveLimiter(limits)

    def offer(self, name: str, t_s: float, speed_mps: float, steer_rate_radps: float) -> None:
        """Store source ``name``'s command received at t_s (ValueError if not finite)."""
        self.mux.offer(name, t_s, speed_mps, steer_rate_radps)

    def set_lock(self, name: str, t_s: float, engaged: bool) -> None:
        """Store lock ``name``'s state received at t_s."""
        self.mux.set_lock(name, t_s, engaged)

    def update(self, t_s: float) -> DriveOutput:
        """Advance to t_s and return the limited command and the source followed."""
        chosen = self.mux.select(t_s)
        if chosen is None:
            return DriveOutput(*self.limiter.update(t_s, None), None)
        command = (chosen.speed_mps, chosen.steer_rate_radps)
        return DriveOutput(*self.limiter.update(t_s, command), chosen.source.name)


class TurretRelay:
    """
    The turret command path of a driver: clipped to +-max_rate, 0 once stale.

    ``request(t, rate)`` stores a rate received at t; ``rate(t)`` returns the rate to
    forward (None before the first request: an omnidirectional robot never gets one),
    clipped to +-``max_rate_radps`` and 0 when the last request is older than
    ``timeout_s`` (a silent controller stops the turret too).
    """

    def __init__(self, max_rate_radps: float, timeout_s: float) -> None:
        self.max_rate_radps = float(max_rate_radps)
        self.timeout_s = float(timeout_s)
        self._request: Optional[tuple[float, float]] = None

    def request(self, t_s: float, rate_radps: float) -> None:
        """Store a turret rate (rad/s) received at t_s."""
        self._request = (float(rate_radps), float(t_s))

    def rate(self, t_s: float) -> Optional[float]:
        """Return the rate to forward at t_s, or None when none was ever requested."""
        if self._request is None:
            return None
        rate, at = self._request
        if t_s - at > self.timeout_s:
            return 0.0
        return min(max(rate, -self.max_rate_radps), self.max_rate_radps)
