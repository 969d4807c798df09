"""
End to end: a two-observer team trial over DDS (run_trial --observers 2).

One short run_trial with ``team_cover`` on the easy room of the single-observer trial
test, the second observer at a free start seeded by the trial. Checks that the trial
completes, that the bag holds every observer's topics (the simulator's, its own
localizer's, controller's and driver's, and its own goal from the team planner), that
each member was driven to its own goals, and that no process is left running.
"""

import json
import math
import os
import subprocess
import sys

import pytest
from tracker_planner.trial.bag import iter_raw, jazzy_typestore
import yaml

DURATION_S = 8.0

EASY = """
name: easy
workspace: [12.0, 9.0]
obstacles:
  - [[9.0, 6.5], [10.5, 6.5], [10.5, 7.5], [9.0, 7.5]]
landmarks:
  - {id: 1, position: [0.3, 0.3]}
  - {id: 2, position: [6.0, 0.3]}
  - {id: 3, position: [11.7, 0.3]}
  - {id: 4, position: [11.7, 4.5]}
  - {id: 5, position: [11.7, 8.7]}
  - {id: 6, position: [6.0, 8.7]}
  - {id: 7, position: [0.3, 8.7]}
  - {id: 8, position: [0.3, 4.5]}
observer: {start: [3.0, 3.0], radius: 0.25, max_speed: 0.6, heading: 0.0,
           max_accel: 0.8, max_turn_rate: 1.6}
target:
  radius: 0.25
  max_speed: 0.3
  max_accel: 0.8
  max_turn_rate: 1.6
  motion: {type: waypoints, speed: 0.3, points: [[4.5, 3.0], [7.5, 3.0], [7.5, 5.0]]}
sensor: {min_range: 0.3, max_range: 6.0}
stage_period: 0.5
stages: 60
"""

#: Every member's own topics (under /<name>/).
MEMBER_TOPICS = ('odom', 'ground_truth', 'camera/image_raw', 'camera/scan', 'pose',
                 'planner/goal', 'cmd_vel', 'drive/cmd_vel')
MEMBERS = ('observer', 'observer_2')


def _alive(pid):
    try:
        with open(f'/proc/{pid}/stat', encoding='utf-8') as stream:
            return stream.read().split(')')[-1].split()[0] != 'Z'
    except OSError:
        return False


@pytest.fixture(scope='module')
def team_trial(tmp_path_factory):
    """Run one team trial; return (completed process, output folder)."""
    tmp = tmp_path_factory.mktemp('team')
    scenario = tmp / 'easy.yaml'
    scenario.write_text(EASY)
    out = tmp / 'trial'
    env = dict(os.environ)
    env.pop('ROS_DOMAIN_ID', None)  # run_trial picks its own
    res = subprocess.run(
        [sys.executable, '-m', 'tracker_planner.commands.run_trial', '--scenario',
         str(scenario), '--observers', '2', '--strategy', 'team_cover', '--duration',
         str(DURATION_S), '--seed', '3', '--out', str(out)],
        capture_output=True, text=True, timeout=240, env=env)
    return res, out


@pytest.mark.timeout(300)
def test_team_trial_completes_and_cleans_up(team_trial):
    res, out = team_trial
    assert res.returncode == 0, res.stderr[-3000:]
    summary = json.loads((out / 'summary.json').read_text())
    assert summary['trial']['completed']
    assert summary['duration_s'] >= DURATION_S - 0.5
    assert not [p for p in summary['trial']['pids'] if _alive(p)]
    # The report is the team's: who sees the target, every member in trial.png.
    assert summary['team']['members'] == list(MEMBERS)
    assert 0.0 <= summary['team']['visible_fraction'] <= 1.0
    assert set(summary['team']['seen_by_fraction']) == set(MEMBERS)
    assert 'team visible' in res.stdout
    assert (out / 'trial.png').read_bytes()[:4] == b'\x89PNG'
    # The team the nodes read: the scenario the trial wrote, with both members.
    team = yaml.safe_load((out / 'scenario.yaml').read_text())['observers']
    assert [m['name'] for m in team] == list(MEMBERS)
    assert team[0]['start'] == [3.0, 3.0] and team[1]['start'] != team[0]['start']


@pytest.mark.timeout(300)
def test_team_bag_holds_every_observers_topics(team_trial):
    res, out = team_trial
    assert res.returncode == 0, res.stderr[-3000:]
    counts = json.loads((out / 'summary.json').read_text())['topic_counts']
    missing = [f'/{m}/{t}' for m in MEMBERS for t in MEMBER_TOPICS
               if counts.get(f'/{m}/{t}', 0) < 3]
    assert not missing, f'observer topics missing or nearly empty in the bag: {missing}'
    # One fused estimate for the team; a team's goals go to the members, not /planner/goal.
    assert counts.get('/target/estimate', 0) > 10 and counts.get('/target/detected', 0) > 10
    assert counts.get('/planner/goal', 0) == 0


@pytest.mark.timeout(300)
def test_each_member_follows_its_own_goals(team_trial):
    res, out = team_trial
    assert res.returncode == 0, res.stderr[-3000:]
    store = jazzy_typestore()
    topics = [f'/{m}/{t}' for m in MEMBERS for t in ('planner/goal', 'ground_truth')]
    first, last, goals = {}, {}, {m: [] for m in MEMBERS}
    for topic, msgtype, _, raw in iter_raw(out / 'bag', topics):
        msg = store.deserialize_cdr(raw, msgtype)
        member = topic.split('/')[1]
        p = msg.pose.position if topic.endswith('goal') else msg.pose.pose.position
        if topic.endswith('goal'):
            goals[member].append((p.x, p.y))
        else:
            first.setdefault(member, (p.x, p.y))
            last[member] = (p.x, p.y)
    for m in MEMBERS:
        assert goals[m], f'/{m}/planner/goal: no goal'
        assert math.dist(first[m], last[m]) > 0.2, f'{m} did not move: {first[m]}'
    # team_cover decides for the team: the members' goals are their own, not one goal.
    pairs = list(zip(goals['observer'], goals['observer_2']))
    assert any(math.dist(a, b) > 0.3 for a, b in pairs)
