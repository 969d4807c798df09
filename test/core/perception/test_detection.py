"""Colour detector on synthetic panoramas with known bearings and ranges."""

import math

from conftest import default_room, frame, true_bearing
import numpy as np
import pytest
from tracker_planner import colours
from tracker_planner.perception import detection as det

STEP = 2 * math.pi / 720


def test_column_bearing_contract():
    b = det.column_bearings(720)
    assert b[0] == pytest.approx(math.pi - STEP / 2)
    assert b[359] == pytest.approx(STEP / 2)
    assert b[360] == pytest.approx(-STEP / 2)
    assert det.column_of_bearing(b[100], 720) == pytest.approx(100.0)


@pytest.mark.parametrize('pose', [(1.5, 1.2, 0.0), (6.0, 4.6, 2.0), (10.0, 2.0, -2.5)])
def test_landmark_bearings_and_ranges(pose):
    _, lm, radii, _ = default_room()
    image, ranges = frame(pose, seed=3)
    dets = [d for d in det.detect(image, ranges) if d.label >= 0]
    assert len(dets) >= 2
    for d in dets:
        # Every detection's code names the landmark really there.
        assert abs(det.wrap_check(d.bearing_rad - true_bearing(pose, lm[d.label]))) < STEP
        dist = math.hypot(*(lm[d.label] - pose[:2]))
        assert d.range_m == pytest.approx(dist - radii[d.label], abs=0.05)


def test_target_across_the_seam_is_one_blob():
    pose = (6.0, 4.5, 0.0)
    target = (4.0, 4.5)   # straight behind: bearing pi, columns 0 and W-1
    image, ranges = frame(pose, target=target)
    targets = [d for d in det.detect(image, ranges) if d.label == det.TARGET]
    assert len(targets) == 1
    assert abs(det.wrap_check(targets[0].bearing_rad - math.pi)) < STEP
    assert targets[0].range_m == pytest.approx(2.0 - 0.25, abs=0.05)
    assert det.range_from_width(targets[0].width_rad, 0.25) == pytest.approx(2.0, rel=0.1)


def test_dim_far_colours_still_classified():
    shade = 0.35
    rng = np.random.default_rng(0)
    img = np.zeros((32, 40, 3))
    img[:, 5:10] = np.asarray(colours.TARGET_RGB) * shade
    top, bottom = colours.landmark_code(13)
    img[:16, 20:24] = np.asarray(top) * shade
    img[16:, 20:24] = np.asarray(bottom) * shade
    img = np.clip(img + rng.normal(0, 4, img.shape), 0, 255).astype(np.uint8)
    labels = [(d.label, d.first_col, d.n_cols) for d in det.detect(img, None)]
    assert labels == [(det.TARGET, 5, 5), (13, 20, 4)]


def test_obstacle_and_background_give_nothing():
    img = np.zeros((32, 64, 3), np.uint8)
    img[:, 10:30] = colours.OBSTACLE_RGB
    assert det.detect(img, None) == []


def test_clipped_blob_is_partial():
    img = np.zeros((32, 720, 3), np.uint8)
    img[:, 100:102] = colours.TARGET_RGB     # 1 deg wide at 1.75 m: expect ~16 deg
    ranges = np.full(720, 1.75)
    (d,) = det.detect(img, ranges, radii_m={det.TARGET: 0.25})
    assert d.partial


@pytest.mark.parametrize('shape', [(32, 720), (32, 720, 4), (1, 720, 3)])
def test_bad_image_shape_raises(shape):
    with pytest.raises(ValueError):
        det.detect(np.zeros(shape, np.uint8), None)


def test_scan_size_mismatch_raises():
    with pytest.raises(ValueError):
        det.detect(np.zeros((32, 720, 3), np.uint8), np.ones(719))


@pytest.mark.parametrize('side', ['left', 'right'])
def test_one_side_clipped_blob_takes_its_clean_edge(side):
    # Target at 2 m straight ahead, half hidden by a nearer grey wall on one side.
    w, r, dist = 720, 0.25, 2.0
    half = math.asin(r / dist)
    bearings = det.column_bearings(w)
    img = np.zeros((32, w, 3), np.uint8)
    ranges_col = np.full(w, np.inf)
    on = np.abs(bearings) <= half
    img[:, on] = colours.TARGET_RGB
    ranges_col[on] = dist - r
    hide = (bearings > 0.02) if side == 'left' else (bearings < -0.02)
    hide &= np.abs(bearings) < 0.5
    img[:, hide] = colours.OBSTACLE_RGB
    ranges_col[hide] = 1.0
    (d,) = [d for d in det.detect(img, ranges_col[::-1], radii_m={det.TARGET: r})
            if d.label == det.TARGET]
    assert not d.partial
    assert abs(d.bearing_rad) < STEP
    assert d.range_m == pytest.approx(dist - r, abs=0.01)
