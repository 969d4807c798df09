"""
Benchmark of the offline DP: time and peak memory, C kernel vs numba and numpy.

Run as ``.venv/bin/python -m bench.offline_dp`` (``--quick`` skips the growth
series).  Prints a markdown table: wall and CPU seconds of each phase (CPU
time is what one core spent, which is what matters on a shared machine), the
peak memory of the planning itself, and the load average during the run.
The plain per-action numpy loop (``--kernel numpy``) is the baseline measured
in the same run; the C kernel's backup is also timed with its vectors capped
at 32 bytes (AVX2) and 16 bytes (SSE2/NEON) for machines without AVX-512.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time

from tracker_planner.resources import resolve_scenario


def _row(label: str, scenario: str, args: list[str]) -> dict:
    """Run one case in a fresh process (so its peak memory is its own) and summarise it."""
    exe = os.path.join(os.path.dirname(sys.executable), 'plan_offline')
    out = subprocess.run([exe, scenario, *args, '--json'], capture_output=True, text=True,
                         check=True)
    d = json.loads(out.stdout)
    return {'case': label, 'grid': f'{d["grid"][0]}x{d["grid"][1]}', 'actions': d['actions'],
            'stages': d['stages'], 'kernel': f'{d["kernel"]} {d["precision"]}',
            'dp_wall': d['seconds_dp'], 'dp_cpu': d['cpu_seconds_dp'],
            'vis_cpu': d['cpu_seconds_visibility'] + d['cpu_seconds_actions'],
            'extract_cpu': d['cpu_seconds_extract'],
            'total_wall': d['seconds_plan'], 'total_cpu': d['cpu_seconds_plan'],
            'peak_mb': d['peak_memory_mb'], 'loss': d['loss'],
            'lost': d['lost_stage_count']}


def _command(args: list[str]) -> dict:
    exe = os.path.join(os.path.dirname(sys.executable), 'plan_offline')
    t0 = time.perf_counter()
    c0 = os.times()
    out = subprocess.run([exe, *args, '--json'], capture_output=True, text=True, check=True)
    c1 = os.times()
    wall = time.perf_counter() - t0
    data = json.loads(out.stdout)
    cpu = (c1.children_user - c0.children_user) + (c1.children_system - c0.children_system)
    return {'wall': wall, 'cpu': cpu, 'inside_wall': data['seconds_total'],
            'plan_cpu': data['cpu_seconds_plan'], 'dp_cpu': data['cpu_seconds_dp'],
            'dp_wall': data['seconds_dp'], 'peak_mb': data['peak_memory_mb'],
            'max_rss_mb': data['max_rss_mb'], 'kernel': data['kernel'],
            'load': os.getloadavg()[0]}


def _vector_widths(fig2: str) -> list[tuple[int, float]]:
    """Return [(vector bytes, dp CPU s)] of fig2 H=0.25 M=32 in this process, per width cap."""
    from tracker_planner.geometry import kernels
    ckernel = kernels.require('c')
    if ckernel is None:
        return []
    vector_bytes = ckernel.vector_bytes
    from tracker_planner.offline.dp import OfflineConfig, plan_offline
    from tracker_planner.scenario import load_scenario
    scenario = load_scenario(fig2)
    config = OfflineConfig(resolution=0.25, headings=32)
    out = []
    try:
        for cap in (64, 32, 16):
            used = vector_bytes(cap)
            if out and used == out[-1][0]:
                continue
            out.append((used, plan_offline(scenario, config).seconds['cpu_seconds_dp']))
    finally:
        vector_bytes(64)
    return out


def main() -> int:
    """Run the benchmark and print the markdown table."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    p.add_argument('--quick', action='store_true', help='only the two fig2 headline cases')
    p.add_argument('--repeat', type=int, default=5,
                   help='runs of the whole fig2 H=0.25 command (default 5)')
    args = p.parse_args()
    fig2 = str(resolve_scenario('fig2'))
    load0 = os.getloadavg()[0]
    rows = []
    for h, m in ((1.0, 16), (0.25, 32)):
        for kern, prec in (('c', 'float32'), ('c', 'float64'), ('numba', 'float32'),
                           ('numpy', 'float64')):
            rows.append(_row(f'fig2 H={h:g} M={m}', fig2, [
                '--resolution', str(h), '--headings', str(m), '--kernel', kern,
                '--precision', prec]))
            sys.stderr.write(f'{rows[-1]}\n')
    if not args.quick:
        for h in (1.0, 0.5, 0.25):
            rows.append(_row(f'cells: H={h:g}', fig2, ['--resolution', str(h)]))
        with tempfile.TemporaryDirectory() as tmp:
            for k in (26, 52, 105):
                path = os.path.join(tmp, f'fig2_k{k}.yaml')
                with open(fig2, encoding='utf-8') as src, open(path, 'w') as dst:
                    dst.write(src.read().replace('stages: 105', f'stages: {k}'))
                rows.append(_row(f'stages: K={k}', path, ['--resolution', '0.5']))
        for m in (8, 16, 32, 64):
            rows.append(_row(f'actions: M={m}', fig2, ['--resolution', '0.5', '--headings',
                                                       str(m)]))
    widths = _vector_widths(fig2)
    cmds = [_command([fig2, '--resolution', '0.25', '--headings', '32'])
            for _ in range(max(1, args.repeat))]
    load1 = os.getloadavg()[0]
    print('| case | grid | actions | stages | kernel | dp wall s | dp CPU s | vis+masks CPU s |'
          ' extract CPU s | plan wall s | plan CPU s | peak MB | loss | lost |')
    print('|---|---|---|---|---|---|---|---|---|---|---|---|---|---|')
    for r in rows:
        print(f'| {r["case"]} | {r["grid"]} | {r["actions"]} | {r["stages"]} | {r["kernel"]} | '
              f'{r["dp_wall"]:.3f} | {r["dp_cpu"]:.3f} | {r["vis_cpu"]:.3f} | '
              f'{r["extract_cpu"]:.3f} | {r["total_wall"]:.3f} | {r["total_cpu"]:.3f} | '
              f'{r["peak_mb"]:.1f} | {r["loss"]:g} | {r["lost"]} |')
    print()
    if widths:
        print('C backup of fig2 H=0.25 M=32 by vector width (dp CPU s, in one process): '
              + ', '.join(f'{b} bytes {t:.3f}' for b, t in widths) + '.')
        print()
    print(f'Whole command `plan_offline fig2 --resolution 0.25 --headings 32 --json` '
          f'({cmds[0]["kernel"]} kernel), {len(cmds)} runs, process start to exit:')
    print()
    print('| run | wall s | CPU s | planning CPU s | dp CPU s | dp wall s | planning peak MB |'
          ' max RSS MB | load (1 min) |')
    print('|---|---|---|---|---|---|---|---|---|')
    for i, c in enumerate(cmds, start=1):
        print(f'| {i} | {c["wall"]:.2f} | {c["cpu"]:.2f} | {c["plan_cpu"]:.2f} | '
              f'{c["dp_cpu"]:.3f} | {c["dp_wall"]:.3f} | {c["peak_mb"]:.1f} | '
              f'{c["max_rss_mb"]:.0f} | {c["load"]:.1f} |')
    med = {key: statistics.median(c[key] for c in cmds) for key in ('wall', 'cpu', 'dp_cpu')}
    print()
    print(f'Median: {med["wall"]:.2f} s wall, {med["cpu"]:.2f} s CPU, dp {med["dp_cpu"]:.3f} s '
          'CPU.')
    print(f'Load average (1 min) {load0:.1f} at start, {load1:.1f} at end, on 2 cores.')
    return 0


if __name__ == '__main__':
    sys.exit(main())
