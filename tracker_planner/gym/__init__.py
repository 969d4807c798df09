"""
The closed loop as a Gymnasium environment, registered as ``TrackerPlanner-v0``.

Needs the ``gym`` extra (``pip install .[gym]``: gymnasium >= 1.0)::

    import gymnasium
    import tracker_planner.gym  # registers TrackerPlanner-v0

    env = gymnasium.make('TrackerPlanner-v0', scenario='default', perception='ideal',
                         behaviour='evasive', duration_s=20.0, action_type='goal')
    obs, info = env.reset(seed=0)
    policy = env.unwrapped.strategy_policy('chase')   # any registered strategy
    done = False
    while not done:
        obs, reward, terminated, truncated, info = env.step(policy(obs))
        done = terminated or truncated
    print(info['result'].visible_fraction)   # what evaluate reports for this trial

``gymnasium.make('tracker_planner.gym:TrackerPlanner-v0', ...)`` imports this module
itself. See :mod:`tracker_planner.gym.env` for the observation, action and reward.
"""

try:
    import gymnasium
except ImportError:  # pragma: no cover - the message is the point
    raise ImportError('tracker_planner.gym needs gymnasium (>= 1.0): '
                      "pip install 'tracker_planner[gym]' (or pip install gymnasium)") from None

from tracker_planner.gym.env import (ACTION_TYPES, decision_inputs, observation,
                                     StrategyPolicy, TrackerPlannerEnv)

ENV_ID = 'TrackerPlanner-v0'

if ENV_ID not in gymnasium.registry:
    gymnasium.register(id=ENV_ID, entry_point='tracker_planner.gym.env:TrackerPlannerEnv')

__all__ = ['ACTION_TYPES', 'decision_inputs', 'ENV_ID', 'observation', 'StrategyPolicy',
           'TrackerPlannerEnv']
