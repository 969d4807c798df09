"""
Real-time scheduling of a trial's node processes (Linux).

The image -> cmd_vel chain (trial.yaml ``rt_priority`` > 0) runs under
SCHED_RR, set on every thread once the graph is up (after the start-up
imports: a busy real-time start-up would take the CPU from everything else),
or at spawn for a restarted node. The other nodes get a niceness. Without
CAP_SYS_NICE or an rtprio rlimit the system refuses SCHED_RR: then nothing is
left half-done and the caller warns once. A restarted node gets a niceness
boost for a while, so it catches up on a busy machine.
"""

from __future__ import annotations

from dataclasses import dataclass
import os
from typing import Callable, Optional, Sequence

#: Niceness steps a restarted node gets ahead of its configured value, and for how long (s).
RESPAWN_BOOST = 5
RESPAWN_BOOST_S = 10.0


@dataclass(frozen=True)
class SpawnPriority:
    """How a child process schedules itself before exec."""

    #: Niceness to add (``os.nice``).
    nice: int
    #: SCHED_RR priority, 0: the normal scheduler.
    rt_priority: int = 0
    #: Niceness steps subtracted from ``nice`` (needs CAP_SYS_NICE; else none).
    boost: int = 0


def spawn_priority(nice: int, rt_priority: int, restarts: int,
                   realtime: bool) -> SpawnPriority:
    """
    Decide a child's scheduling at spawn.

    ``realtime``: start it under SCHED_RR at ``rt_priority`` (a restarted
    chain node while SCHED_RR is permitted). A restarted node (``restarts`` >
    0) starts RESPAWN_BOOST niceness steps ahead of its peers, so it resumes
    quickly on a busy machine; the supervisor renices it back after
    RESPAWN_BOOST_S.
    """
    return SpawnPriority(nice=int(nice), rt_priority=int(rt_priority) if realtime else 0,
                         boost=RESPAWN_BOOST if restarts else 0)


def apply_in_child(priority: SpawnPriority) -> None:
    """
    Apply ``priority`` to the calling process (a child between fork and exec).

    SCHED_RR when asked and permitted; else the boosted niceness, or the plain
    niceness when a negative one is refused. Only plain system calls here.
    """
    if priority.rt_priority:
        try:
            os.sched_setscheduler(0, os.SCHED_RR, os.sched_param(priority.rt_priority))
            os.nice(priority.nice)
            return
        except OSError:
            pass
    try:
        os.nice(priority.nice - priority.boost)
    except OSError:
        os.nice(priority.nice)


def thread_ids(pid: int) -> list[int]:
    """Return the thread ids of process ``pid`` (raises OSError when it is gone)."""
    return [int(t) for t in os.listdir(f'/proc/{pid}/task')]


def set_normal(pid: int) -> None:
    """Put every thread of process ``pid`` back under SCHED_OTHER."""
    try:
        tids = thread_ids(pid)
    except OSError:
        return
    for tid in tids:
        try:
            os.sched_setscheduler(tid, os.SCHED_OTHER, os.sched_param(0))
        except OSError:
            pass


def renice(pid: int, nice: int) -> None:
    """Set the niceness of every thread of process ``pid`` (Linux: nice is per thread)."""
    try:
        tids = thread_ids(pid)
    except OSError:
        tids = [pid]
    for tid in tids:
        try:
            os.setpriority(os.PRIO_PROCESS, tid, nice)
        except OSError:
            pass


def set_realtime(pid: int, priority: int) -> Optional[str]:
    """
    Put every thread of process ``pid`` under SCHED_RR at ``priority``.

    Linux schedules threads: the executor's and the DDS receive threads all
    need it (threads started later inherit it). Returns None, or the reason it
    could not (e.g. no CAP_SYS_NICE), leaving the process as it was.
    """
    try:
        tids = thread_ids(pid)
    except OSError as exc:
        return f'cannot list its threads ({exc.strerror})'
    for tid in tids:
        try:
            os.sched_setscheduler(tid, os.SCHED_RR, os.sched_param(priority))
        except ProcessLookupError:
            continue  # the thread ended meanwhile
        except OSError as exc:
            set_normal(pid)  # all or nothing
            return exc.strerror or str(exc)
    return None


def set_chain_realtime(chain: Sequence[tuple[str, int, int]],
                       set_rt: Optional[Callable[[int, int], Optional[str]]] = None,
                       reset: Optional[Callable[[int], None]] = None
                       ) -> Optional[tuple[str, str]]:
    """
    Give every ``(name, pid, priority)`` of the chain SCHED_RR, or none of them.

    Returns None when all got it; else ``(name, reason)`` of the first
    refusal, after putting the ones before it back on the normal scheduler.
    ``set_rt`` and ``reset`` default to :func:`set_realtime` and
    :func:`set_normal`.
    """
    set_rt = set_rt or set_realtime
    reset = reset or set_normal
    for i, (name, pid, priority) in enumerate(chain):
        problem = set_rt(pid, priority)
        if problem:
            for _, done, _ in chain[:i]:
                reset(done)
            return name, problem
    return None


def launch_prefix(nice: int, rt_priority: int, realtime: bool) -> Optional[str]:
    """
    Return the command prefix that gives a launched node its scheduling.

    ``chrt -r <rt_priority>`` for a chain node when ``realtime`` (launched
    nodes get it from the start: there is no supervisor to switch later),
    ``nice -n <nice>`` for a niced node, else None.
    """
    if realtime and rt_priority:
        return f'chrt -r {int(rt_priority)}'
    if nice:
        return f'nice -n {int(nice)}'
    return None
