"""
Long run: a long simulated trial; resident memory per node and topic rates over time.

Starts ``run_trial`` (every node its own process) for ``--duration`` simulated
seconds at ``--real-time-factor``, joins its ROS domain with a raw, counting
subscriber, and meanwhile samples every node process's resident memory
(``VmRSS`` in /proc) every ``--sample-s`` wall seconds. It reports, per node,
the RSS after warm-up (10% of the run) and at the end, and the growth; per
topic, the message rate in each simulated minute, first full window against
the last. ``--probe`` runs short trials at decreasing real-time factors and
reports which ones hold (achieved >= 90% of requested).

Run: ``.venv/bin/python -m bench.long_run --duration 1800 --real-time-factor 1``
(``--json PATH`` writes the figures).
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
import random
import re
import signal
import subprocess
import sys
import tempfile
import time

from tracker_planner.trial import processes

TOPICS = ('/clock', '/observer/odom', '/target/odom', '/observer/ground_truth',
          '/target/ground_truth', '/observer/camera/image_raw', '/observer/camera/scan',
          '/observer/drive/cmd_vel', '/target/drive/cmd_vel', '/observer/cmd_vel',
          '/target/cmd_vel', '/observer/pose', '/target/estimate', '/target/detected',
          '/planner/goal', '/planner/plan', '/planner/score', '/gui/markers')
BIN = Path(sys.executable).parent


def _children(ppid: int) -> dict[str, int]:
    """Return {node label: pid} of run_trial's node processes."""
    out = {}
    for pid, argv in processes.child_commands(ppid):
        text = [a.decode(errors='replace') for a in argv]
        mod = next((a for a in text if a.startswith('tracker_planner.nodes.')), None)
        if mod is None:
            continue
        ns = next((a.split(':=', 1)[1] for a in text if a.startswith('__ns:=')), '/')
        label = (ns.strip('/') + '/' if ns.strip('/') else '') + mod.rsplit('.', 1)[1]
        out[label] = pid
    return out


def _rss_kib(pid: int) -> int | None:
    try:
        with open(f'/proc/{pid}/status', encoding='utf-8') as f:
            for line in f:
                if line.startswith('VmRSS:'):
                    return int(line.split()[1])
    except OSError:
        return None
    return None


class Counter:
    """A node in the trial's domain counting raw messages per simulated-time window."""

    def __init__(self, window_s: float) -> None:
        import rclpy
        from rclpy.node import Node
        from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
        from rosgraph_msgs.msg import Clock
        self.rclpy = rclpy
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx)
        self.node = Node('long_run_counter', context=self.ctx)
        self.window_s = window_s
        self.clock_s = None
        self.counts: dict[str, dict[int, int]] = {t: {} for t in TOPICS}
        qos = QoSProfile(depth=100, history=HistoryPolicy.KEEP_LAST,
                         reliability=ReliabilityPolicy.BEST_EFFORT)
        self.node.create_subscription(Clock, '/clock', self._on_clock, qos)
        self._subs_pending = set(TOPICS) - {'/clock'}
        self._qos = qos
        from rclpy.executors import SingleThreadedExecutor
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)

    def _on_clock(self, msg) -> None:
        self.clock_s = msg.clock.sec + msg.clock.nanosec * 1e-9
        self._count('/clock')

    def _count(self, topic: str) -> None:
        if self.clock_s is None:
            return
        k = int(self.clock_s // self.window_s)
        bins = self.counts[topic]
        bins[k] = bins.get(k, 0) + 1

    def subscribe_new(self) -> None:
        """Subscribe (raw) to the topics that have appeared in the graph."""
        import importlib
        known = dict(self.node.get_topic_names_and_types())
        for topic in list(self._subs_pending):
            if topic not in known:
                continue
            pkg, _, name = known[topic][0].split('/')
            cls = getattr(importlib.import_module(f'{pkg}.msg'), name)
            self.node.create_subscription(cls, topic, lambda _m, t=topic: self._count(t),
                                          self._qos, raw=True)
            self._subs_pending.discard(topic)

    def spin_for(self, seconds: float) -> None:
        """Process callbacks for about ``seconds``."""
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.05)

    def close(self) -> None:
        """Destroy the node and shut the context down."""
        self.executor.shutdown()
        self.node.destroy_node()
        self.rclpy.try_shutdown(context=self.ctx)


def run(duration_s: float, rtf: float, sample_s: float = 10.0, window_s: float = 60.0,
        out_dir: str | None = None, quiet: bool = False) -> dict:
    """Run one trial and return the memory and rate figures."""
    domain = random.SystemRandom().randint(120, 200)
    os.environ['ROS_DOMAIN_ID'] = str(domain)
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    base = Path(out_dir or tempfile.mkdtemp(prefix='long_run_'))
    out = base / f'trial_{int(duration_s)}s_x{rtf:g}'
    cmd = [str(BIN / 'run_trial'), '--out', str(out), '--duration', str(duration_s),
           '--real-time-factor', str(rtf), '--domain-id', str(domain), '--no-plot']
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    counter = Counter(window_s)
    rss: dict[str, list[tuple[float, float, int]]] = {}
    t0 = time.monotonic()
    next_sample = t0
    try:
        while proc.poll() is None:
            counter.spin_for(0.5)
            counter.subscribe_new()
            now = time.monotonic()
            if now >= next_sample:
                next_sample = now + sample_s
                sim = counter.clock_s or 0.0
                for label, pid in _children(proc.pid).items():
                    kib = _rss_kib(pid)
                    if kib is not None:
                        rss.setdefault(label, []).append((now - t0, sim, kib))
                if not quiet:
                    sys.stderr.write(f'long_run: {now - t0:7.1f} s wall, {sim:7.1f} s sim, '
                                     f'x{sim / max(now - t0, 1e-9):.2f}\n')
    except KeyboardInterrupt:
        proc.send_signal(signal.SIGINT)
    finally:
        stdout, stderr = proc.communicate(timeout=120)
        counter.close()
    wall_s = time.monotonic() - t0
    return _figures(duration_s, rtf, wall_s, rss, counter, window_s, proc.returncode,
                    stderr, out)


def _figures(duration_s, rtf, wall_s, rss, counter, window_s, code, stderr, out) -> dict:
    warm = 0.1 * duration_s
    mem = {}
    for label, samples in sorted(rss.items()):
        after = [s for s in samples if s[1] >= warm] or samples
        first, last = after[0][2], after[-1][2]
        mem[label] = {'series_mib': [round(x[2] / 1024, 1) for x in samples],
                      'rss_warm_mib': round(first / 1024, 1), 'rss_end_mib': round(last / 1024, 1),
                      'rss_max_mib': round(max(s[2] for s in after) / 1024, 1),
                      'growth_pct': round(100.0 * (last - first) / max(first, 1), 1),
                      'samples': len(samples)}
    rates = {}
    n_windows = int(duration_s // window_s)
    for topic, bins in counter.counts.items():
        full = [bins.get(k, 0) / window_s for k in range(1, n_windows)]
        if not full or not any(full):
            continue
        rates[topic] = {'series_hz': [round(v, 2) for v in full],
                        'first_hz': round(full[0], 2), 'last_hz': round(full[-1], 2),
                        'min_hz': round(min(full), 2), 'max_hz': round(max(full), 2),
                        'last_over_first': round(full[-1] / full[0], 3) if full[0] else None}
    m = re.findall(r'x(\d+\.\d+)\s*$', stderr, re.M)
    return {'duration_s': duration_s, 'requested_rtf': rtf, 'wall_s': round(wall_s, 1),
            'achieved_rtf': round(duration_s / wall_s, 3), 'run_trial_exit': code,
            'last_progress_rtf': float(m[-1]) if m else None, 'memory': mem, 'rates': rates,
            'windows': n_windows, 'window_s': window_s, 'out': str(out),
            'failure_lines': [ln for ln in stderr.splitlines() if 'died' in ln or 'error' in ln]}


def print_figures(fig: dict) -> None:
    """Print the memory and rate tables."""
    print(f'{fig["duration_s"]:g} s simulated at x{fig["requested_rtf"]:g} requested, '
          f'x{fig["achieved_rtf"]:.2f} achieved ({fig["wall_s"]:g} s wall incl. start/stop), '
          f'run_trial exit {fig["run_trial_exit"]}')
    print(f'{"node":28} {"RSS warm MiB":>12} {"end MiB":>8} {"max MiB":>8} {"growth":>7}')
    for label, m in fig['memory'].items():
        print(f'{label:28} {m["rss_warm_mib"]:12.1f} {m["rss_end_mib"]:8.1f} '
              f'{m["rss_max_mib"]:8.1f} {m["growth_pct"]:6.1f}%')
    print(f'{"topic":28} {"first Hz":>9} {"last Hz":>8} {"min Hz":>8} {"last/first":>10}')
    for topic, r in fig['rates'].items():
        ratio = '-' if r['last_over_first'] is None else f'{r["last_over_first"]:.3f}'
        print(f'{topic:28} {r["first_hz"]:9.2f} {r["last_hz"]:8.2f} {r["min_hz"]:8.2f} '
              f'{ratio:>10}')
    for line in fig['failure_lines']:
        print('  run_trial:', line)


def main(argv=None) -> int:
    """Parse arguments; run the long trial (or the real-time-factor probe)."""
    p = argparse.ArgumentParser(prog='long_run', description=__doc__.split('\n')[1])
    p.add_argument('--duration', type=float, default=1800.0)
    p.add_argument('--real-time-factor', type=float, default=1.0)
    p.add_argument('--sample-s', type=float, default=10.0)
    p.add_argument('--window-s', type=float, default=60.0)
    p.add_argument('--probe', action='store_true',
                   help='short runs at x4, x3, x2, x1.5, x1: which real-time factors hold')
    p.add_argument('--json', default=None)
    p.add_argument('--out', default=None, help='folder for the trial outputs')
    p.add_argument('--quick', action='store_true',
                   help='a 40 s trial sampled every 2 s, 10 s windows (a smoke run)')
    args = p.parse_args(argv)
    if args.quick:
        args.duration, args.sample_s, args.window_s = 40.0, 2.0, 10.0
    if args.probe:
        results = []
        for rtf in (4.0, 3.0, 2.0, 1.5, 1.0):
            fig = run(60.0 * rtf, rtf, sample_s=5.0, window_s=10.0, out_dir=args.out,
                      quiet=True)
            held = fig['last_progress_rtf'] is not None and \
                fig['last_progress_rtf'] >= 0.9 * rtf
            results.append({'rtf': rtf, 'last_progress_rtf': fig['last_progress_rtf'],
                            'held': held})
            print(f'x{rtf:g}: progress bar shows x{fig["last_progress_rtf"]} -> '
                  f'{"holds" if held else "does not hold"}', flush=True)
            if held:
                break
        fig = {'probe': results}
    else:
        fig = run(args.duration, args.real_time_factor, args.sample_s, args.window_s,
                  args.out)
        print_figures(fig)
    if args.json:
        with open(args.json, 'w', encoding='utf-8') as f:
            json.dump(fig, f, indent=2)
    return 0


if __name__ == '__main__':
    sys.exit(main())
