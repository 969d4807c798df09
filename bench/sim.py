"""
Simulator benchmarks: camera render time, in-process and DDS real-time factors.

Run: ``.venv/bin/python -m bench.sim [--quick]``.

1. Camera: median time of a full 720 x 32 render (default scenario), with the ray
   cast alone as the baseline measured in the same run.
2. In-process: World + target behaviour + camera at 10 Hz, stepped at 10 Hz
   decisions; real-time factor = sim seconds / wall seconds (goal >= 100). The same
   with a team of 3 observers (``mapgen.with_observers``), each camera at 10 Hz
   (goal >= 50).
3. DDS: ``sim_node`` in a child process asked for real_time_factor R with every
   topic published at its default rate; this process subscribes to every topic
   and measures the achieved factor from /clock (goal >= 10), plus sim seconds
   per CPU second of the sim_node process. ``--baseline-node FILE`` runs the same
   measurement, alternating, for another sim_node script (e.g. an older version:
   ``git show <commit>:tracker_planner/nodes/sim_node.py > /tmp/sim_node_old.py``).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time

import numpy as np
from sim_world.behaviours import make_behaviour
from sim_world.world import World
from tracker_planner.mapgen import with_observers
from tracker_planner.resources import resolve_scenario
from tracker_planner.scenario import EvasiveMotion, load_scenario


def bench_camera(scenario, n: int) -> dict:
    world = World(scenario, seed=0)
    world.render_camera()
    cam = world.camera()
    obs, tgt = world.state('observer'), world.state('target')
    times, cast = [], []
    c0 = time.process_time()
    for _ in range(n):
        cam.render(obs, tgt)
    cpu_ms = 1e3 * (time.process_time() - c0) / n
    for _ in range(n):
        t0 = time.perf_counter()
        cam.render(obs, tgt)
        times.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        cam.cast(obs.x_m, obs.y_m, obs.yaw_rad, (tgt.x_m, tgt.y_m))
        cast.append(time.perf_counter() - t0)
    # Baseline: the same rays with the ray caster's numpy twin (the numba-free fallback).
    from tracker_planner.geometry import kernels
    base = []
    with kernels.twins_only('geometry'):
        for _ in range(n):
            t0 = time.perf_counter()
            cam.cast(obs.x_m, obs.y_m, obs.yaw_rad, (tgt.x_m, tgt.y_m))
            base.append(time.perf_counter() - t0)
    return {'render_ms_median': 1e3 * float(np.median(times)),
            'render_ms_p95': 1e3 * float(np.percentile(times, 95)),
            'cast_only_ms_median': 1e3 * float(np.median(cast)), 'render_cpu_ms': cpu_ms,
            'numpy_cast_ms_median': 1e3 * float(np.median(base))}


def bench_in_process(scenario, sim_s: float, motion=None,
                     camera: bool = True) -> tuple[float, float]:
    world = World(scenario, seed=0)
    world.warm_up_camera()  # loads the compiled ray caster
    beh = make_behaviour(scenario, motion, seed=0)
    t0 = time.perf_counter()
    c0 = time.process_time()
    for _ in range(int(round(sim_s / 0.1))):
        cmd = beh.command(world.time_s, world.state('target'), world.state('observer'))
        world.command('target', *cmd)
        for i, name in enumerate(world.observers):
            world.command(name, 0.3, 0.1 * (-1) ** i)
        world.step(0.1)
        if camera:
            for name in world.observers:
                world.render_camera(name)
    return sim_s / (time.perf_counter() - t0), sim_s / (time.process_time() - c0)


def _proc_cpu_s(pid: int) -> float:
    """Return a process's user + system CPU seconds (Linux /proc)."""
    with open(f'/proc/{pid}/stat', encoding='ascii') as f:
        fields = f.read().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def bench_dds(rtf: float, wall_s: float, node_script: str | None = None) -> dict:
    import rclpy
    from rclpy.node import Node
    from nav_msgs.msg import Odometry
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import Image, LaserScan
    from tracker_planner.nodes.common import CLOCK_QOS, SENSOR_QOS

    # A private domain unless one is given: another sim_node on the same domain
    # (another session's benchmark) would interleave its /clock with ours.
    env = dict(os.environ, ROS_DOMAIN_ID=os.environ.get('ROS_DOMAIN_ID',
                                                        str(100 + os.getpid() % 100)),
               ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    os.environ.update(env)
    node_args = (['-m', 'tracker_planner.nodes.sim_node'] if node_script is None
                 else [node_script])
    proc = subprocess.Popen([sys.executable, *node_args, '--ros-args',
                             '-p', f'real_time_factor:={rtf}'],
                            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    topics = {'/clock': (Clock, CLOCK_QOS), '/observer/odom': (Odometry, SENSOR_QOS),
              '/target/odom': (Odometry, SENSOR_QOS),
              '/observer/ground_truth': (Odometry, SENSOR_QOS),
              '/target/ground_truth': (Odometry, SENSOR_QOS),
              '/observer/camera/image_raw': (Image, SENSOR_QOS),
              '/observer/camera/scan': (LaserScan, SENSOR_QOS)}
    counts = dict.fromkeys(topics, 0)
    clock = []
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        node = Node('bench_sim', context=ctx)

        def on(topic, msg):
            # Sim time = the latest stamp of any topic (a starved subscriber that
            # misses /clock samples still sees the odometry and camera stamps).
            counts[topic] += 1
            stamp = msg.clock if topic == '/clock' else msg.header.stamp
            t_s = stamp.sec + stamp.nanosec * 1e-9
            if not clock or t_s > clock[-1][1]:
                clock.append((time.monotonic(), t_s))
        for topic, (kind, qos) in topics.items():
            node.create_subscription(kind, topic, lambda m, t=topic: on(t, m), qos)
        from rclpy.executors import SingleThreadedExecutor
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        deadline = time.monotonic() + 20.0
        while not clock and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.05)
        start_counts = dict(counts)
        start = clock[-1] if clock else (time.monotonic(), 0.0)
        cpu0 = _proc_cpu_s(proc.pid)
        end_wall = time.monotonic() + wall_s
        while time.monotonic() < end_wall:
            ex.spin_once(timeout_sec=0.05)
        end = clock[-1] if clock else start
        cpu1 = _proc_cpu_s(proc.pid)
        ex.shutdown()
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=10)
    sim_s = end[1] - start[1]
    wall = max(end[0] - start[0], 1e-9)  # no /clock at all gives 0
    per_sim_s = {t: (counts[t] - start_counts[t]) / max(sim_s, 1e-9) for t in topics}
    return {'requested': rtf, 'achieved': sim_s / wall, 'sim_s': sim_s,
            'per_cpu_s': sim_s / max(cpu1 - cpu0, 1e-9),
            'rates_per_sim_s': per_sim_s}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--quick', action='store_true', help='shorter runs')
    parser.add_argument('--skip-dds', action='store_true', help='in-process figures only')
    parser.add_argument('--dds-only', action='store_true', help='DDS figures only')
    parser.add_argument('--baseline-node', metavar='FILE',
                        help='also measure this sim_node script over DDS (alternating)')
    parser.add_argument('--rtf', type=float, nargs='+', default=[10.0, 20.0, 40.0],
                        help='requested real-time factors of the DDS runs')
    parser.add_argument('--repeat', type=int, default=1, help='repeat the DDS runs')
    args = parser.parse_args()
    if not args.dds_only:
        bench_core(args.quick)
    if not args.skip_dds:
        runs = [('sim_node', None)]
        if args.baseline_node:
            runs.append(('baseline', args.baseline_node))
        for rtf in [r for r in args.rtf for _ in range(args.repeat)]:
            for label, script in runs:
                r = bench_dds(rtf, 6.0 if args.quick else 10.0, script)
                rates = ', '.join(f'{t} {v:.0f}' for t, v in r['rates_per_sim_s'].items())
                print(f'{label} over DDS, requested {rtf:g}: achieved real-time factor '
                      f'{r["achieved"]:.1f} wall ({r["per_cpu_s"]:.1f} sim s per sim_node '
                      f'CPU s) over {r["sim_s"]:.0f} sim s; msgs received per sim s: {rates}; '
                      f'load average {os.getloadavg()[0]:.0f}', flush=True)


def bench_core(quick: bool) -> None:
    """Print the camera and in-process figures."""
    scenario = load_scenario(resolve_scenario('default'))
    n = 200 if quick else 1000
    cam = bench_camera(scenario, n)
    print(f'camera render 720x32: median {cam["render_ms_median"]:.2f} ms wall, '
          f'p95 {cam["render_ms_p95"]:.2f} ms, {cam["render_cpu_ms"]:.2f} ms CPU '
          f'(ray cast alone {cam["cast_only_ms_median"]:.2f} ms; numpy baseline cast '
          f'{cam["numpy_cast_ms_median"]:.2f} ms) over {n} renders')
    sim_s = 60.0 if quick else 300.0
    for label, motion in (('random', None), ('evasive', EvasiveMotion())):
        with_cam = bench_in_process(scenario, sim_s, motion, camera=True)
        without = bench_in_process(scenario, sim_s, motion, camera=False)
        print(f'in-process World + {label} behaviour, 10 Hz: real-time factor '
              f'{with_cam[0]:.0f} wall / {with_cam[1]:.0f} CPU with camera at 10 Hz, '
              f'{without[0]:.0f} / {without[1]:.0f} without ({sim_s:.0f} sim s)', flush=True)
    team = with_observers(scenario, 3, 0)
    for label, motion in (('random', None), ('evasive', EvasiveMotion())):
        with_cam = bench_in_process(team, sim_s, motion, camera=True)
        print(f'in-process World with 3 observers + {label} behaviour, 10 Hz: real-time '
              f'factor {with_cam[0]:.0f} wall / {with_cam[1]:.0f} CPU with the 3 cameras at '
              f'10 Hz (goal >= 50; {sim_s:.0f} sim s; load average '
              f'{os.getloadavg()[0]:.1f})', flush=True)


if __name__ == '__main__':
    main()
