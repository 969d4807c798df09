"""
Sensor faults, measured in-process with sim_world and the perception core.

The observer drives a fixed loop through the default room (pure pursuit on
ground truth, so only perception is judged); the target follows its scenario
behaviour. Wheel odometry feeds the landmark EKF localizer, camera frames feed
the detector, the localizer and the target tracker, exactly as localizer_node
and tracker_node do. Cases:

- ``baseline``: no fault;
- ``drop50``: half the camera frames lost from t = 20 s to 30 s (independent,
  seeded);
- ``blind10``: no landmark in view for 10 s (landmark detections removed from
  t = 20 s to 30 s; the target stays visible);
- ``odom_spikes``: every 5 s one odometry message is off by a rigid 0.5 m,
  0.3 rad (the next one is back on the true track);
- ``odom_slip``: at t = 20 s the odometry frame jumps by a rigid 0.5 m, 0.3 rad
  for good (a wheel slip): the belief is off by that much until landmarks
  correct it.

Recovery time: from the end of the fault (each spike, the slip, the end of the
window) until the error is back under max(1.5 x baseline mean, baseline + 5 cm)
and stays there for 1 s.

For each it reports the localization error (m) before, during and after the
fault window, the peak, and the time to recover to 1.5x the baseline error,
plus the tracking error. Run: ``.venv/bin/python -m bench.sensor_faults``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import json
import math
import sys
import time
from typing import Optional

import numpy as np
from sim_world.behaviours import make_behaviour
from sim_world.world import World
from tracker_planner.perception.detection import detect, TARGET
from tracker_planner.perception.localizer import (compose, LandmarkLocalizer, LocalizerConfig,
                                                  PoseBelief)
from tracker_planner.perception.pipeline import PerceptionMap
from tracker_planner.perception.target_tracker import TargetTracker
from tracker_planner.resources import resolve_scenario
from tracker_planner.scenario import load_scenario

LOOP = ((5.5, 1.2), (5.8, 4.6), (1.5, 4.6), (1.5, 1.2))
DT_S = 0.02
ODOM_PERIOD_S = 0.04
CAMERA_PERIOD_S = 0.1
FAULT_START_S = 20.0
FAULT_END_S = 30.0
SPIKE = np.array([0.5, 0.0, 0.3])
CASES = ('baseline', 'drop50', 'blind10', 'odom_spikes', 'odom_slip')


@dataclass
class Trace:
    """Time series of one run."""

    case: str
    t_s: list = field(default_factory=list)
    loc_err_m: list = field(default_factory=list)
    track_err_m: list = field(default_factory=list)
    frames_used: int = 0
    frames_dropped: int = 0


def _pursuit(state, goal, speed_mps: float = 0.4, gain: float = 2.0):
    dx, dy = goal[0] - state.x_m, goal[1] - state.y_m
    err = math.atan2(dy, dx) - state.yaw_rad
    err = math.atan2(math.sin(err), math.cos(err))
    speed = speed_mps * max(0.0, math.cos(err))
    return speed, gain * err


def run_case(case: str, duration_s: float = 45.0, seed: int = 0,
             scenario_name: str = 'default') -> Trace:
    """Run one case; return its error traces (deterministic for a seed)."""
    scenario = load_scenario(resolve_scenario(scenario_name))
    world = World(scenario, seed=seed)
    target = make_behaviour(scenario, seed=seed)
    pmap = PerceptionMap.from_scenario(scenario)
    x0, y0, yaw0 = pmap.start_xyyaw
    initial = PoseBelief(0.0, (x0, y0, yaw0), ((0.01, 0.0, 0.0), (0.0, 0.01, 0.0),
                                               (0.0, 0.0, 0.0025)))
    localizer = LandmarkLocalizer(pmap.landmarks_xy, pmap.landmark_radii_m, initial,
                                  LocalizerConfig())
    tracker = TargetTracker()
    radii = pmap.radii_by_label()
    rng = np.random.default_rng(seed + 1000)
    trace = Trace(case)
    leg = 0
    next_odom, next_cam, next_spike = 0.0, 0.0, 5.0
    slip = np.zeros(3)
    steps = int(round(duration_s / DT_S))
    for k in range(steps + 1):
        t = k * DT_S
        obs = world.state('observer')
        goal = LOOP[leg]
        if math.hypot(goal[0] - obs.x_m, goal[1] - obs.y_m) < 0.3:
            leg = (leg + 1) % len(LOOP)
            goal = LOOP[leg]
        world.command('observer', *_pursuit(obs, goal))
        world.command('target', *target.command(t, world.state('target'), obs))
        if t >= next_odom - 1e-9:
            next_odom += ODOM_PERIOD_S
            pose, _ = world.odometry('observer')
            jump = np.zeros(3)
            if case == 'odom_spikes' and t >= next_spike:
                next_spike += 5.0
                jump = SPIKE
            if case == 'odom_slip' and t >= FAULT_START_S:
                slip = SPIKE
            p = compose(compose(slip, jump), np.array([pose.x_m, pose.y_m, pose.yaw_rad]))
            pose = type(pose)(float(p[0]), float(p[1]), float(p[2]))
            localizer.on_odometry(t, pose)
        if t >= next_cam - 1e-9:
            next_cam += CAMERA_PERIOD_S
            frame = world.render_camera()
            lost = frame.dropped or (case == 'drop50' and FAULT_START_S <= t < FAULT_END_S
                                     and rng.random() < 0.5)
            if lost:
                trace.frames_dropped += 1
            else:
                trace.frames_used += 1
                dets = detect(frame.image, frame.scan_ranges(), radii_m=radii)
                if case == 'blind10' and FAULT_START_S <= t < FAULT_END_S:
                    dets = [d for d in dets if d.label == TARGET]
                localizer.on_detections(t, dets)
                b = localizer.belief
                tracker.step(t, dets, np.asarray(b.mean), b.cov_array())
            b = localizer.belief
            trace.t_s.append(t)
            trace.loc_err_m.append(math.hypot(b.mean[0] - obs.x_m, b.mean[1] - obs.y_m))
            st = tracker.predict_to(t)
            tgt = world.state('target')
            trace.track_err_m.append(
                math.nan if st is None
                else math.hypot(st.mean[0] - tgt.x_m, st.mean[1] - tgt.y_m))
        world.step(DT_S)
    return trace


def _window(trace: Trace, series: list, t0: float, t1: float) -> np.ndarray:
    t = np.asarray(trace.t_s)
    v = np.asarray(series, dtype=float)
    v = v[(t >= t0) & (t < t1)]
    return v[np.isfinite(v)]


def fault_ends(case: str) -> list[float]:
    """Return the times at which each fault of a case is over."""
    if case == 'odom_spikes':
        return [5.0 * k for k in range(1, 9)]
    if case == 'odom_slip':
        return [FAULT_START_S]
    return [FAULT_END_S]


def recovery_s(trace: Trace, t_end: float, limit_m: float, hold_s: float = 1.0) -> float:
    """Return the time after t_end until the error stays under limit_m for hold_s."""
    t = np.asarray(trace.t_s)
    e = np.asarray(trace.loc_err_m)
    for i in np.nonzero(t >= t_end - 1e-9)[0]:
        window = (t >= t[i]) & (t < t[i] + hold_s)
        if t[i] + hold_s <= t[-1] and np.all(e[window] < limit_m):
            return float(t[i] - t_end)
    return math.inf


def summarize(trace: Trace, baseline: Optional[Trace] = None) -> dict:
    """Return the figures of one run: errors before/during/after the fault, peak, recovery."""
    before = _window(trace, trace.loc_err_m, 5.0, FAULT_START_S)
    during = _window(trace, trace.loc_err_m, FAULT_START_S, FAULT_END_S)
    after = _window(trace, trace.loc_err_m, FAULT_END_S + 5.0, math.inf)
    alls = _window(trace, trace.loc_err_m, 0.0, math.inf)
    track = _window(trace, trace.track_err_m, 5.0, math.inf)
    ref = summarize(baseline)['loc_mean_m'] if baseline is not None else None
    recover_s = None
    if ref is not None:
        # A fault too close to the end of the run (a short one) cannot show its recovery.
        ends = [t for t in fault_ends(trace.case) if t + 1.0 <= trace.t_s[-1]]
        recover_s = max(recovery_s(trace, t_end, max(1.5 * ref, ref + 0.05))
                        for t_end in ends)
    return {
        'case': trace.case,
        'loc_mean_m': float(alls.mean()),
        'loc_before_m': float(before.mean()),
        'loc_during_m': float(during.mean()),
        'loc_during_max_m': float(during.max()),
        'loc_after_m': float(after.mean()),
        'loc_max_m': float(alls.max()),
        'recover_after_fault_s': recover_s,
        'track_mean_m': float(track.mean()) if len(track) else math.nan,
        'track_p95_m': float(np.percentile(track, 95)) if len(track) else math.nan,
        'frames_used': trace.frames_used,
        'frames_dropped': trace.frames_dropped,
    }


def main(argv=None) -> int:
    """Run every case and print a table (and JSON with --json)."""
    argv = sys.argv[1:] if argv is None else argv
    if '--help' in argv or '-h' in argv:
        print('usage: python -m bench.sensor_faults [--quick] [--json]\n'
              '  --quick  38 s per case instead of 45 s (8 s after the fault window)\n'
              '  --json   also print the figures as JSON')
        return 0
    duration = 38.0 if '--quick' in argv else 45.0
    t0 = time.perf_counter()
    traces = {}
    for case in CASES:
        sys.stderr.write(f'sensor_faults: {case} ...\n')
        traces[case] = run_case(case, duration)
    rows = [summarize(traces['baseline'])]
    rows += [summarize(traces[c], traces['baseline']) for c in CASES[1:]]
    print(f'{"case":12} {"loc mean":>9} {"before":>8} {"during":>8} {"max in":>8} '
          f'{"after":>8} {"recover":>8} {"track mean":>10} {"track p95":>9}')
    for r in rows:
        rec = '-' if r['recover_after_fault_s'] is None else f'{r["recover_after_fault_s"]:.1f} s'
        print(f'{r["case"]:12} {r["loc_mean_m"]:9.3f} {r["loc_before_m"]:8.3f} '
              f'{r["loc_during_m"]:8.3f} {r["loc_during_max_m"]:8.3f} {r["loc_after_m"]:8.3f} '
              f'{rec:>8} {r["track_mean_m"]:10.3f} {r["track_p95_m"]:9.3f}')
    print(f'({duration:g} s simulated per case, fault window {FAULT_START_S:g}-{FAULT_END_S:g} s,'
          f' {time.perf_counter() - t0:.1f} s wall)')
    if '--json' in argv:
        print(json.dumps(rows, indent=2))
    return 0


if __name__ == '__main__':
    sys.exit(main())
