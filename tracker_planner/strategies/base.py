"""
Strategy interface, value types and registry for the on-line planners (paper Sec. 4).

A strategy is built once per scenario with ``make_strategy(name, scenario, **params)``
and then called every planning stage::

    decision = strategy.decide(observer, belief, time_s)

``observer`` is an :class:`ObserverState` (map frame), ``belief`` a
:class:`TargetBelief` (the tracker's estimate, map frame) and ``time_s`` the
current time.  The returned :class:`Decision` names the chosen action (stay, or one
heading x speed held for one stage), the goal point it reaches, a short path, the
action's score and the score's name (``t_esc_s``, ``p_visible``, ...).

Registering a strategy (tracker_planner.optimal does it the same way)::

    @register('my_strategy')
    class MyStrategy(Strategy):
        def decide(self, observer, belief, time_s): ...

and add the defining module to ``STRATEGY_MODULES`` in
``tracker_planner/strategies/__init__.py`` (one line); modules are imported lazily
on first use, so a strategy module may import anything in the core.  Strategies of
other packages need no line here: they are entry points of the group
``tracker_planner.strategies``, or named ``module:attr``
(:mod:`tracker_planner.strategies.plugins`; docs/strategies.md, "Write your own
strategy").
"""

from __future__ import annotations

from dataclasses import dataclass
import importlib
import math
import numbers
from typing import Any, Callable, Optional, Sequence

import numpy as np
from tracker_planner.actions import Action, ActionSet
from tracker_planner.errors import InputError
from tracker_planner.scenario import Scenario
from tracker_planner.state import ObserverState, Point, TargetBelief

#: Strategies extrapolate a (possibly lost) estimate at most this far (s).
MAX_EXTRAPOLATION_S = 1.0


@dataclass(frozen=True)
class Decision:
    """
    A strategy's output for one stage.

    ``goal`` is where the observer should be at the next stage; ``path`` a short
    polyline from the current position to the goal (and possibly beyond, for
    look-ahead strategies); ``score`` the chosen action's value under ``score_name``
    (larger is better); ``action`` the chosen candidate; ``n_candidates`` how many
    collision-free candidates were scored.
    """

    goal: Point
    path: tuple[Point, ...]
    score: float
    score_name: str
    action: Action
    n_candidates: int = 1
    strategy: str = ''


def candidate_actions(scenario: Scenario, observer: ObserverState, *, n_headings: int = 16,
                      n_speeds: int = 4, duration_s: Optional[float] = None,
                      max_speed_mps: Optional[float] = None,
                      heading_offset_rad: float = 0.0) -> ActionSet:
    """
    Return stay plus ``n_headings`` x ``n_speeds`` straight moves, collision-free.

    Speeds are ``max_speed * (s+1)/n_speeds``; headings ``offset + 2*pi*m/n_headings``;
    each move lasts ``duration_s`` (default: the scenario's stage period).
    """
    from tracker_planner import geometry
    dt = scenario.stage_period if duration_s is None else float(duration_s)
    vmax = scenario.observer.max_speed if max_speed_mps is None else float(max_speed_mps)
    start = observer.xy
    headings = heading_offset_rad + 2 * math.pi * np.arange(n_headings) / max(1, n_headings)
    speeds = vmax * (np.arange(n_speeds) + 1.0) / max(1, n_speeds)
    hh, ss = np.meshgrid(headings, speeds, indexing='ij')
    hh = np.concatenate([[0.0], hh.ravel()])
    ss = np.concatenate([[0.0], ss.ravel()])
    ends = start + (ss * dt)[:, None] * np.stack([np.cos(hh), np.sin(hh)], axis=1)
    ok = geometry.segments_free(scenario, scenario.observer.radius,
                                np.broadcast_to(start, ends.shape), ends)
    ok[0] = True
    return ActionSet(start, ends[ok], hh[ok], ss[ok], dt)


class Strategy:
    """
    Base class of on-line strategies: ``decide`` maps (observer, belief, time) to a Decision.

    Subclasses set ``score_name`` and implement ``score_actions`` (vectorised, larger
    is better) or override ``decide``.  Common parameters: ``n_headings`` (M),
    ``n_speeds`` (S), ``horizon_s`` (action duration, default the stage period),
    ``target_speed_mps`` (the bound ||v_t||, default the scenario's target max speed).
    Strategies may keep state between calls; ``reset()`` clears it.
    """

    name = ''
    score_name = 'score'

    def __init__(self, scenario: Scenario, *, n_headings: int = 16, n_speeds: int = 4,
                 horizon_s: Optional[float] = None, target_speed_mps: Optional[float] = None,
                 **params: Any) -> None:
        if params:
            known = ', '.join(sorted(self.extra_params())) or 'none'
            bad = ', '.join(sorted(set(params) - set(self.extra_params())))
            if bad:
                raise InputError(f'strategy {self.name}: unknown parameter(s) {bad} '
                                 f'(extra parameters: {known})')
        self.scenario = scenario
        self.n_headings = int(n_headings)
        self.n_speeds = int(n_speeds)
        self.horizon_s = float(scenario.stage_period if horizon_s is None else horizon_s)
        vt = scenario.target.max_speed if target_speed_mps is None else target_speed_mps
        self.target_speed_mps = float(vt)
        self.params = dict(params)

    @classmethod
    def extra_params(cls) -> dict[str, Any]:
        """Return the strategy-specific parameters and their defaults."""
        return {}

    @classmethod
    def param_help(cls) -> dict[str, str]:
        """Return a description of some ``extra_params`` keys (planner_node describes them)."""
        return {}

    def param(self, key: str) -> Any:
        """Return a strategy-specific parameter (or its default)."""
        return self.params.get(key, self.extra_params()[key])

    def reset(self) -> None:
        """Forget any state kept between decisions."""

    def candidates(self, observer: ObserverState) -> ActionSet:
        """Return this strategy's candidate actions from ``observer``."""
        return candidate_actions(self.scenario, observer, n_headings=self.n_headings,
                                 n_speeds=self.n_speeds, duration_s=self.horizon_s)

    def score_actions(self, actions: ActionSet, observer: ObserverState,
                      belief: TargetBelief, time_s: float) -> np.ndarray:
        """Return one score per candidate (larger is better)."""
        raise NotImplementedError

    def decide(self, observer: ObserverState, belief: TargetBelief, time_s: float) -> Decision:
        """Score every candidate and return the best (ties: the earliest, i.e. stay first)."""
        actions = self.candidates(observer)
        scores = np.asarray(self.score_actions(actions, observer, belief, time_s), dtype=float)
        return self.pick(actions, scores)

    def estimate(self, belief: TargetBelief, time_s: float) -> Point:
        """Return the target position to plan from: CV prediction, at most 1 s ahead."""
        return belief.predicted(time_s, MAX_EXTRAPOLATION_S).position

    def geodesic_to(self, actions: ActionSet, point: Point) -> np.ndarray:
        """Return the shortest free-path distance (observer C-space) from ``point`` to each end."""
        from tracker_planner.strategies.geodesic import geodesic_grid
        gg = geodesic_grid(self.scenario.workspace, self.scenario.observer.radius,
                           float(self.params.get('resolution_m', 0.15)))
        return gg.lookup(gg.field(point), actions.ends)

    def approach(self, actions: ActionSet, belief: TargetBelief, time_s: float) -> Decision:
        """Return the move that most shortens the free path to the estimate (search mode)."""
        d = self.geodesic_to(actions, self.estimate(belief, time_s))
        dec = self.pick(actions, -d)
        return Decision(dec.goal, dec.path, 0.0, self.score_name, dec.action,
                        dec.n_candidates, self.name)

    def pick(self, actions: ActionSet, scores: np.ndarray,
             tie_break: Optional[np.ndarray] = None) -> Decision:
        """Return the Decision for the best score; ``tie_break`` (smaller wins) splits ties."""
        scores = np.where(np.isfinite(scores) | (scores == np.inf), scores, -np.inf)
        best = scores.max()
        close = np.flatnonzero(scores >= best - 1e-9 * max(1.0, abs(best)))
        if tie_break is not None and len(close) > 1:
            i = int(close[np.argmin(np.asarray(tie_break)[close])])
        else:
            i = int(close[0])
        a = actions.action(i)
        return Decision(goal=a.end, path=(a.start, a.end), score=float(scores[i]),
                        score_name=self.score_name, action=a, n_candidates=len(actions),
                        strategy=self.name)


StrategyFactory = Callable[..., Strategy]

#: name -> factory(scenario, **params).  Filled by ``register``.
REGISTRY: dict[str, StrategyFactory] = {}


def register(name: str) -> Callable[[StrategyFactory], StrategyFactory]:
    """Return a decorator that registers a strategy class (or factory) under ``name``."""
    def wrap(factory: StrategyFactory) -> StrategyFactory:
        if isinstance(factory, type) and issubclass(factory, Strategy):
            factory.name = name
        REGISTRY[name] = factory
        return factory
    return wrap


def module_stem(module: str) -> str:
    """Return the prefix of every name a strategy module registers (``a.b.chase`` -> chase)."""
    parts = module.split('.')
    return parts[-2] if parts[-1] == 'strategies' else parts[-1]


def _load_modules(until: Optional[str] = None) -> None:
    """
    Import the registering modules in order; stop once ``until`` is registered.

    With ``until``, only the modules whose stem begins it: a module registers names that
    begin with its stem (a test checks it), so a plugin's name imports no built-in.
    """
    from tracker_planner import strategies
    for module in strategies.STRATEGY_MODULES:
        if until is not None and until in REGISTRY:
            return
        if until is None or until.startswith(module_stem(module)):
            importlib.import_module(module)


def strategy_names() -> Sequence[str]:
    """Return the built-in and installed plugin (entry point) strategy names, sorted."""
    from tracker_planner.strategies import plugins
    _load_modules()
    return sorted(set(REGISTRY) | set(plugins.plugin_names()))


#: Parameters every strategy takes (Strategy.__init__), besides its ``extra_params``.
COMMON_PARAMS = ('n_headings', 'n_speeds', 'horizon_s', 'target_speed_mps')


def _resolve(name: str) -> tuple[StrategyFactory, Optional[str]]:
    """
    Return the factory of strategy ``name`` and, for a plugin, the label errors name it by.

    Built-in names first, then plugins (``module:attr``, entry points); raises
    InputError for unknown names and PluginError for plugins that cannot be used.
    """
    from tracker_planner.strategies import plugins
    if not plugins.is_reference(name):
        # Import only as far as the module that registers ``name``: a (re)starting node
        # pays for one strategy's imports, not all of them (optimal, offline are heavy).
        _load_modules(until=name)
        if name in REGISTRY:
            return REGISTRY[name], None
    found = plugins.find(name)
    if found is None:
        raise InputError(f'unknown strategy {name!r} (known: {", ".join(strategy_names())}; '
                         'or module:attr of a Strategy subclass or factory)')
    return found


def _error(name: str, label: Optional[str], problem: str) -> InputError:
    """Return the error of strategy ``name``: PluginError naming a plugin by ``label``."""
    if label is None:
        return InputError(f'strategy {name}: {problem}')
    from tracker_planner.strategies.plugins import PluginError
    return PluginError(label, problem)


def _declared(factory: StrategyFactory, name: str,
              label: Optional[str]) -> Optional[dict[str, Any]]:
    """Return a factory's ``extra_params()`` (None when it declares none); InputError if bad."""
    extra = getattr(factory, 'extra_params', None)
    if not callable(extra):
        return None
    try:
        declared = extra()
    except Exception as exc:  # a plugin's own code: report it, whatever it raised
        raise _error(name, label, f'extra_params() failed: {type(exc).__name__}: '
                                  f'{exc}') from None
    if not isinstance(declared, dict) or not all(isinstance(k, str) for k in declared):
        raise _error(name, label, 'extra_params() must return a dict of parameter names '
                                  f'and defaults, got {type(declared).__name__}')
    return dict(declared)


def _type_problem(default: Any, value: Any) -> str:
    """Return what is wrong with ``value`` for a parameter defaulting to ``default``, or ''."""
    kinds = ((bool, (bool,), 'a bool'), (int, (numbers.Integral,), 'an integer'),
             (float, (numbers.Real,), 'a number'), (str, (str,), 'a string'))
    for kind, accepted, words in kinds:
        if isinstance(default, kind):
            ok = isinstance(value, accepted) and (kind is bool or not isinstance(value, bool))
            return '' if ok else f'expected {words}, got {type(value).__name__} {value!r}'
    return ''


def check_params(name: str, params: dict[str, Any]) -> None:
    """
    Check ``params`` against strategy ``name``'s parameters, building nothing.

    Names must be common ones (n_headings, ...) or the strategy's ``extra_params``,
    and a value must have its default's type (bool, integer, number, string; an
    integer passes for a number).  A factory that declares no ``extra_params`` is
    left to check its own.  Raises InputError (PluginError for plugins).
    """
    factory, label = _resolve(name)
    _check(factory, name, label, params)


def _check(factory: StrategyFactory, name: str, label: Optional[str],
           params: dict[str, Any]) -> None:
    declared = _declared(factory, name, label)
    if declared is None:
        return
    unknown = sorted(set(params) - set(declared) - set(COMMON_PARAMS))
    if unknown:
        known = ', '.join(sorted(declared)) or 'none'
        raise _error(name, label, f'unknown parameter(s) {", ".join(unknown)} '
                                  f'(extra parameters: {known})')
    for key in sorted(set(params) & set(declared)):
        problem = _type_problem(declared[key], params[key])
        if problem:
            raise _error(name, label, f'parameter {key}: {problem}')


def strategy_defaults(name: str) -> dict[str, Any]:
    """
    Return the strategy-specific parameters of ``name`` and their defaults, building nothing.

    A factory that is not a Strategy class may say them with an ``extra_params``
    attribute (a callable), else it has none.  Raises InputError for unknown names
    (PluginError for plugins that cannot be used).
    """
    factory, label = _resolve(name)
    return _declared(factory, name, label) or {}


def strategy_help(name: str) -> dict[str, str]:
    """
    Return the descriptions strategy ``name`` gives its parameters (``param_help``), if any.

    A factory may give them with a ``param_help`` attribute (a callable); a plugin's
    that fails or returns no dict of strings counts as none.
    """
    factory, _ = _resolve(name)
    given = getattr(factory, 'param_help', None)
    try:
        text = given() if callable(given) else {}
    except Exception:  # a plugin's own code: descriptions are optional, so do without
        return {}
    if not isinstance(text, dict):
        return {}
    return {str(k): str(v) for k, v in text.items()}


def make_strategy(name: str, scenario: Scenario, **params: Any) -> Strategy:
    """
    Build the strategy ``name`` for ``scenario``: a built-in, an entry point or module:attr.

    Raises InputError naming the known strategies when ``name`` is unknown, the
    parameter when ``params`` do not fit (:func:`check_params`), and PluginError
    (one line naming the plugin) when a plugin cannot be used.
    """
    from tracker_planner.strategies import plugins
    factory, label = _resolve(name)
    _check(factory, name, label, params)
    if label is None:
        return factory(scenario, **params)
    return plugins.build(factory, name, label, scenario, params)
