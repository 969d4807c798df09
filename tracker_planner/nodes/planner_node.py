"""
planner_node: the on-line motion planner (paper Sec. 4) as a ROS node.

When the tracker has processed a new camera image (its /target/detected, sent
right after that image's /target/estimate) and at least ``planning_period_s``
passed since the last decision, it runs the strategy named by the ``strategy``
parameter (any name in
``tracker_planner.strategies``, e.g. ``reach_guard``, ``max_escape_time``,
``max_probability``, ``chase``) on the latest /observer/pose
and /target/estimate and publishes /planner/goal (PoseStamped, map),
/planner/plan (Path), /planner/score (Float64: the chosen action's score) and
/diagnostics (strategy, score name, score, decision time in ms).  An estimate
older than ``estimate_timeout_s`` (or /target/detected false) is planned from as
"lost" (the strategies' search mode), from the estimate of the last image that saw the
target. /target/estimate carries the tracker's liveliness (LIVELY_COMMAND_QOS, a 0.2 s
lease): when the tracker dies the target is lost at once and the planner decides (a
search) at once, without waiting for the estimate's timeout. /planner/goal is lively
too, so the controller notices this planner's death within the lease. The
/diagnostics decision says whether it planned from the target as seen
(``target_seen``). A team scenario (``observers:``) is planned for as one: every
member's /<name>/pose in, the team strategy's ``decide_team`` (``team_cover``, ...),
one goal per member out on /<name>/planner/goal (/planner/plan, /planner/score and
/diagnostics are the first member's).  A timer of ``fallback_period_s`` keeps deciding
(e.g. searching) when images stop arriving.  These rules are
``tracker_planner.loop.planning.PlanningStep``'s, which ``evaluate`` runs too; the
node converts messages, calls the step and publishes.

Strategy-specific parameters are ROS parameters named ``<strategy>.<key>``: for
the chosen strategy every key of its ``extra_params()`` is declared (typed by its
default, with a description) and read at start-up, e.g.
``optimal_worst_case.policy_file`` (from ``solve_optimal``),
``optimal_worst_case.execution``, ``offline.plan_file`` (``plan_offline --json``
output), ``chase.distance_m``.  Only the keys that are set are passed to the
strategy (the others keep the strategy's defaults).  A set key the strategy does
not have, or a value of the wrong type, stops the node with an error naming the
parameter; keys under other strategies' names are ignored.

``strategy`` may also name a plugin (docs/strategies.md, "Write your own strategy"):
an installed entry point of the group ``tracker_planner.strategies``, or
``module:attr``. A plugin's parameters are declared the same way; for
``module:attr`` under the name with ``:`` written ``.`` (ROS parameter names have no
``:``), e.g. ``example_strategy_plugin.StandoffStrategy.standoff_m``. A plugin that
cannot be used stops the node with one line naming it and the problem (exit code 2).

With ``map: scan`` the strategy gets no obstacles from the scenario: it plans on
the scan model (``tracker_planner.mapfree``) built from /observer/camera/scan and
the latest /observer/pose (unknown space is neither free for motion nor visible).
"""

from __future__ import annotations

import re
import sys
import threading
import time

from diagnostic_msgs.msg import DiagnosticArray as RosDiagnosticArray
from geometry_msgs.msg import PoseStamped as RosPoseStamped
from geometry_msgs.msg import PoseWithCovarianceStamped as RosPoseWithCovarianceStamped
from msg_adapters.planning import (belief_from_ros, diagnostics_to_ros, goal_to_ros,
                                   observer_from_ros, path_to_ros, score_to_ros,
                                   startup_status_to_ros)
from nav_msgs.msg import Odometry as RosOdometry
from nav_msgs.msg import Path as RosPath
from rcl_interfaces.msg import ParameterDescriptor
import rclpy.clock
from rclpy.exceptions import ParameterException
from rclpy.node import Node
from std_msgs.msg import Bool as RosBool
from std_msgs.msg import Float64 as RosFloat64
from tracker_planner.cli import command
from tracker_planner.errors import InputError
from tracker_planner.geometry import kernels
from tracker_planner.loop.planning import (PlanningConfig, PlanningStep, strategy_kwargs,
                                           warm_up)
from tracker_planner.mapfree.planning import make_planner_strategy, MapFree
from tracker_planner.nodes.common import (COMMAND_QOS, declare, declare_map_mode,
                                          declare_scenario, decode, liveliness_callbacks,
                                          LIVELY_COMMAND_QOS, now_s, spin_node,
                                          subscribe_scan, warn_throttled)
from tracker_planner.strategies.base import strategy_defaults, strategy_help

#: Descriptions of common strategy-specific keys (others get a generic one).
PARAM_HELP = {
    'policy_file': 'Policy table (.npz) written by solve_optimal; empty = solve at start-up.',
    'plan_file': 'plan_offline --json output (observer_path, lost_stages) to follow; '
                 'empty = plan at start-up.',
    'resolution_m': 'Grid resolution (m) of the strategy grid or solve (0 = automatic).',
    'execution': 'How the lookup policy is executed: snap | interpolate.',
    'discount': 'Discount factor of the solved game.',
    'motion_cost': 'Loss per moving stage in the solved game.',
    'metric': 'Target move metric of the solved game: chebyshev | euclidean.',
    'distance': 'Escape distance: euclidean | geodesic.',
    'distance_m': 'Preferred observer-target distance (m).',
    't_cap_s': 'Cap of the escape time score (s).',
    'seed': 'Seed of the strategy random generator.',
    'start_time_s': 'Time (s) of stage 1 of the plan.',
    'path_stages': 'Plan stages published in /planner/plan.',
}

#: Python default types -> ROS parameter type names (for error messages).
_ROS_TYPE = {bool: 'bool', int: 'integer', float: 'double', str: 'string'}


def parameter_namespace(strategy: str) -> str:
    """
    Return the ROS parameter namespace of a strategy's own parameters: its name, ROS-safe.

    ``module:attr`` plugins are written ``module.attr`` (and any other character a ROS
    parameter name cannot hold becomes ``_``).

    >>> parameter_namespace('example_strategy_plugin:StandoffStrategy')
    'example_strategy_plugin.StandoffStrategy'
    """
    return re.sub(r'[^A-Za-z0-9_.]', '_', strategy.replace(':', '.'))


def declare_strategy_params(node: Node, strategy: str) -> dict:
    """
    Declare ``<namespace>.<key>`` for every extra parameter of ``strategy``; return those set.

    The namespace is :func:`parameter_namespace` (the strategy name for the built-ins).
    Raises InputError naming the parameter for a set key the strategy does not have or
    a value of the wrong type (e.g. an integer for a double: write 1.0).
    """
    defaults = strategy_defaults(strategy)
    prefix = f'{parameter_namespace(strategy)}.'
    # rclpy keeps the --ros-args / params-file / constructor overrides here.
    overrides = dict(getattr(node, '_parameter_overrides', {}) or {})
    declarable = {k: v for k, v in defaults.items() if type(v) in _ROS_TYPE}
    unknown = sorted(n[len(prefix):] for n in overrides
                     if n.startswith(prefix) and n[len(prefix):] not in declarable)
    if unknown:
        known = ', '.join(prefix + k for k in sorted(declarable)) or 'none'
        raise InputError(f'parameter {prefix}{unknown[0]}: strategy {strategy} '
                         f'has no parameter {unknown[0]!r} (its parameters: {known})')
    chosen = {}
    own_help = strategy_help(strategy)
    for key, default in sorted(declarable.items()):
        name = prefix + key
        kind = _ROS_TYPE[type(default)]
        help_text = own_help.get(key) or PARAM_HELP.get(key, f'{strategy} strategy parameter')
        desc = ParameterDescriptor(description=f'{help_text} ({kind}, default {default!r})')
        try:
            node.declare_parameter(name, default, desc)
        except ParameterException as exc:
            got = overrides.get(name)
            shown = f'{got.type_.name.lower()} {got.value!r}' if got is not None else str(exc)
            hint = ' (write a decimal point, e.g. 1.0)' if kind == 'double' and \
                isinstance(getattr(got, 'value', None), int) else ''
            raise InputError(f'parameter {name}: expected a {kind}, '
                             f'got {shown}{hint}') from None
        if name in overrides:
            chosen[key] = node.get_parameter(name).value
    return chosen


class PlannerNode(Node):
    """Run a strategy each planning period and publish its decision."""

    def __init__(self, **node_kwargs) -> None:
        super().__init__('planner_node', **node_kwargs)
        self.strategy_name = str(declare(self, 'strategy', 'reach_guard',
                                         'Strategy name (tracker_planner.strategies registry).'))
        params = {
            'n_headings': declare(self, 'n_headings', 16, 'Candidate headings M.'),
            'n_speeds': declare(self, 'n_speeds', 4, 'Candidate speeds S (M*S moves + stay).'),
            'horizon_s': declare(self, 'horizon_s', 0.0,
                                 'Action duration (s); 0 = the scenario stage period.'),
            'target_speed_mps': declare(self, 'target_speed_mps', 0.0, 'Target speed bound '
                                        '||v_t|| (m/s); 0 = the scenario target max.'),
            'planning_period_s': declare(self, 'planning_period_s', 0.05,
                                         'Least time between decisions (s); each new camera '
                                         'image triggers one; 0 = the scenario stage period.'),
            'fallback_period_s': declare(self, 'fallback_period_s', 0.0,
                                         'Decide on this timer when no fresh estimate came '
                                         'for as long (s); 0 = the scenario stage period.'),
            'estimate_timeout_s': declare(self, 'estimate_timeout_s', 1.0, 'Estimate age (s) '
                                          'after which the target counts as lost.'),
            'pose_timeout_s': declare(self, 'pose_timeout_s', 2.0,
                                      'Do not plan from an observer pose older than this (s).'),
        }
        self.frame_id = str(declare(self, 'frame_id', 'map', 'Frame of inputs and outputs.'))
        self.preload = bool(declare(
            self, 'preload_kernels', True,
            'Load the numba kernels and scipy in the background at start-up, then report '
            'ready on /diagnostics (true); or only after the first goal (false: a restarted '
            'planner decides at once with numpy and a pure-Python Dijkstra).'))
        # Publishers and subscriptions first: DDS discovery (matching the tracker's,
        # localizer's and controller's endpoints) then overlaps the strategy's imports and
        # warm-up below, and the inputs that arrive meanwhile wait in the queues, so a
        # restarted planner decides on its first spin (it must resume within 2 s).
        self.pub_goal = self.create_publisher(RosPoseStamped, '/planner/goal',
                                              LIVELY_COMMAND_QOS)
        self.pub_plan = self.create_publisher(RosPath, '/planner/plan', COMMAND_QOS)
        self.pub_score = self.create_publisher(RosFloat64, '/planner/score', COMMAND_QOS)
        self.pub_diag = self.create_publisher(RosDiagnosticArray, '/diagnostics', COMMAND_QOS)
        self.create_subscription(RosOdometry, '/target/estimate', self.on_estimate,
                                 LIVELY_COMMAND_QOS,
                                 event_callbacks=liveliness_callbacks(self.on_tracker_alive))
        self.scenario = declare_scenario(self, 'the map and robots planned for')
        #: The observers planned for: every member of a team (``observers:``) has its
        #: /<name>/pose in and its /<name>/planner/goal out; one observer keeps
        #: /observer/pose and /planner/goal.
        self.members = self.scenario.team_names
        for i, name in enumerate(self.members):
            self.create_subscription(RosPoseWithCovarianceStamped, f'/{name}/pose',
                                     lambda m, i=i: self.on_pose(m, i), COMMAND_QOS)
        # After the poses: a pose and an image's /target/detected ready together are
        # taken pose first (the executor follows the creation order).
        self.create_subscription(RosBool, '/target/detected', self.on_detected, COMMAND_QOS)
        self.pub_goals = [self.pub_goal] if len(self.members) == 1 else [
            self.create_publisher(RosPoseStamped, f'/{name}/planner/goal', LIVELY_COMMAND_QOS)
            for name in self.members]
        self.map_mode = declare_map_mode(self)
        kwargs = strategy_kwargs(params)
        # Decide with the numpy geometry and the pure-Python Dijkstra until numba's kernels
        # and scipy are loaded in the background (~1.6 s CPU a restarted planner must not
        # wait for): see _load_kernels.
        kernels.defer()
        self._first_goal = threading.Event()
        # A bad strategy, parameter or plugin raises InputError: main() reports it in one
        # line and exits with code 2.
        extra = declare_strategy_params(self, self.strategy_name)
        if extra:
            self.get_logger().info(f'planner_node: {self.strategy_name} parameters {extra}')
        kwargs.update(extra)
        self.strategy = make_planner_strategy(self.strategy_name, self.scenario,
                                              self.map_mode, **kwargs)
        # Compile kernels and build grids now, not in the first decision.
        warm_up(self.strategy, self.strategy.scenario)
        if isinstance(self.strategy, MapFree):
            subscribe_scan(self, self.on_scan, self.strategy.model.geometry.n_beams)
        self.step = PlanningStep(self.strategy, PlanningConfig.from_params(self.scenario, params),
                                 self.strategy_name, time.perf_counter,
                                 team_size=len(self.members))
        self.timer = self.create_timer(self.step.config.fallback_period_s, self.on_timer)
        self.get_logger().info(f'planner_node: strategy {self.strategy_name} on '
                               f'{self.scenario.name}, map {self.map_mode}')
        # Until its first decision the planner says on /diagnostics (wall-clock timer: the
        # sim clock may be paused) whether it is still loading: run_trial starts the clock
        # only once it is ready, so no decision of a fresh trial waits for the loading.
        self._ready = False
        self._status_timer = self.create_timer(
            self.STATUS_PERIOD_S, self._publish_startup,
            clock=rclpy.clock.Clock(clock_type=rclpy.clock.ClockType.STEADY_TIME))
        threading.Thread(target=self._load_kernels, name='kernel-loader', daemon=True).start()

    #: Wall seconds between start-up statuses.
    STATUS_PERIOD_S = 0.25

    def _publish_startup(self) -> None:
        loaded = ('numba' if kernels.loaded('geometry') else 'numpy') + ' + ' + \
            ('scipy' if kernels.loaded('csgraph') else 'python dijkstra')
        self.pub_diag.publish(startup_status_to_ros(now_s(self), self._ready, loaded))

    def _load_kernels(self) -> None:
        # Their import holds the GIL for ~1 s, so a decision meanwhile waits: at start-up
        # (preload_kernels; run_trial starts the clock once this planner says 'ready'), or
        # after the first goal (a restarted planner, whose inputs are flowing).
        when = 'at start-up'
        if not self.preload:
            self._first_goal.wait()
            when = 'after the first goal'
        t0 = time.monotonic()
        kernels.load(('geometry', 'csgraph'))
        self._ready = True
        self.get_logger().info(f'planner_node: kernels loaded ({when}) in '
                               f'{time.monotonic() - t0:.2f} s')

    @property
    def last_decision(self):
        """Return the step's last decision (None before the first)."""
        return self.step.last_decision

    def on_estimate(self, msg: RosOdometry) -> None:
        """Keep the latest valid target estimate."""
        belief = decode(self, '/target/estimate', msg, belief_from_ros, self.frame_id)
        if belief is not None:
            self.step.on_estimate(belief)

    def on_pose(self, msg: RosPoseWithCovarianceStamped, member: int = 0) -> None:
        """Keep the latest valid observer pose (of team member ``member``)."""
        observer = decode(self, f'/{self.members[member]}/pose', msg, observer_from_ros,
                          self.frame_id)
        if observer is not None:
            self.step.on_pose(observer, member)

    def on_scan(self, t_s: float, ranges) -> None:
        """Queue a scan for the map-free strategy, taken at the latest pose."""
        obs, belief = self.step.observer, self.step.belief
        if obs is None:
            return
        target = belief.position if belief is not None and self.step.detected else None
        self.strategy.on_scan(obs.xy, obs.yaw_rad, ranges, target)

    def on_detected(self, msg: RosBool) -> None:
        """Note a processed image (its estimate came first) and decide if a decision is due."""
        self.publish(self.step.on_detected(bool(msg.data), now_s(self)))

    def on_tracker_alive(self, alive: bool) -> None:
        """Take the tracker's liveliness: lost, the target is lost and searched at once."""
        if alive and not self.step.tracker_alive:
            self.get_logger().info('tracker alive again')
        elif not alive and self.step.tracker_alive:
            self.get_logger().warning('tracker lost (liveliness): the target counts as lost; '
                                      'searching')
        self.publish(self.step.on_tracker_alive(alive, now_s(self)))

    def on_timer(self) -> None:
        """Decide when no fresh estimate triggered a decision for a fallback period."""
        self.publish(self.step.on_timer(now_s(self)))

    def publish(self, outcome) -> None:
        """Publish a decision (goal, plan, score, diagnostics) or warn about a refusal."""
        if outcome is None:
            return
        if outcome.decision is None:
            warn_throttled(self, outcome.problem, key=outcome.problem.split(':')[0])
            return
        decision, now, dt = outcome.decision, outcome.t_s, outcome.elapsed_s
        for pub, member in zip(self.pub_goals, outcome.decisions or (decision,)):
            pub.publish(goal_to_ros(member, now, self.frame_id))
        self.pub_plan.publish(path_to_ros(decision.path, now, self.frame_id))
        self.pub_score.publish(score_to_ros(decision.score))
        self.pub_diag.publish(diagnostics_to_ros(now, self.strategy_name, decision.score_name,
                                                 decision.score, dt, decision.n_candidates,
                                                 target_seen=outcome.target_seen))
        if not self._first_goal.is_set():
            self._first_goal.set()
            self._status_timer.cancel()
            self.get_logger().info(f'planner_node: first goal ({dt * 1e3:.0f} ms decision, '
                                   f'{time.thread_time():.2f} s CPU since start)')


@command
def main(args=None) -> int:
    """Run planner_node; bad input (strategy, parameters, plugin) is one line, exit code 2."""
    return spin_node(PlannerNode, args)


if __name__ == '__main__':
    # Through the module's own name (python -m): errors then say ``planner_node: error``.
    from tracker_planner.nodes.planner_node import main as _main
    sys.exit(_main())
