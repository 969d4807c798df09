"""
config/<node>.yaml and the parameters its node declares agree.

Every node with a YAML file is built in a private context without overrides; then
- every key of its YAML file is a declared parameter,
- every declared parameter is in its YAML file (the file lists them all), with a
  description,
- each YAML value equals the declared default, unless the node module names the
  parameter in ``CONFIG_DIFFERENCES`` (parameter -> why the file differs), and each
  entry there is a real difference.
"""

import glob
import importlib
import math
import os

from conftest import REPO
import pytest
from rcl_interfaces.srv import ListParameters
import yaml

#: Node module -> namespace it is built in (driver_node runs in a robot's namespace).
NAMESPACES = {'driver_node': '/observer'}
#: Declared by rclpy on every node; in a YAML file only where a node needs it set.
RCLPY_PARAMETERS = {'use_sim_time', 'start_type_description_service'}
CONFIG_FILES = sorted(glob.glob(os.path.join(REPO, 'config', '*_node.yaml')))


def yaml_parameters(path: str) -> dict:
    """Return the file's ros__parameters, nested maps flattened to dotted names."""
    with open(path, encoding='utf-8') as stream:
        data = yaml.safe_load(stream)
    assert len(data) == 1, f'{path}: one node section expected, got {list(data)}'
    (section,) = data.values()
    out = {}

    def flatten(prefix, mapping):
        for key, value in mapping.items():
            if isinstance(value, dict):
                flatten(f'{prefix}{key}.', value)
            else:
                out[prefix + key] = value
    flatten('', section['ros__parameters'])
    return out


def same(a, b) -> bool:
    """Return True when a YAML value and a parameter value are the same setting."""
    if isinstance(a, (list, tuple)) or isinstance(b, (list, tuple)):
        return isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)) and \
            len(a) == len(b) and all(same(x, y) for x, y in zip(a, b))
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return type(a) is type(b) and a == b


def test_every_node_module_has_a_config_file():
    modules = {os.path.basename(p)[:-3] for p in
               glob.glob(os.path.join(REPO, 'tracker_planner', 'nodes', '*_node.py'))}
    files = {os.path.basename(p)[:-5] for p in CONFIG_FILES}
    assert modules == files


@pytest.mark.parametrize('path', CONFIG_FILES, ids=os.path.basename)
def test_config_file_matches_declared_parameters(path, ros_context, tmp_path, monkeypatch):
    name = os.path.basename(path)[:-5]
    module = importlib.import_module(f'tracker_planner.nodes.{name}')
    differences = getattr(module, 'CONFIG_DIFFERENCES', {})
    monkeypatch.chdir(tmp_path)  # recorder_node creates its bag folder in the working dir
    factories = [v for v in vars(module).values()
                 if isinstance(v, type) and v.__module__ == module.__name__
                 and hasattr(v, 'create_subscription')]
    assert len(factories) == 1, f'{name}: one Node class expected'
    kwargs = {'context': ros_context}
    if name in NAMESPACES:
        kwargs['namespace'] = NAMESPACES[name]
    node = factories[0](**kwargs)
    try:
        listed = node.list_parameters([], ListParameters.Request.DEPTH_RECURSIVE).names
        declared = {n: node.get_parameter(n).value for n in listed}
        described = {n: node.describe_parameters([n])[0].description for n in listed}
        strategy = declared.get('strategy')
    finally:
        node.destroy_node()
    in_file = yaml_parameters(path)
    problems = [f'{k}: in the file, not declared by the node' for k in in_file
                if k not in declared]
    # planner_node declares <strategy>.<key> for the chosen strategy only (its defaults).
    optional = RCLPY_PARAMETERS | {n for n in declared
                                   if strategy and n.startswith(f'{strategy}.')}
    problems += [f'{k}: declared (default {v!r}), missing from the file'
                 for k, v in declared.items() if k not in in_file and k not in optional]
    problems += [f'{k}: declared without a description' for k, text in described.items()
                 if not text and k not in RCLPY_PARAMETERS]
    for key, value in in_file.items():
        if key not in declared:
            continue
        differs = not same(value, declared[key])
        if differs and key not in differences:
            problems.append(f'{key}: the file says {value!r}, the node declares '
                            f'{declared[key]!r} (make them equal, or say why in '
                            f'{name}.CONFIG_DIFFERENCES)')
        if not differs and key in differences:
            problems.append(f'{key}: in {name}.CONFIG_DIFFERENCES, but the file and the node '
                            f'agree ({value!r})')
    problems += [f'{key}: in {name}.CONFIG_DIFFERENCES, not in the file'
                 for key in differences if key not in in_file]
    assert not problems, f'{os.path.relpath(path, REPO)}:\n' + '\n'.join(problems)


def test_same_tells_settings_apart():
    assert same(0.05, 0.05) and same(math.nan, math.nan) and same(['a'], ('a',))
    assert not same(0.0, 0.05) and not same(1, 1.0) and not same(True, 1)
    assert not same(['a'], ['a', 'b'])
