"""
Run any strategy on the scan model instead of the scenario's map (``map: scan``).

``MapFree(strategy, model)`` is a Strategy: scans go in with ``on_scan`` (the pose's
position and the camera's map-frame yaw at the scan's stamp, the calibrated ranges),
and each ``decide`` first integrates the scans that came since the last decision
into the occupancy grid, rebuilds the planning map when it is due
(``ScanModel.refresh``) and hands it to the wrapped strategy
(``Strategy.use_scenario``), then lets the strategy decide.  The integration is
part of the decision, so a decision's measured time includes the model's update.

The wrapped strategy is built on ``model.scenario`` (the scenario's robots and
sensor on the workspace rectangle, every cell unknown), never on the scenario's
obstacles.
"""

from __future__ import annotations

from typing import Any, Optional

import numpy as np
from tracker_planner.errors import InputError
from tracker_planner.mapfree.scan_model import ScanModel, ScanModelConfig
from tracker_planner.scenario import Scenario
from tracker_planner.state import ObserverState, TargetBelief
from tracker_planner.strategies.base import Decision, make_strategy, Strategy

#: Where the strategies' obstacles come from: the scenario file, or the observer's scan.
MAP_MODES = ('known', 'scan')


class MapFree(Strategy):
    """A strategy planning on a ScanModel (see the module docstring)."""

    def __init__(self, strategy: Strategy, model: ScanModel) -> None:
        # No Strategy.__init__: every setting is the wrapped strategy's.
        self.inner = strategy
        self.model = model
        self.name = strategy.name
        self.score_name = strategy.score_name
        self._pending: list[tuple[Any, float, np.ndarray, Optional[tuple]]] = []
        # A strategy that reads the local visibility region itself (escape_tree) gets
        # the model's latest scan.
        attach = getattr(strategy, 'attach_model', None)
        if callable(attach):
            attach(model)

    @property
    def scenario(self) -> Scenario:
        """Return the planning scenario: the scan model's current map."""
        return self.model.scenario

    @property
    def horizon_s(self) -> float:
        """Return the wrapped strategy's action duration."""
        return self.inner.horizon_s

    def on_scan(self, origin, camera_yaw_rad: float, ranges_m, target_xy=None) -> None:
        """Queue a scan (map-frame position and camera yaw at its stamp) for the next decision."""
        self._pending.append((tuple(origin), float(camera_yaw_rad),
                              np.asarray(ranges_m, dtype=float),
                              None if target_xy is None else tuple(target_xy)))

    def update(self, time_s: float) -> bool:
        """Integrate the queued scans and refresh the map if due; True when it changed."""
        for origin, yaw, ranges, target in self._pending:
            self.model.integrate(origin, yaw, ranges, target)
        self._pending.clear()
        if self.model.refresh(time_s):
            self.inner.use_scenario(self.model.scenario)
            return True
        return False

    def decide(self, observer: ObserverState, belief: TargetBelief, time_s: float) -> Decision:
        """Update the model with the queued scans, then decide with the wrapped strategy."""
        self.update(time_s)
        return self.inner.decide(observer, belief, time_s)

    def reset(self) -> None:
        """Forget the wrapped strategy's state (the map is kept: the world did not change)."""
        self.inner.reset()


def make_planner_strategy(name: str, scenario: Scenario, map_mode: str = 'known',
                          n_beams: int = 720,
                          model_config: ScanModelConfig = ScanModelConfig(),
                          **params: Any) -> Strategy:
    """
    Build strategy ``name`` for ``scenario`` with its map from the scenario or the scan.

    ``known``: ``make_strategy(name, scenario)``.  ``scan``: the strategy built on a
    fresh ScanModel of ``scenario`` (its obstacles dropped), wrapped in MapFree.
    """
    if map_mode == 'known':
        from tracker_planner.strategies.team import make_scenario_strategy
        return make_scenario_strategy(name, scenario, **params)
    if map_mode != 'scan':
        raise ValueError(f'unknown map mode {map_mode!r} (known: {", ".join(MAP_MODES)})')
    if len(scenario.team) > 1:
        raise InputError(f'{scenario.name}: map-free planning drives one observer; '
                         f'this scenario has a team of {len(scenario.team)}')
    model = ScanModel(scenario, n_beams, model_config)
    return MapFree(make_strategy(name, model.scenario, **params), model)
