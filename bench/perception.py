"""
Perception accuracy benchmark: seeded 60 s in-process runs of sim_world.

Run: ``.venv/bin/python -m bench.perception [--seeds 0 1 2] [--duration 60]``.

The observer drives a loop through the default room (a pure-pursuit driver on
ground truth: the bench drives, perception never reads the truth), the target
moves with its scenario behaviour.  Odometry at 50 Hz and the camera + scan at
10 Hz (the sim_node defaults), default WorldConfig noise.  Per seed:

1. Localization: EKF position RMSE against raw odometry (the baseline).
2. Target: tracker RMSE while the target is visible against the single-frame
   measurement (the baseline); error and predicted sigma by time since the
   target was last visible.
3. Camera blackout 20-30 s: localization error and sigma growth, and recovery;
   and a run with biased odometry (scale error and yaw drift) where it drifts far.
4. Calibration: a 3 deg yaw offset and a 1.03 range scale injected; one spin on
   the spot at start-up; the recovered values, then the run with them applied
   against the same run left uncalibrated.

``--system SECONDS`` instead starts sim_node (3 deg, x1.03 injected), both
drivers, target_node and the three perception nodes as processes (sim time) and
measures the /observer/pose and /target/estimate rates and errors against the
ground-truth topics after calibration_node has handed its result over.
"""

from __future__ import annotations

import argparse
from dataclasses import replace
import math
import os
import subprocess
import sys
import tempfile
import time

from geometry_msgs.msg import PoseWithCovarianceStamped
from nav_msgs.msg import Odometry
import numpy as np
import rclpy
from rclpy.executors import SingleThreadedExecutor
from sim_world.behaviours import make_behaviour
from sim_world.camera import CameraConfig, HIT_TARGET
from sim_world.world import World, WorldConfig
from std_msgs.msg import Bool
from tracker_planner.nodes.common import COMMAND_QOS, SENSOR_QOS
from tracker_planner.perception.calibration import calibrate, CalibrationSample
from tracker_planner.perception.detection import detect, TARGET
from tracker_planner.perception.localizer import (compose, LandmarkLocalizer, PoseBelief,
                                                  relative)
from tracker_planner.perception.pipeline import PerceptionMap
from tracker_planner.perception.target_tracker import (target_measurement, TargetTracker,
                                                       TrackerConfig)
from tracker_planner.pose import wrap_angle
from tracker_planner.resources import resolve_scenario
from tracker_planner.scenario import load_scenario
import yaml

STEP_S = 0.02
CAMERA_EVERY = 5
LOOP = [(5.7, 1.2), (5.8, 4.6), (8.0, 4.6), (8.0, 7.8), (4.0, 8.0), (1.2, 8.0), (1.2, 4.5),
        (1.5, 1.2)]
ODOM_SCALE_ERROR = 0.02
ODOM_YAW_DRIFT_RADPS = 0.005
OCCLUSION_BINS_S = (0.0, 0.5, 1.0, 2.0, 4.0, math.inf)


class LoopDriver:
    """Pure pursuit of the LOOP waypoints at 0.5 m/s (bench only: reads the truth)."""

    def __init__(self) -> None:
        self.i = 0

    def command(self, state) -> tuple[float, float]:
        wx, wy = LOOP[self.i % len(LOOP)]
        if math.hypot(wx - state.x_m, wy - state.y_m) < 0.3:
            self.i += 1
            wx, wy = LOOP[self.i % len(LOOP)]
        err = wrap_angle(math.atan2(wy - state.y_m, wx - state.x_m) - state.yaw_rad)
        return 0.5 * max(0.0, math.cos(err)) ** 2, float(np.clip(3.0 * err, -1.6, 1.6))


def _camera_input(world, pmap):
    frame = world.render_camera()
    if frame.dropped:
        return None, False
    visible = bool(np.any(frame.hit == HIT_TARGET))
    return detect(frame.image, frame.scan_ranges(), radii_m=pmap.radii_by_label()), visible


def spin_calibration(world, pmap, spin_rate_radps=0.8):
    """Spin once on the spot, collecting samples at the odometry pose; return the fit."""
    odom0 = world.odometry('observer')[0]
    o0 = np.array([odom0.x_m, odom0.y_m, odom0.yaw_rad])
    samples = []
    beh = make_behaviour(world.scenario, seed=world.seed)
    n = int(round(2 * math.pi / spin_rate_radps / STEP_S))
    for k in range(n):
        world.command('observer', 0.0, spin_rate_radps)
        world.command('target', *beh.command(world.time_s, world.state('target'),
                                             world.state('observer')))
        world.step(STEP_S)
        if k % CAMERA_EVERY:
            continue
        frame = world.render_camera()
        if frame.dropped:
            continue
        od = world.odometry('observer')[0]
        pose = compose(np.asarray(pmap.start_xyyaw),
                       relative(o0, np.array([od.x_m, od.y_m, od.yaw_rad])))
        dets = detect(frame.image, frame.scan_ranges(), radii_m=pmap.radii_by_label())
        samples.append(CalibrationSample(tuple(pose), tuple(dets),
                                         tuple(frame.scan_ranges())))
    world.command('observer', 0.0, 0.0)
    return calibrate(samples, pmap.landmarks_xy, pmap.landmark_radii_m, pmap.segments,
                     pmap.max_range_m)


def run(seed: int, duration_s: float, yaw_offset_rad: float = 0.0, range_scale: float = 1.0,
        calibration: str = 'none', blackout_s=None, odom_bias: bool = False) -> dict:
    """
    One run; calibration is 'none' (assume identity), 'spin' (fit, then apply).

    Returns per-step arrays and the calibration found.
    """
    scenario = load_scenario(resolve_scenario('default'))
    cam = CameraConfig(camera_yaw_offset_rad=yaw_offset_rad, range_scale=range_scale)
    wcfg = WorldConfig(camera=cam)
    if odom_bias:
        wcfg = replace(wcfg, odom_dist_scale_error=ODOM_SCALE_ERROR,
                       odom_yaw_drift_radps=ODOM_YAW_DRIFT_RADPS)
    world = World(scenario, wcfg, seed=seed)
    pmap = PerceptionMap.from_scenario(scenario)
    fit = None
    if calibration == 'spin':
        fit = spin_calibration(world, pmap)
    x0, y0, yaw0 = pmap.start_xyyaw
    od = world.odometry('observer')[0]
    # The localizer starts at the scenario start; after a spin, start + odometry.
    start = compose(np.array(pmap.start_xyyaw),
                    relative(np.array([x0, y0, yaw0]), np.array([od.x_m, od.y_m, od.yaw_rad])))
    loc = LandmarkLocalizer(pmap.landmarks_xy, pmap.landmark_radii_m,
                            PoseBelief(world.time_s, tuple(start),
                                       tuple(map(tuple, np.diag([0.01, 0.01, 0.0025])))))
    trk = TargetTracker(TrackerConfig(target_radius_m=pmap.target_radius_m))
    if fit is not None:
        loc.set_calibration(fit.camera_yaw_offset_rad, fit.range_scale)
        trk.config = replace(trk.config, camera_yaw_offset_rad=fit.camera_yaw_offset_rad,
                             range_scale=fit.range_scale)
    driver = LoopDriver()
    beh = make_behaviour(scenario, seed=seed)
    t_start = world.time_s
    rec = {k: [] for k in ('t', 'loc_err', 'loc_sigma', 'odom_err', 'yaw_err', 'tgt_err',
                           'tgt_sigma', 'visible', 'since_seen', 'raw_err')}
    last_seen = None
    visible = False
    n_steps = int(round(duration_s / STEP_S))
    for k in range(n_steps):
        obs = world.state('observer')
        world.command('observer', *driver.command(obs))
        world.command('target', *beh.command(world.time_s, world.state('target'), obs))
        world.step(STEP_S)
        t = world.time_s
        od = world.odometry('observer')[0]
        loc.on_odometry(t, od)
        raw = math.nan
        if k % CAMERA_EVERY == 0:
            dets, vis = _camera_input(world, pmap)
            blind = blackout_s is not None and blackout_s[0] <= t - t_start < blackout_s[1]
            if dets is not None and not blind:
                visible = vis
                loc.on_detections(t, dets)
                b = loc.belief
                trk.step(t, dets, np.asarray(b.mean), b.cov_array())
                tg = world.state('target')
                meas = [target_measurement(d, np.asarray(b.mean), b.cov_array(), trk.config)
                        for d in dets if d.label == TARGET and not d.partial]
                meas = [m for m in meas if m is not None]
                if meas and vis:
                    raw = min(math.hypot(m[0][0] - tg.x_m, m[0][1] - tg.y_m) for m in meas)
            elif blind:
                visible = False
            if visible:
                last_seen = t
        truth = world.state('observer')
        m, p = loc.belief.mean, loc.belief.cov_array()
        rec['t'].append(t - t_start)
        rec['loc_err'].append(math.hypot(m[0] - truth.x_m, m[1] - truth.y_m))
        rec['loc_sigma'].append(math.sqrt(p[0, 0] + p[1, 1]))
        rec['yaw_err'].append(abs(wrap_angle(m[2] - truth.yaw_rad)))
        rec['odom_err'].append(math.hypot(od.x_m - truth.x_m, od.y_m - truth.y_m))
        st = trk.predict_to(t)
        tg = world.state('target')
        if st is None:
            rec['tgt_err'].append(math.nan)
            rec['tgt_sigma'].append(math.nan)
        else:
            e = st.mean_array()
            c = st.cov_array()
            rec['tgt_err'].append(math.hypot(e[0] - tg.x_m, e[1] - tg.y_m))
            rec['tgt_sigma'].append(math.sqrt(c[0, 0] + c[1, 1]))
        rec['visible'].append(visible)
        rec['since_seen'].append(math.inf if last_seen is None else t - last_seen)
        rec['raw_err'].append(raw)
    out = {k: np.asarray(v, dtype=float) for k, v in rec.items()}
    out['fit'] = fit
    return out


def _rmse(x) -> float:
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x)]
    return float(np.sqrt(np.mean(x ** 2))) if len(x) else math.nan


def summarise(r: dict) -> dict:
    """Return the headline figures of one run."""
    vis = r['visible'] > 0
    out = {'loc_rmse_m': _rmse(r['loc_err']), 'loc_max_m': float(np.max(r['loc_err'])),
           'yaw_rmse_deg': math.degrees(_rmse(r['yaw_err'])),
           'odom_rmse_m': _rmse(r['odom_err']), 'odom_final_m': float(r['odom_err'][-1]),
           'odom_max_m': float(np.max(r['odom_err'])),
           'tgt_rmse_visible_m': _rmse(r['tgt_err'][vis]),
           'raw_rmse_visible_m': _rmse(r['raw_err'][vis]),
           'visible_frac': float(np.mean(vis))}
    occ = {}
    for lo, hi in zip(OCCLUSION_BINS_S, OCCLUSION_BINS_S[1:]):
        sel = (~vis) & (r['since_seen'] > lo) & (r['since_seen'] <= hi)
        occ[(lo, hi)] = (int(sel.sum()), _rmse(r['tgt_err'][sel]),
                         float(np.nanmean(r['tgt_sigma'][sel])) if sel.any() else math.nan)
    out['occlusion'] = occ
    return out


# ------------------------------------------------------------------ multi-process check

def system_check(duration_s: float, yaw_offset_rad: float, range_scale: float,
                 out_dir: str) -> dict:
    """
    Run sim_node, the drivers, target_node and the three perception nodes as processes.

    Measures, over ``duration_s`` of sim time after the calibration spin, the
    /observer/pose and /target/estimate rates (per sim second) and their errors
    against the ground-truth topics; returns them with the calibration YAML.
    """
    env = dict(os.environ)
    env.setdefault('ROS_DOMAIN_ID', str(40 + os.getpid() % 50))
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    calib_path = os.path.join(out_dir, 'calibration.yaml')
    if os.path.exists(calib_path):
        os.remove(calib_path)
    sim_time = ['-p', 'use_sim_time:=true']
    procs_spec = [
        ('sim_node', ['-p', f'camera_yaw_offset_rad:={yaw_offset_rad}',
                      '-p', f'range_scale:={range_scale}']),
        ('driver_node', ['-r', '__ns:=/observer'] + sim_time),
        ('driver_node', ['-r', '__ns:=/target'] + sim_time),
        ('target_node', sim_time),
        ('localizer_node', sim_time),
        ('tracker_node', sim_time),
        ('calibration_node', sim_time + ['-p', f'output_path:={calib_path}']),
    ]
    procs = [subprocess.Popen([sys.executable, '-m', f'tracker_planner.nodes.{name}',
                               '--ros-args'] + args, env=env,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
             for name, args in procs_spec]
    os.environ['ROS_DOMAIN_ID'] = env['ROS_DOMAIN_ID']
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node('perception_system_check', context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    rec = {'pose': [], 'est': [], 'est_det': [], 'det': [], 'gt_obs': [], 'gt_tgt': []}

    def stamp(msg):
        return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
    node.create_subscription(PoseWithCovarianceStamped, '/observer/pose',
                             lambda m: rec['pose'].append(
                                 (stamp(m), m.pose.pose.position.x, m.pose.pose.position.y)),
                             COMMAND_QOS)
    node.create_subscription(Odometry, '/target/estimate',
                             lambda m: rec['est'].append(
                                 (stamp(m), m.pose.pose.position.x, m.pose.pose.position.y)),
                             COMMAND_QOS)

    def on_detected(msg):
        rec['det'].append(msg.data)
        if msg.data and rec['est']:
            rec['est_det'].append(rec['est'][-1])   # tracker_node publishes the estimate first
    node.create_subscription(Bool, '/target/detected', on_detected, COMMAND_QOS)
    for key, topic in (('gt_obs', '/observer/ground_truth'), ('gt_tgt', '/target/ground_truth')):
        node.create_subscription(Odometry, topic, lambda m, k=key: rec[k].append(
            (stamp(m), m.pose.pose.position.x, m.pose.pose.position.y)), SENSOR_QOS)
    try:
        wall_end = time.monotonic() + 120.0 + 3 * duration_s
        t_cal = None
        while time.monotonic() < wall_end:
            ex.spin_once(timeout_sec=0.05)
            if t_cal is None and os.path.exists(calib_path) and rec['gt_obs']:
                t_cal = rec['gt_obs'][-1][0] + 1.0     # leave a second for SetParameters
            if t_cal is not None and rec['gt_obs'] and rec['gt_obs'][-1][0] > t_cal + duration_s:
                break
    finally:
        for p in procs:
            p.terminate()
        for p in procs:
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
    if t_cal is None:
        return {'error': 'calibration never finished'}

    def errors(est, gt):
        gt = np.asarray(gt)
        e = np.asarray([r for r in est if t_cal <= r[0] <= t_cal + duration_s])
        if len(e) == 0 or len(gt) == 0:
            return e, np.array([])
        gx = np.interp(e[:, 0], gt[:, 0], gt[:, 1])
        gy = np.interp(e[:, 0], gt[:, 0], gt[:, 2])
        return e, np.hypot(e[:, 1] - gx, e[:, 2] - gy)
    pose, pose_err = errors(rec['pose'], rec['gt_obs'])
    est, est_err = errors(rec['est'], rec['gt_tgt'])
    _, det_err = errors(rec['est_det'], rec['gt_tgt'])
    dt_pose = np.diff(pose[:, 0]) if len(pose) > 1 else np.array([math.nan])
    with open(calib_path, encoding='utf-8') as f:
        cal = yaml.safe_load(f)['tracker_node']['ros__parameters']
    return {'pose_rate_hz': len(pose) / duration_s, 'estimate_rate_hz': len(est) / duration_s,
            'pose_stamp_gap_median_s': float(np.median(dt_pose)),
            'pose_stamp_gap_max_s': float(np.max(dt_pose)),
            'pose_rmse_m': _rmse(pose_err), 'estimate_rmse_all_m': _rmse(est_err),
            'estimate_rmse_detected_m': _rmse(det_err),
            'detected_frac': float(np.mean(rec['det'])) if rec['det'] else math.nan,
            'yaw_offset_deg': math.degrees(cal['camera_yaw_offset_rad']),
            'range_scale': cal['range_scale']}


def plot_run(r: dict, path: str) -> None:
    """Write a PNG of one run: localization vs odometry error, target error and sigma."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    t = r['t']
    ax1.plot(t, r['odom_err'], label='raw odometry', color='tab:gray')
    ax1.plot(t, r['loc_err'], label='EKF localizer', color='tab:blue')
    ax1.plot(t, r['loc_sigma'], ':', label='EKF sigma', color='tab:blue')
    ax1.set_ylabel('observer position error (m)')
    ax1.legend(loc='upper left')
    vis = r['visible'] > 0
    ax2.fill_between(t, 0, 1, where=~vis, color='0.9', transform=ax2.get_xaxis_transform(),
                     label='target not visible')
    ax2.plot(t, r['tgt_err'], label='tracker error', color='tab:red')
    ax2.plot(t, r['tgt_sigma'], ':', label='tracker sigma', color='tab:red')
    ax2.set_yscale('log')
    ax2.set_ylabel('target position error (m)')
    ax2.set_xlabel('time (s)')
    ax2.legend(loc='upper left')
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def main(argv=None) -> int:
    """Run the benchmark and print markdown tables."""
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    ap.add_argument('--seeds', type=int, nargs='+', default=[0, 1, 2])
    ap.add_argument('--duration', type=float, default=60.0)
    ap.add_argument('--system', type=float, default=0.0, metavar='SECONDS',
                    help='instead: run the nodes as processes under sim_node for SECONDS '
                    'of sim time after the calibration spin (3 deg, x1.03 injected)')
    ap.add_argument('--plot', default='', metavar='PNG',
                    help='also write the nominal run of the first seed as a picture')
    ap.add_argument('--quick', action='store_true', help='seed 0 only, 40 s runs')
    args = ap.parse_args(argv)
    if args.quick:
        args.seeds, args.duration = [0], 40.0
    if args.system > 0:
        with tempfile.TemporaryDirectory() as tmp:
            res = system_check(args.system, math.radians(3.0), 1.03, tmp)
        print('| quantity | value |\n|---|---|')
        for key, value in res.items():
            print(f'| {key} | {value:.3f} |' if isinstance(value, float) else
                  f'| {key} | {value} |')
        return 0
    t_wall = time.perf_counter()
    rows, occ_all, blackout, calib, biased = [], [], [], [], []
    for seed in args.seeds:
        print(f'seed {seed}: nominal run', file=sys.stderr)
        nominal = run(seed, args.duration)
        if args.plot and seed == args.seeds[0]:
            plot_run(nominal, args.plot)
        s = summarise(nominal)
        rows.append((seed, s))
        occ_all.append(s['occlusion'])
        print(f'seed {seed}: biased odometry run', file=sys.stderr)
        biased.append((seed, summarise(run(seed, args.duration, odom_bias=True))))
        print(f'seed {seed}: camera blackout run', file=sys.stderr)
        b = run(seed, args.duration, blackout_s=(20.0, 30.0))
        t = b['t']
        i_before = int(np.searchsorted(t, 20.0)) - 1
        i_end = int(np.searchsorted(t, 30.0)) - 1
        i_after = int(np.searchsorted(t, 30.5))
        blackout.append((seed, b['loc_err'][i_before], b['loc_sigma'][i_before],
                         b['loc_err'][i_end], b['loc_sigma'][i_end],
                         b['loc_err'][i_after], b['loc_sigma'][i_after],
                         _rmse(b['loc_err'][t > 35.0])))
        print(f'seed {seed}: calibration runs (3 deg, x1.03 injected)', file=sys.stderr)
        off, scale = math.radians(3.0), 1.03
        c = run(seed, args.duration, off, scale, calibration='spin')
        u = run(seed, args.duration, off, scale, calibration='none')
        calib.append((seed, c['fit'], summarise(c), summarise(u)))
    print('### Localization and target tracking (nominal noise)\n')
    print('| seed | loc RMSE (m) | loc max (m) | yaw RMSE (deg) | odometry RMSE / final / max (m) '
          '| target RMSE visible (m) | single-frame baseline (m) | visible |')
    print('|---|---|---|---|---|---|---|---|')
    for seed, s in rows:
        print(f"| {seed} | {s['loc_rmse_m']:.3f} | {s['loc_max_m']:.3f} | "
              f"{s['yaw_rmse_deg']:.2f} | {s['odom_rmse_m']:.3f} / {s['odom_final_m']:.3f} / "
              f"{s['odom_max_m']:.3f} | {s['tgt_rmse_visible_m']:.3f} | "
              f"{s['raw_rmse_visible_m']:.3f} | {100 * s['visible_frac']:.0f} % |")
    print(f'\n### Biased odometry (distance scale error {ODOM_SCALE_ERROR:+.0%}, yaw drift '
          f'{ODOM_YAW_DRIFT_RADPS} rad/s, on top of the default noise)\n')
    print('| seed | loc RMSE (m) | loc max (m) | odometry RMSE / final / max (m) |')
    print('|---|---|---|---|')
    for seed, s in biased:
        print(f"| {seed} | {s['loc_rmse_m']:.3f} | {s['loc_max_m']:.3f} | "
              f"{s['odom_rmse_m']:.3f} / {s['odom_final_m']:.3f} / {s['odom_max_m']:.3f} |")
    print('\n### Target error by time since last seen (all seeds pooled)\n')
    print('| occluded for (s) | steps | RMSE (m) | mean predicted sigma (m) |')
    print('|---|---|---|---|')
    for key in occ_all[0]:
        n = sum(o[key][0] for o in occ_all)
        if n == 0:
            print(f'| {key[0]:g}-{key[1]:g} | 0 | - | - |')
            continue
        err = math.sqrt(sum(o[key][0] * o[key][1] ** 2 for o in occ_all if o[key][0]) / n)
        sig = sum(o[key][0] * o[key][2] for o in occ_all if o[key][0]) / n
        print(f'| {key[0]:g}-{key[1]:g} | {n} | {err:.3f} | {sig:.3f} |')
    print('\n### Camera blackout 20-30 s (odometry only)\n')
    print('| seed | err / sigma at 20 s (m) | err / sigma at 30 s (m) '
          '| err / sigma at 30.5 s (m) | RMSE after 35 s (m) |')
    print('|---|---|---|---|---|')
    for seed, e0, s0, e1, s1, e2, s2, after in blackout:
        print(f'| {seed} | {e0:.3f} / {s0:.3f} | {e1:.3f} / {s1:.3f} | {e2:.3f} / {s2:.3f} '
              f'| {after:.3f} |')
    print('\n### Calibration (3.00 deg yaw offset, range scale 1.030 injected)\n')
    print('| seed | yaw offset found (deg) | error (deg) | range scale found | '
          'loc RMSE calibrated / uncalibrated (m) | target RMSE calibrated / uncalibrated (m) |')
    print('|---|---|---|---|---|---|')
    for seed, fit, sc, su in calib:
        deg = math.degrees(fit.camera_yaw_offset_rad)
        print(f'| {seed} | {deg:.3f} | {deg - 3.0:+.3f} | {fit.range_scale:.4f} | '
              f"{sc['loc_rmse_m']:.3f} / {su['loc_rmse_m']:.3f} | "
              f"{sc['tgt_rmse_visible_m']:.3f} / {su['tgt_rmse_visible_m']:.3f} |")
    print(f'\nwall time {time.perf_counter() - t_wall:.0f} s', file=sys.stderr)
    return 0


if __name__ == '__main__':
    sys.exit(main())
