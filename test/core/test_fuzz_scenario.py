"""
Property-based fuzzing of the scenario loader (bad input).

Whatever the text, ``scenario_from_text`` either returns a Scenario or raises
ScenarioError whose message is one line starting with the file name. Nothing
else escapes (no TypeError, OverflowError, shapely error, RecursionError...).
"""

import copy
import math

from hypothesis import example, given, HealthCheck, settings, strategies as st
import pytest
from tracker_planner.errors import ScenarioError
from tracker_planner.scenario import load_scenario, Scenario, scenario_from_dict, \
    scenario_from_text
import yaml

FUZZ = settings(max_examples=100, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.too_slow])

GOOD = {
    'name': 'fuzz',
    'workspace': [100.0, 100.0],
    'obstacles': [[[20, 30], [40, 30], [40, 45], [20, 45]]],
    'landmarks': [{'id': 1, 'position': [5.0, 5.0]}],
    'observer': {'start': [10.0, 90.0], 'radius': 0.0, 'max_speed': 3.0},
    'target': {'radius': 0.0, 'max_speed': 3.0,
               'motion': {'type': 'waypoints', 'speed': 3.0,
                          'points': [[5, 95], [50, 95], [50, 50]]}},
    'sensor': {'min_range': 0.0, 'max_range': math.inf},
    'stage_period': 1.0,
    'stages': 105,
    'loss': {'visibility_penalty': 500, 'motion': 'binary', 'distance_band': None},
}

#: Values that are wrong somewhere in most fields: wrong types, NaN/Inf, huge, tiny.
NASTY = st.one_of(
    st.none(), st.booleans(), st.text(max_size=8),
    st.integers(min_value=-(10 ** 400), max_value=10 ** 400),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([math.nan, math.inf, -math.inf, 1e308, -1e308, 5e-324, 0, -0.0, 2 ** 63,
                     10 ** 400, -1, '', 'nan', '1e999', [], {}, [1], [1, 2, 3], [[]],
                     {'a': 1}, [math.nan, 1.0], [1.0, math.inf]]),
    st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=4),
    st.dictionaries(st.text(max_size=4), st.integers(), max_size=2),
)

JSONISH = st.recursive(
    st.one_of(st.none(), st.booleans(), st.integers(), st.floats(), st.text(max_size=6)),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(
        st.one_of(st.text(max_size=8), st.sampled_from(sorted(GOOD))), inner, max_size=4),
    max_leaves=20)


def _check_outcome(call, path):
    """Run the loader; a result must be a Scenario, an error one line naming the path."""
    try:
        result = call()
    except ScenarioError as exc:
        message = str(exc)
        assert '\n' not in message, message
        assert message.startswith(f'{path}: '), message
        assert len(message) < 400, message
        return None
    assert isinstance(result, Scenario)
    return result


def _leaf_paths(data, prefix=()):
    """Yield key paths (tuples of keys/indices) to every node of a nested structure."""
    yield prefix
    if isinstance(data, dict):
        for key, value in data.items():
            yield from _leaf_paths(value, prefix + (key,))
    elif isinstance(data, list):
        for i, value in enumerate(data):
            yield from _leaf_paths(value, prefix + (i,))


PATHS = [p for p in _leaf_paths(GOOD) if p]


def _replace(data, path, value):
    out = copy.deepcopy(data)
    node = out
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    return out


def _delete(data, path):
    out = copy.deepcopy(data)
    node = out
    for key in path[:-1]:
        node = node[key]
    del node[path[-1]]
    return out


def test_good_base_loads():
    assert scenario_from_dict(copy.deepcopy(GOOD), 'good.yaml').name == 'fuzz'


@FUZZ
@given(text=st.text(max_size=300))
@example(text='[' * 5000)
@example(text='{a: ' * 3000)
@example(text='a: &x [*x]')
@example(text='!!python/object/apply:os.system ["true"]')
@example(text='name: 2026-12-14\nworkspace: 1')
@example(text='\x00\x01')
@example(text='')
def test_random_text(text):
    _check_outcome(lambda: scenario_from_text(text, 'fuzz.yaml'), 'fuzz.yaml')


@FUZZ
@given(data=JSONISH)
def test_random_structure(data):
    _check_outcome(lambda: scenario_from_dict(data, 'fuzz.yaml'), 'fuzz.yaml')


@FUZZ
@given(path=st.sampled_from(PATHS), value=NASTY)
@example(path=('observer', 'max_speed'), value=10 ** 400)
@example(path=('workspace', 0), value=10 ** 400)
@example(path=('stages',), value=10 ** 400)
@example(path=('target', 'motion', 'speed'), value=-(10 ** 400))
@example(path=('loss', 'distance_band'), value=[0, 10 ** 400])
@example(path=('landmarks', 0, 'id'), value=2 ** 70)
def test_one_field_replaced(path, value):
    """Replace any one field of a good scenario with a nasty value."""
    data = _replace(GOOD, path, value)
    _check_outcome(lambda: scenario_from_dict(data, 'fuzz.yaml'), 'fuzz.yaml')


@FUZZ
@given(path=st.sampled_from(PATHS), value=NASTY)
def test_one_field_replaced_via_yaml_text(path, value):
    """Same, through YAML text (what a user writes), including .nan/.inf spellings."""
    data = _replace(GOOD, path, value)
    try:
        text = yaml.safe_dump(data)
    except (yaml.YAMLError, RecursionError):
        return
    _check_outcome(lambda: scenario_from_text(text, 'fuzz.yaml'), 'fuzz.yaml')


@FUZZ
@given(path=st.sampled_from(PATHS))
def test_one_field_deleted(path):
    data = _delete(GOOD, path)
    _check_outcome(lambda: scenario_from_dict(data, 'fuzz.yaml'), 'fuzz.yaml')


COORD = st.one_of(st.floats(min_value=-10, max_value=110),
                  st.sampled_from([0.0, 50.0, 100.0, math.nan, math.inf, 1e300]))
POINT = st.lists(COORD, min_size=2, max_size=2)


@FUZZ
@given(poly=st.lists(POINT, min_size=0, max_size=7))
@example(poly=[[10, 10], [20, 20], [30, 30]])                   # collinear
@example(poly=[[10, 10], [10, 10], [10, 10], [10, 10]])         # one point
@example(poly=[[10, 10], [20, 20], [10, 10]])                   # closed, two distinct
@example(poly=[[10, 10], [20, 10], [10, 20], [20, 20]])         # bow tie
@example(poly=[[10, 10], [20, 10], [20, 20], [10, 20], [10, 10]])  # explicitly closed
@example(poly=[[0, 0], [100, 0], [100, 100], [0, 100]])         # the whole workspace
@example(poly=[[10, 10], [10 + 1e-13, 10], [10, 10 + 1e-13]])   # sliver
def test_degenerate_polygons(poly):
    data = _replace(GOOD, ('obstacles',), [poly])
    scenario = _check_outcome(lambda: scenario_from_dict(data, 'fuzz.yaml'), 'fuzz.yaml')
    if scenario is not None:
        from shapely.geometry import Polygon
        shape = Polygon(scenario.obstacles[0])
        assert shape.is_valid and shape.area > 0


@FUZZ
@given(blob=st.binary(max_size=200))
@example(blob=b'\xff\xfe\x00name')
def test_binary_files(tmp_path_factory, blob):
    path = tmp_path_factory.mktemp('fuzz') / 'blob.yaml'
    path.write_bytes(blob)
    _check_outcome(lambda: load_scenario(path), str(path))


def test_folder_instead_of_file(tmp_path):
    with pytest.raises(ScenarioError, match='cannot read file'):
        load_scenario(tmp_path)
