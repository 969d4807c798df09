"""evaluate's worker pool (forkserver) gives the trials of the in-process loop."""

import json
import subprocess
import sys

from conftest import REPO


def _trials(tmp_path, jobs):
    out = tmp_path / f'jobs{jobs}.json'
    done = subprocess.run(
        [sys.executable, '-m', 'tracker_planner.commands.evaluate', 'default', 'fig2',
         '--strategies', 'chase,max_escape_time', '--behaviours', 'random', '--trials', '2',
         '--duration', '4', '--jobs', str(jobs), '--quiet', '--json', str(out)],
        cwd=str(REPO), capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    return json.loads(out.read_text())['trials']


def test_pool_and_in_process_trials_are_identical(tmp_path):
    pooled, serial = _trials(tmp_path, 2), _trials(tmp_path, 1)
    assert len(pooled) == 8
    assert pooled == serial
    assert len({t['visible_fraction'] for t in pooled}) > 1  # not all alike
