"""
A trial's output folder: ``bag/``, ``summary.json``, ``trial.png``, ``logs/``.

A folder that exists is refused unless the caller overwrites it, and then only
the entries a trial writes are removed (a user's notes next to them stay).
"""

from __future__ import annotations

import json
from pathlib import Path
import shutil
import tempfile

from tracker_planner.errors import InputError

#: What an overwrite may remove from an existing output folder (nothing else).
OUTPUT_ENTRIES = ('bag', 'summary.json', 'trial.png', 'trial.gif', 'logs', 'calibration.yaml')


def bag_dir(out: Path) -> Path:
    """Return the recorder's bag folder in the output folder ``out``."""
    return out / 'bag'


def calibration_path(out: Path) -> Path:
    """Return the file calibration_node writes its result to in ``out``."""
    return out / 'calibration.yaml'


def log_path(out: Path, label: str) -> Path:
    """Return the log file of the node labelled ``label`` (NodeSpec.label)."""
    return out / 'logs' / f'{label}.log'


def check_output(out: Path, overwrite: bool) -> None:
    """
    Refuse an output folder that exists (without ``overwrite``) or cannot be written.

    Has no side effects; raises InputError with one clear line.
    """
    if (out.exists() or out.is_symlink()) and not overwrite:
        raise InputError(f'{out}: output folder exists already; pass --overwrite to replace '
                         'the previous trial, or choose another --out')
    if out.exists() and not out.is_dir():
        raise InputError(f'{out}: exists and is not a folder')
    probe = out.absolute()
    while not probe.exists():
        probe = probe.parent
    problem = None if probe.is_dir() else f'{probe} is not a folder'
    if problem is None:
        try:  # os.access is no proof (root, read-only mounts): really write a file
            with tempfile.TemporaryFile(dir=probe):
                pass
        except OSError as exc:
            problem = f'cannot write in {probe}: {exc.strerror or exc}'
    if problem:
        raise InputError(f'{out}: output folder is not writable ({problem})')


def prepare_output(out: Path, overwrite: bool) -> None:
    """
    Create the output folder with an empty ``logs/``, or clear a previous trial from it.

    Raises InputError when it exists without ``overwrite``, is not a folder,
    or is not writable. Only OUTPUT_ENTRIES are removed.
    """
    check_output(out, overwrite)
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / '.run_trial_write_test'
        probe.write_bytes(b'')
        probe.unlink()
    except OSError as exc:
        raise InputError(f'{out}: output folder is not writable '
                         f'({exc.strerror or exc})') from None
    for entry in OUTPUT_ENTRIES:
        path = out / entry
        try:
            if path.is_dir() and not path.is_symlink():
                shutil.rmtree(path)
            elif path.exists() or path.is_symlink():
                path.unlink()
        except OSError as exc:
            raise InputError(f'{path}: cannot remove the previous trial '
                             f'({exc.strerror or exc})') from None
    (out / 'logs').mkdir()


def write_summary(out: Path, summary: dict) -> Path:
    """Write ``summary`` as ``<out>/summary.json`` (indented, newline-terminated)."""
    path = out / 'summary.json'
    with open(path, 'w', encoding='utf-8') as stream:
        json.dump(summary, stream, indent=2)
        stream.write('\n')
    return path
