"""
sim_node's publishing path in CPU time: current code against a baseline.

Run: ``.venv/bin/python -m bench.sim_publish [--baseline-node FILE] [--repeat N]``.

A ``SimNode`` is built in this process (no timer) and stepped as its timer would
at real_time_factor 10 (10 steps of 0.01 s per tick, /clock once per tick), with
every topic at its default period, while a child process subscribes to every
topic over DDS. The figure is simulated seconds per CPU second of this process
(all its threads, DDS included), so it does not depend on how the loaded machine
schedules wall time. ``--baseline-node`` loads ``SimNode`` from another sim_node
file (e.g. ``git show <commit>:tracker_planner/nodes/sim_node.py > /tmp/old.py``);
the two are measured alternately, ``--repeat`` times each.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import subprocess
import sys
import time

SUBSCRIBER = """
import sys, time
import rclpy
from nav_msgs.msg import Odometry
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Image, LaserScan
from tracker_planner.nodes.common import CLOCK_QOS, SENSOR_QOS
rclpy.init()
node = rclpy.create_node('bench_sim_publish_sub')
for topic, kind, qos in (('/clock', Clock, CLOCK_QOS), ('/observer/odom', Odometry, SENSOR_QOS),
                         ('/target/odom', Odometry, SENSOR_QOS),
                         ('/observer/ground_truth', Odometry, SENSOR_QOS),
                         ('/target/ground_truth', Odometry, SENSOR_QOS),
                         ('/observer/camera/image_raw', Image, SENSOR_QOS),
                         ('/observer/camera/scan', LaserScan, SENSOR_QOS)):
    node.create_subscription(kind, topic, lambda m: None, qos)
end = time.monotonic() + float(sys.argv[1])
while time.monotonic() < end:
    rclpy.spin_once(node, timeout_sec=0.1)
"""


def _sim_node_class(path: str | None):
    if path is None:
        from tracker_planner.nodes.sim_node import SimNode
        return SimNode
    spec = importlib.util.spec_from_file_location(f'baseline_sim_node_{abs(hash(path))}', path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.SimNode


def measure(node_class, ctx, sim_s: float) -> float:
    """Return sim seconds per CPU second of stepping and publishing sim_s sim seconds."""
    node = node_class(context=ctx)
    try:
        node.destroy_timer(node.timer)
        pubs = [node.pub_clock, node.pub_image, node.pub_scan, *node.pub_odom.values(),
                *node.pub_truth.values()]
        deadline = time.monotonic() + 30.0
        while (not all(p.get_subscription_count() for p in pubs)
               and time.monotonic() < deadline):
            time.sleep(0.05)
        steps_per_tick = 10
        ticks = int(round(sim_s / (steps_per_tick * node.step_s)))
        c0 = time.process_time()
        for _ in range(ticks):
            # The body of SimNode.on_tick with a fixed budget of 10 steps.
            node.budget_s = steps_per_tick * node.step_s + 1e-9
            node._last_tick = time.monotonic()
            rtf, node.rtf = node.rtf, 0.0
            node.on_tick()
            node.rtf = rtf
        return ticks * steps_per_tick * node.step_s / (time.process_time() - c0)
    finally:
        node.destroy_node()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--baseline-node', metavar='FILE', help='sim_node file to compare')
    parser.add_argument('--repeat', type=int, default=3, help='runs of each')
    parser.add_argument('--sim-s', type=float, default=30.0, help='sim seconds per run')
    parser.add_argument('--quick', action='store_true', help='one 5 s run of each')
    args = parser.parse_args()
    if args.quick:
        args.repeat, args.sim_s = 1, 5.0
    os.environ.setdefault('ROS_DOMAIN_ID', str(100 + os.getpid() % 100))
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    import rclpy
    runs = [('sim_node', _sim_node_class(None))]
    if args.baseline_node:
        runs.append(('baseline', _sim_node_class(args.baseline_node)))
    sub = subprocess.Popen([sys.executable, '-c', SUBSCRIBER, '36000'],
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    results = {label: [] for label, _ in runs}
    try:
        for _ in range(args.repeat):
            for label, cls in runs:
                results[label].append(measure(cls, ctx, args.sim_s))
                print(f'{label}: {results[label][-1]:.1f} sim s per CPU s '
                      f'(load average {os.getloadavg()[0]:.0f})', file=sys.stderr, flush=True)
    finally:
        rclpy.try_shutdown(context=ctx)
        sub.terminate()
        try:
            sub.wait(timeout=10)
        except subprocess.TimeoutExpired:
            sub.kill()
            sub.wait(timeout=10)
    for label, values in results.items():
        values.sort()
        print(f'{label}: median {values[len(values) // 2]:.1f} sim s per CPU s '
              f'(runs {", ".join(f"{v:.1f}" for v in values)}; {args.sim_s:g} sim s each, '
              'every topic at its default rate, one DDS subscriber per topic)')


if __name__ == '__main__':
    main()
