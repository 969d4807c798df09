"""
Real-time scheduling of a trial's node processes (Linux).

The image -> cmd_vel chain (trial.yaml ``rt_priority`` > 0) runs under
SCHED_RR, set on every thread once the graph is up (after the start-up
imports: a busy real-time start-up would take the CPU from everything else),
or at spawn for a restarted node. The other nodes get a niceness. Without
CAP_SYS_NICE or an rtprio rlimit the system refuses SCHED_RR: then nothing is
left half-done and the caller warns once. A restarted node gets a niceness
boost for a while, so it catches up on a busy machine.

Every node runs in its own session, and with autogroup scheduling (Linux
``kernel.sched_autogroup_enabled``, on by default in most desktop and many
server kernels) each session is a scheduling group of its own: a thread's
niceness then weighs only against the threads of its group, i.e. not at all.
So the niceness is also written to the group (``/proc/<pid>/autogroup``);
raising it needs no privilege.

Without SCHED_RR, the chain can still ask for a short time slice (Linux >=
6.12, EEVDF: ``sched_setattr`` with ``sched_runtime`` on SCHED_OTHER, no
privilege needed): a task with a shorter slice gets an earlier virtual
deadline, so on waking it is picked, or preempts, ahead of tasks with the
default slice, without getting a larger share of the CPU. Set at spawn
(inherited by every thread the node starts) for the ``rt_priority`` nodes.
"""

from __future__ import annotations

import ctypes
from dataclasses import dataclass
import os
import platform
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
    #: Also set the niceness of the session's autogroup (see the module docstring).
    group: bool = True
    #: EEVDF slice request (ns) on the normal scheduler, 0 for the default slice.
    slice_ns: int = 0


def spawn_priority(nice: int, rt_priority: int, restarts: int,
                   realtime: bool, group: bool = True, slice_ns: int = 0) -> SpawnPriority:
    """
    Decide a child's scheduling at spawn.

    ``realtime``: start it under SCHED_RR at ``rt_priority`` (a restarted
    chain node while SCHED_RR is permitted). A restarted node (``restarts`` >
    0) starts RESPAWN_BOOST niceness steps ahead of its peers, so it resumes
    quickly on a busy machine; the supervisor renices it back after
    RESPAWN_BOOST_S. ``group``: set the autogroup's niceness too.
    ``slice_ns``: the short slice of a chain node (``rt_priority`` > 0).
    """
    return SpawnPriority(nice=int(nice), rt_priority=int(rt_priority) if realtime else 0,
                         boost=RESPAWN_BOOST if restarts else 0, group=bool(group),
                         slice_ns=int(slice_ns) if rt_priority else 0)


class _SchedAttr(ctypes.Structure):
    """``struct sched_attr`` of sched_setattr(2)."""

    _fields_ = [('size', ctypes.c_uint32), ('policy', ctypes.c_uint32),
                ('flags', ctypes.c_uint64), ('nice', ctypes.c_int32),
                ('priority', ctypes.c_uint32), ('runtime', ctypes.c_uint64),
                ('deadline', ctypes.c_uint64), ('period', ctypes.c_uint64),
                ('util_min', ctypes.c_uint32), ('util_max', ctypes.c_uint32)]


#: (sched_setattr, sched_getattr) system call numbers by machine.
_SCHED_ATTR_CALLS = {'x86_64': (314, 315), 'aarch64': (274, 275)}


def _load_libc():
    """Return libc (loaded in the parent, never after fork) or None."""
    try:
        return ctypes.CDLL('libc.so.6', use_errno=True)
    except OSError:
        return None


_LIBC = _load_libc() if platform.system() == 'Linux' else None
_CALLS = _SCHED_ATTR_CALLS.get(platform.machine())


def set_slice(tid: int, slice_ns: int, nice: int) -> Optional[str]:
    """
    Put thread ``tid`` (0: the caller) on SCHED_OTHER at ``nice`` with slice ``slice_ns``.

    ``slice_ns`` 0 restores the default slice; the kernel clamps it to
    [0.1, 100] ms. Returns None, or why not (no such system call: an older
    kernel or another machine). Only plain system calls (safe after fork).
    """
    if _LIBC is None or _CALLS is None:
        return 'sched_setattr is not available here'
    attr = _SchedAttr(size=ctypes.sizeof(_SchedAttr), policy=os.SCHED_OTHER, nice=int(nice),
                      runtime=int(slice_ns))
    if _LIBC.syscall(_CALLS[0], int(tid), ctypes.byref(attr), 0) != 0:
        return os.strerror(ctypes.get_errno())
    return None


def get_slice(tid: int) -> Optional[int]:
    """Return the slice request (ns) of thread ``tid`` on the normal scheduler, or None."""
    if _LIBC is None or _CALLS is None:
        return None
    attr = _SchedAttr()
    if _LIBC.syscall(_CALLS[1], int(tid), ctypes.byref(attr), ctypes.sizeof(attr), 0) != 0:
        return None
    return int(attr.runtime) if attr.policy == os.SCHED_OTHER else None


def set_process_slice(pid: int, slice_ns: int) -> Optional[str]:
    """Give every thread of process ``pid`` the slice ``slice_ns``, keeping its niceness."""
    try:
        tids = thread_ids(pid)
    except OSError as exc:
        return f'cannot list its threads ({exc.strerror})'
    for tid in tids:
        try:
            nice = os.getpriority(os.PRIO_PROCESS, tid)
        except OSError:
            continue  # the thread ended meanwhile
        problem = set_slice(tid, slice_ns, nice)
        if problem:
            return problem
    return None


def set_autogroup_nice(nice: int, pid: object = 'self') -> bool:
    """
    Set the niceness of the autogroup of process ``pid`` (its session's group).

    Returns False where there is none (no autogroup scheduling) or it is
    refused (a lower niceness without CAP_SYS_NICE). Only plain system calls.
    """
    try:
        fd = os.open(f'/proc/{pid}/autogroup', os.O_WRONLY)
    except OSError:
        return False
    try:
        os.write(fd, str(int(nice)).encode())
        return True
    except OSError:
        return False
    finally:
        os.close(fd)


def apply_in_child(priority: SpawnPriority) -> None:
    """
    Apply ``priority`` to the calling process (a child between fork and exec).

    SCHED_RR when asked and permitted; else the boosted niceness, or the plain
    niceness when a negative one is refused, on the process and on its
    session's autogroup (the child is a session leader). Only plain system
    calls here.
    """
    if priority.rt_priority:
        try:
            os.sched_setscheduler(0, os.SCHED_RR, os.sched_param(priority.rt_priority))
            os.nice(priority.nice)
            if priority.group:
                set_autogroup_nice(priority.nice)
            return
        except OSError:
            pass
    try:
        os.nice(priority.nice - priority.boost)
        boosted = priority.nice - priority.boost
    except OSError:
        os.nice(priority.nice)
        boosted = priority.nice
    if priority.group and not set_autogroup_nice(boosted):
        set_autogroup_nice(priority.nice)
    if priority.slice_ns:
        set_slice(0, priority.slice_ns, os.getpriority(os.PRIO_PROCESS, 0))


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


def renice(pid: int, nice: int, group: bool = True) -> None:
    """Set the niceness of every thread of process ``pid`` (and of its autogroup)."""
    try:
        tids = thread_ids(pid)
    except OSError:
        tids = [pid]
    for tid in tids:
        try:
            os.setpriority(os.PRIO_PROCESS, tid, nice)
        except OSError:
            pass
    if group:
        set_autogroup_nice(nice, pid)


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
