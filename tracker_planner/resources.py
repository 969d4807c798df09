"""Find the package's installed config files (colcon, pip install or source tree)."""

from __future__ import annotations

import os
from pathlib import Path
import sys

PACKAGE = 'tracker_planner'


def share_dirs() -> list[Path]:
    """Candidate share/tracker_planner folders, most specific first."""
    dirs = []
    for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        if prefix:
            dirs.append(Path(prefix) / 'share' / PACKAGE)
    dirs.append(Path(sys.prefix) / 'share' / PACKAGE)
    dirs.append(Path(__file__).resolve().parent.parent)  # source tree (pip install -e)
    return dirs


def config_path(relative: str) -> Path:
    """Absolute path of ``config/<relative>``; raises FileNotFoundError if absent."""
    for base in share_dirs():
        candidate = base / 'config' / relative
        if candidate.is_file():
            return candidate
    raise FileNotFoundError(f'config/{relative} not found under any of: '
                            + ', '.join(str(d) for d in share_dirs()))


def resolve_scenario(name_or_path: str) -> Path:
    """Find a scenario file by path, or by name under config/scenarios/ (``fig2``)."""
    path = Path(name_or_path)
    if path.is_file():
        return path
    name = name_or_path if name_or_path.endswith('.yaml') else name_or_path + '.yaml'
    try:
        return config_path(f'scenarios/{name}')
    except FileNotFoundError:
        return path  # let the loader report the missing file by its given name
