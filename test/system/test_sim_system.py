"""sim_node + two driver_nodes + target_node as separate processes: the robots move."""

import math
import os
import signal
import subprocess
import sys
import time

from conftest import REPO
from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry
import numpy as np
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from sensor_msgs.msg import Image
from tracker_planner.nodes.common import COMMAND_QOS, SENSOR_QOS

TIMEOUT_S = 30.0


def _start(module, *ros_args):
    cmd = [sys.executable, '-m', f'tracker_planner.nodes.{module}', '--ros-args', *ros_args]
    return subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)


def test_sim_driver_target_processes_move_the_robots(ros_context):
    cfg = os.path.join(REPO, 'config')
    procs = [
        _start('sim_node', '--params-file', f'{cfg}/sim_node.yaml',
               '-p', 'real_time_factor:=2.0'),
        _start('driver_node', '-r', '__ns:=/observer', '--params-file',
               f'{cfg}/driver_node.yaml'),
        _start('driver_node', '-r', '__ns:=/target', '--params-file',
               f'{cfg}/driver_node.yaml'),
        _start('target_node', '--params-file', f'{cfg}/target_node.yaml'),
    ]
    node = Node('system_probe', context=ros_context)
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(node)
    first, last, images = {}, {}, []

    def on_truth(robot, msg):
        p = msg.pose.pose.position
        first.setdefault(robot, (p.x, p.y))
        last[robot] = (p.x, p.y)
    for robot in ('observer', 'target'):
        node.create_subscription(Odometry, f'/{robot}/ground_truth',
                                 lambda m, r=robot: on_truth(r, m), SENSOR_QOS)
    node.create_subscription(Image, '/observer/camera/image_raw', images.append, SENSOR_QOS)
    pub = node.create_publisher(Twist, '/observer/cmd_vel', COMMAND_QOS)
    cmd = Twist()
    cmd.linear.x, cmd.angular.z = 0.4, 0.2

    def moved(robot):
        return robot in last and math.dist(first[robot], last[robot]) > 0.3
    try:
        deadline = time.monotonic() + TIMEOUT_S
        while time.monotonic() < deadline and not (moved('observer') and moved('target')
                                                   and len(images) >= 3):
            pub.publish(cmd)
            ex.spin_once(timeout_sec=0.05)
            assert all(p.poll() is None for p in procs), 'a node died'
        assert moved('observer') and moved('target')
        assert len(images) >= 3
        # the picture changes as the robots move (row means cancel the pixel noise)
        profiles = [np.frombuffer(bytes(m.data), np.uint8).reshape(32, 720, 3).mean(axis=0)
                    for m in (images[0], images[-1])]
        assert np.abs(profiles[1] - profiles[0]).max() > 20
    finally:
        for p in procs:
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGINT)
        for p in procs:
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait()
        ex.shutdown()
        node.destroy_node()
