"""
driver_node: the low-level drive driver of one robot (run it in /observer or /target).

It arbitrates velocity commands (geometry_msgs/Twist) from named sources in the style
of twist_mux (``sim_world.driver.CommandMux``): each source in ``sources`` has a
topic, a priority and a timeout (``source.<name>.topic``, ``.priority``,
``.timeout_s``), and the driver follows the highest-priority source whose latest
command is at most its timeout old. The shipped sources (config/driver_node.yaml;
relative topics, so the namespace picks the robot): ``teleop`` (``teleop/cmd_vel``,
a person) over ``calibration`` (``calibration/cmd_vel``, calibration_node's spin)
over ``controller`` (``cmd_vel``, controller_node or target_node). A bad command
(NaN, Inf, huge) is dropped with a throttled warning naming the topic and does not
make its source alive.

Locks (twist_mux's, ``sim_world.driver.CommandLock``; ``locks``, and per lock
``lock.<name>.topic``, ``.priority``, ``.timeout_s``): a std_msgs/Bool topic (latched
QoS) that, while True, blocks every source of lower priority; with nothing alive
above it the watchdog brake applies at once, and a lock's change is applied on
arrival, not at the next period. ``timeout_s`` > 0 is a heartbeat: a lock silent for
longer (or never heard) is engaged. The shipped lock ``controller_stop``
(``controller/stop``, priority 15: over the controller, under calibration and
teleop; no heartbeat) is controller_node's: it engages it when its planner or its
localizer has died.

It publishes the limited ``drive/cmd_vel`` every ``control_period_s``: speed,
acceleration and steering-rate limits (``sim_world.driver.DriveLimiter``), and a
watchdog that brakes to a stop at ``watchdog_decel_mps2`` when every source is
silent. ``cmd_timeout_s`` is the timeout of a source with ``timeout_s`` <= 0 (the
controller's: 0.2 s = two periods of the 10 Hz controller, 4 m/s^2: a stop from
0.6 m/s about 0.35-0.42 s after the last command, within the 0.5 s requirement).
Timers and the watchdog use the node clock, so with ``use_sim_time`` it follows
/clock.

The active source goes out on ``/diagnostics`` (a status named
``<node>: command source``: the active source, every source's topic, priority,
timeout, age and liveness; when it changes and every ``diagnostics_period_s``) and
on the latched ``active_source`` (std_msgs/String, '' when none is alive).

It relays the turret command the same way: ``turret/cmd_vel`` (std_msgs/Float64,
rad/s relative to the steering; the controller sends it for cone sensors only)
to ``drive/turret/cmd_vel``, clipped to ``max_turret_rate_radps`` and 0 once no
turret command arrived within ``cmd_timeout_s``.  Nothing is published on it
before the first turret command (an omnidirectional robot never sees the topic).
"""

from __future__ import annotations

import math
import sys
from typing import Optional

from diagnostic_msgs.msg import DiagnosticArray as RosDiagnosticArray
from geometry_msgs.msg import Twist as RosTwist
from msg_adapters.sim import (active_source_to_ros, command_status_to_ros,
                              drive_command_from_ros, drive_command_to_ros,
                              turret_command_from_ros, turret_command_to_ros)
from rclpy.node import Node
from sim_world.driver import CommandLock, CommandSource, DriveLimits, Driver, TurretRelay
from std_msgs.msg import Bool as RosBool
from std_msgs.msg import Float64 as RosFloat64
from std_msgs.msg import String as RosString
from tracker_planner.cli import command
from tracker_planner.nodes.common import (COMMAND_QOS, declare, declare_config, declare_scenario,
                                          decode, LATCHED_QOS, now_s, spin_node, warn_throttled)

#: Declared defaults of the command sources (as config/driver_node.yaml): name ->
#: (topic, priority, timeout_s; <= 0 = cmd_timeout_s). A source not listed here
#: needs its topic and priority set.
SOURCE_DEFAULTS = {
    'teleop': ('teleop/cmd_vel', 30, 0.5),
    'calibration': ('calibration/cmd_vel', 20, 0.5),
    'controller': ('cmd_vel', 10, 0.0),
}
#: Declared defaults of the locks (as config/driver_node.yaml): name -> (topic,
#: priority, timeout_s; 0 = no heartbeat). A lock not listed here needs its topic and
#: priority set.
LOCK_DEFAULTS = {
    'controller_stop': ('controller/stop', 15, 0.0),
}


#: Parameters whose value in config/driver_node.yaml differs from the declared default, and why.
CONFIG_DIFFERENCES = {
    'use_sim_time': 'rclpy declares it false (wall time); the file runs the driver on the '
                    "simulator's /clock, as run_trial and the launch file do.",
}


class DriverNode(Node):
    """Arbitrate command sources, limit into drive/cmd_vel, brake when all are silent."""

    def __init__(self, **node_kwargs) -> None:
        super().__init__('driver_node', **node_kwargs)
        robot = declare(self, 'robot', '',
                        'Robot whose scenario limits apply (observer|target); '
                        'empty = the namespace.')
        robot = robot or self.get_namespace().strip('/').split('/')[-1] or 'observer'
        scen = declare_scenario(self, 'the default limits')
        # The limits default to 0, which takes the scenario robot's.
        from_scenario = {
            'max_speed_mps': 'Speed limit (m/s); <= 0 = the scenario robot max_speed.',
            'max_accel_mps2': 'Acceleration limit (m/s^2); <= 0 = scenario max_accel.',
            'max_steer_rate_radps': 'Steering-rate limit (rad/s); <= 0 = scenario max_turn_rate.'}
        limits = declare_config(self, DriveLimits, defaults=dict.fromkeys(from_scenario, 0.0),
                                descriptions=from_scenario)
        max_speed, max_accel, max_rate, decel = (
            float(limits[k]) for k in ('max_speed_mps', 'max_accel_mps2', 'max_steer_rate_radps',
                                       'watchdog_decel_mps2'))
        timeout = float(declare(self, 'cmd_timeout_s', 0.2,
                                'Watchdog timeout (s) of the turret command and of every '
                                'command source whose timeout_s is <= 0 (0.2 = two periods '
                                'of the 10 Hz controller).'))
        period = float(declare(self, 'control_period_s', 0.05,
                               'Period of drive/cmd_vel (s, node clock).'))
        max_turret_rate = float(declare(
            self, 'max_turret_rate_radps', 3.0, 'Turret rate limit of drive/turret/cmd_vel '
            '(rad/s).'))
        self.diag_period_s = float(declare(
            self, 'diagnostics_period_s', 1.0,
            'Period of the command-source status on /diagnostics (s, node clock); it also '
            'goes out at once when the active source changes.'))
        # A team member (observers: name) drives with its own limits.
        names = scen.team_names
        spec = scen.target if robot == 'target' else \
            scen.member(names.index(robot)).observer if robot in names else scen.observer
        max_speed = max_speed if max_speed > 0 else spec.max_speed
        max_accel = max_accel if max_accel > 0 else spec.max_accel
        max_rate = max_rate if max_rate > 0 else spec.max_turn_rate
        if not (math.isfinite(timeout) and timeout > 0 and decel > 0):
            self._refuse(f'driver_node: cmd_timeout_s ({timeout}) and watchdog_decel_mps2 '
                         f'({decel}) must be > 0')
        if not self.diag_period_s > 0:
            self._refuse(f'driver_node: diagnostics_period_s ({self.diag_period_s}) must be > 0')
        sources = self._declare_sources(timeout)
        locks = self._declare_locks()
        try:
            self.driver = Driver(DriveLimits(max_speed, max_accel, max_rate, decel), sources,
                                 locks)
        except ValueError as exc:
            self._refuse(f'driver_node: parameters sources, locks: {exc}')
        self.pub = self.create_publisher(RosTwist, 'drive/cmd_vel', COMMAND_QOS)
        self.pub_diag = self.create_publisher(RosDiagnosticArray, '/diagnostics', COMMAND_QOS)
        self.pub_active = self.create_publisher(RosString, 'active_source', LATCHED_QOS)
        for source in self.driver.mux.sources:
            self.create_subscription(RosTwist, source.topic,
                                     lambda m, s=source: self.on_cmd(s, m), COMMAND_QOS)
        for lock in self.driver.mux.locks:
            self.create_subscription(RosBool, lock.topic,
                                     lambda m, k=lock: self.on_lock(k, m), LATCHED_QOS)
        self.pub_turret = self.create_publisher(RosFloat64, 'drive/turret/cmd_vel', COMMAND_QOS)
        self.create_subscription(RosFloat64, 'turret/cmd_vel', self.on_turret, COMMAND_QOS)
        self.turret = TurretRelay(max_turret_rate, timeout)
        self.status_name = f'{self.get_fully_qualified_name()}: command source'
        self.active: Optional[str] = None
        self._braking = False
        self._diag_s: Optional[float] = None
        self.pub_active.publish(active_source_to_ros(None))
        self.timer = self.create_timer(period, self.on_timer)
        ranking = ' > '.join(f'{s.name} ({s.topic}, {s.timeout_s:g} s)'
                             for s in self.driver.mux.sources)
        ranking += ''.join(f'; lock {k.name} ({k.topic}, priority {k.priority})'
                           for k in self.driver.mux.locks)
        self.get_logger().info(
            f'driver_node for {robot}: max_speed {max_speed:g} m/s, max_accel {max_accel:g}, '
            f'max_steer_rate {max_rate:g} rad/s, watchdog_decel {decel:g} m/s^2; '
            f'sources {ranking}')

    def _refuse(self, message: str) -> None:
        self.get_logger().error(message)
        raise ValueError(message)

    def _declare_entries(self, kind: str, defaults: dict, list_help: str, topic_help: str,
                         priority_help: str, timeout_help: str,
                         allow_none: bool = False) -> list[tuple]:
        """
        Declare ``<kind>s`` and each entry's ``<kind>.<name>.topic/.priority/.timeout_s``.

        Returns (name, resolved topic, priority, timeout_s, parameter prefix) per entry.
        With ``allow_none`` an empty name is skipped ([''] stands for none: a ROS
        parameter list has a type).
        """
        out = []
        for name in declare(self, f'{kind}s', list(defaults), list_help):
            if allow_none and not name:
                continue
            topic, priority, timeout_s = defaults.get(name, ('', 0, 0.0))
            prefix = f'{kind}.{name}'
            topic = declare(self, f'{prefix}.topic', topic, topic_help.format(name=name))
            priority = declare(self, f'{prefix}.priority', priority,
                               priority_help.format(name=name))
            timeout_s = float(declare(self, f'{prefix}.timeout_s', timeout_s,
                                      timeout_help.format(name=name)))
            if not topic:
                self._refuse(f'driver_node: parameter {prefix}.topic: must be set')
            out.append((name, self.resolve_topic_name(topic), int(priority), timeout_s, prefix))
        return out

    def _declare_sources(self, default_timeout_s: float) -> list[CommandSource]:
        """Declare ``sources`` and every source's parameters; return the sources."""
        sources = []
        for name, topic, priority, timeout_s, prefix in self._declare_entries(
                'source', SOURCE_DEFAULTS,
                'Names of the velocity-command sources; each has source.<name>.topic, '
                '.priority and .timeout_s. The alive source of highest priority is followed.',
                'Twist topic of command source {name} (relative: in the namespace).',
                'Priority of command source {name} (higher wins; unique).',
                'Command source {name} is alive while its latest command is at most this '
                'old (s, node clock); <= 0 = cmd_timeout_s.'):
            if not (timeout_s > 0 or math.isnan(timeout_s)):
                timeout_s = default_timeout_s
            try:
                sources.append(CommandSource(name, topic, priority, timeout_s))
            except ValueError as exc:
                self._refuse(f'driver_node: parameter {prefix}: {exc}')
        return sources

    def _declare_locks(self) -> list[CommandLock]:
        """Declare ``locks`` and every lock's parameters; return the locks."""
        locks = []
        for name, topic, priority, timeout_s, prefix in self._declare_entries(
                'lock', LOCK_DEFAULTS,
                'Names of the command locks; each has lock.<name>.topic (std_msgs/Bool), '
                '.priority and .timeout_s. An engaged lock blocks every source of '
                'lower priority.',
                'Bool topic of command lock {name}, True = engaged (relative: in the '
                'namespace; latched QoS).',
                'Priority of command lock {name}: while engaged, every source of lower '
                'priority is blocked (unique among sources and locks).',
                'Heartbeat of command lock {name} (s, node clock): silent for longer, or '
                'never heard, it is engaged; 0 = no heartbeat (the latest state holds).',
                allow_none=True):
            try:
                locks.append(CommandLock(name, topic, priority, timeout_s))
            except ValueError as exc:
                self._refuse(f'driver_node: parameter {prefix}: {exc}')
        return locks

    def on_cmd(self, source: CommandSource, msg: RosTwist) -> None:
        """Offer a validated command of ``source`` to the arbitration."""
        command = decode(self, source.topic, msg, drive_command_from_ros)
        if command is not None:
            self.driver.offer(source.name, now_s(self), *command)

    def on_lock(self, lock: CommandLock, msg: RosBool) -> None:
        """Store a lock's state and apply it at once (a lock brakes without a period)."""
        engaged = bool(msg.data)
        was = self.driver.mux.engaged(lock.name, now_s(self))
        self.driver.set_lock(lock.name, now_s(self), engaged)
        if engaged != was:
            self.get_logger().info(f'lock {lock.name} ({lock.topic}): '
                                   f'{"engaged" if engaged else "released"}')
            self.on_timer()

    def on_turret(self, msg: RosFloat64) -> None:
        """Store a validated turret rate request."""
        rate = decode(self, self.resolve_topic_name('turret/cmd_vel'), msg,
                      turret_command_from_ros)
        if rate is not None:
            self.turret.request(now_s(self), rate)

    def on_timer(self) -> None:
        """Publish the limited command of the active source, and its status."""
        now = now_s(self)
        was_moving = self.driver.limiter.speed_mps != 0.0
        speed, rate, active = self.driver.update(now)
        braking = active is None and (was_moving or speed != 0.0)
        if braking and not self._braking:
            lock = self.driver.mux.engaged_lock(now)
            if lock is not None:
                warn_throttled(self, f'lock {lock.name} engaged ({lock.topic}): watchdog stop')
            else:
                topics = ', '.join(s.topic for s in self.driver.mux.sources)
                warn_throttled(self, f'no command on {topics} within their timeouts: '
                               'watchdog stop')
        if math.isfinite(speed) and math.isfinite(rate):
            self.pub.publish(drive_command_to_ros(speed, rate))
        changed = active != self.active or braking != self._braking
        if active != self.active:
            self.get_logger().info(f'command source: {self.active or "none"} -> '
                                   f'{active or "none"}')
            self.pub_active.publish(active_source_to_ros(active))
        self.active, self._braking = active, braking
        if changed or self._diag_s is None or not 0.0 <= now - self._diag_s < \
                self.diag_period_s:
            self._diag_s = now
            self.pub_diag.publish(command_status_to_ros(
                now, self.status_name, active, self.driver.mux.status(now), braking,
                self.driver.mux.lock_status(now)))
        turret = self.turret.rate(now)
        if turret is not None:
            self.pub_turret.publish(turret_command_to_ros(turret))


@command
def main(args=None) -> int:
    """Run driver_node."""
    return spin_node(DriverNode, args)


if __name__ == '__main__':
    # Through the module's own name (python -m): errors then say ``driver_node: error``.
    from tracker_planner.nodes.driver_node import main as _main
    sys.exit(_main())
