"""The nodes of a team (observers:): each member's own chain, one planner for the team."""

from conftest import spin_until
from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped
from msg_adapters.planning import belief_to_ros, observer_to_ros
from nav_msgs.msg import Odometry
import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from tracker_planner.errors import InputError
from tracker_planner.nodes.common import COMMAND_QOS, LIVELY_COMMAND_QOS
from tracker_planner.nodes.controller_node import ControllerNode
from tracker_planner.nodes.localizer_node import LocalizerNode
from tracker_planner.nodes.planner_node import PlannerNode
from tracker_planner.strategies import ObserverState, TargetBelief

TIMEOUT_S = 30.0
TEAM = """
name: pair
workspace: [10.0, 8.0]
obstacles:
  - [[4.5, 3.0], [5.5, 3.0], [5.5, 5.0], [4.5, 5.0]]
landmarks:
  - {id: 1, position: [0.3, 0.3]}
  - {id: 2, position: [9.7, 0.3]}
  - {id: 3, position: [9.7, 7.7]}
  - {id: 4, position: [0.3, 7.7]}
observers:
  - {name: scout, start: [1.5, 1.5], radius: 0.2, max_speed: 0.6}
  - {name: guard, start: [8.5, 6.5], radius: 0.2, max_speed: 0.4}
target:
  start: [5.0, 1.5]
  radius: 0.2
  max_speed: 0.5
  motion: {type: random}
sensor: {min_range: 0.3, max_range: 6.0}
stage_period: 0.5
stages: 40
"""


@pytest.fixture
def team_file(tmp_path):
    path = tmp_path / 'pair.yaml'
    path.write_text(TEAM)
    return str(path)


@pytest.fixture
def harness(ros_context):
    nodes = []
    ex = SingleThreadedExecutor(context=ros_context)

    def add(node):
        nodes.append(node)
        ex.add_node(node)
        return node
    yield ros_context, ex, add
    ex.shutdown()
    for n in nodes:
        n.destroy_node()


def test_a_members_localizer_and_controller_take_its_own_start_and_limits(harness, team_file):
    ctx, _, add = harness
    params = [Parameter('scenario', value=team_file), Parameter('member', value='guard')]
    localizer = add(LocalizerNode(context=ctx, namespace='/guard', parameter_overrides=params))
    assert localizer.member == 'guard'
    assert tuple(localizer.localizer.belief.mean[:2]) == pytest.approx((8.5, 6.5))
    controller = add(ControllerNode(context=ctx, namespace='/guard', parameter_overrides=params))
    assert controller.scenario.observer.max_speed == pytest.approx(0.4)
    assert controller.step.config.control.max_speed_mps == pytest.approx(0.4)


def test_an_unknown_member_is_refused_naming_the_parameter(ros_context, team_file):
    with pytest.raises(InputError, match=r"parameter member: no observer 'nobody'.*scout, guard"):
        LocalizerNode(context=ros_context, parameter_overrides=[
            Parameter('scenario', value=team_file), Parameter('member', value='nobody')])


def test_the_planner_decides_for_the_team_one_goal_per_member(harness, team_file):
    ctx, ex, add = harness
    add(PlannerNode(context=ctx, parameter_overrides=[
        Parameter('scenario', value=team_file), Parameter('strategy', value='team_chase'),
        Parameter('planning_period_s', value=0.1)]))
    probe = add(Node('probe', context=ctx))
    goals = {}
    for topic in ('/scout/planner/goal', '/guard/planner/goal', '/planner/goal'):
        probe.create_subscription(PoseStamped, topic,
                                  lambda m, t=topic: goals.__setitem__(t, m), COMMAND_QOS)
    pub_t = probe.create_publisher(Odometry, '/target/estimate', LIVELY_COMMAND_QOS)
    pubs = {name: probe.create_publisher(PoseWithCovarianceStamped, f'/{name}/pose',
                                         COMMAND_QOS) for name in ('scout', 'guard')}
    starts = {'scout': (1.5, 1.5), 'guard': (8.5, 6.5)}

    def feed():
        t = probe.get_clock().now().nanoseconds * 1e-9
        pub_t.publish(belief_to_ros(TargetBelief((5.0, 1.5), stamp_s=t)))
        for name, pub in pubs.items():
            pub.publish(observer_to_ros(ObserverState(starts[name], 0.0, 0.0, t)))

    probe.create_timer(0.05, feed)
    assert spin_until(ex, lambda: len(goals) >= 2, timeout_s=TIMEOUT_S)
    assert '/planner/goal' not in goals  # a team's goals are the members'
    scout, guard = (goals[f'/{n}/planner/goal'].pose.position for n in ('scout', 'guard'))
    # Each member chases from its own pose: its goal is near itself, not the other's.
    assert abs(scout.x - 1.5) + abs(scout.y - 1.5) < abs(scout.x - 8.5) + abs(scout.y - 6.5)
    assert abs(guard.x - 8.5) + abs(guard.y - 6.5) < abs(guard.x - 1.5) + abs(guard.y - 1.5)


def test_the_tracker_fuses_the_frames_of_one_stamp_once_every_camera_came(harness, team_file):
    from sim_world.world import World, WorldConfig
    from tracker_planner.nodes.tracker_node import TrackerNode
    from tracker_planner.perception.localizer import PoseBelief
    ctx, _, add = harness
    tracker = add(TrackerNode(context=ctx, parameter_overrides=[
        Parameter('scenario', value=team_file)]))
    assert tracker.members == ('scout', 'guard')
    assert [c.image_topic for c in tracker.cameras] == ['/scout/camera/image_raw',
                                                        '/guard/camera/image_raw']
    published = []
    tracker._publish = lambda out, problem: published.append((out, problem))
    world = World(tracker.scenario, WorldConfig(), seed=1)
    frames = {}
    for i, name in enumerate(tracker.members):
        frame = world.render_camera(name)
        frames[i] = (frame.image, frame.scan_ranges())
        s = world.state(name)
        cov = ((1e-4, 0.0, 0.0), (0.0, 1e-4, 0.0), (0.0, 0.0, 1e-4))
        for t in (0.0, 0.1, 0.2):
            tracker.step.on_pose(PoseBelief(t, (s.x_m, s.y_m, s.yaw_rad), cov), i)
    tracker._process_view(0, 0.0, *frames[0])
    assert published == []  # waits for the other camera of the stamp
    tracker._process_view(1, 0.0, *frames[1])
    assert len(published) == 1
    out, problem = published[0]
    assert problem == '' and out.detected  # the target in the open, seen by the team
    # A camera's frame that never comes (dropped) does not hold the next stamp back.
    tracker._process_view(0, 0.1, *frames[0])
    tracker._process_view(0, 0.2, *frames[0])
    assert len(published) == 2
    tracker._process_view(1, 0.2, *frames[1])
    assert len(published) == 3


def test_the_gui_draws_every_member_and_who_sees_the_target(harness, team_file):
    from tracker_planner.nodes.gui_node import GuiNode
    ctx, _, add = harness
    gui = add(GuiNode(context=ctx, parameter_overrides=[Parameter('scenario', value=team_file)]))
    now = gui.get_clock().now().nanoseconds * 1e-9
    for i, xy in enumerate(((1.5, 1.5), (8.5, 6.5))):
        gui.on_pose(observer_to_ros(ObserverState(xy, 0.0, 0.0, now)), i)
    gui.on_estimate(belief_to_ros(TargetBelief((3.0, 1.5), stamp_s=now)))
    drawn = {(m.ns, m.id): m for m in gui.markers() if m.action == 0}
    for i in (0, 1):
        assert {('observer', i), ('visibility', i), ('line_of_sight', i)} <= set(drawn)
    # scout sees the target in the open; guard's view is blocked by the post.
    scout, guard = (drawn[('line_of_sight', i)].colors[0] for i in (0, 1))
    assert scout.g > scout.r and guard.r > guard.g
