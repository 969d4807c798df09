"""
Exposure: no node loads or executes anything named by message data.

An AST scan of every node module and every message adapter for code loading
or execution (eval, exec, compile, __import__, importlib, pickle, marshal,
subprocess, os.system/popen/exec*, unsafe yaml.load, ctypes). The one known
use, recorder_node importing ``<pkg>.msg`` for a type it sees in the ROS
graph, is allowed only for message packages; a probe checks that (it failed
until 216537f restricted the recorder to *_msgs / *_interfaces types).
"""

import ast
import os
import sys

from conftest import REPO
import pytest

SCANNED = [os.path.join('tracker_planner', 'nodes'), 'msg_adapters']
FORBIDDEN_CALLS = {'eval', 'exec', 'compile', '__import__', 'execfile'}
FORBIDDEN_ATTRS = {
    ('importlib', 'import_module'), ('importlib', '__import__'), ('pickle', 'load'),
    ('pickle', 'loads'), ('marshal', 'loads'), ('marshal', 'load'), ('os', 'system'),
    ('os', 'popen'), ('os', 'execv'), ('os', 'execvp'), ('os', 'execl'), ('os', 'spawnv'),
    ('subprocess', 'run'), ('subprocess', 'Popen'), ('subprocess', 'call'),
    ('subprocess', 'check_call'), ('subprocess', 'check_output'), ('yaml', 'load'),
    ('yaml', 'unsafe_load'), ('ctypes', 'CDLL'), ('runpy', 'run_module'),
    ('runpy', 'run_path')}
FORBIDDEN_IMPORTS = {'pickle', 'marshal', 'subprocess', 'ctypes', 'runpy', 'shelve', 'dill'}
#: (file, call) pairs reviewed and allowed, with the reason.
ALLOWED = {
    ('recorder_node.py', 'importlib.import_module'):
        'imports <pkg>.msg for a type name advertised in the graph (test below)',
    ('node_container.py', 'importlib.import_module'):
        'imports tracker_planner.nodes.<name> for a node named on its command line '
        '(an argument of the executable, never a message; only *_node names)',
}


def _files():
    for top in SCANNED:
        for folder, _, names in os.walk(os.path.join(REPO, top)):
            for name in sorted(names):
                if name.endswith('.py'):
                    yield os.path.join(folder, name)


def _findings(path):
    with open(path, encoding='utf-8') as f:
        tree = ast.parse(f.read(), path)
    base = os.path.basename(path)
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(base, f'import {a.name}') for a in node.names
                    if a.name.split('.')[0] in FORBIDDEN_IMPORTS]
        elif isinstance(node, ast.ImportFrom) and node.module:
            if node.module.split('.')[0] in FORBIDDEN_IMPORTS:
                out.append((base, f'from {node.module} import'))
        elif isinstance(node, ast.Call):
            fn = node.func
            if isinstance(fn, ast.Name) and fn.id in FORBIDDEN_CALLS:
                out.append((base, fn.id))
            elif isinstance(fn, ast.Attribute) and isinstance(fn.value, ast.Name) \
                    and (fn.value.id, fn.attr) in FORBIDDEN_ATTRS:
                out.append((base, f'{fn.value.id}.{fn.attr}'))
    return out


def test_scan_sees_the_nodes():
    names = {os.path.basename(p) for p in _files()}
    assert 'common.py' in names and 'geometry.py' in names


@pytest.mark.parametrize('path', sorted(_files()), ids=lambda p: os.path.relpath(p, REPO))
def test_no_code_loading_or_execution(path):
    bad = [f for f in _findings(path) if f not in ALLOWED]
    assert not bad, f'{os.path.relpath(path, REPO)}: {bad}'


def test_scanner_catches_eval(tmp_path):
    path = tmp_path / 'bad_node.py'
    path.write_text('import pickle\nimport importlib\n'
                    'def cb(msg):\n    eval(msg.data)\n'
                    '    importlib.import_module(msg.data)\n    pickle.loads(msg.data)\n')
    found = {f[1] for f in _findings(str(path))}
    assert found == {'import pickle', 'eval', 'importlib.import_module', 'pickle.loads'}


def _recorder_message_class():
    from tracker_planner.nodes.recorder_node import message_class
    return message_class


def test_recorder_loads_real_message_types():
    message_class = _recorder_message_class()
    from nav_msgs.msg import Odometry
    assert message_class('nav_msgs/msg/Odometry') is Odometry


def test_recorder_does_not_import_arbitrary_packages(tmp_path, monkeypatch):
    message_class = _recorder_message_class()
    pkg = tmp_path / 'exposure_probe_pkg'
    (pkg / 'msg').mkdir(parents=True)
    (pkg / '__init__.py').write_text('import os\nos.environ["EXPOSURE_PROBE_RAN"] = "1"\n')
    (pkg / 'msg' / '__init__.py').write_text('class Evil:\n    pass\n')
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.delenv('EXPOSURE_PROBE_RAN', raising=False)
    try:
        message_class('exposure_probe_pkg/msg/Evil')
        assert 'EXPOSURE_PROBE_RAN' not in os.environ, \
            'a type name from the graph made the recorder run an arbitrary package'
    finally:
        for name in [m for m in sys.modules if m.startswith('exposure_probe_pkg')]:
            del sys.modules[name]
