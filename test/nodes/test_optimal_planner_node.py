"""planner_node runs the optimal strategies from the registry."""

import time

import pytest

SCENARIO = """
name: small_room
workspace: [4.0, 3.0]
obstacles:
  - [[1.5, 1.0], [2.5, 1.0], [2.5, 2.0], [1.5, 2.0]]
observer: {start: [0.5, 0.5], radius: 0.0, max_speed: 0.5}
target: {start: [3.5, 2.5], radius: 0.0, max_speed: 0.5, motion: {type: evasive}}
stage_period: 0.5
"""


@pytest.mark.parametrize('strategy', ['optimal_worst_case', 'optimal_expected'])
def test_planner_node_publishes_the_optimal_goal(ros_context, tmp_path, monkeypatch, strategy):
    from geometry_msgs.msg import PoseStamped as RosPoseStamped
    from geometry_msgs.msg import PoseWithCovarianceStamped as RosPoseCov
    from msg_adapters.planning import belief_to_ros, goal_from_ros, observer_to_ros
    from nav_msgs.msg import Odometry as RosOdometry
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from tracker_planner.nodes.common import COMMAND_QOS, LIVELY_COMMAND_QOS, now_s
    from tracker_planner.nodes.planner_node import PlannerNode
    from tracker_planner.strategies import ObserverState, TargetBelief

    from tracker_planner.optimal import strategies as optimal_strategies
    monkeypatch.setattr(optimal_strategies, 'AUTO_NODES', 48)  # a 8 x 6 grid: fast to solve
    path = tmp_path / 'small_room.yaml'
    path.write_text(SCENARIO)
    node = PlannerNode(context=ros_context, parameter_overrides=[
        Parameter('scenario', value=str(path)), Parameter('strategy', value=strategy),
        Parameter('planning_period_s', value=0.1)])
    peer = Node('optimal_peer', context=ros_context)
    goals = []
    peer.create_subscription(RosPoseStamped, '/planner/goal', goals.append, COMMAND_QOS)
    pub_pose = peer.create_publisher(RosPoseCov, '/observer/pose', LIVELY_COMMAND_QOS)
    pub_est = peer.create_publisher(RosOdometry, '/target/estimate', LIVELY_COMMAND_QOS)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)
    executor.add_node(peer)
    try:
        deadline = time.monotonic() + 10.0
        while not goals and time.monotonic() < deadline:
            now = now_s(node)
            pub_pose.publish(observer_to_ros(ObserverState((0.5, 0.5), 0.0, 0.0, now)))
            pub_est.publish(belief_to_ros(TargetBelief((3.5, 0.5), stamp_s=now)))
            executor.spin_once(timeout_sec=0.05)
        assert goals, 'no /planner/goal within 10 s'
        assert node.last_decision.strategy == strategy
        _, goal, _ = goal_from_ros(goals[-1])
        assert goal == pytest.approx(node.last_decision.goal)
        # One game stage at most: the goal is within max_speed * stage of the observer.
        table = node.strategy.table
        reach = 0.5 * table.stage_period_s + 1e-6
        assert abs(goal[0] - 0.5) <= reach and abs(goal[1] - 0.5) <= reach
    finally:
        executor.shutdown()
        node.destroy_node()
        peer.destroy_node()
