"""Round trips of the planner/controller message adapters."""

import math

from msg_adapters.planning import (belief_from_ros, belief_to_ros, diagnostics_from_ros,
                                   diagnostics_to_ros, goal_from_ros, goal_to_ros,
                                   observer_from_ros, observer_to_ros, path_from_ros,
                                   path_to_ros, score_to_ros)
import numpy as np
import pytest
from tracker_planner.strategies import Action, Decision, ObserverState, TargetBelief


def test_belief_round_trip_rotates_twist_and_covariance():
    vcov = np.array([[0.04, 0.01], [0.01, 0.09]])
    b = TargetBelief((1.5, -2.0), (0.3, -0.4), np.array([[0.2, 0.05], [0.05, 0.1]]), vcov,
                     12.25)
    msg = belief_to_ros(b)
    assert msg.header.frame_id == 'map'
    assert msg.twist.twist.linear.x == pytest.approx(0.5)
    back = belief_from_ros(msg)
    assert back.position == pytest.approx(b.position)
    assert back.velocity == pytest.approx(b.velocity)
    assert back.position_cov == pytest.approx(b.position_cov)
    assert back.velocity_cov == pytest.approx(vcov)
    assert back.stamp_s == pytest.approx(12.25)


@pytest.mark.parametrize('bad', [math.nan, math.inf, 1e9])
def test_bad_belief_values_raise(bad):
    msg = belief_to_ros(TargetBelief((1.0, 1.0)))
    msg.pose.pose.position.x = bad
    with pytest.raises(ValueError):
        belief_from_ros(msg)


def test_observer_round_trip():
    s = ObserverState((3.0, 4.0), 1.2, 0.0, 5.5)
    back = observer_from_ros(observer_to_ros(s))
    assert back.position == pytest.approx(s.position)
    assert back.yaw_rad == pytest.approx(1.2)
    assert back.stamp_s == pytest.approx(5.5)
    msg = observer_to_ros(s)
    msg.pose.pose.position.y = math.nan
    with pytest.raises(ValueError):
        observer_from_ros(msg)


def test_goal_path_score_and_diagnostics_round_trip():
    a = Action(0.5, 0.4, 0.5, (1.0, 1.0), (1.2, 1.1))
    d = Decision((1.2, 1.1), ((1.0, 1.0), (1.2, 1.1), (1.5, 1.5)), 3.25, 't_esc_s', a, 65, 'x')
    t, xy, yaw = goal_from_ros(goal_to_ros(d, 7.0))
    assert (t, yaw) == pytest.approx((7.0, 0.5))
    assert xy == pytest.approx((1.2, 1.1))
    assert np.allclose(path_from_ros(path_to_ros(d.path, 7.0)), d.path)
    assert score_to_ros(d.score).data == 3.25
    kv = diagnostics_from_ros(diagnostics_to_ros(7.0, 'x', 't_esc_s', 3.25, 0.0021, 65))
    assert kv['strategy'] == 'x' and kv['score_name'] == 't_esc_s'
    assert float(kv['decision_time_ms']) == pytest.approx(2.1)
    assert float(kv['score']) == 3.25 and kv['n_candidates'] == '65'


def test_startup_status_round_trip():
    """planner_node's start-up status: 'loading kernels', then 'ready' (run_trial waits)."""
    from msg_adapters.planning import READY, STARTUP_STATUS, startup_status_to_ros
    loading = startup_status_to_ros(-1.0, False, 'numpy + python dijkstra')
    ready = startup_status_to_ros(2.5, True, 'numba + scipy')
    assert loading.status[0].name == ready.status[0].name == STARTUP_STATUS
    assert loading.status[0].message != READY and ready.status[0].message == READY
    assert diagnostics_from_ros(ready) == {'kernels': 'numba + scipy'}
    assert (loading.header.stamp.sec, ready.header.stamp.sec) == (0, 2)
