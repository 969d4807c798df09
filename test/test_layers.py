"""The import rule: the core never imports rclpy or any ROS message package."""

import ast
import os

from conftest import REPO
import pytest

CORE_DIRS = ['tracker_planner', 'sim_world']
EXEMPT = {os.path.join('tracker_planner', 'nodes')}
FORBIDDEN_PREFIXES = ('rclpy', 'rosidl', 'rcl_interfaces', 'builtin_interfaces', 'rmw',
                      'msg_adapters', 'launch', 'ament_index_python')


def _core_files():
    for top in CORE_DIRS:
        for folder, _, files in os.walk(os.path.join(REPO, top)):
            rel = os.path.relpath(folder, REPO)
            if any(rel == e or rel.startswith(e + os.sep) for e in EXEMPT):
                continue
            for name in files:
                if name.endswith('.py'):
                    yield os.path.join(folder, name)


def _imported_modules(path):
    with open(path, encoding='utf-8') as f:
        tree = ast.parse(f.read(), path)
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield alias.name
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            yield node.module


def _forbidden(module):
    root = module.split('.')[0]
    return root.startswith(FORBIDDEN_PREFIXES) or root.endswith('_msgs')


def test_core_files_exist():
    assert len(list(_core_files())) >= 3


@pytest.mark.parametrize('path', sorted(_core_files()), ids=lambda p: os.path.relpath(p, REPO))
def test_core_imports_no_ros(path):
    bad = [m for m in _imported_modules(path) if _forbidden(m)]
    assert not bad, f'{os.path.relpath(path, REPO)} imports {bad}'


def test_rule_detects_violation(tmp_path):
    sample = tmp_path / 'x.py'
    sample.write_text('import rclpy\nfrom nav_msgs.msg import Odometry\nimport numpy\n')
    assert [m for m in _imported_modules(str(sample)) if _forbidden(m)] == \
        ['rclpy', 'nav_msgs.msg']
