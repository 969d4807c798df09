"""
TrackerPlanner-v0 in a few lines: a random policy and a strategy as a policy.

Run it from the repository (with the ``gym`` extra installed)::

    python docs/gym_example.py [--duration 20] [--perception ideal|camera] [--observers K]

Each policy plays one episode (the trial of seed 0: the default scenario, an evasive
target) and the script prints its return and the visible fraction, which for the
strategy is the one ``evaluate`` reports for the same trial. With ``--observers K``
(K > 1) a team plays: the random policy draws a velocity per member, ``chase`` runs on
each member, and the team strategy ``team_cover`` plays too.
"""

import argparse

import gymnasium
import tracker_planner.gym  # noqa: F401  (registers TrackerPlanner-v0)


def play(env, policy, seed):
    """Play one episode; return (return, visible fraction)."""
    obs, info = env.reset(seed=seed)
    total, done = 0.0, False
    while not done:
        obs, reward, terminated, truncated, info = env.step(policy(obs))
        total += reward
        done = terminated or truncated
    return total, info['result'].visible_fraction


def main():
    """Play a random policy and the chase strategy (a team: also team_cover); print returns."""
    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    p.add_argument('--duration', type=float, default=20.0, help='episode length (s)')
    p.add_argument('--perception', default='ideal', choices=['ideal', 'camera'])
    p.add_argument('--observers', type=int, default=1, help='team size')
    args = p.parse_args()
    env = gymnasium.make('TrackerPlanner-v0', scenario='default', behaviour='evasive',
                         perception=args.perception, duration_s=args.duration,
                         action_type='velocity', motion_cost=0.01, observers=args.observers)
    env.action_space.seed(0)
    policies = {'random': lambda obs: env.action_space.sample(),
                'chase': env.unwrapped.strategy_policy('chase')}
    if args.observers > 1:
        policies['team_cover'] = env.unwrapped.strategy_policy('team_cover')
    for name, policy in policies.items():
        ret, visible = play(env, policy, seed=0)
        print(f'{name:>10}: return {ret:7.2f}, target visible {100 * visible:5.1f}%')
    env.close()


if __name__ == '__main__':
    main()
