"""Vehicle clock → host clock: the least-delayed message sets the offset."""

from __future__ import annotations

import pytest

from quadland.vehicles.clock import ClockOffset


def test_offset_is_the_smallest_delay_and_restarts_with_the_vehicle() -> None:
    clock = ClockOffset()
    # Vehicle time 10.0 s arrives at host 110.05 (50 ms late), 10.1 at 110.12 (20 ms late).
    assert clock.to_host(10.0, 110.05) == pytest.approx(110.05)
    assert clock.to_host(10.1, 110.12) == pytest.approx(110.12)
    # From now on the 20 ms-late message sets the offset: a 60 ms-late one is placed 60 ms back.
    assert clock.to_host(10.2, 110.26) == pytest.approx(110.22)
    # Never later than its arrival.
    assert clock.to_host(10.3, 110.301) <= 110.301
    # The vehicle rebooted: its clock starts again near zero.
    assert clock.to_host(0.5, 120.0) == pytest.approx(120.0)
    assert clock.to_host(0.6, 120.2) == pytest.approx(120.1)
