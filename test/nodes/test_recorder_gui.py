"""recorder_node and gui_node in a private context."""

import time

import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import Image
from std_msgs.msg import Bool
from tracker_planner.nodes.common import COMMAND_QOS, LATCHED_QOS, SENSOR_QOS
from tracker_planner.trial.bag import read_messages


def _spin_until(executor, condition, timeout_s=10.0):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if condition():
            return True
        executor.spin_once(timeout_sec=0.05)
    return condition()


def test_recorder_records_topics_with_matched_qos(ros_context, tmp_path):
    bag = tmp_path / 'bag'
    pub_node = Node('pub', context=ros_context)
    p_bool = pub_node.create_publisher(Bool, '/test/flag', COMMAND_QOS)
    p_img = pub_node.create_publisher(Image, '/test/image', SENSOR_QOS)
    p_latched = pub_node.create_publisher(Bool, '/test/latched', LATCHED_QOS)
    p_latched.publish(Bool(data=True))  # before the recorder exists: transient local
    rec = _make_recorder(ros_context, bag)
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(pub_node)
    ex.add_node(rec)
    try:
        assert _spin_until(ex, lambda: {'/test/flag', '/test/image', '/test/latched'}
                           <= set(rec.subs))
        assert _spin_until(ex, lambda: p_bool.get_subscription_count() > 0
                           and p_img.get_subscription_count() > 0)
        for i in range(20):
            p_bool.publish(Bool(data=bool(i % 2)))
            img = Image(height=2, width=3, encoding='rgb8', step=9, data=bytes(range(18)))
            p_img.publish(img)
            ex.spin_once(timeout_sec=0.01)
        assert _spin_until(ex, lambda: rec.writer.counts().get('/test/flag', 0) == 20
                           and rec.writer.counts().get('/test/latched', 0) == 1)
        _spin_until(ex, lambda: rec.writer.counts().get('/test/image', 0) >= 15, 3.0)
    finally:
        ex.remove_node(rec)
        rec.destroy_node()
        pub_node.destroy_node()
        ex.shutdown()
    msgs = list(read_messages(bag))
    flags = [m.data for t, _, m in msgs if t == '/test/flag']
    assert flags == [bool(i % 2) for i in range(20)]
    images = [m for t, _, m in msgs if t == '/test/image']
    assert images and bytes(images[0].data) == bytes(range(18))
    assert [m.data for t, _, m in msgs if t == '/test/latched'] == [True]
    assert '/rosout' not in {t for t, _, _ in msgs}


def _make_recorder(ctx, bag, **params):
    from tracker_planner.nodes.recorder_node import RecorderNode

    overrides = [Parameter('bag_path', value=str(bag)), Parameter('split_period_s', value=0.3)]
    overrides += [Parameter(k, value=v) for k, v in params.items()]
    return RecorderNode(context=ctx, parameter_overrides=overrides)


def test_recorder_refuses_existing_bag(ros_context, tmp_path):
    (tmp_path / 'bag').mkdir()
    with pytest.raises(SystemExit):
        _make_recorder(ros_context, tmp_path / 'bag')
