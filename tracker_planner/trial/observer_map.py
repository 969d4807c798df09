"""
The map a map-free observer built during a trial, rebuilt from its bag.

The planner of a ``map: scan`` trial keeps its scan model in memory only; this
module replays what it read -- each /observer/camera/scan with the latest
/observer/pose stamped at or before it and the target estimate of that time --
through the same :class:`~tracker_planner.mapfree.scan_model.ScanModel`, so the
trial picture can show the map as the observer knew it at the end.
"""

from __future__ import annotations

import os

import numpy as np
from tracker_planner.mapfree.scan_model import ScanModel
from tracker_planner.scenario import Scenario
from tracker_planner.trial.bag import iter_raw, jazzy_typestore
from tracker_planner.trial.metrics import TrialData

SCAN_TOPIC = '/observer/camera/scan'


def rebuild_observer_map(bag_dir: str | os.PathLike, data: TrialData,
                         scenario: Scenario) -> tuple[ScanModel, int]:
    """Return (the scan model after every scan of the bag, the number of scans used)."""
    model = ScanModel(scenario)
    pose, est = data.observer_pose, data.target_estimate
    store = jazzy_typestore()
    used = 0
    for _, msgtype, _, raw in iter_raw(bag_dir, [SCAN_TOPIC]):
        msg = store.deserialize_cdr(raw, msgtype)
        t = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        k = int(np.searchsorted(pose.t_s, t + 1e-9)) - 1
        if k < 0:
            continue
        ranges = np.asarray(msg.ranges, dtype=float)
        ranges = np.where(np.isnan(ranges) | (ranges < 0), np.inf, ranges)
        if len(ranges) != model.geometry.n_beams:
            continue
        target = est.at(np.array([t]))[0] if len(est) else None
        model.integrate(pose.xy[k], float(pose.yaw[k]), ranges, target)
        used += 1
    model.refresh(float('inf'), force=True)
    return model, used


def map_summary(model: ScanModel, scans: int) -> dict:
    """Return the summary block of an observer's map: scans and the share of each kind."""
    g = model.grid
    n = g.log_odds.size
    return {'scans': int(scans), 'resolution_m': float(g.grid.resolution),
            'known_free_fraction': float(g.known_free().sum() / n),
            'occupied_fraction': float(g.occupied().sum() / n),
            'unknown_fraction': float(g.unknown().sum() / n)}
