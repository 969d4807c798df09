"""Strategy plugins through the commands: evaluate and run_trial take them, refuse bad ones."""

import json
import subprocess
import sys

from conftest import REPO
import pytest
from tracker_planner.commands import evaluate, run_trial
from tracker_planner.trial.wiring import load_trial_config

#: One short trial per strategy: ideal perception, one scenario, one behaviour, one seed.
SUITE = """\
name: plugin_check
scenarios: [default]
duration_s: 8
trials: 1
behaviours: [random]
strategies: [standoff, 'example_strategy_plugin:StandoffStrategy']
strategy_params:
  standoff: {standoff_m: 0.6}
  'example_strategy_plugin:StandoffStrategy': {standoff_m: 2.5}
"""


def _evaluate(*args, cwd=REPO):
    return subprocess.run([sys.executable, '-m', 'tracker_planner.commands.evaluate', *args],
                          cwd=str(cwd), capture_output=True, text=True, timeout=300)


@pytest.fixture(scope='module')
def suite_run(strategy_plugins, tmp_path_factory):
    """Run the suite above (an entry point and a module:attr name) in two worker processes."""
    tmp = tmp_path_factory.mktemp('plugin_suite')
    (tmp / 'suite.yaml').write_text(SUITE)
    done = _evaluate('--suite', str(tmp / 'suite.yaml'), '--perception', 'ideal', '--jobs', '2',
                     '--quiet', '--json', str(tmp / 'out.json'))
    assert done.returncode == 0, done.stderr
    return done, json.loads((tmp / 'out.json').read_text())


def test_evaluate_runs_plugins_by_entry_point_and_module_attr(suite_run):
    done, out = suite_run
    trials = {t['strategy']: t for t in out['trials']}
    assert set(trials) == {'standoff', 'example_strategy_plugin:StandoffStrategy'}
    assert all(t['visible_fraction'] > 0.5 for t in trials.values())
    assert 'example_strategy_plugin:StandoffStrategy' in done.stdout  # the table row
    # Each got its own typed parameter from the suite: the far standoff keeps farther.
    assert trials['standoff']['mean_distance_m'] + 0.3 < \
        trials['example_strategy_plugin:StandoffStrategy']['mean_distance_m']


def test_evaluate_runs_a_plugin_with_camera_perception(strategy_plugins, tmp_path, capsys):
    out = tmp_path / 'camera.json'
    assert evaluate.main(['default', '--strategies', 'standoff_near', '--behaviours', 'random',
                          '--trials', '1', '--duration', '5', '--perception', 'camera',
                          '--jobs', '1', '--quiet', '--json', str(out)]) == 0
    (trial,) = json.loads(out.read_text())['trials']
    assert trial['strategy'] == 'standoff_near' and trial['perception'] == 'camera'
    assert trial['visible_fraction'] > 0.5


def _one_error_line(err: str, *words: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and 'Traceback' not in err, err
    for w in words:
        assert w in lines[0], lines[0]
    return lines[0]


@pytest.mark.parametrize('strategies, words', [
    ('standoff,broken_import', ['--strategies: strategy plugin broken_import',
                                'ModuleNotFoundError']),
    ('not_a_strategy', ['strategy plugin not_a_strategy', 'not a subclass']),
    ('not_callable', ['strategy plugin not_callable', 'neither a Strategy subclass']),
    ('example_strategy_plugin:Missing', ["has no attribute 'Missing'"]),
    ('no_such_strategy', ["unknown strategy 'no_such_strategy'", 'standoff', 'module:attr']),
])
def test_evaluate_refuses_a_bad_plugin_in_one_line(strategy_plugins, capsys, strategies,
                                                   words):
    assert evaluate.main(['default', '--strategies', strategies, '--perception', 'ideal',
                          '--trials', '1', '--duration', '1', '--quiet']) == 2
    captured = capsys.readouterr()
    _one_error_line(captured.err, 'evaluate: error:', *words)
    assert captured.out == ''  # refused before any trial


@pytest.mark.parametrize('params, words', [
    ('{standoff_m: far}', ['parameter standoff_m', "expected a number, got str 'far'"]),
    ('{standoff: 1.0}', ['unknown parameter(s) standoff', 'extra parameters: standoff_m']),
])
def test_evaluate_refuses_bad_plugin_parameters_in_one_line(strategy_plugins, tmp_path,
                                                            capsys, params, words):
    suite = tmp_path / 'bad.yaml'
    suite.write_text(f'scenarios: [default]\nstrategies: [standoff]\n'
                     f'strategy_params: {{standoff: {params}}}\n')
    assert evaluate.main(['--suite', str(suite), '--perception', 'ideal', '--quiet']) == 2
    _one_error_line(capsys.readouterr().err, 'strategy plugin standoff', *words)


def test_evaluate_worker_reports_a_factory_that_returns_no_strategy(strategy_plugins):
    # Found only when a worker builds it: the error still reaches the command, one line.
    done = _evaluate('default', '--strategies', 'returns_none', '--perception', 'ideal',
                     '--behaviours', 'random', '--trials', '2', '--duration', '1', '--jobs',
                     '2', '--quiet')
    assert done.returncode == 2
    start, *rest = done.stderr.strip().splitlines()  # 'evaluate: 2 ideal trials (...)'
    assert start.startswith('evaluate: 2 ideal trials'), done.stderr
    _one_error_line('\n'.join(rest), 'evaluate: error: strategy plugin returns_none',
                    'factory returned NoneType')


def test_run_trial_takes_plugins_and_refuses_bad_ones(strategy_plugins, tmp_path, capsys):
    cfg = load_trial_config()
    for name in ('standoff', 'example_strategy_plugin:standoff_near'):
        args = run_trial.build_parser().parse_args(['--strategy', name])
        settings, _ = run_trial.trial_settings(args, cfg)
        assert settings['strategy'] == name
    out = tmp_path / 'out'
    assert run_trial.main(['--strategy', 'broken_import', '--out', str(out)]) == 2
    _one_error_line(capsys.readouterr().err, 'run_trial: error: --strategy: strategy plugin '
                    'broken_import', 'ModuleNotFoundError')
    assert not out.exists()
