"""
Run every benchmark of bench/ in its quick mode; print and keep their figures.

    .venv/bin/python -m bench.run_all [--out DIR] [--only a,b] [--timeout S]

(``make bench``.) Each module ``bench/<name>.py`` runs as ``python -m
bench.<name> --quick``, one after the other, from the repository root; every
benchmark offers ``--quick``, a short run of the same measurement (fewer
sizes, seeds or seconds), so the whole set takes a few minutes. The figures
each one prints go to stdout and to ``DIR/<name>.md`` (its progress and errors
to ``DIR/<name>.log``); ``DIR/run_all.json`` holds each one's exit code and
wall time, with the machine's CPU count and load. Quick figures are for a
smoke check: docs/benchmarks.md quotes the full runs, on a quiet machine.
The exit code is 1 when a benchmark failed or timed out.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
import subprocess
import sys
import time

REPO = Path(__file__).resolve().parent.parent
SELF = Path(__file__).stem


def benchmarks() -> list[str]:
    """Return the benchmark module names of bench/, sorted (this runner left out)."""
    return sorted(p.stem for p in (REPO / 'bench').glob('*.py')
                  if p.stem not in ('__init__', SELF))


def run_one(name: str, out: Path, timeout_s: float) -> dict:
    """Run ``bench.<name> --quick``; write its output files; return its record."""
    cmd = [sys.executable, '-m', f'bench.{name}', '--quick']
    load0 = os.getloadavg()[0]
    t0 = time.monotonic()
    try:
        res = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=timeout_s)
        code, stdout, stderr = res.returncode, res.stdout, res.stderr
    except subprocess.TimeoutExpired as exc:
        code = None
        stdout = exc.stdout.decode() if isinstance(exc.stdout, bytes) else (exc.stdout or '')
        stderr = (exc.stderr.decode() if isinstance(exc.stderr, bytes) else (exc.stderr or '')) \
            + f'\nbench.run_all: timed out after {timeout_s:g} s\n'
    wall_s = time.monotonic() - t0
    (out / f'{name}.md').write_text(stdout, encoding='utf-8')
    (out / f'{name}.log').write_text(stderr, encoding='utf-8')
    return {'name': name, 'command': ' '.join(['python'] + cmd[1:]), 'exit_code': code,
            'wall_s': round(wall_s, 1), 'load_before': round(load0, 2),
            'load_after': round(os.getloadavg()[0], 2)}


def main(argv=None) -> int:
    """Run the benchmarks; return 0 when every one succeeded."""
    p = argparse.ArgumentParser(prog='bench.run_all', description=__doc__.split('\n')[1])
    p.add_argument('--out', default='bench_out', metavar='DIR',
                   help='folder for the figures (default bench_out)')
    p.add_argument('--only', default=None, metavar='LIST',
                   help='comma-separated benchmark names (default: all of bench/)')
    p.add_argument('--timeout', type=float, default=300.0, metavar='S',
                   help='wall seconds allowed per benchmark (default 300)')
    args = p.parse_args(argv)
    names = benchmarks()
    if args.only:
        chosen = [n.strip() for n in args.only.split(',') if n.strip()]
        unknown = sorted(set(chosen) - set(names))
        if unknown:
            p.error(f'--only: unknown benchmark {", ".join(unknown)} '
                    f'(known: {", ".join(names)})')
        names = [n for n in names if n in chosen]
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.monotonic()
    records = []
    for i, name in enumerate(names, 1):
        sys.stderr.write(f'bench.run_all: [{i}/{len(names)}] bench.{name} --quick ...\n')
        sys.stderr.flush()
        rec = run_one(name, out, args.timeout)
        records.append(rec)
        status = 'ok' if rec['exit_code'] == 0 else (
            'timed out' if rec['exit_code'] is None else f'exit code {rec["exit_code"]}')
        print(f'\n## bench.{name} --quick ({status}, {rec["wall_s"]:.1f} s wall, load '
              f'{rec["load_before"]:.1f}-{rec["load_after"]:.1f})\n', flush=True)
        print((out / f'{name}.md').read_text(encoding='utf-8').rstrip() or '(no output)')
        if rec['exit_code'] != 0:
            tail = (out / f'{name}.log').read_text(encoding='utf-8').strip().splitlines()[-5:]
            print('\n'.join(['', 'stderr (last lines):'] + tail))
        sys.stdout.flush()
    failed = [r['name'] for r in records if r['exit_code'] != 0]
    total_s = time.monotonic() - t0
    summary = {'date_utc': time.strftime('%Y-%m-%d %H:%M', time.gmtime()),
               'cpus': os.cpu_count(), 'total_wall_s': round(total_s, 1),
               'failed': failed, 'benchmarks': records}
    (out / 'run_all.json').write_text(json.dumps(summary, indent=2) + '\n', encoding='utf-8')
    print(f'\nbench.run_all: {len(records) - len(failed)}/{len(records)} benchmarks ok in '
          f'{total_s:.0f} s wall' + (f'; failed: {", ".join(failed)}' if failed else '')
          + f'; figures in {out}/')
    return 1 if failed else 0


if __name__ == '__main__':
    sys.exit(main())
