"""Least-squares calibration of the camera yaw offset and the scan range scale."""

import math

from conftest import default_room, frame
import numpy as np
import pytest
from tracker_planner.perception import calibration as cal
from tracker_planner.perception.detection import detect
import yaml


def _spin_samples(offset_rad, scale, n=37, odom_yaw_noise=0.0, target=None):
    rng = np.random.default_rng(5)
    out = []
    for k in range(n):
        yaw = 0.2 + k * 2 * math.pi / n
        pose = (1.5, 1.2, yaw)
        image, ranges = frame(pose, target=target, offset_rad=offset_rad, scale=scale,
                              seed=k)
        believed = (1.5, 1.2, yaw + rng.normal(0, odom_yaw_noise))
        out.append(cal.CalibrationSample(believed, tuple(detect(image, ranges)),
                                         tuple(ranges)))
    return out


@pytest.mark.parametrize('offset_deg, scale', [(3.0, 1.0), (-2.0, 1.04), (0.0, 0.97)])
def test_recovers_injected_offset_and_scale(offset_deg, scale):
    _, lm, radii, segs = default_room()
    res = cal.calibrate(_spin_samples(math.radians(offset_deg), scale, target=(3.5, 1.2)),
                        lm, radii, segs, 6.0)
    assert math.degrees(res.camera_yaw_offset_rad) == pytest.approx(offset_deg, abs=0.05)
    assert res.range_scale == pytest.approx(scale, abs=0.002)
    assert res.n_bearings > 40 and res.n_ranges > 1000


def test_scale_from_landmarks_alone():
    _, lm, radii, _ = default_room()
    res = cal.calibrate(_spin_samples(0.0, 1.05), lm, radii, None, 6.0)
    assert res.range_scale == pytest.approx(1.05, abs=0.005)


def test_no_data_gives_identity():
    res = cal.calibrate([], np.zeros((0, 2)), np.zeros(0))
    assert (res.camera_yaw_offset_rad, res.range_scale) == (0.0, 1.0)
    assert math.isinf(res.yaw_offset_sigma_rad)


def test_params_yaml_is_a_ros_params_file():
    res = cal.CalibrationResult(0.05, 1.02, 1e-4, 1e-4, 10, 100, 0.01, 0.01)
    data = yaml.safe_load(cal.params_yaml(res))
    for node in ('tracker_node', 'localizer_node'):
        params = data[node]['ros__parameters']
        assert params == {'camera_yaw_offset_rad': 0.05, 'range_scale': 1.02}
