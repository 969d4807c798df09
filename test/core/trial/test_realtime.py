"""Real-time decisions of a trial: spawn priorities, all-or-nothing SCHED_RR, launch prefixes."""

import os
import sys
import time

import pytest
from tracker_planner.trial import realtime, supervisor
from tracker_planner.trial.realtime import (launch_prefix, RESPAWN_BOOST, set_chain_realtime,
                                            spawn_priority, SpawnPriority)
from tracker_planner.trial.wiring import load_trial_config

SETTINGS = {'scenario_path': '/x/easy.yaml', 'seed': 4, 'real_time_factor': 1.0,
            'strategy': 'chase', 'domain_id': 7, 'realtime': True}


@pytest.mark.parametrize('nice, rt, restarts, realtime_on, expected', [
    (5, 0, 0, False, SpawnPriority(5, 0, 0)),
    (0, 12, 0, False, SpawnPriority(0, 0, 0)),          # chain node, first start: normal
    (0, 12, 1, True, SpawnPriority(0, 12, RESPAWN_BOOST)),  # restarted chain node: RR
    (10, 0, 2, True, SpawnPriority(10, 0, RESPAWN_BOOST)),  # restarted: boosted niceness
])
def test_spawn_priority(nice, rt, restarts, realtime_on, expected):
    assert spawn_priority(nice, rt, restarts, realtime_on) == expected


def test_chain_gets_realtime_all_or_nothing():
    chain = [('/a', 1, 11), ('/b', 2, 12), ('/c', 3, 13)]
    calls, reset = [], []

    def set_rt(pid, priority):
        calls.append((pid, priority))
        return 'Operation not permitted' if pid == 3 else None
    assert set_chain_realtime(chain, set_rt, reset.append) == ('/c', 'Operation not permitted')
    assert calls == [(1, 11), (2, 12), (3, 13)] and reset == [1, 2]
    calls.clear()
    reset.clear()
    assert set_chain_realtime(chain[:2], set_rt, reset.append) is None
    assert calls == [(1, 11), (2, 12)] and reset == []


@pytest.mark.parametrize('nice, rt, realtime_on, expected', [
    (0, 12, True, 'chrt -r 12'), (0, 12, False, None), (10, 0, True, 'nice -n 10'),
    (5, 0, False, 'nice -n 5'), (0, 0, True, None),
])
def test_launch_prefix(nice, rt, realtime_on, expected):
    assert launch_prefix(nice, rt, realtime_on) == expected


class _Proc:
    def __init__(self, pid):
        self.pid = pid

    def poll(self):
        return None


def test_refused_realtime_warns_once_and_leaves_nodes_normal(tmp_path, monkeypatch, capsys):
    """Without CAP_SYS_NICE: one warning naming the node and the reason, nothing half-done."""
    cfg = load_trial_config()
    trial = supervisor.Trial(SETTINGS, cfg['nodes'], tmp_path, respawn=False)
    for i, child in enumerate(trial.children):
        child.proc = _Proc(1000 + i)
    chain = [c for c in trial.children if c.spec.rt_priority]
    calls, reset = [], []
    refuse_at = chain[2].proc.pid

    def fake_set(pid, priority):
        calls.append(pid)
        return 'Operation not permitted' if pid == refuse_at else None
    monkeypatch.setattr(realtime, 'set_realtime', fake_set)
    monkeypatch.setattr(realtime, 'set_normal', reset.append)
    trial.apply_realtime(trial.children)
    err = capsys.readouterr().err
    assert err.count('warning: no real-time scheduling') == 1
    assert f'{chain[2].spec.fqn}: Operation not permitted' in err
    assert reset == [c.proc.pid for c in chain[:2]] and calls[-1] == refuse_at
    assert trial.realtime is False
    trial.apply_realtime(trial.children)  # refused once: not tried again
    assert calls[-1] == refuse_at and len(calls) == 3


def test_permitted_realtime_names_every_chain_node(tmp_path, monkeypatch, capsys):
    cfg = load_trial_config()
    trial = supervisor.Trial(SETTINGS, cfg['nodes'], tmp_path, respawn=False)
    for i, child in enumerate(trial.children):
        child.proc = _Proc(1000 + i)
    got = {}
    monkeypatch.setattr(realtime, 'set_realtime', lambda pid, prio: got.update({pid: prio}))
    trial.apply_realtime(trial.children)
    chain = {c.proc.pid: c.spec.rt_priority for c in trial.children if c.spec.rt_priority}
    assert got == chain and len(chain) >= 5 and trial.realtime
    err = capsys.readouterr().err
    assert 'SCHED_RR for ' in err and '/localizer_node (11)' in err and '/sim_node (10)' in err


def test_no_realtime_setting_touches_nothing(tmp_path, monkeypatch):
    cfg = load_trial_config()
    trial = supervisor.Trial({**SETTINGS, 'realtime': False}, cfg['nodes'], tmp_path, False)
    for i, child in enumerate(trial.children):
        child.proc = _Proc(1000 + i)
    monkeypatch.setattr(realtime, 'set_realtime', lambda *a: pytest.fail('called'))
    trial.apply_realtime(trial.children)


def test_spawn_priority_sets_the_autogroup_unless_told_not_to():
    assert spawn_priority(10, 0, 0, False).group
    assert not spawn_priority(10, 0, 0, False, group=False).group


def _autogroup(pid):
    try:
        with open(f'/proc/{pid}/autogroup', encoding='utf-8') as stream:
            return stream.read().strip()
    except OSError:
        return None


@pytest.mark.parametrize('group', [True, False])
def test_a_niced_child_niceness_reaches_its_session_autogroup(group):
    """Under autogroup scheduling a session's nice is what weighs against other sessions."""
    import subprocess
    priority = SpawnPriority(nice=7, group=group)
    child = subprocess.Popen(['sleep', '30'], start_new_session=True,
                             preexec_fn=lambda: realtime.apply_in_child(priority))
    try:
        with open(f'/proc/{child.pid}/stat', encoding='utf-8') as stream:
            nice = int(stream.read().rsplit(')', 1)[1].split()[16])
        assert nice == 7
        text = _autogroup(child.pid)
        if text is None:  # a kernel without autogroup: nothing to set
            assert not realtime.set_autogroup_nice(7, child.pid)
        else:
            assert text.endswith(' nice 7' if group else ' nice 0'), text
            realtime.renice(child.pid, 9, group=group)
            assert _autogroup(child.pid).endswith(' nice 9' if group else ' nice 0')
    finally:
        child.kill()
        child.wait()


def test_only_chain_nodes_get_the_short_slice():
    assert spawn_priority(0, 12, 0, False, slice_ns=300_000).slice_ns == 300_000
    assert spawn_priority(10, 0, 0, False, slice_ns=300_000).slice_ns == 0


def test_a_chain_child_runs_with_its_short_slice_on_every_thread():
    """sched_setattr's slice request needs no privilege (Linux >= 6.12) and is inherited."""
    import subprocess
    # Whether this kernel takes a slice request (on this test's own thread: the default).
    probe = realtime.set_slice(0, 0, os.getpriority(os.PRIO_PROCESS, 0))
    priority = SpawnPriority(nice=3, slice_ns=400_000)
    code = ('import threading, time; threading.Thread(target=time.sleep, args=(30,)).start(); '
            'time.sleep(30)')
    child = subprocess.Popen([sys.executable, '-c', code], start_new_session=True,
                             preexec_fn=lambda: realtime.apply_in_child(priority))
    try:
        deadline = time.monotonic() + 10.0
        while len(realtime.thread_ids(child.pid)) < 2 and time.monotonic() < deadline:
            time.sleep(0.02)
        tids = realtime.thread_ids(child.pid)
        assert len(tids) >= 2
        if probe is not None:  # no sched_setattr here: nothing changes, and it says why
            assert realtime.set_process_slice(child.pid, 400_000) == probe
            return
        assert [realtime.get_slice(t) for t in tids] == [400_000] * len(tids)
        assert realtime.set_process_slice(child.pid, 250_000) is None
        assert [realtime.get_slice(t) for t in tids] == [250_000] * len(tids)
        # The niceness is kept.
        with open(f'/proc/{child.pid}/stat', encoding='utf-8') as stream:
            assert int(stream.read().rsplit(')', 1)[1].split()[16]) == 3
    finally:
        child.kill()
        child.wait()
