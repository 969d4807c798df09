"""The solve_optimal command: JSON summary, policy files, picture, one-line errors."""

import json

import numpy as np
from tracker_planner.commands.solve_optimal import main
from tracker_planner.optimal.policy import PolicyTable


def test_solve_optimal_writes_policies_and_picture(tmp_path, capsys):
    out = tmp_path / 'sub' / 'opt'
    assert main(['default', '--resolution', '1.0', '--discount', '0.9', '--out', str(out)]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary['game']['joint_states'] > 1000
    for model in ('worst_case', 'expected'):
        res = summary['models'][model]
        table = PolicyTable.load(res['policy_file'])
        assert table.model == model
        assert res['invariant_states'] == int(table.invariant.sum())
        assert np.isinf(table.guaranteed_stages[table.invariant]).all()
    assert (tmp_path / 'sub' / 'opt.png').stat().st_size > 10_000


def test_solve_optimal_horizon(tmp_path, capsys):
    out = tmp_path / 'h'
    assert main(['default', '--resolution', '1.0', '--horizon', '5', '--model', 'worst_case',
                 '--no-plot', '--out', str(out)]) == 0
    res = json.loads(capsys.readouterr().out)['models']['worst_case']
    assert res['horizon'] == 5 and res['value_max'] <= 5.0
    assert not (tmp_path / 'h.png').exists()


def test_solve_optimal_bad_input(tmp_path, capsys):
    assert main(['no_such_scenario']) == 2
    assert main(['default', '--discount', '1.5']) == 2
    err = capsys.readouterr().err
    assert 'no_such_scenario' in err and '--discount' in err and 'Traceback' not in err
