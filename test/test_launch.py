"""launch/trial.launch.py: parses everywhere, builds its nodes where launch imports."""

import ast
import os

from conftest import REPO
import pytest
import yaml

LAUNCH = os.path.join(REPO, 'launch', 'trial.launch.py')


def test_launch_file_mirrors_run_trial_nodes():
    """Without launch installed: the file parses and uses trial.yaml's node list."""
    with open(LAUNCH, encoding='utf-8') as stream:
        source = stream.read()
    tree = ast.parse(source)
    names = {n.name for n in ast.walk(tree) if isinstance(n, ast.FunctionDef)}
    assert 'generate_launch_description' in names
    assert "'trial.yaml'" in source and "f'{name}.yaml'" in source
    with open(os.path.join(REPO, 'config', 'trial.yaml'), encoding='utf-8') as stream:
        trial = yaml.safe_load(stream)
    for spec in trial['nodes']:
        module = os.path.join(REPO, 'tracker_planner', 'nodes', f"{spec['name']}.py")
        if os.path.isfile(module):  # nodes still being written are reported by run_trial
            assert os.path.isfile(os.path.join(REPO, 'config', f"{spec['name']}.yaml")), spec


def test_launch_description_builds_every_node(tmp_path, monkeypatch):
    """Where launch and launch_ros import: every node of trial.yaml is launched."""
    launch = pytest.importorskip('launch')
    if not hasattr(launch, 'LaunchDescription'):  # only this repo's launch/ folder
        pytest.skip('the ROS launch package is not installed')
    pytest.importorskip('launch_ros')
    import importlib.util

    from launch import LaunchContext
    spec = importlib.util.spec_from_file_location('trial_launch', LAUNCH)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    monkeypatch.setattr(module, 'get_package_share_directory', lambda pkg: REPO)
    description = module.generate_launch_description()
    context = LaunchContext()
    for action in description.entities[:-1]:
        action.visit(context)
    nodes = description.entities[-1].execute(context)
    with open(os.path.join(REPO, 'config', 'trial.yaml'), encoding='utf-8') as stream:
        trial = yaml.safe_load(stream)
    assert len(nodes) == len(trial['nodes'])
