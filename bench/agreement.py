"""
Agreement of the two ways to run a trial: over DDS (``run_trial``) and in process.

For every scene of ``config/scenarios/agreement/`` and each strategy, the same trial
(scenario, strategy, seed, duration) is run ``--repeats`` times with ``run_trial``
(every node its own process) and once each with ``evaluate``'s two in-process modes
(``camera``: the nodes' own steps on their schedule; ``ideal``: the fast model), and the
visible fractions are tabulated (markdown on stdout, per-run JSON with ``--json``).

The scenes are seeded cluttered maps (``mapgen.random_map``, 24 obstacles, 0.6 m gaps)
with eight landmark posts on the walls, a 4 m sensor range so that losses happen, and a
deterministic target at the observer's speed: a looping waypoint route (``_route``) or
an evasive target (``_evasive``). ``--write-scenes`` regenerates the files.

Usage::

    python -m bench.agreement --write-scenes
    python -m bench.agreement --repeats 2 --domain-id 161 --json agreement.json
    python -m bench.agreement --quick      # one scene, chase, one DDS run of 10 s

A DDS trial runs in real time, about 45-60 wall seconds for 30 s with its start-up:
4 scenes x 2 motions x 2 strategies x 2 repeats took 34 minutes. The table says what the
machine's load was (DDS trials are timing-sensitive: run it on a quiet machine).
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
import subprocess
import sys
import tempfile
import time
from typing import Optional

from tracker_planner import mapgen
from tracker_planner.evaluation import run_trial, scenario_behaviour, TrialSpec
from tracker_planner.scenario import load_scenario
from tracker_planner.trial.metrics import load_trial, visible_fraction
import yaml

REPO = Path(__file__).resolve().parents[1]
SCENE_DIR = REPO / 'config' / 'scenarios' / 'agreement'
#: Map seeds of the scenes (not the evaluation suite's 5000-5007): of the seeds 7001-7020,
#: those whose route scene loses the target in an in-process trial of chase or reach_guard
#: (the others kept it in view all the time).
SCENE_SEEDS = (7010, 7012, 7016, 7018)
MOTIONS = ('route', 'evasive')
STRATEGIES = ('reach_guard', 'chase')
DURATION_S = 30.0
TRIAL_SEED = 3
#: Map settings: the default suite's clutter with a short sensor range.
MAP_OPTS = {'n_obstacles': 24, 'size_m': 1.6, 'min_gap_m': 0.6, 'max_range_m': 4.0,
            'max_speed_mps': 0.5}


def scene_dict(seed: int, motion: str) -> dict:
    """Return the YAML mapping of one agreement scene."""
    sc = mapgen.random_map(seed, **MAP_OPTS)
    ws = sc.workspace
    w, h = ws.width, ws.height
    posts = [(0.3, 0.3), (w / 2, 0.3), (w - 0.3, 0.3), (w - 0.3, h / 2), (w - 0.3, h - 0.3),
             (w / 2, h - 0.3), (0.3, h - 0.3), (0.3, h / 2)]
    o, t = sc.observer, sc.target
    if motion == 'route':
        route = mapgen.random_map_route(sc, seed)
        target_motion = {'type': 'waypoints', 'speed': o.max_speed, 'loop': True,
                         'points': [list(p) for p in route]}
        start = list(route[0])
    else:
        target_motion = {'type': 'evasive', 'speed': o.max_speed}
        start = list(t.start)
    return {
        'name': f'agreement_{seed}_{motion}',
        'workspace': [w, h],
        'obstacles': [[[round(x, 3), round(y, 3)] for x, y in poly] for poly in ws.obstacles],
        'landmarks': [{'id': i + 1, 'position': [round(x, 3), round(y, 3)]}
                      for i, (x, y) in enumerate(posts)],
        'observer': {'start': list(o.start), 'radius': o.radius, 'max_speed': o.max_speed,
                     'heading': o.heading, 'max_accel': o.max_accel,
                     'max_turn_rate': o.max_turn_rate},
        'target': {'start': start, 'radius': t.radius, 'max_speed': o.max_speed,
                   'max_accel': t.max_accel, 'max_turn_rate': t.max_turn_rate,
                   'motion': target_motion},
        'sensor': {'min_range': sc.sensor.min_range, 'max_range': sc.sensor.max_range},
        'stage_period': sc.stage_period,
        'stages': sc.stages,
    }


def write_scenes() -> list[Path]:
    """Write every scene file; return their paths."""
    SCENE_DIR.mkdir(parents=True, exist_ok=True)
    paths = []
    for seed in SCENE_SEEDS:
        for motion in MOTIONS:
            path = SCENE_DIR / f'clutter_{seed}_{motion}.yaml'
            text = ('# Agreement scene (DDS trial vs in-process evaluate), written by\n'
                    '# `python -m bench.agreement --write-scenes`; do not edit by hand.\n')
            text += yaml.safe_dump(scene_dict(seed, motion), sort_keys=False,
                                   default_flow_style=None, width=95)
            path.write_text(text, encoding='utf-8')
            load_scenario(path)  # the loader's checks: starts and landmarks free, ...
            paths.append(path)
    return paths


def scene_paths() -> list[Path]:
    """Return the scene files in a stable order."""
    return sorted(SCENE_DIR.glob('*.yaml'))


def in_process(path: Path, strategy: str, seed: int, duration_s: float,
               perception: str) -> float:
    """Return the visible fraction of the in-process trial (``evaluate``'s engine)."""
    sc = load_scenario(path)
    spec = TrialSpec(strategy, scenario_behaviour(sc), sc, seed, duration_s=duration_s,
                     perception=perception)
    return run_trial(spec).visible_fraction


def over_dds(path: Path, strategy: str, seed: int, duration_s: float,
             domain_id: Optional[int] = None, timeout_s: float = 600.0) -> dict:
    """
    Run ``run_trial`` (every node a process) and return its summary.json.

    ``domain_id``: the ROS_DOMAIN_ID (default: run_trial's random one in 1..101; give
    one of your own on a shared machine, or another trial's messages end up in the bag).
    """
    with tempfile.TemporaryDirectory(prefix='agreement_') as tmp:
        out = Path(tmp) / 'trial'
        cmd = [sys.executable, '-m', 'tracker_planner.commands.run_trial', '--scenario',
               str(path), '--strategy', strategy, '--duration', str(duration_s), '--seed',
               str(seed), '--out', str(out), '--no-plot']
        if domain_id is not None:
            cmd += ['--domain-id', str(domain_id)]
        done = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s)
        if done.returncode != 0:
            raise RuntimeError(f'run_trial failed ({done.returncode}): {done.stderr[-2000:]}')
        summary = json.loads((out / 'summary.json').read_text())
        # The bag runs on a few tenths of a second while the nodes stop: the same span
        # as the in-process trial is [0, duration].
        data = load_trial(out / 'bag', load_scenario(path))
        summary['visible_fraction_in_duration'] = visible_fraction(data, duration_s)
        return summary


def main(argv=None) -> int:
    """Run the comparison and print the table."""
    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    p.add_argument('--write-scenes', action='store_true', help='regenerate the scene files')
    p.add_argument('--repeats', type=int, default=2, help='DDS runs per trial (default 2)')
    p.add_argument('--duration', type=float, default=DURATION_S)
    p.add_argument('--seed', type=int, default=TRIAL_SEED)
    p.add_argument('--strategies', default=','.join(STRATEGIES))
    p.add_argument('--scenes', default='', help='comma-separated name filters')
    p.add_argument('--no-dds', action='store_true', help='in-process modes only')
    p.add_argument('--domain-id', type=int, default=None,
                   help='ROS_DOMAIN_ID of the DDS trials (default: a random one)')
    p.add_argument('--json', metavar='PATH', help='write every run as JSON')
    p.add_argument('--quick', action='store_true',
                   help='one scene (clutter_7010_evasive), chase, one DDS run of 10 s')
    args = p.parse_args(argv)
    if args.quick:
        args.scenes, args.strategies, args.repeats, args.duration = \
            'clutter_7010_evasive', 'chase', 1, 10.0
    if args.write_scenes:
        for path in write_scenes():
            print(f'wrote {path.relative_to(REPO)}')
        return 0
    paths = [q for q in scene_paths()
             if not args.scenes or any(f in q.stem for f in args.scenes.split(','))]
    rows = []
    for path in paths:
        for strategy in args.strategies.split(','):
            row = {'scene': path.stem, 'strategy': strategy, 'seed': args.seed,
                   'duration_s': args.duration}
            for mode in ('camera', 'ideal'):
                t0 = time.process_time()
                row[mode] = in_process(path, strategy, args.seed, args.duration, mode)
                row[f'{mode}_cpu_s'] = round(time.process_time() - t0, 2)
            row['dds'], row['load'], row['dds_latency_p95_ms'], row['dds_wall_s'] = \
                [], [], [], []
            for _ in range(0 if args.no_dds else args.repeats):
                summary = over_dds(path, strategy, args.seed, args.duration, args.domain_id)
                row['dds'].append(summary['visible_fraction_in_duration'])
                row.setdefault('dds_report', []).append(summary['visible_fraction'])
                row['load'].append(round(os.getloadavg()[0], 1))
                latency = summary.get('pipeline_latency_ms') or {}
                row['dds_latency_p95_ms'].append(latency.get('p95'))
                row['dds_wall_s'].append((summary.get('trial') or {}).get('wall_s'))
            rows.append(row)
            sys.stderr.write(f'{path.stem} {strategy}: dds {row["dds"]} camera '
                             f'{row["camera"]:.3f} ideal {row["ideal"]:.3f}\n')
    print(table(rows))
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1) + '\n', encoding='utf-8')
    return 0


def table(rows: list[dict]) -> str:
    """Return the markdown table: visible % per run and the DDS - camera differences."""
    head = ('| scene | strategy | DDS runs % | camera % | DDS - camera (points) | ideal % | '
            'load (1 min) |')
    lines = [head, '|---|---|---|---|---|---|---|']
    for r in rows:
        dds = ', '.join(f'{100 * v:.1f}' for v in r['dds']) or 'n/a'
        diff = ', '.join(f'{100 * (v - r["camera"]):+.1f}' for v in r['dds']) or 'n/a'
        load = ', '.join(f'{v:.1f}' for v in r['load']) or 'n/a'
        lines.append(f'| {r["scene"]} | {r["strategy"]} | {dds} | {100 * r["camera"]:.1f} | '
                     f'{diff} | {100 * r["ideal"]:.1f} | {load} |')
    diffs = [v - r['camera'] for r in rows for v in r['dds']]
    if diffs:
        mean = sum(diffs) / len(diffs)
        mean_abs = sum(abs(d) for d in diffs) / len(diffs)
        lines.append(f'\nDDS - camera over {len(diffs)} runs: mean {100 * mean:+.2f} points, '
                     f'mean |difference| {100 * mean_abs:.2f}, largest '
                     f'{100 * max(diffs, key=abs):+.1f}.')
    return '\n'.join(lines)


if __name__ == '__main__':
    sys.exit(main())
