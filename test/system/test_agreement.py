"""
One trial, two ways: over DDS and in process, with the same visible fraction.

run_trial (every node a process) and evaluate --perception camera, with the same
scenario, strategy, seed and duration, agree within 5 points per trial and 2 points
on average.

The scenes are agreement scenes of config/scenarios/agreement/ (seeded clutter, a 4 m
sensor range, a deterministic target at the observer's speed). The DDS trials run
once for the module and every assertion shares them (about 45 s of wall time each).
The full table, with more scenes and repeated DDS runs, is bench/agreement.py's.
"""

import os
from pathlib import Path
import subprocess
import sys

import pytest
from tracker_planner.evaluation import run_trial, scenario_behaviour, TrialSpec
from tracker_planner.scenario import load_scenario
from tracker_planner.trial.metrics import load_trial, visible_fraction

REPO = Path(__file__).resolve().parents[2]
SCENES = REPO / 'config' / 'scenarios' / 'agreement'
#: (scene, strategy): a route the target follows whatever the observer does, and an
#: evasive target; chase loses the target in both. Of bench/agreement.py's table, trials
#: whose repeated DDS runs agree with each other (others differ by up to 45 points from
#: run to run: docs/benchmarks.md).
PAIRS = (('clutter_7012_route', 'chase'), ('clutter_7012_evasive', 'chase'))
SEED = 3
DURATION_S = 30.0
PER_TRIAL = 0.05
ON_AVERAGE = 0.02


def _dds(path: Path, strategy: str, out: Path) -> float:
    cmd = [sys.executable, '-m', 'tracker_planner.commands.run_trial', '--scenario',
           str(path), '--strategy', strategy, '--duration', str(DURATION_S), '--seed',
           str(SEED), '--out', str(out), '--no-plot', '--domain-id',
           os.environ['ROS_DOMAIN_ID']]
    done = subprocess.run(cmd, cwd=str(REPO), capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    return visible_fraction(load_trial(out / 'bag', load_scenario(path)), DURATION_S)


def _camera(path: Path, strategy: str) -> float:
    sc = load_scenario(path)
    spec = TrialSpec(strategy, scenario_behaviour(sc), sc, SEED, duration_s=DURATION_S,
                     perception='camera')
    return run_trial(spec).visible_fraction


@pytest.fixture(scope='module')
def trials(tmp_path_factory):
    """Return {(scene, strategy): (DDS visible fraction, camera visible fraction)}."""
    out = {}
    for scene, strategy in PAIRS:
        path = SCENES / f'{scene}.yaml'
        folder = tmp_path_factory.mktemp(f'{scene}_{strategy}')
        out[(scene, strategy)] = (_dds(path, strategy, folder / 'trial'),
                                  _camera(path, strategy))
    return out


@pytest.mark.system
@pytest.mark.parametrize('pair', PAIRS, ids=['/'.join(p) for p in PAIRS])
def test_each_trial_agrees_within_five_points(trials, pair):
    dds, camera = trials[pair]
    assert abs(dds - camera) <= PER_TRIAL, f'{pair}: DDS {dds:.3f}, camera {camera:.3f}'


@pytest.mark.system
def test_trials_agree_within_two_points_on_average_and_lose_the_target(trials):
    dds = [v[0] for v in trials.values()]
    camera = [v[1] for v in trials.values()]
    mean_diff = sum(dds) / len(dds) - sum(camera) / len(camera)
    assert abs(mean_diff) <= ON_AVERAGE, f'DDS {dds}, camera {camera}'
    # Not a comparison of two perfect runs: the target is lost in these scenes.
    assert min(dds + camera) < 0.99, (dds, camera)
