"""The trial supervisor's start-up gate, with a fake graph monitor (no processes, no DDS)."""

import pytest
from tracker_planner.trial import supervisor
from tracker_planner.trial.wiring import load_trial_config, select_nodes

SETTINGS = {'scenario_path': '/x/easy.yaml', 'seed': 4, 'real_time_factor': 1.0,
            'strategy': 'chase', 'domain_id': 7, 'realtime': False, 'duration_s': 5.0,
            'startup_timeout_s': 0.3, 'first_clock_timeout_s': 0.3, 'stall_timeout_s': 1.0,
            'shutdown_timeout_s': 0.1}


class FakeMonitor:
    """The TrialMonitor calls the supervisor makes, over a node set the test controls."""

    def __init__(self, present=(), ready=()):
        self.present = set(present)
        self.ready_names = set(ready)
        self.status = {}
        self.clock_s = None
        self.set_calls = []

    def spin_once(self, timeout_s):
        pass

    def missing(self, expected):
        return [n for n in expected if n not in self.present]

    def ready(self, name):
        return name in self.ready_names

    def unrecorded_topics(self):
        return []

    def set_parameter(self, fqn, name, value, timeout_s, alive):
        self.set_calls.append((fqn, name, value))
        return None


class _Proc:
    returncode = None

    def __init__(self, pid):
        self.pid = pid

    def poll(self):
        return None


def _trial(tmp_path, only=None, skip=None):
    nodes = load_trial_config()['nodes']
    local = select_nodes(nodes, only, skip)
    remote = [n for n in nodes if n not in local]
    trial = supervisor.Trial(SETTINGS, local, tmp_path, respawn=False, remote=remote)
    for i, child in enumerate(trial.children):
        child.proc = _Proc(1000 + i)
    return trial, local, remote


def test_a_share_waits_for_the_nodes_of_the_other_hosts(tmp_path):
    trial, local, remote = _trial(tmp_path, only=['sim_node', 'driver_node'])
    assert [c.spec.fqn for c in trial.children] == [n.fqn for n in local]
    trial.monitor = FakeMonitor(present=[n.fqn for n in local])
    assert not trial.wait_for_graph(trial.children)
    assert 'nodes not in the graph after 0.3 s: /recorder_node' in trial.failure
    assert '/planner_node' in trial.failure and 'run on another host' in trial.failure
    trial.monitor.present |= {n.fqn for n in remote}
    assert trial.wait_for_graph(trial.children)


def test_the_host_with_sim_node_starts_the_clock(tmp_path):
    trial, _, _ = _trial(tmp_path, only=['sim_node'])
    trial.monitor = FakeMonitor()
    assert trial.start_clock() and trial.monitor.set_calls == [('/sim_node', 'start_paused',
                                                                False)]
    other, _, _ = _trial(tmp_path, skip=['sim_node'])
    other.monitor = FakeMonitor()
    assert other.start_clock() and other.monitor.set_calls == []


def test_remote_ready_statuses_are_waited_for(tmp_path, capsys):
    trial, _, _ = _trial(tmp_path, skip=['planner_node'])
    trial.monitor = FakeMonitor(ready=[])
    assert trial.wait_for_ready(trial.children)  # times out with a warning, starts anyway
    assert 'not ready after 0.3 s: /planner_node (planner_node: start-up' in \
        capsys.readouterr().err
    trial.monitor = FakeMonitor(ready=['planner_node: start-up'])
    assert trial.wait_for_ready(trial.children)
    assert capsys.readouterr().err == ''


def test_the_whole_table_on_one_host_waits_for_nothing_else(tmp_path):
    trial, local, remote = _trial(tmp_path)
    assert remote == [] and len(trial.children) == len(local) == 11
    trial.monitor = FakeMonitor(present=[n.fqn for n in local])
    assert trial.wait_for_graph(trial.children)
    assert trial.env['ROS_DOMAIN_ID'] == '7'
    assert trial.env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'


def test_discovery_range():
    assert supervisor.trial_env(3, 'subnet')['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'SUBNET'
    with pytest.raises(ValueError):
        supervisor.trial_env(3, 'everywhere')


CHAIN = ['/localizer_node', '/tracker_node', '/planner_node', '/controller_node']


class _Dead(_Proc):
    returncode = -9

    def poll(self):
        return self.returncode


def _container_trial(tmp_path, respawn=False):
    nodes = load_trial_config()['nodes']
    trial = supervisor.Trial({**SETTINGS, 'containers': True}, nodes, tmp_path,
                             respawn=respawn)
    for i, child in enumerate(trial.children):
        child.proc = _Proc(1000 + i)
    (chain,) = [c for c in trial.children if c.spec.container]
    return trial, nodes, chain


def test_containers_start_the_chain_as_one_process(tmp_path):
    trial, nodes, chain = _container_trial(tmp_path)
    assert len(trial.children) == len(nodes) - len(CHAIN) + 1
    assert trial.node_count == len(nodes)
    assert [n.fqn for n in chain.spec.nodes] == CHAIN
    assert chain.cmd[2] == 'tracker_planner.nodes.node_container'
    assert chain.log_path == tmp_path / 'logs' / 'chain_container.log'
    for name in ('localizer_node', 'tracker_node', 'planner_node', 'controller_node'):
        assert chain.cmd.count(name) == 1 and f'__node:={name}' in chain.cmd
    # A restart passes the planner's restart_params to the planner only.
    restart = chain.restart_cmd
    assert restart.count('preload_kernels:=false') == 1
    planner_at = restart.index('planner_node')
    assert planner_at < restart.index('preload_kernels:=false') < \
        restart.index('controller_node')
    assert 'preload_kernels:=false' not in chain.cmd
    without = supervisor.Trial({**SETTINGS, 'containers': False}, nodes, tmp_path, False)
    assert [c.spec.fqn for c in without.children] == [n.fqn for n in nodes]


def test_the_graph_wait_looks_for_every_node_of_a_container(tmp_path):
    trial, nodes, _ = _container_trial(tmp_path)
    present = {n.fqn for n in nodes} - {'/tracker_node'}
    trial.monitor = FakeMonitor(present=present)
    assert not trial.wait_for_graph(trial.children)
    assert 'nodes not in the graph after 0.3 s: /tracker_node' in trial.failure
    trial.monitor.present.add('/tracker_node')
    assert trial.wait_for_graph(trial.children)
    trial.monitor = FakeMonitor(ready=[])
    assert trial.wait_for_ready(trial.children)  # warns with the planner's own name


def test_a_dead_container_respawns_with_all_its_nodes(tmp_path, capsys, monkeypatch):
    trial, _, chain = _container_trial(tmp_path, respawn=True)
    chain.proc = _Dead(chain.proc.pid)
    started = []
    monkeypatch.setattr(type(chain), 'start',
                        lambda self, env, **kw: started.append(self))
    assert trial.check_children()
    assert started == [chain] and chain.restarts == 1
    err = capsys.readouterr().err
    assert ('chain_container (' + ', '.join(CHAIN) + ') died (exit code -9); respawning '
            'all its 4 nodes (restart 1)') in err
