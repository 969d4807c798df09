"""A trial's output folder: refused when it exists, cleared of trial entries only."""

import json
import os

import pytest
from tracker_planner.errors import InputError
from tracker_planner.trial.output import (calibration_path, check_output, prepare_output,
                                          write_summary)


def test_overwrite_removes_only_what_a_trial_writes(tmp_path):
    out = tmp_path / 'out'
    (out / 'bag').mkdir(parents=True)
    (out / 'bag' / 'metadata.yaml').write_text('x')
    (out / 'summary.json').write_text('{}')
    calibration_path(out).write_text('old')
    (out / 'notes.txt').write_text('mine')
    prepare_output(out, overwrite=True)
    assert sorted(os.listdir(out)) == ['logs', 'notes.txt']
    assert (out / 'notes.txt').read_text() == 'mine'


def test_existing_folder_refused_without_overwrite_and_left_alone(tmp_path):
    out = tmp_path / 'prev'
    (out / 'bag').mkdir(parents=True)
    with pytest.raises(InputError, match='exists already; pass --overwrite'):
        prepare_output(out, overwrite=False)
    with pytest.raises(InputError, match='exists already'):
        check_output(out, overwrite=False)
    assert os.listdir(out) == ['bag']


def test_check_output_has_no_side_effects(tmp_path):
    out = tmp_path / 'a' / 'b'
    check_output(out, overwrite=False)
    assert not (tmp_path / 'a').exists()
    prepare_output(out, overwrite=False)
    assert os.listdir(out) == ['logs']


def test_a_file_in_the_way_is_refused(tmp_path):
    (tmp_path / 'f').write_text('x')
    with pytest.raises(InputError, match='exists and is not a folder'):
        check_output(tmp_path / 'f', overwrite=True)
    with pytest.raises(InputError, match='is not a folder'):
        check_output(tmp_path / 'f' / 'trial', overwrite=False)


def test_write_summary(tmp_path):
    path = write_summary(tmp_path, {'a': 1, 'trial': {'completed': True}})
    assert path == tmp_path / 'summary.json'
    assert json.loads(path.read_text()) == {'a': 1, 'trial': {'completed': True}}
    assert path.read_text().endswith('}\n')
