"""Round trips of the perception adapters, and their rejection of bad messages."""

import math

from msg_adapters import perception as pa
import numpy as np
import pytest
from tracker_planner.perception.localizer import PoseBelief
from tracker_planner.perception.target_tracker import TrackState


def test_image_round_trip():
    img = np.random.default_rng(0).integers(0, 256, (32, 720, 3), dtype=np.uint8)
    msg = pa.image_to_ros(img, 1.5, 'observer/camera')
    assert (msg.encoding, msg.step, msg.header.frame_id) == ('rgb8', 2160, 'observer/camera')
    assert np.array_equal(pa.image_from_ros(msg), img)


def test_image_with_padded_rows():
    img = np.arange(2 * 4 * 3, dtype=np.uint8).reshape(2, 4, 3)
    msg = pa.image_to_ros(img, 0.0, 'c')
    msg.step = 16
    msg.data = b''.join(img[r].tobytes() + b'\0\0\0\0' for r in range(2))
    assert np.array_equal(pa.image_from_ros(msg), img)


@pytest.mark.parametrize('change', ['encoding', 'empty', 'short'])
def test_bad_images_raise(change):
    msg = pa.image_to_ros(np.zeros((32, 720, 3), np.uint8), 0.0, 'c')
    if change == 'encoding':
        msg.encoding = 'bgr8'
    elif change == 'empty':
        msg.height, msg.width, msg.data = 0, 0, b''
    else:
        msg.data = bytes(100)
    with pytest.raises(ValueError):
        pa.image_from_ros(msg)


def test_scan_round_trip_and_layout_check():
    r = np.linspace(0.5, 5.0, 720)
    r[3] = np.inf
    msg = pa.scan_to_ros(r, 2.0, 'observer/camera', 0.3, 6.0)
    assert np.allclose(pa.scan_from_ros(msg, 720), r, rtol=1e-6)
    msg.ranges[5] = float('nan')
    assert math.isinf(pa.scan_from_ros(msg, 720)[5])
    with pytest.raises(ValueError):
        pa.scan_from_ros(msg, 360)
    msg.angle_min = 0.0
    with pytest.raises(ValueError):
        pa.scan_from_ros(msg, 720)


def test_pose_belief_round_trip():
    cov = ((0.01, 0.002, 0.001), (0.002, 0.02, -0.003), (0.001, -0.003, 0.005))
    b = PoseBelief(3.25, (1.0, -2.0, 2.5), cov)
    msg = pa.pose_belief_to_ros(b)
    assert msg.header.frame_id == 'map'
    back = pa.pose_belief_from_ros(msg)
    assert back.t_s == pytest.approx(3.25)
    assert back.mean == pytest.approx(b.mean)
    assert np.allclose(back.cov_array(), b.cov_array())


def test_nan_pose_rejected():
    eye = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
    msg = pa.pose_belief_to_ros(PoseBelief(0.0, (0.0, 0.0, 0.0), eye))
    msg.pose.pose.position.x = float('nan')
    with pytest.raises(ValueError):
        pa.pose_belief_from_ros(msg)
    msg.pose.pose.position.x = 0.0
    msg.pose.covariance[0] = -1.0
    with pytest.raises(ValueError):
        pa.pose_belief_from_ros(msg)
    msg.pose.covariance[0] = 1e300
    with pytest.raises(ValueError):
        pa.pose_belief_from_ros(msg)


def test_track_round_trip():
    p = np.diag([0.01, 0.02, 0.03, 0.04])
    st = TrackState(4.0, (1.0, 2.0, -0.3, 0.4), tuple(map(tuple, p)), True, 0)
    msg = pa.track_to_ros(st)
    assert (msg.header.frame_id, msg.child_frame_id) == ('map', 'target/base_link')
    assert msg.twist.twist.linear.x == pytest.approx(0.5)
    t, mean, cov = pa.track_from_ros(msg)
    assert t == pytest.approx(4.0)
    assert mean == pytest.approx([1.0, 2.0, -0.3, 0.4])
    assert cov == pytest.approx(p[:2, :2])
    tw = np.asarray(msg.twist.covariance).reshape(6, 6)
    assert tw[0, 0] + tw[1, 1] == pytest.approx(0.07)     # rotation keeps the trace
    assert pa.detected_to_ros(True).data is True
