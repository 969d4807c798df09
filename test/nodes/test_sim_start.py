"""sim_node's paused start (run_trial's gate against a recorder that matches late)."""

from conftest import spin_until
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Image
from tracker_planner.nodes.common import SENSOR_QOS
from tracker_planner.nodes.sim_node import SimNode

TIMEOUT_S = 10.0
#: Deep like a recorder's queue, so no /clock message is replaced before it is read.
DEEP_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)


def test_paused_sim_publishes_nothing_until_unpaused_then_starts_at_zero(ros_context):
    executor = SingleThreadedExecutor(context=ros_context)
    sim = SimNode(context=ros_context, parameter_overrides=[
        Parameter('start_paused', Parameter.Type.BOOL, True),
        Parameter('real_time_factor', Parameter.Type.DOUBLE, 4.0)])
    probe = Node('probe', context=ros_context)
    clocks, images = [], []
    probe.create_subscription(Clock, '/clock', clocks.append, DEEP_QOS)
    probe.create_subscription(Image, '/observer/camera/image_raw', images.append, SENSOR_QOS)
    try:
        executor.add_node(sim)
        executor.add_node(probe)
        # The probe's subscriptions are matched, yet nothing comes while paused.
        assert spin_until(executor, lambda: not sim.unmatched_topics()
                          and sim.count_subscribers('/clock') >= 1, timeout_s=TIMEOUT_S)
        assert not spin_until(executor, lambda: clocks or images, timeout_s=0.5)
        assert not sim.started and sim.world.time_s == 0.0

        result = sim.set_parameters([Parameter('start_paused', Parameter.Type.BOOL, False)])
        assert result[0].successful
        assert spin_until(executor, lambda: len(clocks) >= 3 and images, timeout_s=TIMEOUT_S)
        assert sim.started
        first = clocks[0].clock
        assert (first.sec, first.nanosec) == (0, 0)  # the trial's first instant is recorded
        stamps = [c.clock.sec + c.clock.nanosec * 1e-9 for c in clocks]
        assert all(b > a for a, b in zip(stamps, stamps[1:]))

        # Pausing again once running is refused (the trial's clock cannot stop).
        again = sim.set_parameters([Parameter('start_paused', Parameter.Type.BOOL, True)])
        assert not again[0].successful and 'runs already' in again[0].reason
    finally:
        for node in (sim, probe):
            executor.remove_node(node)
            node.destroy_node()
        executor.shutdown()


def test_unpaused_sim_starts_after_the_match_timeout_when_a_reader_never_matches(ros_context):
    executor = SingleThreadedExecutor(context=ros_context)
    sim = SimNode(context=ros_context, parameter_overrides=[
        Parameter('start_paused', Parameter.Type.BOOL, True),
        Parameter('start_match_timeout_s', Parameter.Type.DOUBLE, 0.3)])
    try:
        executor.add_node(sim)
        sim.unmatched_topics = lambda: ['/clock']  # a subscription DDS never matches
        sim.set_parameters([Parameter('start_paused', Parameter.Type.BOOL, False)])
        assert not sim.started
        assert spin_until(executor, lambda: sim.started, timeout_s=TIMEOUT_S)
        assert sim.world.time_s >= 0.0
    finally:
        executor.remove_node(sim)
        sim.destroy_node()
        executor.shutdown()
