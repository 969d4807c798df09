"""
Sensor faults with sim_world + the perception core: no crash, bounded error, recovery.

Shorter runs of ``bench/sensor_faults.py`` (which prints the full figures).
"""

import math

from bench.sensor_faults import FAULT_END_S, FAULT_START_S, recovery_s, run_case, summarize
import pytest

DURATION_S = 36.0


@pytest.fixture(scope='module')
def runs():
    return {case: run_case(case, DURATION_S) for case in ('drop50', 'blind10', 'odom_slip')}


def test_runs_are_complete(runs):
    for trace in runs.values():
        assert trace.t_s[-1] == pytest.approx(DURATION_S, abs=0.11)
        assert all(math.isfinite(e) for e in trace.loc_err_m)


def test_half_the_frames_dropped(runs):
    s = summarize(runs['drop50'])
    assert s['frames_dropped'] > 30  # about half of the 100 frames in the window
    assert s['loc_during_max_m'] < 0.1 and s['loc_after_m'] < 0.05


def test_no_landmark_for_10_s_error_bounded_then_recovers(runs):
    trace = runs['blind10']
    s = summarize(trace)
    assert s['loc_during_m'] > s['loc_before_m']  # it does grow without landmarks
    assert s['loc_during_max_m'] < 0.3            # but in a bounded way
    assert recovery_s(trace, FAULT_END_S, 0.05) < 2.0


def test_odometry_slip_is_rejected_or_corrected(runs):
    """A 0.5 m / 0.3 rad odometry jump: gated out, or corrected by the landmarks."""
    trace = runs['odom_slip']
    s = summarize(trace)
    assert s['loc_during_max_m'] < 2.0             # bounded (the jump moves poses <= 1.7 m)
    assert recovery_s(trace, FAULT_START_S, 0.05) < 10.0
    assert s['loc_after_m'] < 0.05
