"""
Strategies from other packages: entry points and ``module:attr`` names.

A strategy name that is not a built-in one (``@register`` in ``STRATEGY_MODULES``) is
looked up here, in two forms:

- the name of an entry point of the group ``tracker_planner.strategies`` (a package's
  ``[project.entry-points."tracker_planner.strategies"]``), e.g. ``standoff``;
- ``module:attr`` (``attr`` may be dotted), imported directly, e.g.
  ``example_strategy_plugin:StandoffStrategy``. The module must be importable:
  installed, or its folder on ``PYTHONPATH``.

Either names a :class:`~tracker_planner.strategies.base.Strategy` subclass or a
factory ``f(scenario, **params)`` that returns a Strategy. Its per-strategy
parameters are the class's ``extra_params()`` (or the factory's ``extra_params``
attribute, a callable): planner_node declares them as typed ROS parameters and
``make_strategy`` checks names and types, as for the built-in strategies.

A bad plugin (its module does not import, the attribute is missing, it is not a
Strategy subclass or factory, its factory returns something else, its parameters are
wrong) raises :class:`PluginError`, one line that names the plugin and the problem.
Entry points are listed without importing them, so one broken installed plugin
does not affect the others: it is reported when it is used (built, or its
parameters asked for). A built-in name shadows an entry point of the same name.
"""

from __future__ import annotations

import importlib
from importlib import metadata
from typing import Any, Callable, Optional

from tracker_planner.errors import InputError

#: The entry-point group third-party strategies register in.
GROUP = 'tracker_planner.strategies'


class PluginError(InputError):
    """A strategy plugin that cannot be used: ``strategy plugin <label>: <problem>``."""

    def __init__(self, label: str, problem: str) -> None:
        self.label = label
        self.problem = problem
        super().__init__(f'strategy plugin {label}: {problem}')

    def __reduce__(self):
        """Pickle by label and problem (an evaluate worker's error reaches the parent)."""
        return type(self), (self.label, self.problem)


def is_reference(name: str) -> bool:
    """Return whether ``name`` is a ``module:attr`` reference rather than a registry name."""
    return ':' in name


def _entry_points() -> dict[str, list[metadata.EntryPoint]]:
    """Return the group's entry points by name (distributions' metadata only, no import)."""
    found: dict[str, list[metadata.EntryPoint]] = {}
    for ep in metadata.entry_points(group=GROUP):
        found.setdefault(ep.name, []).append(ep)
    return found


def plugin_names() -> list[str]:
    """Return the names of the installed entry points of the group, sorted (none imported)."""
    return sorted(_entry_points())


def _distribution(ep: metadata.EntryPoint) -> str:
    dist = getattr(ep, 'dist', None)
    return f'{dist.name} {dist.version}' if dist is not None else 'unknown distribution'


def _import(reference: str, label: str) -> Any:
    """Return the object ``module:attr`` names, or raise PluginError saying why not."""
    module_name, _, attr = reference.partition(':')
    if not module_name or not attr or ':' in attr:
        raise PluginError(label, f'{reference!r} is not a module:attr reference '
                                 '(e.g. my_package.strategies:MyStrategy)')
    try:
        obj = importlib.import_module(module_name)
    except ModuleNotFoundError as exc:
        if exc.name == module_name or module_name.startswith(f'{exc.name}.'):
            raise PluginError(label, f'no module named {exc.name!r} (is it installed, or '
                                     'its folder on PYTHONPATH?)') from None
        raise PluginError(label, f'importing {module_name} failed: '
                                 f'ModuleNotFoundError: {exc}') from None
    except Exception as exc:  # the plugin's own code: report it, whatever it raised
        raise PluginError(label, f'importing {module_name} failed: '
                                 f'{type(exc).__name__}: {exc}') from None
    for part in attr.split('.'):
        try:
            obj = getattr(obj, part)
        except AttributeError:
            raise PluginError(label, f'module {module_name} has no attribute '
                                     f'{attr!r}') from None
    return obj


def _factory(obj: Any, label: str) -> Callable:
    """Return ``obj`` when it is a Strategy subclass or a callable; else raise PluginError."""
    from tracker_planner.strategies.base import Strategy
    if isinstance(obj, type):
        if not issubclass(obj, Strategy):
            raise PluginError(label, f'class {obj.__module__}.{obj.__qualname__} is not a '
                                     'subclass of tracker_planner.strategies.Strategy')
        return obj
    if not callable(obj):
        raise PluginError(label, f'{type(obj).__name__} object is neither a Strategy '
                                 'subclass nor a factory f(scenario, **params)')
    return obj


def find(name: str) -> Optional[tuple[Callable, str]]:
    """
    Return the factory of plugin ``name`` and the label errors name it by, or None.

    None when ``name`` is neither a ``module:attr`` reference nor an installed entry
    point; PluginError when it is one but cannot be used.
    """
    if is_reference(name):
        return _factory(_import(name, name), name), name
    eps = _entry_points().get(name)
    if not eps:
        return None
    if len(eps) > 1:
        raise PluginError(name, 'entry point defined by several distributions: '
                                + ', '.join(f'{_distribution(ep)} ({ep.value})'
                                            for ep in eps))
    ep = eps[0]
    label = f'{name} ({ep.value}, from {_distribution(ep)})'
    return _factory(_import(ep.value, label), label), label


def build(factory: Callable, name: str, label: str, scenario, params: dict) -> Any:
    """
    Call a plugin's factory, check it returned a Strategy and name it ``name``.

    Whatever the plugin's code raises becomes PluginError naming the plugin.
    """
    from tracker_planner.strategies.base import Strategy
    try:
        strategy = factory(scenario, **params)
    except PluginError:
        raise
    except InputError as exc:
        raise PluginError(label, str(exc)) from None
    except (TypeError, ValueError) as exc:
        raise PluginError(label, f'bad parameters: {type(exc).__name__}: {exc}') from None
    except Exception as exc:  # the plugin's own code: report it, whatever it raised
        raise PluginError(label, f'building it failed: {type(exc).__name__}: {exc}') from None
    if not isinstance(strategy, Strategy):
        raise PluginError(label, f'factory returned {type(strategy).__name__}, not a '
                                 'tracker_planner.strategies.Strategy')
    strategy.name = name
    return strategy
