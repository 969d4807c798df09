"""PEP 257 docstrings, with the Jazzy ament configuration."""

import os

from ament_pep257.main import main
from conftest import REPO
import pytest

PATHS = ['tracker_planner', 'sim_world', 'msg_adapters', 'bench', 'launch']


@pytest.mark.linter
@pytest.mark.pep257
def test_pep257():
    paths = [os.path.join(REPO, p) for p in PATHS if os.path.exists(os.path.join(REPO, p))]
    rc = main(argv=paths)
    assert rc == 0, 'Found code style errors / warnings'
