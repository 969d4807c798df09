"""
The node processes of a trial: start, signal, stop in order, and measure (Linux /proc).

Every node runs in its own session (so a terminal's Ctrl-C reaches only the
supervisor, which stops them in order) and gets SIGTERM when the supervisor
dies, even by SIGKILL: no node is ever left behind.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import os
from pathlib import Path
import signal
import subprocess
import sys
import time
from typing import Callable, Optional

from tracker_planner.errors import InputError
from tracker_planner.trial.realtime import apply_in_child, RESPAWN_BOOST_S, spawn_priority
from tracker_planner.trial.wiring import CONTAINER_EXECUTABLE, ProcessSpec, split_container_args


def _load_libc():
    """Return libc through ctypes (loaded in the parent, never after fork), or None."""
    try:
        import ctypes
        return ctypes.CDLL('libc.so.6', use_errno=True)
    except (OSError, ImportError):
        return None


_LIBC = _load_libc() if sys.platform.startswith('linux') else None


def die_with_parent() -> None:
    """
    In the child before exec: get SIGTERM when the parent dies (Linux prctl).

    Only a plain system call runs here (fork in a threaded parent).
    """
    if _LIBC is not None:
        _LIBC.prctl(1, 15, 0, 0, 0)  # PR_SET_PDEATHSIG, SIGTERM


@dataclass
class Child:
    """A node (or container) process: its command, its log file and its restarts."""

    spec: ProcessSpec
    cmd: list[str]
    log_path: Path
    #: The command of a restart (spec.restart_params on top); None: cmd.
    restart_cmd: Optional[list[str]] = None
    proc: Optional[subprocess.Popen] = None
    restarts: int = 0
    reported: bool = False
    pids: list[int] = field(default_factory=list)
    boost_until: float = 0.0

    def start(self, env: dict, realtime: bool = False, group_nice: bool = True,
              slice_ns: int = 0) -> None:
        """
        Start (or restart) the process in its own session, logging to its file.

        ``realtime``: start it under SCHED_RR at ``spec.rt_priority`` (a
        restarted chain node; failing that, its niceness, boosted while young).
        ``group_nice``: set the niceness on its session's autogroup too.
        ``slice_ns``: the short EEVDF slice of a chain node (0: the default).
        """
        priority = spawn_priority(self.spec.nice, self.spec.rt_priority, self.restarts,
                                  realtime, group_nice, slice_ns)
        self.boost_until = time.monotonic() + RESPAWN_BOOST_S if priority.boost else 0.0

        def preexec() -> None:
            die_with_parent()
            apply_in_child(priority)
        cmd = self.restart_cmd if self.restarts and self.restart_cmd else self.cmd
        with open(self.log_path, 'ab') as log:
            self.proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=log,
                                         stderr=subprocess.STDOUT, env=env,
                                         start_new_session=True, preexec_fn=preexec)
        self.pids.append(self.proc.pid)

    def alive(self) -> bool:
        """Return True while the process runs."""
        return self.proc is not None and self.proc.poll() is None

    def signal(self, sig: int) -> None:
        """Send sig to the process group (the node and anything it started)."""
        if self.proc is None:
            return
        try:
            os.killpg(self.proc.pid, sig)
        except (ProcessLookupError, PermissionError):
            pass

    def log_tail(self, lines: int = 3) -> str:
        """Return the last lines of the node's log, on one line."""
        try:
            text = self.log_path.read_text(encoding='utf-8', errors='replace')
        except OSError:
            return ''
        tail = [ln.strip() for ln in text.strip().splitlines()[-lines:]]
        return ' | '.join(t for t in tail if t)


def stop_group(group: list[Child], timeout_s: float, say: Callable[[str], None]) -> None:
    """
    Stop the processes of ``group``: SIGINT, then SIGTERM, then SIGKILL.

    Waits up to ``timeout_s`` after each signal, naming the ones still
    running; finally kills each process group and reaps it.
    """
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
        alive = [c for c in group if c.alive()]
        if not alive:
            break
        if sig != signal.SIGINT:
            say(f'{", ".join(c.spec.fqn for c in alive)} still running; sending '
                f'{signal.Signals(sig).name}')
        for child in alive:
            child.signal(sig)
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline and any(c.alive() for c in alive):
            time.sleep(0.05)
    for child in group:
        if child.proc is not None:
            child.signal(signal.SIGKILL)  # the group: nothing left behind
            try:
                child.proc.wait(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                say(f'{child.spec.fqn} (pid {child.proc.pid}) did not exit')


def _schedstat(pid: int) -> dict[str, float]:
    """Sum /proc/<pid>/task/*/schedstat: on-CPU s, run-queue wait s, timeslices."""
    oncpu = wait = slices = 0
    try:
        tasks = os.listdir(f'/proc/{pid}/task')
    except OSError:
        return {}
    for tid in tasks:
        try:
            with open(f'/proc/{pid}/task/{tid}/schedstat', encoding='utf-8') as stream:
                a, b, c = stream.read().split()[:3]
        except (OSError, ValueError):
            continue
        oncpu, wait, slices = oncpu + int(a), wait + int(b), slices + int(c)
    return {'oncpu_s': round(oncpu * 1e-9, 3), 'runq_wait_s': round(wait * 1e-9, 3),
            'slices': slices}


def usage(children: list[Child]) -> dict[str, dict[str, float]]:
    """
    Return CPU use of each running node (from /proc), keyed by its fqn.

    ``cpu_s`` (user + system) and ``rss_mb`` from /proc/<pid>/stat; from
    /proc/<pid>/schedstat (all threads of the process): ``oncpu_s``,
    ``runq_wait_s`` (time runnable but waiting for a CPU) and ``slices``
    (times it was scheduled in). Missing files leave keys out.
    """
    out = {}
    tick = os.sysconf('SC_CLK_TCK') if hasattr(os, 'sysconf') else 100
    page_mb = (os.sysconf('SC_PAGE_SIZE') if hasattr(os, 'sysconf') else 4096) / 2**20
    for child in children:
        if not child.alive():
            continue
        pid = child.proc.pid
        try:
            with open(f'/proc/{pid}/stat', encoding='utf-8') as stream:
                fields = stream.read().rsplit(')', 1)[1].split()
        except (OSError, IndexError):
            continue
        row = {'cpu_s': round((int(fields[11]) + int(fields[12])) / tick, 2),
               'rss_mb': round(int(fields[21]) * page_mb, 1), 'nice': int(fields[16]),
               'rt_priority': int(fields[37]) if len(fields) > 37 else 0, 'pid': pid}
        row.update(_schedstat(pid))
        out[child.spec.fqn] = row
    return out


def run_phase_usage(start: dict, end: dict) -> dict[str, dict[str, float]]:
    """
    Return per-node CPU figures of the simulated run only (``end - start``).

    Per node: ``cpu_s``, ``oncpu_s``, ``runq_wait_s``, ``slices`` and
    ``wait_per_slice_ms`` (mean run-queue wait each time it got a CPU: what a
    wake-up costs in waiting); nodes missing in either snapshot are left out.
    """
    out = {}
    for fqn, b in end.items():
        a = start.get(fqn)
        if a is None or a.get('pid') != b.get('pid'):  # absent, or restarted meanwhile
            continue
        row = {k: round(b[k] - a[k], 3) for k in ('cpu_s', 'oncpu_s', 'runq_wait_s', 'slices')
               if k in a and k in b}
        if row.get('slices'):
            row['wait_per_slice_ms'] = round(1e3 * row['runq_wait_s'] / row['slices'], 3)
        out[fqn] = row
    return out


def start_wall_s(pid: int) -> float:
    """
    Return when process ``pid`` started, on the wall clock (s; nan if it is gone).

    From /proc/<pid>/stat starttime (CLOCK_BOOTTIME ticks, 1/CLK_TCK
    resolution), comparable with DDS source timestamps (wall clock).
    """
    try:
        with open(f'/proc/{pid}/stat', encoding='utf-8') as stream:
            ticks = int(stream.read().rsplit(')', 1)[1].split()[19])
    except (OSError, IndexError, ValueError):
        return float('nan')
    age_s = time.clock_gettime(time.CLOCK_BOOTTIME) - ticks / os.sysconf('SC_CLK_TCK')
    return time.time() - age_s


def _runs_node(argv: list[bytes], name: str) -> bool:
    """Return True when a command line runs node ``name``, alone or in a node_container."""
    if f'tracker_planner.nodes.{name}'.encode() in argv:
        return True
    module = f'tracker_planner.nodes.{CONTAINER_EXECUTABLE}'.encode()
    if module not in argv:
        return False
    args = [a.decode(errors='replace') for a in argv[argv.index(module) + 1:] if a]
    try:
        segments, _ = split_container_args(args)
    except InputError:
        return False
    return any(node == name for node, _ in segments)


def child_commands(parent_pid: int) -> list[tuple[int, list[bytes]]]:
    """Return ``(pid, argv)`` of every live child of ``parent_pid``, from /proc."""
    out = []
    for entry in os.listdir('/proc'):
        if not entry.isdigit():
            continue
        try:
            with open(f'/proc/{entry}/stat', encoding='utf-8') as stream:
                ppid = int(stream.read().rsplit(')', 1)[1].split()[1])
            if ppid != parent_pid:
                continue
            with open(f'/proc/{entry}/cmdline', 'rb') as stream:
                argv = stream.read().split(b'\0')
        except (OSError, ValueError, IndexError):
            continue
        out.append((int(entry), argv))
    return out


def node_pids(parent_pid: int, name: str) -> list[int]:
    """
    Return the pids of ``parent_pid``'s children that run node ``name``.

    Its own process (``tracker_planner.nodes.<name>``), or the node_container
    that runs it among others (config/trial.yaml ``containers``).
    """
    return [pid for pid, argv in child_commands(parent_pid) if _runs_node(argv, name)]
