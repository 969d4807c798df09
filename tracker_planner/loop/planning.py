"""
The planning step of the closed loop (paper Sec. 4): belief + pose in, decision out.

``PlanningStep`` holds everything planner_node decides with, so that the node and the
in-process evaluator run the same rules:

- the latest target estimate and observer pose (``on_estimate``, ``on_pose``);
- one decision per processed camera image (``on_detected``, sent by the tracker right
  after that image's estimate), at most one per ``period_s``;
- a fallback schedule (``on_timer``): decide when neither a decision nor an image came
  for ``fallback_period_s`` (images stopped: keep searching);
- lost-target handling: an estimate older than ``estimate_timeout_s``, or an image
  without the target, is planned from as lost (``visible`` False), from the estimate of
  the last image that saw the target (its position, velocity and stamp). The tracker's
  constant-velocity predictions during an occlusion drift through walls and would
  restart the search, with a fresh stamp, somewhere the target cannot be;
- the tracker's liveliness (``on_tracker_alive``: its estimate publisher's DDS lease):
  once it is lost the target is lost at once (no waiting for the estimate's timeout),
  a decision follows at once, and the planner searches from the last estimate that
  saw the target until the tracker is alive again (its liveliness event, or an
  estimate stamped ``HEAL_MARGIN_S`` after the loss) and sees it. An estimate is never
  planned from as seen once it is older than ``estimate_timeout_s``;
- no decision from an observer pose older than ``pose_timeout_s``;
- a team (``team_size`` > 1): one pose per member (``on_pose(pose, member)``), one
  request with every pose (``PlanRequest.team``) answered by the team strategy's
  ``decide_team``, one decision per member (``PlanOutcome.decisions``);
- a strategy that fails on an input (ValueError, FloatingPointError, IndexError) gives
  no goal for that period, and the loop goes on.

Times are explicit inputs (seconds of the loop's clock); the decision's compute time is
measured with the ``clock`` callable passed in (none: 0), so the step stays clock-free.

A decision is a request (``request``: the observer and belief the strategy decides
from, a ``PlanRequest``) and its answer (``answer``: the strategy's, or ``complete``
with a decision made elsewhere). The in-process loops are generators that yield each
``PlanRequest`` and take the ``PlanOutcome`` sent back; ``run_loop`` answers every
request with the step's strategy, and an outside agent (the Gymnasium environment)
answers them one at a time instead.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Callable, Generator, Optional, Union

from tracker_planner.loop.driving import HEAL_MARGIN_S
from tracker_planner.scenario import Scenario
from tracker_planner.state import ObserverState, TargetBelief
from tracker_planner.strategies.base import Decision, Strategy

#: Exceptions of a strategy on an unusual input that cost one period, not the loop.
STRATEGY_ERRORS = (ValueError, FloatingPointError, IndexError)

#: Slack (s) of the schedule comparisons (clock stamps are rounded to ns).
_EPS_S = 1e-6


@dataclass(frozen=True)
class PlanningConfig:
    """Schedule and input ages of the planning step (seconds)."""

    period_s: float
    fallback_period_s: float
    estimate_timeout_s: float = 1.0
    pose_timeout_s: float = 2.0

    @classmethod
    def for_scenario(cls, scenario: Scenario, planning_period_s: float = 0.0,
                     fallback_period_s: float = 0.0, estimate_timeout_s: float = 1.0,
                     pose_timeout_s: float = 2.0) -> 'PlanningConfig':
        """Return the config with periods <= 0 replaced by the scenario's stage period."""
        stage = float(scenario.stage_period)
        return cls(planning_period_s if planning_period_s > 0 else stage,
                   fallback_period_s if fallback_period_s > 0 else stage,
                   float(estimate_timeout_s), float(pose_timeout_s))

    @classmethod
    def from_params(cls, scenario: Scenario, params: dict) -> 'PlanningConfig':
        """Return the config from planner_node's parameters (``planning_period_s``, ...)."""
        return cls.for_scenario(scenario, float(params['planning_period_s']),
                                float(params['fallback_period_s']),
                                float(params['estimate_timeout_s']),
                                float(params['pose_timeout_s']))


def strategy_kwargs(params: dict) -> dict:
    """Return the strategy arguments from planner_node's parameters (0 = the default)."""
    out = {'n_headings': int(params['n_headings']), 'n_speeds': int(params['n_speeds'])}
    if float(params['horizon_s']) > 0:
        out['horizon_s'] = float(params['horizon_s'])
    if float(params['target_speed_mps']) > 0:
        out['target_speed_mps'] = float(params['target_speed_mps'])
    return out


def warm_up(strategy: Strategy, scenario: Scenario) -> None:
    """
    Decide once from the scenario's start (compile kernels, build grids), then reset.

    A strategy with a ``warm_up()`` method also gets that call (work its first
    decisions would not reach, such as a planner used only once a condition holds).
    """
    hook = getattr(strategy, 'warm_up', None)
    if callable(hook):
        hook()
    ws = scenario.workspace
    obs = scenario.observer.start or (ws.width / 2, ws.height / 2)
    strategy.decide(ObserverState(obs), TargetBelief(scenario.target.start or obs), 0.0)
    strategy.reset()


@dataclass(frozen=True)
class PlanOutcome:
    """
    What one decision attempt gave.

    ``decision`` is None when the step refused (``problem`` says why: a stale pose, a
    failing strategy); ``elapsed_s`` is the decision's compute time by the clock given.
    """

    t_s: float
    decision: Optional[Decision] = None
    elapsed_s: float = 0.0
    problem: str = ''
    #: Whether the decision planned from the target as seen (False: lost, searching).
    target_seen: bool = False
    #: A team's decisions, one per member in the team's order (``decision`` is the
    #: first's); empty for a single observer.
    decisions: tuple = ()


@dataclass(frozen=True)
class PlanRequest:
    """A decision due at ``t_s``: the observer pose and belief a strategy decides from."""

    t_s: float
    observer: ObserverState
    belief: TargetBelief
    #: A team's poses, one per member (``observer`` is the first's); empty for one.
    team: tuple = ()


#: A loop stepped one decision at a time: it yields each decision request and is sent
#: the outcome of each (``run_loop``); its return value is the loop's record.
Loop = Generator[PlanRequest, PlanOutcome, object]


def run_loop(loop: Loop, planning: 'PlanningStep') -> object:
    """Run ``loop`` to its end, answering every request with ``planning``'s strategy."""
    outcome = None
    try:
        while True:
            outcome = planning.answer(loop.send(outcome))
    except StopIteration as stop:
        return stop.value


class PlanningStep:
    """Decide with a strategy on the planner's schedule (see the module docstring)."""

    def __init__(self, strategy: Strategy, config: PlanningConfig, name: str = '',
                 clock: Optional[Callable[[], float]] = None, team_size: int = 1) -> None:
        self.strategy = strategy
        #: The members' latest poses (a team decides once every member's pose came).
        self.team_poses: list[Optional[ObserverState]] = [None] * max(1, int(team_size))
        self.config = config
        self.name = name or getattr(strategy, 'name', type(strategy).__name__)
        self.clock = clock
        self.belief: Optional[TargetBelief] = None
        #: The estimate of the last image that saw the target.
        self.seen_belief: Optional[TargetBelief] = None
        self.observer: Optional[ObserverState] = None
        self.detected = True
        self.last_decision: Optional[Decision] = None
        self.decided_s = -float('inf')
        self.image_rx_s = -float('inf')
        #: False once the tracker lost liveliness, until it is alive again.
        self.tracker_alive = True
        self.tracker_lost_s = -float('inf')

    def on_tracker_alive(self, alive: bool, now_s: float) -> Optional[PlanOutcome]:
        """
        Note the tracker's liveliness; its loss is a lost target at once.

        Returns the outcome of the decision taken at once on a loss (None when there
        was no change, or an input is still missing).
        """
        alive = bool(alive)
        if alive == self.tracker_alive:
            return None
        self.tracker_alive = alive
        if alive:
            return None
        self.tracker_lost_s = now_s
        self.detected = False
        return self.decide(now_s)

    def on_estimate(self, belief: TargetBelief) -> None:
        """Keep the latest target estimate (not one of a lost tracker, delivered late)."""
        if not self.tracker_alive and belief.stamp_s > self.tracker_lost_s + HEAL_MARGIN_S:
            self.tracker_alive = True  # sent after the loss: the tracker lives
        if self.tracker_alive:
            self.belief = belief

    def on_pose(self, observer: ObserverState, member: int = 0) -> None:
        """Keep the latest pose of the observer (of team member ``member``)."""
        self.team_poses[member] = observer
        if member == 0:
            self.observer = observer

    def on_detected(self, detected: bool, now_s: float) -> Optional[PlanOutcome]:
        """
        Note whether the latest image saw the target and decide if the period allows.

        Returns the outcome of the decision, or None when none was due (or an input is
        still missing).
        """
        return self.decide(now_s) if self.detected_due(detected, now_s) else None

    def detected_due(self, detected: bool, now_s: float) -> bool:
        """Note whether the latest image saw the target; return True when a decision is due."""
        self.detected = bool(detected) and self.tracker_alive
        if self.detected and self.belief is not None:
            self.seen_belief = self.belief
        self.image_rx_s = now_s
        return now_s - self.decided_s >= self.config.period_s - _EPS_S

    def on_timer(self, now_s: float) -> Optional[PlanOutcome]:
        """Decide when neither a decision nor an image came for a fallback period."""
        return self.decide(now_s) if self.timer_due(now_s) else None

    def timer_due(self, now_s: float) -> bool:
        """Return True when neither a decision nor an image came for a fallback period."""
        return min(now_s - self.decided_s, now_s - self.image_rx_s) >= \
            self.config.fallback_period_s - _EPS_S

    def planning_belief(self, now_s: float) -> TargetBelief:
        """Return the belief the strategy plans from at now_s (lost: the last one seen)."""
        seen = self.tracker_alive and self.detected and \
            now_s - self.belief.stamp_s <= self.config.estimate_timeout_s
        last = self.belief if seen or self.seen_belief is None else self.seen_belief
        return replace(last, visible=seen)

    def decide(self, now_s: float) -> Optional[PlanOutcome]:
        """Decide now (None until both inputs arrived); a refusal names its problem."""
        request = self.request(now_s)
        return self.answer(request) if isinstance(request, PlanRequest) else request

    def request(self, now_s: float) -> Union[PlanRequest, PlanOutcome, None]:
        """
        Return the decision due now as a request, or why there is none.

        None until both inputs arrived; a refusal (a stale pose) is a ``PlanOutcome``
        naming its problem.
        """
        poses = [self.observer] + self.team_poses[1:]
        if self.belief is None or None in poses:
            return None
        for i, pose in enumerate(poses):
            age = now_s - pose.stamp_s
            if age > self.config.pose_timeout_s:
                who = 'observer' if i == 0 else f'team member {i}'
                return PlanOutcome(now_s, problem=f'/{who}/pose: stale ({age:.2f} s old): '
                                   'not planning')
        team = tuple(poses) if len(poses) > 1 else ()
        return PlanRequest(now_s, self.observer, self.planning_belief(now_s), team)

    def answer(self, request: PlanRequest) -> PlanOutcome:
        """Answer a request with the strategy (a failure costs this period's goal)."""
        t0 = self.clock() if self.clock else 0.0
        decisions = ()
        try:
            if request.team:
                out = self.strategy.decide_team(request.team, request.belief, request.t_s)
                decisions = out.decisions
                decision = decisions[0]
            else:
                decision = self.strategy.decide(request.observer, request.belief, request.t_s)
        except STRATEGY_ERRORS as exc:
            return PlanOutcome(request.t_s, problem=f'planner: {self.name} failed on this '
                               f'input ({type(exc).__name__}: {exc}); no goal this period')
        elapsed = (self.clock() - t0) if self.clock else 0.0
        return self.complete(request, decision, elapsed, decisions)

    def complete(self, request: PlanRequest, decision: Decision,
                 elapsed_s: float = 0.0, decisions: tuple = ()) -> PlanOutcome:
        """
        Take ``decision`` as the answer to ``request`` (made here or by an outside agent).

        A team's answer gives every member's decision in ``decisions``.
        """
        self.last_decision = decision
        self.decided_s = request.t_s
        return PlanOutcome(request.t_s, decision, elapsed_s, target_seen=request.belief.visible,
                           decisions=tuple(decisions))
