"""
Map-free tracking: the observer plans on what its scan has shown, not on the scenario's map.

- :mod:`.scan_model`: the local visibility region of a scan, the log-odds occupancy
  grid that accumulates the views, and the planning map built from it (unknown space
  is an obstacle for motion and a hiding place for the target);
- :mod:`.planning`: ``MapFree``, which runs any strategy on the scan model, and
  ``MAP_MODES`` (``known`` | ``scan``).
"""

from tracker_planner.mapfree.planning import make_planner_strategy, MAP_MODES, MapFree
from tracker_planner.mapfree.scan_model import (local_view, LocalView, OccupancyGrid,
                                                ScanGeometry, ScanModel, ScanModelConfig)

__all__ = ['local_view', 'LocalView', 'make_planner_strategy', 'MAP_MODES', 'MapFree',
           'OccupancyGrid', 'ScanGeometry', 'ScanModel', 'ScanModelConfig']
