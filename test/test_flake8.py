"""flake8 with the Jazzy ament configuration (99 columns, single quotes, ...)."""

import os

from ament_flake8.main import main_with_errors
import pytest

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PATHS = ['tracker_planner', 'sim_world', 'msg_adapters', 'test', 'bench', 'launch',
         'setup.py']


@pytest.mark.flake8
@pytest.mark.linter
def test_flake8():
    paths = [os.path.join(REPO, p) for p in PATHS if os.path.exists(os.path.join(REPO, p))]
    rc, errors = main_with_errors(argv=paths)
    assert rc == 0, 'Found %d code style errors / warnings:\n' % len(errors) + \
        '\n'.join(errors)
