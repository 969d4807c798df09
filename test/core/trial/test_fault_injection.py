"""Kill-to-stop figures of trial.faults: the stop delay and the distribution."""

import math

import pytest
from tracker_planner.trial.faults import distribution, stop_delay_s, STOPPED_MPS


def _ramp(t_stop_s, v0=0.4, dt=0.04, until=3.0):
    """Speeds falling linearly from v0 at t=1 to 0 at t_stop_s, then 0 (sim time s)."""
    out = []
    for k in range(int(until / dt) + 1):
        t = k * dt
        v = v0 if t <= 1.0 else max(0.0, v0 * (t_stop_s - t) / (t_stop_s - 1.0))
        out.append((t, v))
    return out


def test_the_delay_is_to_the_first_stopped_sample_that_is_held():
    speeds = _ramp(1.4)
    v_kill, delay = stop_delay_s(speeds, 1.0)
    assert v_kill == pytest.approx(0.4)
    first_stopped = min(t for t, v in speeds if t >= 1.0 and v < STOPPED_MPS)
    assert delay == pytest.approx(first_stopped - 1.0) and 0.35 < delay < 0.45


def test_a_stop_not_held_does_not_count_and_moving_on_is_never_stopped():
    # at rest for 0.2 s, moving again, then at rest for good at 2.2 s
    speeds = [(t, 0.3 if (t < 1.3 or 1.5 <= t < 2.2) else 0.0) for t in
              (k * 0.04 for k in range(100))]
    assert stop_delay_s(speeds, 1.0)[1] == pytest.approx(
        min(t for t, v in speeds if t >= 2.2 and v == 0.0) - 1.0)
    assert stop_delay_s([(t, 0.3) for t, _ in speeds], 1.0)[1] == math.inf
    # stopped all along; a stop too close to the last sample cannot be seen held
    assert stop_delay_s([(t, 0.0) for t, _ in speeds], 1.0) == (0.0, 0.0)
    assert stop_delay_s(speeds, 3.8)[1] == math.inf
    with pytest.raises(ValueError, match='no ground truth'):
        stop_delay_s(speeds, 10.0)


def test_distribution_nearest_rank_p95_and_median():
    d = distribution([0.3, 0.1, 0.2, 0.5, 0.4])
    assert d == {'n': 5, 'min': 0.1, 'median': 0.3, 'p95': 0.5, 'max': 0.5}
    d = distribution([float(k) for k in range(1, 21)])
    assert d['median'] == 10.5 and d['p95'] == 19.0 and d['max'] == 20.0
    assert distribution([])['n'] == 0 and math.isnan(distribution([])['max'])
