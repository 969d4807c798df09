"""The synthetic omnidirectional camera: bearings, widths, occlusion, ranges, offsets, colours."""

import math

import numpy as np
import pytest
from sim_world.camera import (bearing_to_column, Camera, CameraConfig, column_bearings,
                              HIT_LANDMARK0, HIT_NONE, HIT_OBSTACLE, HIT_TARGET)
from sim_world.world import World, WorldConfig
from tracker_planner.colours import landmark_code, TARGET_RGB
from tracker_planner.scenario import scenario_from_dict

W = 720


class _Pose:
    def __init__(self, x, y, yaw=0.0):
        self.x_m, self.y_m, self.yaw_rad = x, y, yaw


def room(obstacles=(), landmarks=(), min_range=0.0, max_range=50.0):
    return scenario_from_dict({
        'name': 'cam', 'workspace': [20.0, 20.0], 'obstacles': [list(o) for o in obstacles],
        'landmarks': [{'id': i + 1, 'position': list(p), 'radius': 0.1}
                      for i, p in enumerate(landmarks)],
        'observer': {'start': [10.0, 10.0], 'radius': 0.25, 'max_speed': 0.6},
        'target': {'start': [13.0, 10.0], 'radius': 0.25, 'max_speed': 0.6,
                   'motion': {'type': 'teleop'}},
        'sensor': {'min_range': min_range, 'max_range': max_range}})


def quiet(**kw):
    return CameraConfig(pixel_noise_std=0.0, **kw)


def test_column_bearing_layout():
    b = column_bearings(W)
    assert b[0] == pytest.approx(math.pi - math.pi / W)
    assert b[W // 2 - 1] == pytest.approx(math.pi / W)   # just left of straight ahead
    assert b[W // 2] == pytest.approx(-math.pi / W)      # just right
    assert bearing_to_column(0.0, W) == pytest.approx(W / 2 - 0.5)
    assert bearing_to_column(math.pi / 2, W) == pytest.approx(W / 4 - 0.5)


@pytest.mark.parametrize('bearing, dist, yaw', [(0.0, 3.0, 0.0), (1.2, 2.0, 0.3),
                                                (-2.5, 4.0, -1.0), (math.pi - 0.05, 5.0, 2.0)])
def test_target_pixels_at_expected_bearing_and_width(bearing, dist, yaw):
    scen = room()
    cam = Camera(scen, quiet())
    obs = _Pose(10.0, 10.0, yaw)
    tgt = _Pose(10.0 + dist * math.cos(yaw + bearing), 10.0 + dist * math.sin(yaw + bearing))
    frame = cam.render(obs, tgt)
    cols = np.flatnonzero(frame.hit == HIT_TARGET)
    assert cols.size > 0
    width_cols = 2 * math.asin(0.25 / dist) * W / (2 * math.pi)
    assert cols.size == pytest.approx(width_cols, abs=1.5)
    # circular mean of the target columns' bearings equals the true bearing
    b = column_bearings(W)[cols]
    mean = math.atan2(np.sin(b).sum(), np.cos(b).sum())
    assert math.remainder(mean - bearing, 2 * math.pi) == pytest.approx(0.0, abs=2 * math.pi / W)
    # the whole column is the target colour (no noise): every row
    centre = cols[np.argmin(np.abs(np.angle(np.exp(1j * (b - bearing)))))]
    column = frame.image[:, centre].astype(float)
    assert np.all(column.max(axis=1) > 0)
    chroma = column / column.sum(axis=1, keepdims=True)
    np.testing.assert_allclose(chroma, np.tile(np.array(TARGET_RGB) / sum(TARGET_RGB),
                                               (column.shape[0], 1)), atol=0.01)
    assert frame.ranges_m[centre] == pytest.approx(dist - 0.25, abs=0.02)


def test_occluded_target_is_absent():
    wall = [(11.0, 9.0), (12.0, 9.0), (12.0, 11.0), (11.0, 11.0)]
    cam = Camera(room(obstacles=[wall]), quiet())
    frame = cam.render(_Pose(10.0, 10.0), _Pose(13.0, 10.0))
    assert not np.any(frame.hit == HIT_TARGET)
    assert frame.hit[W // 2] == HIT_OBSTACLE
    assert frame.ranges_m[W // 2] == pytest.approx(1.0, abs=1e-3)
    # ... and visible again once it steps out from behind the wall
    frame = cam.render(_Pose(10.0, 10.0), _Pose(13.0, 13.5))
    assert np.any(frame.hit == HIT_TARGET)


def test_range_limits_hold():
    cam = Camera(room(min_range=1.0, max_range=4.0), quiet())
    obs = _Pose(10.0, 10.0)
    near = cam.render(obs, _Pose(10.5, 10.0))
    far = cam.render(obs, _Pose(15.0, 10.0))
    mid = cam.render(obs, _Pose(12.0, 10.0))
    assert not np.any(near.hit == HIT_TARGET)
    assert not np.any(far.hit == HIT_TARGET)
    assert np.any(mid.hit == HIT_TARGET)
    for frame in (near, far, mid):
        finite = np.isfinite(frame.ranges_m)
        assert np.all((frame.ranges_m[finite] >= 1.0) & (frame.ranges_m[finite] <= 4.0))
        assert np.all(frame.hit[~finite] == HIT_NONE)
        assert np.all(frame.image[:, ~finite] == 0)  # background is black
    # a too-near target still hides the wall behind it: occlusion is exact
    assert near.hit[W // 2] == HIT_NONE


def test_yaw_offset_shifts_the_image():
    scen = room(obstacles=[[(12, 12), (14, 12), (14, 14), (12, 14)]],
                landmarks=[(5.0, 5.0), (18.0, 3.0)])
    obs, tgt = _Pose(10.0, 10.0, 0.4), _Pose(8.0, 11.0)
    k = 37
    base = Camera(scen, quiet()).render(obs, tgt)
    shifted = Camera(scen, quiet(camera_yaw_offset_rad=k * 2 * math.pi / W)).render(obs, tgt)
    assert np.mean(shifted.hit == np.roll(base.hit, k)) > 0.99
    rolled = np.isclose(shifted.ranges_m, np.roll(base.ranges_m, k), rtol=1e-6)
    assert np.mean(rolled) > 0.99
    assert np.mean(np.isclose(shifted.ranges_m, base.ranges_m, rtol=1e-6)) < 0.5


def test_landmark_codes_shading_and_scan_order():
    scen = room(landmarks=[(14.0, 10.0), (10.0, 16.0)], max_range=8.0)
    cam = Camera(scen, quiet())
    frame = cam.render(_Pose(10.0, 10.0), _Pose(5.0, 5.0))
    h = frame.image.shape[0]
    for i, bearing, dist in ((0, 0.0, 4.0), (1, math.pi / 2, 6.0)):
        c = int(round(bearing_to_column(bearing, W)))
        assert frame.hit[c] == HIT_LANDMARK0 + i
        top, bottom = landmark_code(i)
        shade = 1 - 0.65 * (dist - 0.1) / 8.0
        np.testing.assert_allclose(frame.image[0, c], np.array(top) * shade, atol=1.0)
        np.testing.assert_allclose(frame.image[h - 1, c], np.array(bottom) * shade, atol=1.0)
    assert frame.image.dtype == np.uint8 and frame.image.shape == (32, W, 3)
    np.testing.assert_array_equal(frame.scan_ranges(), frame.ranges_m[::-1])


def test_range_scale_noise_and_drops():
    scen = room()
    obs, tgt = _Pose(10.0, 10.0), _Pose(13.0, 10.0)
    true = Camera(scen, quiet()).render(obs, tgt).ranges_m
    biased = Camera(scen, quiet(range_scale=1.05)).render(obs, tgt).ranges_m
    np.testing.assert_allclose(biased, true * 1.05)
    cam = Camera(scen, CameraConfig(pixel_noise_std=3.0, frame_drop_rate=0.3), seed=2)
    frames = [cam.render(obs, tgt) for _ in range(300)]
    assert np.mean([f.dropped for f in frames]) == pytest.approx(0.3, abs=0.08)
    clean = Camera(scen, quiet()).render(obs, tgt).image.astype(float)
    diff = frames[0].image.astype(float) - clean
    mask = (clean > 20) & (clean < 235)
    assert np.std(diff[mask]) == pytest.approx(3.0, rel=0.1)


def test_world_camera_masks_own_body_and_is_deterministic():
    scen = room()
    cfg = WorldConfig(camera=CameraConfig(pixel_noise_std=2.0))
    a = World(scen, config=cfg, seed=4).render_camera()
    b = World(scen, config=cfg, seed=4).render_camera()
    np.testing.assert_array_equal(a.image, b.image)
    # own body (radius 0.25 around the camera) is never seen: nearest return is far away
    assert np.nanmin(a.ranges_m) > 2.0
    assert np.any(a.hit == HIT_TARGET)
