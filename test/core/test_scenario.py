"""Scenario loading: the schema, defaults, and one clear error per kind of bad input."""

import math
import os

from conftest import REPO
import pytest

from tracker_planner.errors import ScenarioError
from tracker_planner.scenario import (GoalsMotion, load_scenario, RandomMotion,
                                      scenario_from_text, WaypointMotion)

SCENARIOS = os.path.join(REPO, 'config', 'scenarios')

GOOD = """
name: t
workspace: [100.0, 100.0]
obstacles:
  - [[20, 30], [40, 30], [40, 45], [20, 45]]
landmarks:
  - {id: 1, position: [5.0, 5.0]}
observer: {start: [10.0, 90.0], radius: 0.0, max_speed: 3.0}
target:
  radius: 0.0
  max_speed: 3.0
  motion: {type: waypoints, speed: 3.0, points: [[5, 95], [50, 95], [50, 50]]}
sensor: {min_range: 0.0, max_range: .inf}
stage_period: 1.0
stages: 105
loss: {visibility_penalty: 500, motion: binary, distance_band: null}
"""


def test_good_scenario_fields():
    s = scenario_from_text(GOOD, 'good.yaml')
    assert s.name == 't'
    assert (s.workspace.width, s.workspace.height) == (100.0, 100.0)
    assert s.obstacles[0][0] == (20.0, 30.0)
    assert s.landmarks[0].id == 1
    assert s.observer.start == (10.0, 90.0)
    assert isinstance(s.target.motion, WaypointMotion)
    assert s.target.start == (5.0, 95.0)
    assert math.isinf(s.sensor.max_range)
    assert s.loss.visibility_penalty == 500
    assert s.stages == 105


def test_waypoint_stage_positions_follow_arc_length():
    s = scenario_from_text(GOOD, 'good.yaml')
    pos = s.target_stage_positions()
    assert pos.shape == (106, 2)
    assert tuple(pos[0]) == (5.0, 95.0)
    assert tuple(pos[1]) == pytest.approx((8.0, 95.0))
    assert tuple(pos[15]) == pytest.approx((50.0, 95.0))       # 45 units: the corner
    assert tuple(pos[16]) == pytest.approx((50.0, 92.0))
    assert tuple(pos[-1]) == pytest.approx((50.0, 50.0))       # held at the end


def test_frozen():
    s = scenario_from_text(GOOD, 'good.yaml')
    with pytest.raises(AttributeError):
        s.stages = 3


@pytest.mark.parametrize('name', sorted(
    os.path.relpath(os.path.join(d, f), SCENARIOS)
    for d, _, files in os.walk(SCENARIOS) for f in files if f.endswith('.yaml')))
def test_shipped_scenarios_load(name):
    s = load_scenario(os.path.join(SCENARIOS, name))
    assert s.name


def test_random_motion_requires_start():
    text = GOOD.replace('motion: {type: waypoints, speed: 3.0, points: [[5, 95], [50, 95], '
                        '[50, 50]]}', 'motion: {type: random, seed: 3}')
    with pytest.raises(ScenarioError, match='target.start: required for random'):
        scenario_from_text(text, 'r.yaml')
    s = scenario_from_text(text.replace('  radius: 0.0\n  max_speed', '  start: [1, 1]\n'
                                        '  radius: 0.0\n  max_speed', 1), 'r.yaml')
    assert isinstance(s.target.motion, RandomMotion) and s.target.start == (1.0, 1.0)


GOALS = GOOD.replace('motion: {type: waypoints, speed: 3.0, points: [[5, 95], [50, 95], '
                     '[50, 50]]}', 'motion: {type: goals, destinations: [[5, 95], [50, 50]], '
                     'pause_s: 1.5, change_of_mind_p: 0.1, heading_noise: 0.3, seed: 4, '
                     'speed: 2.0}').replace('  radius: 0.0\n  max_speed',
                                            '  start: [1, 1]\n  radius: 0.0\n  max_speed', 1)


def test_goals_motion_fields_and_known_destinations():
    s = scenario_from_text(GOALS, 'g.yaml')
    m = s.target.motion
    assert m == GoalsMotion(destinations=((5.0, 95.0), (50.0, 50.0)), speed=2.0, pause_s=1.5,
                            change_of_mind_p=0.1, heading_noise=0.3, seed=4)
    assert s.destinations == m.destinations
    d = scenario_from_text(GOALS.replace(', pause_s: 1.5, change_of_mind_p: 0.1, '
                                         'heading_noise: 0.3, seed: 4, speed: 2.0', ''))
    assert d.target.motion.speed is None and d.target.motion.pause_s == 2.0
    # a scenario whose target is not goal-directed has no destinations
    assert scenario_from_text(GOOD).destinations == ()


BAD = [
    ('name: [', 'malformed YAML'),
    ('- 1\n- 2', 'must be a mapping'),
    (GOOD.replace('name: t\n', ''), 'name: missing required key'),
    (GOOD + 'colour: red\n', 'colour: unknown key'),
    (GOOD.replace('max_speed: 3.0}', 'max_speed: -3.0}'), 'observer.max_speed: must be >= 0'),
    (GOOD.replace('max_speed: 3.0}', 'max_speed: .nan}'), 'observer.max_speed: must be a '
     'number, got NaN'),
    (GOOD.replace('max_speed: 3.0}', 'max_speed: fast}'), 'observer.max_speed: must be a '
     'number'),
    (GOOD.replace('stages: 105', 'stages: 1.5'), 'stages: must be an integer'),
    (GOOD.replace('[[20, 30], [40, 30], [40, 45], [20, 45]]',
                  '[[20, 30], [40, 45], [40, 30], [25, 45]]'), 'obstacles[0]: not a simple'),
    (GOOD.replace('[[20, 30], [40, 30], [40, 45], [20, 45]]',
                  '[[20, 30], [40, 30], [60, 30]]'), 'obstacles[0]: degenerate'),
    (GOOD.replace('[[20, 30], [40, 30], [40, 45], [20, 45]]',
                  '[[90, 30], [140, 30], [140, 45], [90, 45]]'), 'obstacles[0]: lies'),
    (GOOD.replace('start: [10.0, 90.0]', 'start: [30.0, 40.0]'), 'observer.start: '
     '(30.0, 40.0) lies inside an obstacle'),
    (GOOD.replace('[50, 50]]', '[30, 40]]'), 'target.motion.points[2]: (30.0, 40.0) lies '
     'inside an obstacle'),
    (GOOD.replace('type: waypoints', 'type: teleport'), 'target.motion.type: must be one of'),
    (GOOD.replace('type: waypoints', 'type: []'), 'target.motion.type: must be one of'),
    (GOOD.replace('max_range: .inf', 'max_range: -1'), 'sensor.max_range: must be > 0'),
    (GOOD.replace('distance_band: null', 'distance_band: [25, 10]'), 'loss.distance_band'),
    (GOOD.replace('motion: binary', 'motion: quadratic'), 'loss.motion: must be binary'),
    (GOOD.replace('workspace: [100.0, 100.0]', 'workspace: [100.0, .inf]'),
     'workspace[1]: must be finite'),
    (GOALS.replace('[[5, 95], [50, 50]]', '[[5, 95]]'), 'target.motion.destinations: must be '
     'a list of at least 2 points'),
    (GOALS.replace('[[5, 95], [50, 50]]', '[[5, 95], [5, 95]]'), 'target.motion.destinations:'
     ' needs at least 2 distinct'),
    (GOALS.replace('[50, 50]]', '[30, 40]]'), 'target.motion.destinations[1]: (30.0, 40.0) '
     'lies inside an obstacle'),
    (GOALS.replace('change_of_mind_p: 0.1', 'change_of_mind_p: 1.5'),
     'target.motion.change_of_mind_p: must be at most 1'),
    (GOALS.replace('pause_s: 1.5', 'pause_s: -1'), 'target.motion.pause_s: must be >= 0'),
    (GOALS.replace('heading_noise: 0.3', 'heading_noise: .nan'),
     'target.motion.heading_noise: must be a number, got NaN'),
    (GOALS.replace('seed: 4', 'seed: x'), 'target.motion.seed: must be an integer'),
    (GOALS.replace('seed: 4', 'route: []'), 'target.motion.route: unknown key'),
    (GOALS.replace('  start: [1, 1]\n', ''), 'target.start: required for goals'),
]


@pytest.mark.parametrize('text,expected', BAD)
def test_bad_input_names_file_field_problem(text, expected):
    with pytest.raises(ScenarioError) as info:
        scenario_from_text(text, 'bad.yaml')
    message = str(info.value)
    assert message.startswith('bad.yaml: ')
    assert expected in message
    assert '\n' not in message


def test_missing_file(tmp_path):
    with pytest.raises(ScenarioError, match='cannot read file'):
        load_scenario(tmp_path / 'nope.yaml')
