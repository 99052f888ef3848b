"""The ring buffer of IMU intervals: interval lookup and the base across wrap-around."""

from __future__ import annotations

import numpy as np

from quadland.estimation.history import StateHistory


def filled(capacity: int, samples: int) -> StateHistory[str, int]:
    history: StateHistory[str, int] = StateHistory(capacity, 2)
    history.set_base(0.0, np.zeros(2), np.eye(2), -1)
    for k in range(samples):
        index = history.append(0.1 * (k + 1), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
        history.store(index, np.full(2, float(k)), np.eye(2) * k, k)
    return history


def test_interval_lookup_before_wrap():
    history = filled(8, 5)
    assert history.find_interval(0.0) == 0  # the base's time opens the first interval
    assert history.find_interval(0.05) == 0
    assert history.find_interval(0.1) == 0  # intervals are (start, end]
    assert history.find_interval(0.1000001) == 1
    assert history.find_interval(0.5) == 4
    assert history.find_interval(0.51) is None
    assert history.find_interval(-0.01) is None
    state, _, flags = history.restore_before(3)
    assert flags == 2 and state[0] == 2.0


def test_overwritten_slot_becomes_the_base():
    history = filled(4, 10)  # intervals 6 … 9 held; the posterior of 5 is the base
    assert history.oldest == 6
    assert np.isclose(history.base_time, 0.6)
    assert history.find_interval(0.55) is None
    assert history.find_interval(0.65) == 6
    state, covariance, flags = history.restore_before(6)
    assert flags == 5 and state[0] == 5.0 and covariance[0, 0] == 5.0
    assert np.isclose(history.start_time(6), 0.6) and np.isclose(history.start_time(7), 0.7)
