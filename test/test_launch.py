"""
launch/trial.launch.py: its actions come from the wiring run_trial uses, checked without launch.

The ROS launch packages are not on this machine: the launch file imports them
inside its functions only, and these tests give it stand-ins that record how
each action is built.
"""

import ast
import importlib.util
import os
import sys
import types

from conftest import REPO
import pytest
from tracker_planner.trial.wiring import (LAUNCH_ARGUMENTS, launch_entries, load_trial_config,
                                          node_command, node_wiring)

LAUNCH = os.path.join(REPO, 'launch', 'trial.launch.py')


class _Action:
    """A stand-in launch action: it keeps its positional and keyword arguments."""

    def __init__(self, *args, **kwargs):
        self.args, self.kwargs = args, kwargs


class _Context:
    def __init__(self, values):
        self.values = values


class _LaunchConfiguration:
    def __init__(self, name):
        self.name = name

    def perform(self, context):
        return context.values[self.name]


@pytest.fixture
def fake_launch(monkeypatch):
    """Install stand-in launch and launch_ros modules; return the loaded launch file."""
    kinds = {}
    for name in ('LaunchDescription', 'DeclareLaunchArgument', 'OpaqueFunction',
                 'ExecuteProcess', 'Node'):
        kinds[name] = type(name, (_Action,), {})
    modules = {'launch': {'LaunchDescription': kinds['LaunchDescription']},
               'launch.actions': {k: kinds[k] for k in ('DeclareLaunchArgument',
                                                        'OpaqueFunction', 'ExecuteProcess')},
               'launch.substitutions': {'LaunchConfiguration': _LaunchConfiguration},
               'launch_ros': {}, 'launch_ros.actions': {'Node': kinds['Node']}}
    for name, attrs in modules.items():
        module = types.ModuleType(name)
        module.__dict__.update(attrs)
        monkeypatch.setitem(sys.modules, name, module)
    spec = importlib.util.spec_from_file_location('trial_launch', LAUNCH)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module, kinds


def _values(tmp_path, **given):
    values = {k: default for k, (default, _) in LAUNCH_ARGUMENTS.items()}
    values.update(bag=str(tmp_path / 'bag'), **given)
    return values


def test_launch_file_imports_launch_only_inside_its_functions():
    with open(LAUNCH, encoding='utf-8') as stream:
        tree = ast.parse(stream.read())
    top = [n for n in tree.body if isinstance(n, (ast.Import, ast.ImportFrom))]
    assert top == []
    names = {n.name for n in tree.body if isinstance(n, ast.FunctionDef)}
    assert 'generate_launch_description' in names


def test_description_declares_every_argument_and_builds_the_wiring(fake_launch, tmp_path):
    module, kinds = fake_launch
    description = module.generate_launch_description()
    assert isinstance(description, kinds['LaunchDescription'])
    *declared, opaque = description.args[0]
    assert [d.args[0] for d in declared] == list(LAUNCH_ARGUMENTS)
    assert [d.kwargs['default_value'] for d in declared] == \
        [default for default, _ in LAUNCH_ARGUMENTS.values()]
    assert isinstance(opaque, kinds['OpaqueFunction'])
    values = _values(tmp_path, strategy='chase', seed='3', realtime='true')
    actions = opaque.kwargs['function'](_Context(values))
    nodes = [a for a in actions if isinstance(a, kinds['Node'])]
    gates = [a for a in actions if isinstance(a, kinds['ExecuteProcess'])]
    assert [a.kwargs for a in nodes] + [a.kwargs for a in gates] == \
        [kw for _, kw in launch_entries(values)]
    table = load_trial_config()['nodes']
    assert [(a.kwargs['namespace'], a.kwargs['executable']) for a in nodes] == \
        [(n.namespace, n.name) for n in table]
    assert len(gates) == 1 and gates[0].kwargs['cmd'][1:] == \
        ['-m', 'tracker_planner.commands.start_clock']


def test_launched_nodes_get_the_parameters_of_run_trial(tmp_path):
    values = _values(tmp_path, scenario='default', strategy='chase', seed='3',
                     real_time_factor='1.5')
    entries = [kw for kind, kw in launch_entries(values) if kind == 'node']
    cfg = load_trial_config()
    bag = tmp_path / 'bag'
    from tracker_planner.resources import resolve_scenario
    settings = {'scenario_path': str(resolve_scenario('default').resolve()), 'seed': 3,
                'strategy': 'chase', 'real_time_factor': 1.5}
    for spec, kwargs in zip(cfg['nodes'], entries):
        wiring = node_wiring(spec, settings, bag, tmp_path / 'calibration.yaml')
        assert kwargs['parameters'] == [wiring.params_file, wiring.overrides]
        cmd = node_command(wiring)
        assert cmd[cmd.index('--params-file') + 1] == kwargs['parameters'][0]
    by_name = {(kw['namespace'], kw['name']): kw['parameters'][-1] for kw in entries}
    assert by_name[('/', 'sim_node')]['start_paused'] is True
    assert by_name[('/', 'sim_node')]['seed'] == 3
    assert by_name[('/', 'sim_node')]['real_time_factor'] == 1.5
    assert by_name[('/', 'calibration_node')]['output_path'] == \
        str(tmp_path / 'calibration.yaml')
    assert by_name[('/', 'recorder_node')]['bag_path'] == str(bag)
    assert by_name[('/', 'planner_node')]['strategy'] == 'chase'


def test_launch_defaults_come_from_trial_yaml_and_prefixes_from_realtime(tmp_path):
    cfg = load_trial_config()
    plain = {(kw['namespace'], kw['name']): kw
             for kind, kw in launch_entries(_values(tmp_path)) if kind == 'node'}
    sim = plain[('/', 'sim_node')]['parameters'][-1]
    assert sim['seed'] == cfg['seed'] and sim['real_time_factor'] == cfg['real_time_factor']
    assert plain[('/', 'planner_node')]['parameters'][-1]['strategy'] == cfg['strategy']
    assert plain[('/', 'planner_node')]['prefix'] is None
    assert plain[('/', 'gui_node')]['prefix'] == 'nice -n 10'
    fast = {(kw['namespace'], kw['name']): kw
            for kind, kw in launch_entries(_values(tmp_path, realtime='true')) if kind == 'node'}
    assert fast[('/', 'planner_node')]['prefix'] == 'chrt -r 13'


def test_launch_takes_a_plugin_strategy_and_refuses_a_bad_one(tmp_path, strategy_plugins):
    from tracker_planner.errors import InputError
    for name in ('standoff', 'example_strategy_plugin:StandoffStrategy'):
        nodes = {(kw['namespace'], kw['name']): kw
                 for kind, kw in launch_entries(_values(tmp_path, strategy=name))
                 if kind == 'node'}
        assert nodes[('/', 'planner_node')]['parameters'][-1]['strategy'] == name
    with pytest.raises(InputError, match='launch argument strategy: strategy plugin '
                                         'not_a_strategy .*not a subclass'):
        launch_entries(_values(tmp_path, strategy='not_a_strategy'))


@pytest.mark.parametrize('given, message', [
    ({'seed': 'x'}, 'launch argument seed: not a number'),
    ({'scenario': 'no_such_scenario'}, 'launch argument scenario: no scenario'),
    ({'strategy': 'no_such_strategy'}, 'launch argument strategy: unknown strategy '
                                       "'no_such_strategy'"),
])
def test_bad_launch_arguments_are_named(tmp_path, given, message):
    from tracker_planner.errors import InputError
    with pytest.raises(InputError, match=message):
        launch_entries(_values(tmp_path, **given))


def test_launched_processes_get_the_fast_dds_profile_of_run_trial(tmp_path):
    from tracker_planner.trial.wiring import dds_env
    values = _values(tmp_path)
    entries = launch_entries(values, environ={})
    assert entries and all(kw['additional_env'] == dds_env({}) != {} for _, kw in entries)
    mine = {'FASTDDS_DEFAULT_PROFILES_FILE': '/etc/mine.xml'}
    assert all(kw['additional_env'] == {} for _, kw in launch_entries(values, environ=mine))
