"""The simulator's schedule helpers: periodic events and held commands."""

import pytest
from sim_world.runner import HeldCommand, Periodic


def test_periodic_is_due_once_per_period_and_skips_missed_ones():
    p = Periodic(0.1)
    assert [p.due(t) for t in (0.0, 0.05, 0.1, 0.1, 0.35)] == [True, False, True, False, True]
    with pytest.raises(ValueError):
        Periodic(0.0)


def test_held_command_holds_each_part_until_it_is_stale():
    held = HeldCommand(timeout_s=1.0)
    assert held.current(0.0) == (0.0, 0.0, 0.0)  # nothing received yet
    held.drive(1.0, 0.5, 0.2)
    held.turret(1.5, 0.7)
    assert held.current(2.0) == (0.5, 0.2, 0.7)
    assert held.current(2.2) == (0.0, 0.0, 0.7)  # the drive command is 1.2 s old
    assert held.current(2.6) == (0.0, 0.0, 0.0)
