"""
The team interface (paper Sec. 5): observers' states and a belief in, one decision each out.

A team strategy is registered and built like a single one (``register``,
``make_strategy``); it is a :class:`TeamStrategy`, whose ``decide_team`` is called every
planning stage::

    team = make_team_strategy(name, scenario, **params)
    out = team.decide_team(observers, belief, time_s)    # a TeamDecision
    out.decisions[i].goal                                # member i's goal

``observers`` holds one :class:`ObserverState` per member of ``scenario.team``, in
its order; ``belief`` is the target estimate fused from every camera (``visible`` when
any member sees the target). ``make_team_strategy`` also takes a single-observer
strategy's name: each member then runs its own copy of it, built for that member's
view of the scenario (``Scenario.member``: its radius, speed and sensor), so a
single-observer strategy works unchanged for a team of one, and ``team_independent``
is exactly that with reach_guard.

A team strategy is also a :class:`Strategy`: its ``decide(observer, belief, time_s)``
decides for a team of one, so it runs wherever a single strategy runs.

Writing one::

    @register('team_mine')
    class TeamMine(TeamStrategy):
        def decide_team(self, observers, belief, time_s): ...
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

from tracker_planner.scenario import Scenario
from tracker_planner.state import ObserverState, Point, TargetBelief
from tracker_planner.strategies.base import (_resolve, Decision, make_strategy, register,
                                             Strategy, strategy_defaults)


@dataclass(frozen=True)
class TeamDecision:
    """
    A team strategy's output for one stage: one :class:`Decision` per member, in order.

    ``score`` is the joint decision's value under ``score_name`` (larger is better;
    for independent members the sum of their scores).
    """

    decisions: tuple[Decision, ...]
    score: float = 0.0
    score_name: str = 'score'
    strategy: str = ''

    @property
    def goals(self) -> tuple[Point, ...]:
        """Return each member's goal."""
        return tuple(d.goal for d in self.decisions)

    def __len__(self) -> int:
        """Return the number of members decided for."""
        return len(self.decisions)


class TeamStrategy(Strategy):
    """
    Base class of team strategies: ``decide_team`` maps (observers, belief, time) out.

    ``self.members`` holds each member's view of the scenario (``Scenario.member``);
    parameters are checked as a single strategy's (``extra_params``).
    """

    score_name = 'team_score'

    def __init__(self, scenario: Scenario, **params: Any) -> None:
        super().__init__(scenario, **params)
        self.members = tuple(scenario.member(i) for i in range(len(scenario.team)))

    @property
    def size(self) -> int:
        """Return the number of members."""
        return len(self.members)

    def check(self, observers: Sequence[ObserverState]) -> None:
        """Raise ValueError unless there is one observer state per member."""
        if len(observers) != self.size:
            raise ValueError(f'{self.name}: {len(observers)} observer states for a team of '
                             f'{self.size}')

    def decide_team(self, observers: Sequence[ObserverState], belief: TargetBelief,
                    time_s: float) -> TeamDecision:
        """Return one decision per member (``observers`` in the team's order)."""
        raise NotImplementedError

    def decide(self, observer: ObserverState, belief: TargetBelief, time_s: float) -> Decision:
        """Decide for the first member alone (a team of one; the others stand still)."""
        if self.size == 1:
            return self.decide_team((observer,), belief, time_s).decisions[0]
        rest = tuple(ObserverState(m.observer.start or observer.position, 0.0, 0.0, time_s)
                     for m in self.members[1:])
        return self.decide_team((observer,) + rest, belief, time_s).decisions[0]


class Independent(TeamStrategy):
    """Each member runs its own copy of a single-observer strategy (``single``)."""

    #: The single-observer strategy every member runs (set by the factory).
    single = 'reach_guard'

    def __init__(self, scenario: Scenario, single: str = '', **params: Any) -> None:
        # The members' strategies check their parameters; the team takes them all.
        Strategy.__init__(self, scenario, **{k: v for k, v in params.items()
                                             if k in self.extra_params()})
        self.members = tuple(scenario.member(i) for i in range(len(scenario.team)))
        self.single = single or self.single
        self.params = dict(params)
        self.solo = tuple(make_strategy(self.single, m, **params) for m in self.members)
        self.score_name = self.solo[0].score_name

    def decide_team(self, observers: Sequence[ObserverState], belief: TargetBelief,
                    time_s: float) -> TeamDecision:
        """Return each member's own decision."""
        self.check(observers)
        out = tuple(s.decide(o, belief, time_s) for s, o in zip(self.solo, observers))
        return TeamDecision(out, float(sum(d.score for d in out)), self.score_name, self.name)

    def reset(self) -> None:
        """Reset every member's strategy."""
        for s in self.solo:
            s.reset()


def _independent(name: str, single: str):
    """Register ``name``: every member runs ``single`` on its own."""
    def build(scenario: Scenario, **params: Any) -> Independent:
        team = Independent(scenario, single, **params)
        team.name = name
        return team
    build.extra_params = lambda: strategy_defaults(single)
    build.team = True
    register(name)(build)


_independent('team_independent', 'reach_guard')
_independent('team_chase', 'chase')


def make_team_strategy(name: str, scenario: Scenario, **params: Any) -> TeamStrategy:
    """
    Build the team strategy ``name`` for ``scenario``'s team.

    A team strategy is built as registered; a single-observer strategy's name gives a
    team whose members each run it on their own (for a team of one: that strategy,
    unchanged). Raises InputError for unknown names.
    """
    factory, _ = _resolve(name)
    if isinstance(factory, type) and issubclass(factory, TeamStrategy) or \
            getattr(factory, 'team', False):
        return make_strategy(name, scenario, **params)
    team = Independent(scenario, name, **params)
    team.name = name
    return team


def make_scenario_strategy(name: str, scenario: Scenario, **params: Any) -> Strategy:
    """Return ``make_strategy``'s strategy, or for a scenario with a team its team strategy."""
    if len(scenario.team) > 1:
        return make_team_strategy(name, scenario, **params)
    return make_strategy(name, scenario, **params)


def is_team_strategy(strategy: Any) -> bool:
    """Return True for a team strategy (it decides with ``decide_team``)."""
    return isinstance(strategy, TeamStrategy)
