"""The perception steps: odometry bookkeeping, frame pairing, pose-by-stamp lookup, drops."""

import math

import numpy as np
import pytest
from sim_world.world import World
from tracker_planner.loop.perception import (initial_pose, LocalizerStep, observer_state,
                                             target_belief, TrackerStep)
from tracker_planner.loop.settings import node_parameters
from tracker_planner.perception.localizer import PoseBelief
from tracker_planner.perception.pipeline import PerceptionMap
from tracker_planner.perception.target_tracker import TrackState
from tracker_planner.pose import Pose2D
from tracker_planner.resources import resolve_scenario
from tracker_planner.scenario import load_scenario


@pytest.fixture(scope='module')
def scenario():
    return load_scenario(resolve_scenario('default'))


@pytest.fixture(scope='module')
def pmap(scenario):
    return PerceptionMap.from_scenario(scenario)


def _pose(t, x=1.5, y=1.2, yaw=0.0):
    return PoseBelief(t, (x, y, yaw), ((1e-4, 0, 0), (0, 1e-4, 0), (0, 0, 1e-5)))


def test_steps_build_from_the_nodes_parameter_files(pmap):
    loc = LocalizerStep.from_params(pmap, node_parameters('localizer_node'))
    assert loc.localizer.belief.mean == pmap.start_xyyaw
    assert loc.max_image_age_s == pytest.approx(0.8)
    trk = TrackerStep.from_params(pmap, node_parameters('tracker_node'))
    assert trk.tracker.config.target_radius_m == pmap.target_radius_m
    assert trk.publish_period_s == pytest.approx(0.05)


def test_localizer_odometry_drops_backwards_and_reports_jumps(pmap):
    step = LocalizerStep(pmap, initial_pose(pmap))
    assert step.on_odometry(1.0, Pose2D(1.5, 1.2, 0.0), 0.0, 0.0) == ''
    assert step.on_odometry(1.1, Pose2D(1.6, 1.2, 0.0), 1.0, 0.0) == ''
    assert step.localizer.belief.mean[0] == pytest.approx(1.6)
    assert 'backwards' in step.on_odometry(1.05, Pose2D(1.7, 1.2, 0.0), 1.0, 0.0)
    assert 'non-finite' in step.on_odometry(1.2, Pose2D(math.nan, 1.2, 0.0), 1.0, 0.0)
    assert 'max_odom_step_m' in step.on_odometry(1.2, Pose2D(9.0, 1.2, 0.0), 1.0, 0.0)
    # The published pose is predicted to now with the last twist (1 m/s along x).
    assert step.pose(1.3).mean[0] == pytest.approx(1.6 + 0.2, abs=1e-9)


def test_localizer_drops_frames_older_than_the_odometry(pmap, scenario):
    step = LocalizerStep(pmap, initial_pose(pmap), max_image_age_s=0.8)
    step.on_odometry(2.0, Pose2D(1.5, 1.2, 0.0), 0.0, 0.0)
    frame = World(scenario, seed=1).render_camera()
    assert 'stale' in step.on_detections(1.0, [])
    assert 'stale' in step.on_frame(1.0, frame.image, frame.scan_ranges())
    assert step.on_frame(1.5, frame.image, frame.scan_ranges()) == ''


def test_tracker_needs_a_pose_near_the_image_stamp(pmap, scenario):
    world = World(scenario, seed=2)
    frame = world.render_camera()
    step = TrackerStep(pmap, max_pose_age_s=0.5)
    assert 'no /observer/pose yet' in step.on_detections(0.0, [])[1]
    step.on_pose(_pose(-1.0))
    out, problem = step.on_frame(0.0, frame.image, frame.scan_ranges())
    assert out is None and 'within 0.5 s' in problem
    step.on_pose(_pose(0.02))
    step.on_pose(_pose(-0.01, x=9.0))   # nearest to the stamp: taken, though out of order
    out, problem = step.on_frame(0.0, frame.image, frame.scan_ranges())
    assert problem == '' and out.detected
    # Seen from x = 9.0, the target (truly at 3.5, 1.2, seen 2 m ahead) is placed at ~11.
    assert out.state.mean[0] == pytest.approx(9.0 + 2.0, abs=0.1)
    assert 'older than the track' in step.on_detections(-0.005, [])[1]


def test_tracker_prediction_only_when_images_stopped(pmap, scenario):
    frame = World(scenario, seed=3).render_camera()
    step = TrackerStep(pmap, publish_period_s=0.05)
    step.on_pose(_pose(0.0))
    out, _ = step.on_frame(0.0, frame.image, frame.scan_ranges())
    assert out.detected
    assert step.prediction(0.04) is None
    pred = step.prediction(0.06)
    assert pred.t_s == pytest.approx(0.06) and pred.detected is False


def test_belief_and_observer_state_carry_the_estimates():
    cov = np.diag([0.01, 0.02, 0.03, 0.04])
    state = TrackState(2.5, (1.0, 2.0, 0.3, -0.1), tuple(map(tuple, cov)), True)
    b = target_belief(state)
    assert b.position == (1.0, 2.0) and b.velocity == (0.3, -0.1) and b.stamp_s == 2.5
    assert b.visible and np.allclose(b.position_cov, cov[:2, :2])
    assert np.allclose(b.velocity_cov, cov[2:, 2:])
    o = observer_state(_pose(1.0, 3.0, 4.0, 0.5))
    assert o.position == (3.0, 4.0) and o.yaw_rad == 0.5 and o.stamp_s == 1.0


def test_calibration_step_fits_the_camera_after_its_collection(pmap, scenario):
    from sim_world.camera import CameraConfig
    from sim_world.world import WorldConfig
    from tracker_planner.loop.perception import CalibrationStep
    world = World(scenario, WorldConfig(odom_dist_noise_per_sqrt_m=0.0,
                                        odom_yaw_noise_per_sqrt_m=0.0,
                                        camera=CameraConfig(camera_yaw_offset_rad=0.05,
                                                            range_scale=1.02)), seed=1)
    step = CalibrationStep(pmap, collect_duration_s=2.0)
    assert not step.collecting and step.finish() is None
    world.command('observer', 0.0, 0.8)
    fitted_at = None
    for k in range(26):
        pose, _ = world.odometry('observer')
        assert step.on_odometry(world.time_s, pose) == ''
        if k % 2 == 0:
            frame = world.render_camera()
            step.on_frame(world.time_s, frame.image, frame.scan_ranges())
        if step.finish() is not None:
            assert fitted_at is None  # fitted once
            fitted_at = world.time_s
        world.step(0.1)
    assert fitted_at == pytest.approx(2.0) and not step.collecting
    result = step.result
    assert result.camera_yaw_offset_rad == pytest.approx(0.05, abs=0.005)
    assert result.range_scale == pytest.approx(1.02, abs=0.005)
    assert 'backwards' in step.on_odometry(1.0, Pose2D(0, 0, 0))


def test_calibration_step_spins_for_its_turns_then_stops_commanding(pmap):
    from tracker_planner.loop.perception import CalibrationStep
    step = CalibrationStep(pmap, collect_duration_s=99.0, spin_rate_radps=0.8, spin_turns=1.0)
    assert step.collect_s == pytest.approx(2 * math.pi / 0.8)  # the spin sets the duration
    assert step.spin_command() is None  # not collecting before the first odometry
    step.on_odometry(0.0, Pose2D(0.0, 0.0, 0.0))
    assert step.spin_command() == 0.8
    step.on_odometry(8.0, Pose2D(0.0, 0.0, 0.0))
    assert step.spin_command() is None  # 8 s > one turn at 0.8 rad/s
    assert CalibrationStep(pmap, collect_duration_s=2.0).spin_command() is None


def test_tracker_fuses_a_team_s_frames_of_a_stamp_once_all_came(pmap, scenario):
    frame = World(scenario, seed=2).render_camera()
    image, ranges = frame.image, frame.scan_ranges()
    step = TrackerStep(pmap, max_pose_age_s=0.5)
    for member in (0, 1):
        for t in (0.0, 0.1, 0.2):
            step.on_pose(_pose(t), member)
    assert step.on_view(0, 2, 0.0, image, ranges) == []           # waits for member 1
    fused = step.on_view(1, 2, 0.0, image, ranges)
    assert len(fused) == 1 and fused[0][1] == '' and fused[0][0].detected
    assert step.on_view(0, 2, 0.1, image, ranges) == []           # member 1's is dropped
    later = step.on_view(0, 2, 0.2, image, ranges)                # ... 0.1 goes as it is
    assert len(later) == 1 and later[0][0] is not None
