"""
Fault injection into a running trial (no ROS here): a run_trial child, kills, figures.

``TrialProcess`` starts ``run_trial`` as a subprocess, collects its stderr lines with
their wall times and SIGKILLs one node's process by name. ``stop_delay_s`` turns
ground-truth speeds after a kill into the kill-to-stop delay, and ``distribution``
the delays of many kills into the figures docs/reliability.md gives. The ROS side
(following /clock, the ground truth, the goals and the decisions) is
``tracker_planner.nodes.trial_monitor.FaultWatcher``. Used by bench/kill_stop.py
and the system tests.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
import re
import signal
import subprocess
import sys
import threading
import time
from typing import Optional, Sequence

from tracker_planner.trial.processes import node_pids

#: The observer counts as stopped below this ground-truth speed (m/s).
STOPPED_MPS = 0.02


class TrialProcess:
    """A run_trial subprocess whose stderr lines are collected with their wall times."""

    def __init__(self, out: Path, *extra: str, duration_s: float = 90.0, rtf: float = 1.0,
                 domain_id: Optional[str] = None, bin_dir: Optional[Path] = None) -> None:
        bin_dir = bin_dir or Path(sys.executable).parent
        domain = domain_id if domain_id is not None else os.environ.get('ROS_DOMAIN_ID', '0')
        cmd = [str(bin_dir / 'run_trial'), '--out', str(out), '--duration', str(duration_s),
               '--real-time-factor', str(rtf), '--no-plot', '--domain-id', str(domain),
               *extra]
        self.proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                     text=True, cwd=str(Path(out).parent))
        self.lines: list[tuple[float, str]] = []
        self.stdout = ''
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        for line in self.proc.stderr:
            self.lines.append((time.time(), line.rstrip('\n')))

    def wait_line(self, pattern: str, timeout_s: float = 90.0, after: float = 0.0):
        """Wait for a stderr line matching ``pattern`` (regex); return (wall time, line)."""
        deadline = time.monotonic() + timeout_s
        rx = re.compile(pattern)
        while time.monotonic() < deadline:
            for t, line in list(self.lines):
                if t >= after and rx.search(line):
                    return t, line
            if self.proc.poll() is not None and not self._reader.is_alive():
                break
            time.sleep(0.05)
        raise AssertionError(f'no stderr line like {pattern!r}; got:\n' + self.text())

    def sim_progress_s(self) -> float:
        """Return the last simulated time the progress bar showed."""
        for _, line in reversed(self.lines):
            m = re.search(r'(\d+\.\d+)/\d+\.\d+ s sim', line)
            if m:
                return float(m.group(1))
        return 0.0

    def wait_sim(self, t_s: float, timeout_s: float = 90.0) -> None:
        """Wait until the progress bar has passed ``t_s`` simulated seconds."""
        deadline = time.monotonic() + timeout_s
        while self.sim_progress_s() < t_s:
            if self.proc.poll() is not None:
                raise AssertionError('run_trial ended early:\n' + self.text())
            if time.monotonic() >= deadline:
                raise AssertionError('the trial does not progress:\n' + self.text())
            time.sleep(0.05)

    def child_pids(self, name: str) -> list[int]:
        """
        Return the pids of this run_trial's children that run node ``name``.

        A node's own process, or the node_container that runs it among others
        (config/trial.yaml ``containers``).
        """
        return node_pids(self.proc.pid, name)

    def kill_node(self, name: str) -> tuple[int, int]:
        """
        SIGKILL the (single) process of node ``name``; return (pid, wall time ns).

        In a container, that kills the other nodes there too, as a crash would.
        """
        pids = self.child_pids(name)
        if len(pids) != 1:
            raise AssertionError(f'{name}: processes {pids}')
        t_ns = time.time_ns()
        os.kill(pids[0], signal.SIGKILL)
        return pids[0], t_ns

    def finish(self, timeout_s: float = 90.0) -> int:
        """Wait for run_trial to end; return its exit code."""
        out = threading.Thread(target=lambda: setattr(self, 'stdout', self.proc.stdout.read()),
                               daemon=True)
        out.start()
        try:
            self.proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
            raise
        out.join(timeout=5.0)
        self._reader.join(timeout=5.0)
        return self.proc.returncode

    def stop(self) -> Optional[int]:
        """End run_trial (SIGINT: it stops its nodes in order); return its exit code."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
        try:
            return self.finish()
        except subprocess.TimeoutExpired:
            return None

    def text(self) -> str:
        """Return everything run_trial wrote on stderr so far."""
        return '\n'.join(line for _, line in self.lines)


#: Stopped means held below STOPPED_MPS at least this long (s, sim): a restarted node
#: may drive the observer again later (a restart takes > 1 s).
HOLD_S = 0.5


def stop_delay_s(speeds: Sequence[tuple[float, float]], t_kill_s: float,
                 hold_s: float = HOLD_S) -> tuple[float, float]:
    """
    Return (speed at the kill, delay from the kill until the observer is at rest and held).

    ``speeds`` are (sim time s, |speed| m/s) samples. The delay is to the first sample
    at or after the kill below STOPPED_MPS from which every sample for ``hold_s`` stays
    below it (the samples must reach that far); inf when there is none. Raises
    ValueError without samples after the kill.
    """
    window = sorted((t, v) for t, v in speeds if t >= t_kill_s)
    if not window:
        raise ValueError(f'no ground truth after {t_kill_s:.3f} s')
    v_kill = window[0][1]
    for k, (t, v) in enumerate(window):
        if v >= STOPPED_MPS:
            continue
        if window[-1][0] < t + hold_s:
            break  # not enough samples to see it held
        held = all(v2 < STOPPED_MPS for t2, v2 in window[k:] if t2 <= t + hold_s)
        if held:
            return v_kill, t - t_kill_s
    return v_kill, math.inf


def rest_s(speeds: Sequence[tuple[float, float]], t_kill_s: float) -> float:
    """Return the delay from the kill to the first sample below STOPPED_MPS (inf: none)."""
    return next((t - t_kill_s for t, v in sorted(speeds) if t >= t_kill_s
                 and v < STOPPED_MPS), math.inf)


def moving_between(speeds: Sequence[tuple[float, float]], t0_s: float, t1_s: float) -> bool:
    """Return True when a sample in [t0_s, t1_s] is at or above STOPPED_MPS."""
    return any(t0_s <= t <= t1_s and v >= STOPPED_MPS for t, v in speeds)


def distribution(values: Sequence[float]) -> dict:
    """Return n, min, median, p95 (nearest rank) and max of ``values`` (nan when empty)."""
    xs = sorted(values)
    if not xs:
        return {'n': 0, 'min': math.nan, 'median': math.nan, 'p95': math.nan, 'max': math.nan}
    n = len(xs)
    median = xs[n // 2] if n % 2 else 0.5 * (xs[n // 2 - 1] + xs[n // 2])
    return {'n': n, 'min': xs[0], 'median': median,
            'p95': xs[min(n - 1, math.ceil(0.95 * n) - 1)], 'max': xs[-1]}


#: A kill waits until the observer drives at least this fast (m/s).
MOVING_MPS = 0.15
#: What each killed node sends first once restarted (FaultWatcher.sent keys).
OUTPUT_OF = {'planner_node': '/planner/goal', 'controller_node': '/observer/cmd_vel',
             'localizer_node': '/observer/pose'}


def kill_once(run: TrialProcess, watcher, victim: str, drive_timeout_s: float = 45.0) -> dict:
    """
    SIGKILL ``victim`` while the observer drives; return what followed (run_trial respawns).

    ``watcher`` is a ``FaultWatcher`` (tracker_planner.nodes.trial_monitor). The record:
    ``t_kill_s`` (sim time: the last /clock sim_node sent before the kill),
    ``v_kill_mps``, ``stop_s`` (``stop_delay_s``: at rest and held for HOLD_S),
    ``stop_wall_s`` (the same by sim_node's send times of the ground truth), ``rest_s``
    (to the first sample at rest) and ``held_to_budget`` (at rest from then until 0.5 s
    after the kill),
    ``respawn_seen_s``, ``acts_again_s`` (the restarted node's first message this
    watcher got, ``OUTPUT_OF``: an upper bound); for tracker_node also
    ``lost_decision_s`` (to the planner's first decision planned from the target as
    lost) and ``seen_before_restart`` (decisions planned from it as seen after that,
    within 1 s of the kill: before a restarted tracker could send). ``error`` instead
    when the observer did not drive (the tracker is killed without waiting: its death
    must not stop the observer anyway).
    """
    alive = (lambda: run.proc.poll() is None)
    driving = (lambda: watcher.speed_mps >= MOVING_MPS)
    if victim != 'tracker_node' and not watcher.spin_until(driving, drive_timeout_s, alive):
        return {'node': victim, 'error': f'the observer did not drive ({drive_timeout_s:g} s)'}
    n_decisions = len(watcher.decisions)
    old_pid, kill_ns = run.kill_node(victim)
    watcher.spin_until(lambda: any(p != old_pid for p in run.child_pids(victim)), 30.0,
                       alive=alive)
    new_wall_s = time.time()
    # the kill in sim time: wait for a /clock sent after it (the queue may lag behind)
    watcher.spin_until(lambda: bool(watcher.clock_pairs)
                       and watcher.clock_pairs[-1][0] > max(kill_ns * 1e-9, new_wall_s),
                       30.0, alive=alive)
    t_kill = watcher.sim_at_wall(kill_ns * 1e-9)
    t_new = watcher.sim_at_wall(new_wall_s)
    watcher.spin_until(lambda: watcher.clock_s >= t_kill + 2.0, 30.0, alive=alive)
    # (one publisher per topic: a message sent after the kill is the restarted node's)
    again = [t for t in watcher.sent.get(OUTPUT_OF.get(victim), ()) if t > kill_ns * 1e-9]
    acts_s = watcher.sim_at_wall(min(again)) if again else math.inf
    v_kill, delay = stop_delay_s(watcher.gt, t_kill)
    # The same in wall time (sim_node's send times): a loaded simulator catches up on
    # late ticks (up to 0.1 s of sim time each, the nodes' commands held meanwhile),
    # which the sim-time figure counts and a real robot would not have.
    _, delay_wall = stop_delay_s(watcher.gt_wall, kill_ns * 1e-9)
    rest = rest_s(watcher.gt, t_kill)
    out = {'node': victim, 't_kill_s': t_kill, 'kill_wall_s': kill_ns * 1e-9,
           'v_kill_mps': v_kill, 'stop_s': delay, 'stop_wall_s': delay_wall, 'rest_s': rest,
           # at rest from then until the 0.5 s budget ends (a restart may act later)
           'held_to_budget': not moving_between(watcher.gt, t_kill + rest, t_kill + 0.5),
           'respawn_seen_s': t_new - t_kill,
           # the samples the figure came from (sim s, m/s), for a second look
           'speeds': [(round(t, 3), round(v, 3)) for t, v in sorted(watcher.gt)
                      if t_kill - 0.2 <= t <= t_kill + 2.0],
           'acts_again_s': acts_s - t_kill}
    if victim == 'tracker_node':
        after = [(t, seen) for t, seen in watcher.decisions[n_decisions:] if t >= t_kill]
        lost = [t for t, seen in after if not seen]
        out['lost_decision_s'] = (lost[0] - t_kill) if lost else math.inf
        # once it knew (its first lost decision), never seen again before a restarted
        # tracker could send (a restart takes > 1 s)
        t_lost = lost[0] if lost else math.inf
        out['seen_before_restart'] = sum(1 for t, seen in after
                                         if seen and t_lost < t <= t_kill + 1.0)
    return out


def kill_round(out: Path, watcher, schedule: Sequence[str], duration_s: float = 300.0,
               domain_id: Optional[str] = None, report=None,
               extra: Sequence[str] = (), retries: int = 0,
               settle_s: float = 0.0) -> list[dict]:
    """
    Run one ``run_trial --respawn`` at real-time factor 1 and kill ``schedule``'s nodes in turn.

    Factor 1: the liveliness lease is wall-clock time. Returns the ``kill_once`` records
    (``report(record)`` is called on each; ``extra``: more run_trial arguments); the trial
    is stopped at the end. A kill that found the observer already at rest (it may slow
    down between the watcher's last sample and the kill) measures nothing: with
    ``retries`` it is repeated up to that many times, and its record is kept with
    ``void: True``. ``settle_s``: simulated seconds of the trial before the first kill.
    """
    run = TrialProcess(out, '--respawn', *extra, duration_s=duration_s, rtf=1.0,
                       domain_id=domain_id)
    records = []
    try:
        run.wait_line(r'all \d+ nodes are up', timeout_s=120.0)
        if settle_s > 0:
            watcher.spin_until(lambda: watcher.clock_s >= settle_s, 60.0,
                               alive=lambda: run.proc.poll() is None)
        for victim in schedule:
            if run.proc.poll() is not None:
                break
            for attempt in range(retries + 1):
                rec = kill_once(run, watcher, victim)
                still = 'error' not in rec and victim != 'tracker_node' \
                    and rec['v_kill_mps'] < STOPPED_MPS
                if still and attempt < retries:
                    rec['void'] = True
                records.append(rec)
                if report is not None:
                    report(rec)
                if not still or run.proc.poll() is not None:
                    break
    finally:
        run.stop()
    return records
