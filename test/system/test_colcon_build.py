"""Build the package with colcon into a temporary folder and check the ament layout."""

import os
import shutil
import subprocess
import sys

from conftest import REPO
import pytest

BIN = os.path.dirname(sys.executable)
SKIP = shutil.ignore_patterns('.venv', '.git', 'build', 'install', 'log', '__pycache__',
                              '*.egg-info', 'trial_out', 'out', '.pytest_cache',
                              '.hypothesis')


def _setup_names():
    ns = {}
    with open(os.path.join(REPO, 'setup.py'), encoding='utf-8') as f:
        src = f.read()
    start = src.index('NODES = [')
    end = src.index('\n\n\ndef _data_tree')
    exec(src[start:end], ns)  # noqa: S102 - our own setup.py's name lists
    return list(ns['NODES']) + list(ns['COMMANDS'])


@pytest.fixture(scope='module')
def install_dir(tmp_path_factory):
    colcon = os.path.join(BIN, 'colcon')
    if not os.path.exists(colcon):
        pytest.skip('colcon is not installed in this environment')
    work = tmp_path_factory.mktemp('colcon')
    shutil.copytree(REPO, work / 'src' / 'tracker_planner', ignore=SKIP)
    env = dict(os.environ, PATH=BIN + os.pathsep + os.environ.get('PATH', ''))
    proc = subprocess.run(
        [colcon, 'build', '--merge-install', '--base-paths', str(work / 'src'),
         '--build-base', str(work / 'build'), '--install-base', str(work / 'install'),
         '--event-handlers', 'console_direct-'],
        cwd=work, env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    return work / 'install'


def test_executables_installed(install_dir):
    for exe in _setup_names():
        path = install_dir / 'lib' / 'tracker_planner' / exe
        assert path.is_file(), f'missing {path}'
        assert os.access(path, os.X_OK)


def test_ament_index_and_share(install_dir):
    assert (install_dir / 'share' / 'ament_index' / 'resource_index' / 'packages'
            / 'tracker_planner').is_file()
    assert (install_dir / 'share' / 'tracker_planner' / 'package.xml').is_file()


def test_config_files_installed(install_dir):
    src_cfg = os.path.join(REPO, 'config')
    for folder, _, files in os.walk(src_cfg):
        for name in files:
            rel = os.path.relpath(os.path.join(folder, name), REPO)
            assert (install_dir / 'share' / 'tracker_planner' / rel).is_file(), rel
