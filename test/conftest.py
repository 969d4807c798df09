"""Test isolation: a random ROS_DOMAIN_ID per test process, discovery on localhost only."""

import os
import random

import pytest
from tracker_planner.trial.wiring import dds_env

# Set before anything creates an rclpy context, so every test process of this run
# talks only to itself (and to the child processes it starts, which inherit it).
if 'TRACKER_PLANNER_TEST_DOMAIN' not in os.environ:
    os.environ['TRACKER_PLANNER_TEST_DOMAIN'] = str(random.SystemRandom().randint(1, 101))
os.environ['ROS_DOMAIN_ID'] = os.environ['TRACKER_PLANNER_TEST_DOMAIN']
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('MPLBACKEND', 'Agg')
# The trials' Fast DDS profile (config/fastdds.xml) in the test processes too (Fast DDS reads
# it once, at a process's first participant): a test watching a trial then discovers a
# restarted node as soon as the trial's own nodes do, and misses none of its first messages.
os.environ.update(dds_env(os.environ))

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


@pytest.fixture
def ros_context():
    """A private, initialised rclpy context, shut down after the test."""
    import rclpy
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        yield ctx
    finally:
        rclpy.try_shutdown(context=ctx)


@pytest.fixture
def repo_root():
    """Absolute path of the source tree."""
    return REPO
