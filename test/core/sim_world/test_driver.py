"""Command arbitration of the driver core: priorities, timeouts, locks, hand-overs, watchdog."""

import math

import numpy as np
import pytest
from sim_world.driver import CommandLock, CommandMux, CommandSource, DriveLimits, Driver

TELEOP = CommandSource('teleop', 'teleop/cmd_vel', 30, 0.5)
CALIBRATION = CommandSource('calibration', 'calibration/cmd_vel', 20, 0.5)
CONTROLLER = CommandSource('controller', 'cmd_vel', 10, 0.2)
THREE = (CONTROLLER, TELEOP, CALIBRATION)  # any order: the priority decides
#: The controller's stop lock: above the controller, below calibration and teleop.
STOP = CommandLock('controller_stop', 'controller/stop', 15)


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


# ------------------------------------------------------------------------- locks

@pytest.mark.parametrize('alive, expected', [
    (('teleop', 'calibration', 'controller'), 'teleop'),
    (('calibration', 'controller'), 'calibration'),
    (('teleop', 'controller'), 'teleop'),
    (('controller',), None),
])
def test_an_engaged_lock_blocks_every_lower_priority_only(alive, expected):
    mux = CommandMux(THREE, [STOP])
    for name in alive:
        mux.offer(name, 1.0, 0.3, 0.0)
    assert mux.select(1.05).source.name == alive[0]
    mux.set_lock('controller_stop', 1.02, True)
    assert mux.engaged('controller_stop', 1.05) and mux.engaged_lock(1.05) is STOP
    chosen = mux.select(1.05)
    assert (chosen.source.name if chosen else None) == expected
    mux.set_lock('controller_stop', 1.04, False)
    assert mux.select(1.05).source.name == alive[0]
    assert mux.engaged_lock(1.05) is None


def test_a_lock_without_heartbeat_holds_its_latest_state():
    mux = CommandMux(THREE, [STOP])
    assert not mux.engaged('controller_stop', 0.0)       # never heard: open
    mux.set_lock('controller_stop', 1.0, True)
    assert mux.engaged('controller_stop', 1000.0)       # no heartbeat: it holds
    assert mux.engaged('controller_stop', 0.5)          # also for an earlier clock
    mux.set_lock('controller_stop', 1001.0, False)
    assert not mux.engaged('controller_stop', 5000.0)


def test_a_heartbeat_lock_engages_when_silent_never_heard_or_from_the_future():
    lock = CommandLock('estop', 'estop', 40, timeout_s=0.5)
    mux = CommandMux(THREE, [lock])
    mux.offer('teleop', 0.0, 0.3, 0.0)
    assert mux.engaged('estop', 0.0) and mux.select(0.0) is None   # fails safe
    mux.set_lock('estop', 1.0, False)
    mux.offer('teleop', 1.0, 0.3, 0.0)
    assert not mux.engaged('estop', 1.5 - 1e-9)
    assert mux.select(1.2).source.name == 'teleop'
    assert mux.engaged('estop', 1.5 + 1e-6)      # its heartbeat is late
    assert mux.engaged('estop', 0.9)             # a state from the future is stale
    st = mux.lock_status(1.25)
    assert len(st) == 1 and st[0].lock is lock and st[0].age_s == pytest.approx(0.25)
    assert not st[0].engaged


def test_the_highest_engaged_lock_decides():
    low = CommandLock('low', 'low', 15)
    high = CommandLock('high', 'high', 25)
    mux = CommandMux(THREE, [low, high])
    assert [k.name for k in mux.locks] == ['high', 'low']
    for name in ('teleop', 'calibration', 'controller'):
        mux.offer(name, 0.0, 0.1, 0.0)
    mux.set_lock('low', 0.0, True)
    mux.set_lock('high', 0.0, True)
    assert mux.engaged_lock(0.1) is high and mux.select(0.1).source.name == 'teleop'
    mux.set_lock('high', 0.0, False)
    assert mux.engaged_lock(0.1) is low and mux.select(0.1).source.name == 'teleop'


@pytest.mark.parametrize('locks, match', [
    ((CommandLock('controller', 'stop', 15),), 'name controller'),
    ((CommandLock('stop', 'cmd_vel', 15),), 'topic cmd_vel'),
    ((CommandLock('stop', 'stop', 10),), 'priority 10'),
    ((STOP, CommandLock('controller_stop', 'other', 16)), 'name controller_stop'),
])
def test_inconsistent_locks_are_refused_with_the_field(locks, match):
    with pytest.raises(ValueError, match=match):
        CommandMux(THREE, locks)


@pytest.mark.parametrize('timeout_s', [-1.0, math.nan, math.inf])
def test_a_lock_needs_a_finite_non_negative_heartbeat(timeout_s):
    with pytest.raises(ValueError, match='timeout_s'):
        CommandLock('stop', 'stop', 1, timeout_s)


def test_unknown_lock_and_non_finite_time_are_refused():
    mux = CommandMux(THREE, [STOP])
    with pytest.raises(KeyError, match='brake'):
        mux.set_lock('brake', 0.0, True)
    with pytest.raises(ValueError, match='controller_stop'):
        mux.set_lock('controller_stop', math.nan, True)


def test_a_lock_brakes_at_the_watchdog_deceleration_at_once():
    """A live controller blocked by its lock: the emergency brake, not the ramp."""
    limits = DriveLimits(0.6, max_accel_mps2=0.8, max_steer_rate_radps=1.0,
                         watchdog_decel_mps2=4.0)
    driver = Driver(limits, THREE, [STOP])
    t = 0.0
    while t < 2.0:
        driver.offer('controller', t, 0.6, 0.2)
        driver.update(t)
        t = round(t + 0.02, 9)
    assert driver.limiter.speed_mps == pytest.approx(0.6)
    t_lock = t
    driver.set_lock('controller_stop', t_lock, True)
    out = []
    while t < t_lock + 1.0:
        driver.offer('controller', t, 0.6, 0.2)  # still talking: blocked all the same
        out.append((t, *driver.update(t)))
        t = round(t + 0.02, 9)
    assert all(a is None and w == 0.0 for _, _, w, a in out)
    stopped = next(s for s, v, _, _ in out if v == 0.0)
    assert stopped - t_lock == pytest.approx(0.6 / 4.0, abs=0.021)
    # released: the controller is followed again, from rest, at the ramp
    driver.set_lock('controller_stop', t, False)
    driver.offer('controller', t, 0.6, 0.0)
    first = driver.update(t)   # one 0.02 s step after the last braking update
    assert first.active == 'controller' and first.speed_mps == pytest.approx(0.8 * 0.02)


def test_locks_match_a_brute_force_reference_on_random_schedules():
    rng = np.random.default_rng(11)
    locks = (STOP, CommandLock('estop', 'estop', 40, timeout_s=0.3))
    mux = CommandMux(THREE, locks)
    latest, states = {}, {}
    for k in range(3000):
        t = k * 0.01
        for s in THREE:
            if rng.random() < 0.05:
                cmd = tuple(rng.uniform(-1, 1, 2))
                mux.offer(s.name, t, *cmd)
                latest[s.name] = (t, cmd)
        for lock in locks:
            if rng.random() < 0.03:
                states[lock.name] = (t, bool(rng.random() < 0.3))
                mux.set_lock(lock.name, t, states[lock.name][1])

        def engaged(lock):
            if lock.name not in states:
                return lock.timeout_s > 0
            t0, on = states[lock.name]
            return on or (lock.timeout_s > 0 and t - t0 > lock.timeout_s)
        floor = max((k.priority for k in locks if engaged(k)), default=-math.inf)
        alive = [s for s in THREE if s.name in latest and s.priority >= floor
                 and t - latest[s.name][0] <= s.timeout_s]
        chosen = mux.select(t)
        if not alive:
            assert chosen is None
        else:
            best = max(alive, key=lambda s: s.priority)
            assert chosen.source == best
            assert (chosen.speed_mps, chosen.steer_rate_radps) == latest[best.name][1]


def test_turret_relay_clips_and_zeroes_a_stale_rate():
    from sim_world.driver import TurretRelay
    relay = TurretRelay(max_rate_radps=3.0, timeout_s=0.2)
    assert relay.rate(0.0) is None  # no turret: nothing is relayed
    relay.request(1.0, 5.0)
    assert relay.rate(1.1) == 3.0
    relay.request(1.2, -1.0)
    assert relay.rate(1.4) == -1.0
    assert relay.rate(1.41) == 0.0
