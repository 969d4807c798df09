"""PEP 257 docstrings, with the Jazzy ament configuration."""

import os

from ament_pep257.main import main
import pytest

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PATHS = ['tracker_planner', 'sim_world', 'msg_adapters', 'bench', 'launch']


@pytest.mark.linter
@pytest.mark.pep257
def test_pep257():
    paths = [os.path.join(REPO, p) for p in PATHS if os.path.exists(os.path.join(REPO, p))]
    rc = main(argv=paths)
    assert rc == 0, 'Found code style errors / warnings'
