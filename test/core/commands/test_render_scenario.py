"""render_scenario: a picture and a one-line summary; bad input -> one line, exit 2."""

import os
import re
import subprocess
import sys

from conftest import REPO
import pytest
from tracker_planner.commands.render_scenario import main

DEFAULT = os.path.join(REPO, 'config', 'scenarios', 'default.yaml')
SUMMARY = re.compile(r'^default: from \(1\.5, 1\.2\), ranges \[0\.3, 6\]: visible area '
                     r'([0-9.]+) \(([0-9.]+)% of free space [0-9.]+\), (\d+) vertices, '
                     r'1 part\(s\) -> (.+)$')


def test_default_scenario_png_and_summary(tmp_path, capsys):
    out = tmp_path / 'pics' / 'default.png'
    assert main([DEFAULT, '--out', str(out)]) == 0
    line = capsys.readouterr().out.strip()
    match = SUMMARY.match(line)
    assert match, line
    area, share, vertices = float(match[1]), float(match[2]), int(match[3])
    assert 0 < area < 12 * 9 and 0 < share < 100 and vertices > 4
    with open(out, 'rb') as f:
        assert f.read(8) == b'\x89PNG\r\n\x1a\n'


def test_point_and_range_options(tmp_path, capsys):
    out = tmp_path / 'centre.png'
    assert main(['default', '--point', '6', '4.5', '--max-range', 'inf', '--min-range', '0',
                 '--out', str(out)]) == 0
    line = capsys.readouterr().out
    assert 'from (6, 4.5), ranges [0, inf]' in line and out.is_file()


@pytest.mark.parametrize('args, message', [
    (['--point', '3', '2.5'], 'inside an obstacle'),
    (['--point', '30', '2'], 'outside the workspace'),
    (['--max-range', '0.1'], 'must exceed the min range'),
    (['--out', 'x.jpg'], 'must be a .png'),
])
def test_bad_options_one_line_exit_2(args, message, capsys):
    assert main([DEFAULT, *args]) == 2
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and message in err and err.startswith('render_scenario: error')


def test_bad_scenario_file_exit_2_no_traceback(tmp_path):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('name: bad\nworkspace: [10, 10]\nobstacles: [[[1, 1], [2, 1]]]\n'
                   'observer: {start: [5, 5], max_speed: 1}\n'
                   'target: {max_speed: 1, motion: {type: teleop}, start: [6, 6]}\n')
    exe = os.path.join(os.path.dirname(sys.executable), 'render_scenario')
    cmd = [exe] if os.path.exists(exe) else [sys.executable, '-m',
                                             'tracker_planner.commands.render_scenario']
    proc = subprocess.run([*cmd, str(bad), '--out', str(tmp_path / 'x.png')],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert 'Traceback' not in proc.stderr and proc.stderr.count('\n') == 1
    assert 'bad.yaml: obstacles[0]' in proc.stderr
    assert not (tmp_path / 'x.png').exists()
