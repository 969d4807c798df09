"""Command arbitration of the driver core: priorities, timeouts, hand-overs, watchdog."""

import math

import numpy as np
import pytest
from sim_world.driver import CommandMux, CommandSource, DriveLimits, Driver

TELEOP = CommandSource('teleop', 'teleop/cmd_vel', 30, 0.5)
CALIBRATION = CommandSource('calibration', 'calibration/cmd_vel', 20, 0.5)
CONTROLLER = CommandSource('controller', 'cmd_vel', 10, 0.2)
THREE = (CONTROLLER, TELEOP, CALIBRATION)  # any order: the priority decides


def test_sources_are_ranked_by_priority_whatever_their_order():
    mux = CommandMux(THREE)
    assert [s.name for s in mux.sources] == ['teleop', 'calibration', 'controller']
    assert mux.source('controller') is CONTROLLER


@pytest.mark.parametrize('alive, expected', [
    (('teleop', 'calibration', 'controller'), 'teleop'),
    (('calibration', 'controller'), 'calibration'),
    (('teleop', 'controller'), 'teleop'),
    (('controller',), 'controller'),
    (('calibration',), 'calibration'),
    ((), None),
])
def test_the_highest_priority_alive_source_wins(alive, expected):
    mux = CommandMux(THREE)
    for k, name in enumerate(alive):
        mux.offer(name, 1.0, 0.1 * (k + 1), -0.1 * (k + 1))
    chosen = mux.select(1.05)
    if expected is None:
        assert chosen is None
        return
    assert chosen.source.name == expected
    k = alive.index(expected)
    assert (chosen.speed_mps, chosen.steer_rate_radps) == pytest.approx(
        (0.1 * (k + 1), -0.1 * (k + 1)))


@pytest.mark.parametrize('source', THREE, ids=lambda s: s.name)
def test_a_source_is_alive_up_to_its_timeout_and_not_after(source):
    mux = CommandMux(THREE)
    assert mux.age_s(source.name, 5.0) == math.inf and not mux.alive(source.name, 5.0)
    mux.offer(source.name, 5.0, 0.3, 0.0)
    assert mux.alive(source.name, 5.0)
    assert mux.alive(source.name, 5.0 + source.timeout_s - 1e-9)
    assert not mux.alive(source.name, 5.0 + source.timeout_s + 1e-6)
    assert mux.select(5.0 + source.timeout_s + 1e-6) is None
    # a command from the future (the clock jumped back) is stale, not alive for 5 s
    assert not mux.alive(source.name, 0.0)


def test_bad_commands_are_refused_and_do_not_make_a_source_alive():
    mux = CommandMux(THREE)
    mux.offer('controller', 0.0, 0.2, 0.0)
    for bad in ((math.nan, 0.0), (0.0, math.inf), (-math.inf, math.nan)):
        with pytest.raises(ValueError, match='teleop'):
            mux.offer('teleop', 0.1, *bad)
    assert not mux.alive('teleop', 0.1)
    assert mux.select(0.1).source.name == 'controller'
    with pytest.raises(KeyError, match='joystick'):
        mux.offer('joystick', 0.1, 0.0, 0.0)


@pytest.mark.parametrize('sources, match', [
    ((), 'at least one'),
    ((CONTROLLER, CommandSource('controller', 'x/cmd_vel', 5)), 'name controller'),
    ((CONTROLLER, CommandSource('nav', 'x/cmd_vel', 10)), 'priority 10'),
    ((CONTROLLER, CommandSource('nav', 'cmd_vel', 5)), 'topic cmd_vel'),
])
def test_inconsistent_sources_are_refused_with_the_field(sources, match):
    with pytest.raises(ValueError, match=match):
        CommandMux(sources)


@pytest.mark.parametrize('timeout_s', [0.0, -1.0, math.nan, math.inf])
def test_a_source_needs_a_finite_positive_timeout(timeout_s):
    with pytest.raises(ValueError, match='timeout_s'):
        CommandSource('teleop', 'teleop/cmd_vel', 1, timeout_s)


def _interleaved(driver, until_s=6.0, dt_s=0.05):
    """
    Run the three sources interleaved; return [(t, speed, rate, active)].

    controller: 0.5 m/s straight at 10 Hz all along; calibration: a spin (0, 0.8)
    at 10 Hz for 1-4 s, then one stop and silence; teleop: (-0.2, 0.3) at 10 Hz for
    2-3 s.
    """
    out = []
    for k in range(int(round(until_s / dt_s)) + 1):
        t = k * dt_s
        if k % 2 == 0:
            driver.offer('controller', t, 0.5, 0.0)
            if 1.0 <= t < 4.0:
                driver.offer('calibration', t, 0.0, 0.8)
            elif abs(t - 4.0) < 1e-9:
                driver.offer('calibration', t, 0.0, 0.0)
            if 2.0 <= t < 3.0:
                driver.offer('teleop', t, -0.2, 0.3)
        out.append((t, *driver.update(t)))
    return out


def test_three_interleaved_sources_hand_over_up_and_back_down():
    limits = DriveLimits(0.6, max_accel_mps2=0.8, max_steer_rate_radps=1.0)
    out = _interleaved(Driver(limits, THREE))

    def active(t):
        return next(a for s, _, _, a in out if s == pytest.approx(t))
    assert active(0.5) == 'controller'
    assert active(1.0) == 'calibration'     # at once: the higher priority takes over
    assert active(2.0) == 'teleop'
    # teleop's last command at 2.9 s holds its 0.5 s timeout, then calibration again
    assert active(3.4) == 'teleop' and active(3.45) == 'calibration'
    # calibration's stop at 4.0 s holds 0.5 s (no fight), then the controller resumes
    assert active(4.5) == 'calibration' and active(4.55) == 'controller'
    changes = [a for (_, _, _, a), (_, _, _, b) in zip(out, out[1:]) if a != b] + [out[-1][3]]
    assert changes == ['controller', 'calibration', 'teleop', 'calibration', 'controller']
    # every source's steer rate is followed (limited) while it is active ...
    assert {round(w, 9) for _, _, w, a in out if a == 'teleop'} == {0.3}
    assert all(w == pytest.approx(0.8) for t, _, w, a in out if a == 'calibration'
               and 1.0 <= t < 4.0)
    # ... and the speed never jumps at a hand-over: the max_accel ramp applies
    speeds = np.array([v for _, v, _, _ in out])
    assert np.max(np.abs(np.diff(speeds))) <= 0.8 * 0.05 + 1e-12
    assert speeds[-1] == pytest.approx(0.5)


def test_all_sources_silent_brakes_with_the_watchdog_deceleration():
    limits = DriveLimits(0.6, max_accel_mps2=0.8, max_steer_rate_radps=1.0,
                         watchdog_decel_mps2=4.0)
    driver = Driver(limits, THREE)
    t = 0.0
    while t < 2.0:  # teleop alone at top speed, turning
        driver.offer('teleop', t, 0.6, 0.5)
        driver.update(t)
        t = round(t + 0.05, 9)
    last_s = t - 0.05
    out = []
    while t < 3.0:
        out.append((t, *driver.update(t)))
        t = round(t + 0.05, 9)
    following = [o for o in out if o[3] == 'teleop']
    braking = [o for o in out if o[3] is None]
    assert following and all(v == pytest.approx(0.6) for _, v, _, _ in following)
    assert following[-1][0] >= last_s + TELEOP.timeout_s - 0.05 - 1e-9  # its own timeout
    assert braking[0][0] >= last_s + TELEOP.timeout_s - 1e-9
    assert braking[0][0] <= last_s + TELEOP.timeout_s + 0.05 + 1e-9
    assert all(w == 0.0 for _, _, w, _ in braking)
    speeds = [v for _, v, _, _ in braking]
    assert speeds[0] == pytest.approx(0.6 - 4.0 * 0.05)      # harder than max_accel
    assert speeds[-1] == 0.0 and all(b <= a for a, b in zip(speeds, speeds[1:]))
    # a source that speaks again is followed again, from rest, at the ramp
    driver.offer('controller', t, 0.5, 0.0)
    assert driver.update(t).active == 'controller'


def test_matches_a_brute_force_reference_on_random_schedules():
    rng = np.random.default_rng(7)
    mux = CommandMux(THREE)
    latest = {}
    for k in range(2000):
        t = k * 0.01
        for s in THREE:
            if rng.random() < 0.05:
                cmd = tuple(rng.uniform(-1, 1, 2))
                mux.offer(s.name, t, *cmd)
                latest[s.name] = (t, cmd)
        alive = [s for s in THREE if s.name in latest
                 and t - latest[s.name][0] <= s.timeout_s]
        chosen = mux.select(t)
        if not alive:
            assert chosen is None
        else:
            best = max(alive, key=lambda s: s.priority)
            assert chosen.source == best
            assert (chosen.speed_mps, chosen.steer_rate_radps) == latest[best.name][1]
