"""
Every subscribing node survives >= 10,000 bad messages (bad input is dropped).

For each node: NaN/Inf/huge values, wrong frame ids,
stale/future/out-of-order stamps, wrong image encodings and sizes on every
topic it subscribes to. The node must not raise, must drop bad input through
``warn_throttled`` (and the warnings actually logged must be throttled), and
must still accept a good message on every topic afterwards.
"""

import math

from conftest import spin_until
from fuzz_harness import bad_variants, fuzz_node, good_message
from nav_msgs.msg import Odometry
import pytest
from rclpy.node import Node
from sensor_msgs.msg import Image
from tracker_planner.nodes.common import WARN_THROTTLE_S, warn_throttled

TOTAL = 10_000
#: node module -> (parameters, namespace)
NODES = {
    'sim_node': ({}, None),
    'driver_node': ({}, '/observer'),
    'target_node': ({}, None),
    'tracker_node': ({}, None),
    'localizer_node': ({}, None),
    'calibration_node': ({'output_path': '', 'target_nodes': ['']}, None),
    'planner_node': ({}, None),
    'controller_node': ({}, None),
    'gui_node': ({}, None),
}
#: Findings reported to their owners: node -> ((symptoms...), explanation). The test
#: xfails only when every problem it finds is one of those symptoms. Empty now: the
#: future-stamp finding (localizer_node, calibration_node) was fixed in 2f20328.
KNOWN: dict = {}
#: Topics where a node may legitimately accept everything (no field can be bad).
NOTHING_TO_CHECK = {'std_msgs/Bool'}


@pytest.mark.timeout(120)
@pytest.mark.parametrize('name', sorted(NODES))
def test_node_survives_bad_messages(name, ros_context):
    params, namespace = NODES[name]
    report = fuzz_node(name, ros_context, total=TOTAL, parameters=params, namespace=namespace)
    assert report.topics, f'{name} subscribes to nothing'
    assert report.total_sent >= TOTAL
    problems = []
    for topic, rep in report.topics.items():
        if rep.type_name not in NOTHING_TO_CHECK and rep.variants and not rep.drop_calls:
            problems.append(f'{name} {topic}: no bad message was dropped')
        if not rep.good_accepted:
            problems.append(f'{name} {topic}: a good message after the fuzz was dropped: '
                            f'{rep.good_drop_message}')
    if problems and name in KNOWN and all(any(k in p for k in KNOWN[name][0])
                                          for p in problems):
        pytest.xfail(KNOWN[name][1])
    assert not problems, '; '.join(problems)
    # Warnings are throttled: far fewer logged than dropped.
    sites = 4 * len(report.topics)
    limit = sites * (report.elapsed_s / WARN_THROTTLE_S + 1)
    assert report.warnings_emitted <= limit, (report.warnings_emitted, limit)
    assert report.warnings_emitted < report.drop_calls / 10


# -------------------------------------------------------- the harness itself can fail

class _FragileNode(Node):
    """A node that trusts its input: NaN poisons it, a bad image crashes it."""

    def __init__(self, **kwargs):
        super().__init__('fragile_node', **kwargs)
        self.x = 0.0
        self.create_subscription(Odometry, '/observer/odom', self.on_odom, 10)
        self.create_subscription(Image, '/observer/camera/image_raw', self.on_image, 10)

    def on_odom(self, msg):
        if msg.header.frame_id != 'observer/odom':
            warn_throttled(self, 'wrong frame')
            return
        self.x = msg.pose.pose.position.x

    def on_image(self, msg):
        assert len(msg.data) == msg.height * msg.step


def test_harness_reports_a_fragile_node(ros_context, monkeypatch):
    import sys
    import types
    module = types.ModuleType('tracker_planner.nodes.fragile_node')
    module.warn_throttled = warn_throttled
    module.spin_node = lambda factory, args=None: 0
    module.main = lambda args=None: module.spin_node(_FragileNode, args)
    monkeypatch.setitem(sys.modules, 'tracker_planner.nodes.fragile_node', module)
    with pytest.raises(AssertionError):
        fuzz_node('fragile_node', ros_context, total=200, dds_copies=False)


def test_variants_cover_the_issue_list():
    variants = bad_variants('/observer/camera/image_raw', Image, 100.0)
    labels = ' '.join(v.label for v in variants)
    for needle in ('frame_id', 'stamp-3600', 'stamp+3600', 'encoding=', 'size='):
        assert needle in labels, needle
    odo = ' '.join(v.label for v in bad_variants('/observer/odom', Odometry, 100.0))
    for needle in ('=nan', '=inf', '=-inf', '=1e+300', 'covariance', 'stamp=0'):
        assert needle in odo, needle
    assert 'pose.pose.position.x=nan' in odo and 'twist.twist.linear.x=1e+300' in odo
    good = good_message('/observer/odom', Odometry, 100.0)
    assert good.header.frame_id == 'observer/odom' and math.isfinite(good.pose.pose.position.x)


def test_throttle_is_per_call_site(ros_context):
    node = Node('throttle_probe', context=ros_context)
    try:
        first = [warn_throttled(node, f'a {i}') for i in range(5)]
        second = [warn_throttled(node, f'b {i}') for i in range(5)]
    finally:
        node.destroy_node()
    assert first == [True, False, False, False, False]
    assert second[0], 'a second call site was silenced by the first one'


def test_shared_validator_throttles_per_topic_and_problem(ros_context, monkeypatch):
    from tracker_planner.nodes import common
    node = Node('camera_input_probe', context=ros_context)
    emitted = []
    real_warn = common.warn_throttled
    monkeypatch.setattr(common, 'warn_throttled',
                        lambda n, m, key=None: emitted.append(real_warn(n, m, key=key)))
    camera = common.CameraInput(node, common.CameraSettings())
    try:
        future_s = common.now_s(node) + 100.0
        for _ in range(3):
            assert camera.in_future(future_s, '/observer/odom')
        for _ in range(3):
            assert camera.in_future(future_s, '/observer/camera/scan')
        for _ in range(3):
            assert not common.frame_ok(node, '/observer/odom', 'odom', 'observer/odom')
    finally:
        node.destroy_node()
    # One call site inside CameraInput (and one in frame_ok), yet each topic and each
    # problem gets its own throttle.
    assert emitted == [True, False, False, True, False, False, True, False, False]


def test_spin_until_times_out(ros_context):
    from rclpy.executors import SingleThreadedExecutor
    ex = SingleThreadedExecutor(context=ros_context)
    try:
        assert not spin_until(ex, lambda: False, 0.1)
    finally:
        ex.shutdown()
