"""
Benchmark of the offline DP (issue 3): time and peak memory, numba kernel vs numpy baseline.

Run as ``.venv/bin/python -m bench.offline_dp`` (``--quick`` skips the growth
series).  Prints a markdown table: wall and CPU seconds of each phase (CPU
time is what one core spent, which is what matters on a shared machine), the
peak memory of the planning itself, and the load average during the run.
"""

from __future__ import annotations

import argparse
import json
import os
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
            'plan_cpu': data['cpu_seconds_plan'], 'jit_cpu': data['cpu_seconds_jit'],
            'peak_mb': data['peak_memory_mb'], 'max_rss_mb': data['max_rss_mb']}


def main() -> int:
    """Run the benchmark and print the markdown table."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    p.add_argument('--quick', action='store_true', help='only the two fig2 headline cases')
    args = p.parse_args()
    fig2 = str(resolve_scenario('fig2'))
    load0 = os.getloadavg()[0]
    rows = []
    for h, m in ((1.0, 16), (0.25, 32)):
        for kern, prec in (('numba', 'float32'), ('numba', 'float64'), ('numpy', 'float64')):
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
    cmd = _command([fig2, '--resolution', '0.25', '--headings', '32'])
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
    print(f'Whole command `plan_offline fig2 --resolution 0.25 --headings 32 --json`: '
          f'{cmd["wall"]:.2f} s wall, {cmd["cpu"]:.2f} s CPU in all (interpreter, imports, '
          f'numba cache load {cmd["jit_cpu"]:.2f} s CPU, planning {cmd["plan_cpu"]:.2f} s CPU; '
          f'{cmd["inside_wall"]:.2f} s wall inside main), planning '
          f'peak {cmd["peak_mb"]:.1f} MB, process max RSS {cmd["max_rss_mb"]:.0f} MB.')
    print(f'Load average (1 min) {load0:.1f} at start, {load1:.1f} at end, on 2 cores.')
    return 0


if __name__ == '__main__':
    sys.exit(main())
