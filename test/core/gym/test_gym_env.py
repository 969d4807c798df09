"""TrackerPlanner-v0: the closed loop as a Gymnasium environment."""

from pathlib import Path
import subprocess
import sys
import warnings

from conftest import REPO
import gymnasium
from gymnasium.utils.env_checker import check_env
import numpy as np
import pytest
from tracker_planner import mapgen
from tracker_planner.errors import InputError
from tracker_planner.evaluation import run_trial, TrialSpec
import tracker_planner.gym
from tracker_planner.gym import decision_inputs, TrackerPlannerEnv
from tracker_planner.resources import resolve_scenario
from tracker_planner.scenario import load_scenario


def play(env, policy, seed, **reset):
    """Play one episode; return the infos (the reset's first) and the rewards."""
    obs, info = env.reset(seed=seed, **reset)
    infos, rewards, done = [info], [], False
    while not done:
        obs, reward, terminated, truncated, info = env.step(policy(obs))
        assert not terminated
        infos.append(info)
        rewards.append(reward)
        done = truncated
    return infos, rewards


@pytest.mark.parametrize('perception', ['ideal', 'camera'])
@pytest.mark.parametrize('action_type', ['goal', 'velocity'])
def test_the_env_passes_gymnasium_s_checker(perception, action_type):
    env = gymnasium.make('TrackerPlanner-v0', perception=perception, duration_s=2.0,
                         action_type=action_type)
    assert env.spec.id == tracker_planner.gym.ENV_ID
    with warnings.catch_warnings():
        # Metres and m/s are not [-1, 1], and estimates are unbounded: advice, not faults.
        warnings.filterwarnings('ignore', message='.*(normalized|infinity).*')
        check_env(env.unwrapped)
    env.close()


# A strategy through the env scores what evaluate reports: (perception, strategy,
# behaviour, seed, map: the default office or a generated one); each loses the target
# at times, so the lost-target handling runs too.
PARITY = [('ideal', 'max_escape_time', 'evasive', 3, 'default'),
          ('camera', 'chase', 'evasive', 3, 'default'),
          ('camera', 'max_probability', 'random', 5, 'corridors-7100')]


@pytest.fixture(scope='module', params=PARITY, ids=lambda p: '-'.join(map(str, p)))
def parity(request):
    perception, strategy, behaviour, seed, where = request.param
    sc = load_scenario(resolve_scenario(where)) if where == 'default' else \
        mapgen.generate(where.split('-')[0], int(where.split('-')[1]))
    env = TrackerPlannerEnv(sc, perception=perception, behaviour=behaviour, duration_s=6.0)
    infos, rewards = play(env, env.strategy_policy(strategy), seed)
    spec = TrialSpec(strategy, behaviour, sc, seed, duration_s=6.0, perception=perception)
    return infos, rewards, run_trial(spec)


def test_a_strategy_scores_through_the_env_what_evaluate_reports(parity):
    infos, _, expected = parity
    got = infos[-1]['result']
    assert got.visible_fraction == expected.visible_fraction
    assert got.mean_distance_m == expected.mean_distance_m
    assert got.first_loss_s == expected.first_loss_s
    assert 0.0 < expected.visible_fraction < 1.0


def test_the_rewards_are_the_trial_s_visibility_samples(parity):
    infos, rewards, expected = parity
    n = np.array([i['samples'] for i in infos])
    vis = np.array([i['visible'] for i in infos])
    assert rewards == pytest.approx(list(vis[1:]))  # no motion cost here
    assert np.sum(vis * n) / np.sum(n) == pytest.approx(expected.visible_fraction)
    # each step is one decision: one per stage (ideal) or per image (camera)
    assert len(rewards) == len(expected.decision_times_s)


@pytest.mark.parametrize('perception', ['ideal', 'camera'])
def test_same_seed_same_episode_and_the_seed_matters(perception):
    def episode(seed):
        env = TrackerPlannerEnv('default', perception=perception, behaviour='waypoints',
                                duration_s=3.0, action_type='velocity')
        env.action_space.seed(7)
        obs, _ = env.reset(seed=seed)
        seen = [obs['target'].copy()]
        rewards, done = [], False
        while not done:
            obs, reward, _, done, _ = env.step(env.action_space.sample())
            seen.append(obs['target'].copy())
            rewards.append(reward)
        return np.array(seen), rewards
    a, b, c = episode(11), episode(11), episode(12)
    assert np.array_equal(a[0], b[0]) and a[1] == b[1]
    assert not np.array_equal(a[0], c[0])


def test_observations_are_what_the_strategy_decides_from():
    env = TrackerPlannerEnv('default', perception='camera', behaviour='waypoints',
                            duration_s=2.0)
    obs, _ = env.reset(seed=1)
    request = env._request
    observer, belief, t = decision_inputs(obs)
    assert t == request.t_s and observer.position == request.observer.position
    assert belief.position == request.belief.position and \
        belief.stamp_s == request.belief.stamp_s and belief.visible == request.belief.visible
    assert np.array_equal(belief.position_cov, request.belief.position_cov)
    assert obs['scan'].shape == (env.n_rays,) and np.isfinite(obs['scan']).any()
    assert obs in env.observation_space


def test_a_velocity_action_drives_the_observer_and_motion_costs():
    def run(cost, velocity):
        env = TrackerPlannerEnv('default', perception='ideal', behaviour='evasive',
                                duration_s=4.0, action_type='velocity', motion_cost=cost)
        obs, _ = env.reset(seed=2)
        x0 = obs['observer'][0]
        infos, rewards = [], []
        done = False
        while not done:
            obs, reward, _, done, info = env.step(np.array(velocity))
            infos.append(info)
            rewards.append(reward)
        return x0, obs['observer'][0], infos, rewards
    x0, x1, infos, free = run(0.0, (-0.4, 0.0))
    assert x1 < x0 - 0.5  # drove toward -x
    _, _, _, costly = run(0.5, (-0.4, 0.0))
    driven = np.array([i['motion_m'] for i in infos])
    assert driven.sum() > 0.5
    assert costly == pytest.approx(list(np.array(free) - 0.5 * driven))


def test_no_decision_keeps_the_observer_waiting_and_the_planner_asking():
    env = gymnasium.make('tracker_planner.gym:TrackerPlanner-v0', perception='camera',
                         behaviour='evasive', duration_s=2.0)
    obs, _ = env.reset(seed=0)
    start, times, done = obs['observer'][:2].copy(), [], False
    while not done:
        obs, _, _, done, info = env.step(None)
        times.append(info['time_s'])
    assert np.allclose(obs['observer'][:2], start, atol=0.02)  # no goal: at rest
    assert len(times) >= 15  # asked again at (nearly) every image


def test_a_suite_draws_its_scenarios_and_a_reset_option_picks_one(tmp_path):
    suite = tmp_path / 'two.yaml'
    suite.write_text('duration_s: 2\nbehaviours: [random, evasive]\n'
                     'scenarios: [default, fig2]\n')
    env = TrackerPlannerEnv(suite=str(suite), perception='ideal')
    assert env.trial is None and len(env.scenarios) == 2
    widths = [sc.workspace.width for _, sc in env.scenarios]
    assert env.action_space.high[0] == max(widths)
    drawn = set()
    for seed in range(6):
        env.reset(seed=seed)
        drawn.add((env.trial.scenario_label, env.trial.behaviour))
    assert len({label for label, _ in drawn}) == 2 and len({b for _, b in drawn}) == 2
    env.reset(seed=0, options={'scenario': 'fig2', 'behaviour': 'waypoints'})
    assert (env.trial.scenario_label, env.trial.behaviour) == ('fig2', 'waypoints')
    with pytest.raises(InputError, match='scenario: unknown'):
        env.reset(options={'scenario': 'nowhere'})


@pytest.mark.parametrize('kwargs, message', [
    ({'observers': 0}, 'observers: must be an int'),
    ({'observers': 2.0}, 'observers: must be an int'),
    ({'target_speed_ratio': 0.0}, 'target_speed_ratio: must be in'),
    ({'perception': 'lidar'}, 'perception: unknown mode'),
    ({'action_type': 'torque'}, 'action_type: unknown'),
    ({'behaviour': 'sleepy'}, 'behaviour: unknown'),
    ({'motion_cost': -1.0}, 'motion_cost: must be >= 0'),
    ({'suite': 'x.yaml', 'scenario': 'default'}, 'not both'),
])
def test_bad_configuration_is_one_clear_error(kwargs, message):
    with pytest.raises(InputError, match=message):
        TrackerPlannerEnv(**kwargs)


# ----------------------------------------------------------------- teams
@pytest.mark.parametrize('perception', ['ideal', 'camera'])
@pytest.mark.parametrize('action_type', ['goal', 'velocity'])
def test_a_team_env_passes_gymnasium_s_checker(perception, action_type):
    env = gymnasium.make('TrackerPlanner-v0', perception=perception, duration_s=1.0,
                         action_type=action_type, observers=2)
    u = env.unwrapped
    assert u.observation_space['observer'].shape == (2, 4)
    assert u.observation_space['scan'].shape == (2, u.n_rays)
    assert u.observation_space['target'].shape == (4,)  # the belief once
    assert env.action_space.shape == (2, 2)
    with warnings.catch_warnings():
        warnings.filterwarnings('ignore', message='.*(normalized|infinity).*')
        check_env(u)
    env.close()


# A team through the env scores what evaluate --observers 2 reports: a fresh corridor
# map, a target 1.5 x faster than each observer (it gets away at times); team
# strategies and a single strategy on each member.
TEAM_MAP = ('corridors', 7303)
TEAM_PARITY = [('ideal', 'team_chase'), ('ideal', 'team_cover'), ('ideal', 'reach_guard'),
               ('camera', 'team_cover')]


@pytest.fixture(scope='module', params=TEAM_PARITY, ids=lambda p: '-'.join(p))
def team_parity(request):
    perception, strategy = request.param
    sc = mapgen.generate(*TEAM_MAP)
    env = TrackerPlannerEnv(sc, perception=perception, behaviour='evasive', duration_s=6.0,
                            observers=2, target_speed_ratio=1.5)
    infos, rewards = play(env, env.strategy_policy(strategy), 1)
    spec = TrialSpec(strategy, 'evasive', sc, 1, duration_s=6.0, perception=perception,
                     observers=2, target_speed_ratio=1.5)
    return infos, rewards, run_trial(spec)


def test_a_team_strategy_scores_through_the_env_what_evaluate_reports(team_parity):
    infos, rewards, expected = team_parity
    got = infos[-1]['result']
    assert got.observers == expected.observers == 2
    assert got.visible_fraction == expected.visible_fraction
    assert got.mean_distance_m == expected.mean_distance_m
    assert got.first_loss_s == expected.first_loss_s
    assert 0.0 < expected.visible_fraction < 1.0
    assert len(rewards) == len(expected.decision_times_s)
    # the reward counts a sample visible when any member sees the target
    n = np.array([i['samples'] for i in infos])
    vis = np.array([i['visible'] for i in infos])
    assert rewards == pytest.approx(list(vis[1:]))
    assert np.sum(vis * n) / np.sum(n) == pytest.approx(expected.visible_fraction)
    driven = np.array([i['member_motion_m'] for i in infos])
    assert driven.shape == (len(infos), 2) and (driven.sum(axis=0) > 0.3).all()
    assert [i['motion_m'] for i in infos] == pytest.approx(list(driven.sum(axis=1)))


@pytest.mark.parametrize('perception', ['ideal', 'camera'])
def test_a_team_observation_is_every_member_s_pose_and_scan(perception):
    env = TrackerPlannerEnv('default', perception=perception, behaviour='waypoints',
                            duration_s=1.0, observers=2)
    obs, _ = env.reset(seed=4)
    request = env._request
    observers, belief, t = decision_inputs(obs)
    assert len(request.team) == len(observers) == 2 and t == request.t_s
    assert [o.position for o in observers] == [o.position for o in request.team]
    assert belief.position == request.belief.position
    assert observers[0].position != observers[1].position
    assert obs['scan'].shape == (2, env.n_rays) and np.isfinite(obs['scan']).any(axis=1).all()
    assert not np.array_equal(obs['scan'][0], obs['scan'][1])
    assert obs in env.observation_space


def test_each_member_follows_its_own_row_and_motion_costs_sum():
    def run(cost):
        env = TrackerPlannerEnv('default', perception='ideal', behaviour='evasive',
                                duration_s=3.0, observers=3, action_type='velocity',
                                motion_cost=cost)
        assert env.action_space.shape == (3, 2)
        obs, _ = env.reset(seed=2)
        start, infos, rewards, done = obs['observer'][:, :2].copy(), [], [], False
        while not done:  # member 0 drives along -x, 1 along +y, 2 stays
            obs, reward, _, done, info = env.step(np.array([[-0.4, 0], [0, 0.4], [0, 0]]))
            infos.append(info)
            rewards.append(reward)
        return obs['observer'][:, :2] - start, infos, rewards
    moved, infos, free = run(0.0)
    assert moved[0, 0] < -0.4 and moved[1, 1] > 0.4 and np.hypot(*moved[2]) < 0.02
    driven = np.array([i['member_motion_m'] for i in infos]).sum(axis=0)
    assert driven[0] > 0.4 and driven[1] > 0.4 and driven[2] < 0.02
    _, _, costly = run(0.5)
    total = np.array([i['motion_m'] for i in infos])
    assert costly == pytest.approx(list(np.array(free) - 0.5 * total))


def test_the_team_size_defaults_to_the_scenario_s_and_a_suite_s(tmp_path):
    one = load_scenario(resolve_scenario('default'))
    team = mapgen.with_observers(one, 3, 4)
    assert TrackerPlannerEnv(one, perception='ideal').action_space.shape == (2,)
    env = TrackerPlannerEnv(team, perception='ideal', duration_s=1.0)
    assert env.n_observers == 3 and env.action_space.shape == (3, 2)
    obs, _ = env.reset(seed=0)
    assert [tuple(p) for p in obs['observer'][:, :2]] == [m.start for m in team.team]
    assert TrackerPlannerEnv(team, observers=2).action_space.shape == (2, 2)
    suite = tmp_path / 'team.yaml'
    suite.write_text('duration_s: 1\nobservers: 2\nscenarios: [default, fig2]\n')
    assert TrackerPlannerEnv(suite=str(suite)).n_observers == 2
    with pytest.raises(ValueError, match=r'shape \(2, 2\)'):
        env = TrackerPlannerEnv(suite=str(suite), perception='ideal')
        env.reset(seed=0)
        env.step(np.zeros(2))


def test_without_gymnasium_the_import_says_what_to_install():
    code = ('import sys; sys.modules["gymnasium"] = None\n'
            'try:\n    import tracker_planner.gym\n'
            'except ImportError as exc:\n    print(exc)\n')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         check=True, timeout=60).stdout
    assert 'needs gymnasium' in out and 'tracker_planner[gym]' in out


def test_the_docs_example_runs():
    script = Path(REPO) / 'docs' / 'gym_example.py'
    out = subprocess.run([sys.executable, str(script), '--duration', '3'],
                         capture_output=True, text=True, check=True, timeout=120).stdout
    assert 'random: return' in out and 'chase: return' in out


def test_the_docs_example_runs_a_team():
    script = Path(REPO) / 'docs' / 'gym_example.py'
    out = subprocess.run([sys.executable, str(script), '--duration', '2', '--observers', '2'],
                         capture_output=True, text=True, check=True, timeout=120).stdout
    assert 'team_cover: return' in out and 'chase: return' in out
