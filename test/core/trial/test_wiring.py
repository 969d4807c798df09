"""The node wiring of a trial: one table for run_trial's commands and the launch file."""

import os
import sys

from conftest import REPO
import pytest
from tracker_planner.errors import InputError
from tracker_planner.trial.wiring import (container_command, launch_entries,
                                          launch_node_kwargs, load_trial_config, node_command,
                                          node_wiring, NodeSpec, process_command,
                                          process_table, select_nodes, split_container_args)
import yaml

SETTINGS = {'scenario_path': '/x/easy.yaml', 'seed': 4, 'real_time_factor': 2.0,
            'strategy': 'chase'}


def _wirings(tmp_path):
    cfg = load_trial_config()
    return {n.fqn: node_wiring(n, SETTINGS, tmp_path / 'bag', tmp_path / 'calibration.yaml')
            for n in cfg['nodes']}


def test_node_commands_follow_the_node_table(tmp_path):
    cmds = {fqn: node_command(w) for fqn, w in _wirings(tmp_path).items()}
    assert len(cmds) == 11 and '/observer/driver_node' in cmds and '/target/driver_node' in cmds
    for fqn, cmd in cmds.items():
        name = fqn.rsplit('/', 1)[1]
        assert cmd[:3] == [sys.executable, '-m', f'tracker_planner.nodes.{name}']
        assert f'__node:={name}' in cmd and 'scenario:=/x/easy.yaml' in cmd
        assert cmd[cmd.index('--params-file') + 1].endswith(f'config/{name}.yaml')
        assert ('use_sim_time:=true' in cmd) == (name != 'sim_node')
    assert '__ns:=/observer' in cmds['/observer/driver_node']
    assert 'real_time_factor:=2.0' in cmds['/sim_node'] and 'seed:=4' in cmds['/sim_node']
    assert 'strategy:=chase' in cmds['/planner_node']
    assert f'bag_path:={tmp_path / "bag"}' in cmds['/recorder_node']
    # calibration_node's spin override from trial.yaml reaches the command.
    assert 'spin:=false' in cmds['/calibration_node']


def test_sim_starts_paused_and_calibration_writes_into_the_trial(tmp_path):
    wirings = _wirings(tmp_path)
    assert wirings['/sim_node'].overrides['start_paused'] is True
    assert 'start_paused:=true' in node_command(wirings['/sim_node'])
    assert wirings['/calibration_node'].overrides['output_path'] == \
        str(tmp_path / 'calibration.yaml')
    assert all('start_paused' not in w.overrides for f, w in wirings.items() if f != '/sim_node')


def test_trial_settings_win_over_the_table_params(tmp_path):
    cfg = load_trial_config()
    spec = next(n for n in cfg['nodes'] if n.name == 'planner_node')
    spec = type(spec)(**{**spec.__dict__, 'params': {'strategy': 'nope', 'x_m': 1.5}})
    wiring = node_wiring(spec, SETTINGS, tmp_path / 'bag', tmp_path / 'c.yaml')
    assert wiring.overrides['strategy'] == 'chase' and wiring.overrides['x_m'] == 1.5
    assert 'x_m:=1.5' in node_command(wiring)
    restart = wiring.with_overrides(spec.restart_params)
    assert 'preload_kernels:=false' in node_command(restart)
    assert 'preload_kernels' not in wiring.overrides


def test_launch_kwargs_carry_the_same_parameters_as_the_command(tmp_path):
    for fqn, wiring in _wirings(tmp_path).items():
        kwargs = launch_node_kwargs(wiring, prefix='nice -n 3')
        assert kwargs['package'] == 'tracker_planner'
        assert kwargs['executable'] == kwargs['name'] == wiring.spec.name
        assert kwargs['namespace'] == wiring.spec.namespace and kwargs['prefix'] == 'nice -n 3'
        params_file, overrides = kwargs['parameters']
        cmd = node_command(wiring)
        assert params_file == cmd[cmd.index('--params-file') + 1]
        pairs = [cmd[i + 1] for i, a in enumerate(cmd) if a == '-p']
        assert [p.split(':=', 1)[0] for p in pairs] == list(overrides)
        assert overrides['use_sim_time'] == (wiring.spec.name != 'sim_node'), fqn


@pytest.mark.parametrize('only, skip, expected', [
    (['sim_node', 'driver_node'], None, ['/observer/driver_node', '/target/driver_node',
                                         '/sim_node']),
    (['/observer/driver_node'], None, ['/observer/driver_node']),
    (None, ['recorder_node', 'gui_node', '/target/driver_node'], None),
    (['driver_node'], ['/target/driver_node'], ['/observer/driver_node']),
])
def test_select_nodes(only, skip, expected):
    nodes = load_trial_config()['nodes']
    chosen = [n.fqn for n in select_nodes(nodes, only, skip)]
    if expected is None:
        expected = [n.fqn for n in nodes
                    if n.fqn not in ('/recorder_node', '/gui_node', '/target/driver_node')]
    assert chosen == expected


@pytest.mark.parametrize('only, skip, message', [
    (['sim_nod'], None, r'--nodes: unknown node sim_nod \(known: /recorder_node, '),
    (None, ['/observer/planner_node'], r'--skip-nodes: unknown node /observer/planner_node'),
    (['sim_node'], ['sim_node'], r'--nodes: no node left to start'),
])
def test_select_nodes_refuses_bad_lists(only, skip, message):
    with pytest.raises(InputError, match=message):
        select_nodes(load_trial_config()['nodes'], only, skip)


def test_rt_priority_out_of_range_is_refused(tmp_path):
    with open(os.path.join(REPO, 'config', 'trial.yaml'), encoding='utf-8') as stream:
        cfg = yaml.safe_load(stream)
    cfg['nodes'][0]['rt_priority'] = 120
    path = tmp_path / 'trial.yaml'
    path.write_text(yaml.safe_dump(cfg))
    with pytest.raises(InputError, match=r'trial\.yaml: nodes: /recorder_node: rt_priority '
                                         r'must be an integer in \[0, 99\]'):
        load_trial_config(str(path))


@pytest.mark.parametrize('text, message', [
    ('nodes: []\n', 'nodes: empty list'),
    ('nodes: [{name: sim_node, colour: red}]\n', 'cannot read the trial settings'),
    ('nodes: [\n', 'cannot read the trial settings'),
])
def test_bad_trial_config_names_the_file(tmp_path, text, message):
    path = tmp_path / 'trial.yaml'
    path.write_text(text)
    with pytest.raises(InputError, match=f'{path}: {message}'):
        load_trial_config(str(path))


CHAIN = ['/localizer_node', '/tracker_node', '/planner_node', '/controller_node']


def test_process_table_groups_the_chain_into_one_container():
    nodes = load_trial_config()['nodes']
    alone = process_table(nodes, containers=False)
    assert [p.fqn for p in alone] == [n.fqn for n in nodes]
    assert all(not p.container and len(p.nodes) == 1 for p in alone)
    grouped = process_table(nodes, containers=True)
    chain = [p for p in grouped if p.container]
    assert len(chain) == 1 and [n.fqn for n in chain[0].nodes] == CHAIN
    assert len(grouped) == len(nodes) - len(CHAIN) + 1
    # In table order, at the place of its first node; the rest keep their order.
    first = [n.fqn for n in nodes].index(CHAIN[0])
    assert grouped[first] is chain[0]
    assert [p.fqn for p in grouped if not p.container] == \
        [n.fqn for n in nodes if n.fqn not in CHAIN]
    proc = chain[0]
    assert proc.name == proc.fqn == proc.label == 'chain_container'
    assert proc.title == 'chain_container (' + ', '.join(CHAIN) + ')'
    by_fqn = {n.fqn: n for n in nodes}
    assert proc.rt_priority == max(by_fqn[f].rt_priority for f in CHAIN)
    assert proc.nice == min(by_fqn[f].nice for f in CHAIN)
    assert proc.ready_statuses == ['planner_node: start-up']
    assert not proc.critical and not proc.last
    assert proc.hosts('planner_node') and proc.hosts('/controller_node')
    assert not proc.hosts('sim_node')


def test_container_takes_the_most_demanding_scheduling_of_its_nodes():
    nodes = [NodeSpec('a_node', nice=3, rt_priority=0, container='c'),
             NodeSpec('b_node', nice=1, rt_priority=20, critical=True, container='c'),
             NodeSpec('x_node'),
             NodeSpec('c_node', nice=2, last=True, ready_status='c: ready', container='c')]
    procs = process_table(nodes, containers=True)
    assert [p.name for p in procs] == ['c_container', 'x_node']
    c = procs[0]
    assert (c.nice, c.rt_priority, c.critical, c.last) == (1, 20, True, True)
    assert c.ready_statuses == ['c: ready']


def test_container_command_holds_each_node_command_and_parses_back(tmp_path):
    wirings = _wirings(tmp_path)
    chain = [wirings[f] for f in CHAIN]
    cmd = container_command(chain)
    assert cmd[:3] == [sys.executable, '-m', 'tracker_planner.nodes.node_container']
    segments, global_args = split_container_args(cmd[3:])
    assert global_args == []
    assert [name for name, _ in segments] == [w.spec.name for w in chain]
    for (name, args), wiring in zip(segments, chain):
        # Exactly the arguments the node's own process would get.
        assert args == node_command(wiring)[3:]
    assert process_command(chain, container=True) == cmd
    assert process_command(chain[:1], container=False) == node_command(chain[0])
    with pytest.raises(ValueError):
        process_command(chain, container=False)


@pytest.mark.parametrize('argv, nodes, global_args', [
    (['a_node'], [('a_node', [])], []),
    (['a_node', 'b_node', '--ros-args', '-p', 'x:=1'],
     [('a_node', []), ('b_node', ['--ros-args', '-p', 'x:=1'])], []),
    (['a_node', '--ros-args', '-p', 'x:=1', '--', '--ros-args', '--log-level', 'warn'],
     [('a_node', ['--ros-args', '-p', 'x:=1'])], ['--ros-args', '--log-level', 'warn']),
])
def test_split_container_args(argv, nodes, global_args):
    assert split_container_args(argv) == (nodes, global_args)


@pytest.mark.parametrize('argv, message', [
    ([], 'no node to run'),
    (['--ros-args', '-p', 'x:=1'], r"argument 1: expected a node name .*got '--ros-args'"),
    (['a_node', '--', 'b_node'], r"argument 2: expected a node name .*got '--'"),
    (['tracker_planner.nodes.a_node'], 'argument 1: expected a node name'),
])
def test_split_container_args_refuses_bad_arguments(argv, message):
    with pytest.raises(InputError, match=message):
        split_container_args(argv)


def test_container_name_must_be_a_name(tmp_path):
    path = tmp_path / 'trial.yaml'
    path.write_text('nodes: [{name: sim_node, container: "a b"}]\n')
    with pytest.raises(InputError, match=r'nodes: /sim_node: container must be a name'):
        load_trial_config(str(path))


def test_launch_runs_a_container_as_one_node_container_action(tmp_path):
    from tracker_planner.resources import resolve_scenario
    values = {'scenario': 'default', 'bag': str(tmp_path / 'bag'), 'realtime': 'true'}
    plain = [kw for _, kw in launch_entries({**values, 'containers': 'false'})]
    grouped = [kw for _, kw in launch_entries({**values, 'containers': 'true'})]
    assert len(plain) - len(grouped) == len(CHAIN) - 1
    (container,) = [kw for kw in grouped if kw.get('executable') == 'node_container']
    assert 'name' not in container and 'namespace' not in container
    assert 'parameters' not in container
    assert container['exec_name'] == 'chain_container'
    assert container['prefix'] == 'chrt -r 14'
    segments, _ = split_container_args(container['arguments'])
    settings = {'scenario_path': str(resolve_scenario('default').resolve()),
                'seed': 0, 'strategy': load_trial_config()['strategy'],
                'real_time_factor': 1.0}
    by_fqn = {n.fqn: n for n in load_trial_config()['nodes']}
    for (name, args), fqn in zip(segments, CHAIN):
        wiring = node_wiring(by_fqn[fqn], {**settings, 'seed': load_trial_config()['seed'],
                                           'real_time_factor': load_trial_config()[
                                               'real_time_factor']},
                             tmp_path / 'bag', tmp_path / 'calibration.yaml')
        assert name == by_fqn[fqn].name and args == node_command(wiring)[3:]
    with pytest.raises(InputError, match='launch argument containers: expected true or false'):
        launch_entries({**values, 'containers': 'maybe'})


def test_trial_nodes_get_the_shipped_fast_dds_profile_unless_one_is_set():
    from tracker_planner.trial.wiring import dds_env, DDS_PROFILE_VARS
    env = dds_env({'PATH': '/bin'})
    assert set(env) == set(DDS_PROFILE_VARS)
    assert len(set(env.values())) == 1 and env[DDS_PROFILE_VARS[0]].endswith('fastdds.xml')
    assert os.path.isfile(env[DDS_PROFILE_VARS[0]])
    for var in DDS_PROFILE_VARS:
        assert dds_env({var: '/home/me/my_profile.xml'}) == {}
    assert dds_env({DDS_PROFILE_VARS[0]: ''}) == env  # empty counts as unset


def test_run_trial_environment_carries_the_profile_and_keeps_the_users(monkeypatch):
    from tracker_planner.trial.supervisor import trial_env
    from tracker_planner.trial.wiring import DDS_PROFILE_VARS
    for var in DDS_PROFILE_VARS:
        monkeypatch.delenv(var, raising=False)
    env = trial_env(12)
    assert env['ROS_DOMAIN_ID'] == '12'
    assert all(env[var].endswith(os.path.join('config', 'fastdds.xml'))
               for var in DDS_PROFILE_VARS)
    monkeypatch.setenv('FASTRTPS_DEFAULT_PROFILES_FILE', '/etc/mine.xml')
    env = trial_env(12)
    assert env['FASTRTPS_DEFAULT_PROFILES_FILE'] == '/etc/mine.xml'
    assert 'FASTDDS_DEFAULT_PROFILES_FILE' not in env


def test_fast_dds_profile_sets_the_discovery_timing():
    """The profile is a default participant profile with the documented discovery periods."""
    import xml.etree.ElementTree as ET
    from tracker_planner.resources import config_path
    ns = {'p': 'http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles'}
    root = ET.parse(config_path('fastdds.xml')).getroot()
    participants = root.findall('p:participant', ns)
    assert len(participants) == 1 and participants[0].get('is_default_profile') == 'true'
    disc = participants[0].find('p:rtps/p:builtin/p:discovery_config', ns)

    def seconds(path):
        node = disc.find(path, ns)
        return sum(float(node.findtext(f'p:{k}', '0', ns)) * scale
                   for k, scale in (('sec', 1.0), ('nanosec', 1e-9)))
    assert int(disc.findtext('p:initialAnnouncements/p:count', namespaces=ns)) == 10
    assert seconds('p:initialAnnouncements/p:period') == pytest.approx(0.02)
    assert seconds('p:leaseAnnouncement') == pytest.approx(0.25)
    # Peers forget a participant only after several missed announcements.
    assert seconds('p:leaseDuration') >= 10 * seconds('p:leaseAnnouncement')
