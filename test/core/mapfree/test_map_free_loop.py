"""The closed loop in map-free mode: the planner and the controller plan on the scan model."""

import numpy as np
import pytest
from tracker_planner import geometry as geo
from tracker_planner import mapgen
from tracker_planner.evaluation import run_trial, trial_scenario, TrialSpec
from tracker_planner.geometry.grid import rasterize
from tracker_planner.loop.system import make_system
from tracker_planner.mapfree.planning import MapFree


@pytest.fixture(scope='module')
def world():
    return trial_scenario(TrialSpec('reach_guard', 'random', mapgen.generate('clutter', 5150),
                                    3))


@pytest.fixture(scope='module')
def run(world):
    system = make_system(world, 'reach_guard', 3, map_mode='scan')
    record = system.run(8.0)
    return system, record


def test_planner_and_controller_plan_on_the_scan_model(world, run):
    system, record = run
    strategy = system.planning.strategy
    assert isinstance(strategy, MapFree)
    planning_map = strategy.scenario
    # The controller's keep-clear map is the planner's scan model, not the world.
    assert system.driving.scenario is planning_map
    assert planning_map.workspace != world.workspace
    model = strategy.model
    assert model.view is not None and model.grid.known_free().any()
    # Seen free space is free in the world, up to the localizer's pose error and the
    # chord between two beams (a few cm): no known-free cell centre lies deeper than
    # 0.2 m inside a true obstacle, and few lie inside at all.
    free = model.grid.known_free()
    assert not (free & rasterize(geo.obstacle_union(world).buffer(-0.2), model.grid.grid)).any()
    assert geo.inside_obstacle(world, model.grid.grid.node_xy()[free]).mean() < 0.02
    # The observer moved (on what it had seen) and kept the target in view a while.
    xy = np.array(record.observer_xy)
    assert np.hypot(*(xy[-1] - xy[0])) > 0.3
    assert len(record.decision_times_s) > 10


@pytest.mark.parametrize('perception', ['ideal', 'camera'])
def test_map_free_trials_run_and_are_deterministic(world, perception):
    spec = TrialSpec('escape_tree', 'random', world, 3, duration_s=4.0,
                     perception=perception, map_mode='scan')
    a, b = run_trial(spec), run_trial(spec)
    assert a.map_mode == 'scan' and a.perception == perception
    assert a.visible_fraction == b.visible_fraction and a.mean_distance_m == b.mean_distance_m
    known = run_trial(TrialSpec('escape_tree', 'random', world, 3, duration_s=4.0,
                                perception=perception))
    assert known.map_mode == 'known'
    assert (known.mean_distance_m, known.visible_fraction) != (a.mean_distance_m,
                                                               a.visible_fraction)
