"""Real-time decisions of a trial: spawn priorities, all-or-nothing SCHED_RR, launch prefixes."""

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
    assert got == chain and len(chain) == 5 and trial.realtime
    err = capsys.readouterr().err
    assert 'SCHED_RR for /localizer_node (11)' in err and '/sim_node (10)' in err


def test_no_realtime_setting_touches_nothing(tmp_path, monkeypatch):
    cfg = load_trial_config()
    trial = supervisor.Trial({**SETTINGS, 'realtime': False}, cfg['nodes'], tmp_path, False)
    for i, child in enumerate(trial.children):
        child.proc = _Proc(1000 + i)
    monkeypatch.setattr(realtime, 'set_realtime', lambda *a: pytest.fail('called'))
    trial.apply_realtime(trial.children)
