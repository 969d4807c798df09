"""flake8 with the Jazzy ament configuration (99 columns, single quotes, ...)."""

import os
import subprocess
import sys

from conftest import REPO
import pytest

PATHS = ['tracker_planner', 'sim_world', 'msg_adapters', 'test', 'bench', 'launch',
         'setup.py']


@pytest.mark.flake8
@pytest.mark.linter
def test_flake8():
    # ament_flake8 in its own process: flake8 forks a worker pool, and children forked from
    # this pytest process (rclpy contexts, EventsExecutors and numba threads of earlier
    # tests) crash when their garbage collector finalises those objects.
    paths = [os.path.join(REPO, p) for p in PATHS if os.path.exists(os.path.join(REPO, p))]
    res = subprocess.run([sys.executable, '-m', 'ament_flake8.main', *paths],
                         capture_output=True, text=True, timeout=500)
    assert res.returncode == 0, f'ament_flake8 exit code {res.returncode}:\n' \
        f'{res.stdout[-20000:]}\n{res.stderr[-5000:]}'
