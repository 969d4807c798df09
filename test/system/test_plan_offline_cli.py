"""plan_offline as installed: the README command works, bad input is exit 2 with one line."""

import json
import os
import subprocess
import sys

EXE = os.path.join(os.path.dirname(sys.executable), 'plan_offline')


def _run(*args, cwd=None):
    return subprocess.run([EXE, *args], capture_output=True, text=True, timeout=300, cwd=cwd)


def test_fig2_json_and_plot(tmp_path, repo_root):
    scenario = os.path.join(repo_root, 'config', 'scenarios', 'fig2.yaml')
    png = tmp_path / 'fig2.png'
    out = _run(scenario, '--resolution', '2', '--headings', '8', '--json', '--plot', str(png))
    assert out.returncode == 0, out.stderr
    data = json.loads(out.stdout)
    assert data['grid'] == [50, 50] and data['stages'] == 105
    assert len(data['observer_path']) == 106
    assert data['lost_stages'] == [] and data['stationary_lost_stages'] > 0
    assert png.read_bytes()[:4] == b'\x89PNG'
    assert 'plan_offline: dp' in out.stderr        # progress goes to stderr


def test_bad_argument_exit_2_one_line(repo_root):
    scenario = os.path.join(repo_root, 'config', 'scenarios', 'fig2.yaml')
    out = _run(scenario, '--headings', '0')
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and '--headings' in lines[0] and 'Traceback' not in out.stderr
