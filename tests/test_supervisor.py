"""The state machine of §3.3 (Tables 1 and 2): properties over random event sequences."""

from __future__ import annotations

import logging
from collections import deque

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from quadland.errors import QuadlandError
from quadland.supervisor import (
    TRANSITIONS,
    Event,
    EventKind,
    FlightState,
    OperatorCommand,
    StateMachine,
    Trigger,
    next_state,
)

events = st.sampled_from(list(Event))
#: Each step fires a (possibly empty) set of events at once.
event_sets = st.lists(st.lists(events, max_size=4), min_size=1, max_size=60)


def run(sequence: list[list[Event]]):
    """Feed the machine; yield (state before, triggers, transition) per step."""
    machine = StateMachine()
    for step, fired in enumerate(sequence):
        before = machine.state
        triggers = [Trigger(event, f"test step {step}") for event in fired]
        transition = machine.fire(float(step), triggers)
        yield before, triggers, transition, machine.state


@settings(max_examples=400, deadline=None)
@given(event_sets)
def test_emergency_is_left_only_by_restart(sequence):
    for before, _, transition, after in run(sequence):
        if before is FlightState.EMERGENCY and after is not FlightState.EMERGENCY:
            assert transition.trigger.event is Event.RESTART
            assert after is FlightState.REST


@settings(max_examples=400, deadline=None)
@given(event_sets)
def test_highest_priority_available_event_wins(sequence):
    for before, triggers, transition, _ in run(sequence):
        available = [t for t in triggers if next_state(before, t.event) is not None]
        if not available:
            assert transition is None
            continue
        assert transition is not None
        best = max(t.event.kind for t in available)
        assert transition.trigger.event.kind == best
        # among equals, the first fired wins
        assert transition.trigger is next(t for t in available if t.event.kind == best)


@settings(max_examples=400, deadline=None)
@given(event_sets)
def test_a_grounded_vehicle_flies_only_by_taking_off(sequence):
    for before, _, transition, after in run(sequence):
        if not before.airborne and after.airborne:
            assert before is FlightState.REST
            assert transition.trigger.event is Event.TAKE_OFF
            assert after is FlightState.TAKE_OFF


@settings(max_examples=400, deadline=None)
@given(event_sets)
def test_every_visited_state_has_a_way_down(sequence):
    for _, _, _, state in run(sequence):
        assert state in WAY_DOWN
        if state.airborne:
            assert next_state(state, Event.EMERGENCY) is FlightState.EMERGENCY
            assert (
                next_state(state, Event.HARD_LAND) is FlightState.HARD_LAND
                or state is FlightState.HARD_LAND
            )


def states_leading_to_rest() -> set[FlightState]:
    """Every state from which some sequence of transitions reaches rest."""
    incoming: dict[FlightState, list[FlightState]] = {state: [] for state in FlightState}
    for (source, _), target in TRANSITIONS.items():
        incoming[target].append(source)
    found, queue = {FlightState.REST}, deque([FlightState.REST])
    while queue:
        for source in incoming[queue.popleft()]:
            if source not in found:
                found.add(source)
                queue.append(source)
    return found


WAY_DOWN = states_leading_to_rest()


def test_every_state_reachable_from_rest_can_get_back_down():
    reachable, queue = {FlightState.REST}, deque([FlightState.REST])
    while queue:
        state = queue.popleft()
        for event in Event:
            target = next_state(state, event)
            if target is not None and target not in reachable:
                reachable.add(target)
                queue.append(target)
    assert reachable == set(FlightState)
    assert reachable <= WAY_DOWN


def test_table_shape():
    # no automatic transition leads to emergency; soft land from every regular airborne state
    for (_, event), target in TRANSITIONS.items():
        if target is FlightState.EMERGENCY:
            assert event is Event.EMERGENCY
    regular_airborne = [s for s in FlightState if s.airborne and not s.critical]
    for state in regular_airborne:
        assert next_state(state, Event.SOFT_LAND) is FlightState.SOFT_LAND
    # a poor estimate in a closed-loop state leads to a safe (critical) state
    for state in (
        FlightState.HOVER,
        FlightState.GO_TO_POINT,
        FlightState.TRACK,
        FlightState.SOFT_LAND,
    ):
        assert next_state(state, Event.POOR_ESTIMATE) is FlightState.HARD_LAND
    # a hard land, being critical, is left only by touchdown or emergency
    leaving = {e for (s, e) in TRANSITIONS if s is FlightState.HARD_LAND}
    assert leaving == {Event.LAND_DETECTED, Event.EMERGENCY}
    assert [kind for kind in EventKind] == sorted(EventKind)
    assert Event.EMERGENCY.kind > Event.POOR_ESTIMATE.kind > Event.HOVER.kind
    assert Event.HOVER.kind > Event.ARRIVED.kind
    # a change of landing phase never outranks anything and never leaves the soft land
    assert Event.ARRIVED.kind > Event.LANDING_PHASE.kind == min(EventKind)
    assert {(s, t) for (s, e), t in TRANSITIONS.items() if e is Event.LANDING_PHASE} == {
        (FlightState.SOFT_LAND, FlightState.SOFT_LAND)
    }
    # a soft land that loses its landmark for good may hover, like a lost track
    assert next_state(FlightState.SOFT_LAND, Event.TARGET_LOST) is FlightState.HOVER


def test_transition_is_logged_with_its_reason(caplog):
    machine = StateMachine()
    with caplog.at_level(logging.INFO, logger="quadland.supervisor"):
        machine.fire(1.5, [Trigger(Event.TAKE_OFF, "gamepad command")])
    assert machine.history[-1].source is FlightState.REST
    assert "rest -> take_off on A1 take_off: gamepad command" in caplog.text


def test_operator_commands_are_checked():
    with pytest.raises(QuadlandError, match="automatic"):
        OperatorCommand(Event.LAND_DETECTED)
    with pytest.raises(QuadlandError, match="at least one waypoint"):
        OperatorCommand(Event.GO_TO_POINT)
    with pytest.raises(QuadlandError, match="three finite numbers"):
        OperatorCommand(Event.SOFT_LAND, points=((0.0, 1.0),))
    command = OperatorCommand(Event.GO_TO_POINT, points=([1, 2, 3],))
    assert command.points == ((1.0, 2.0, 3.0),)


def test_estimate_quality_rules():
    import numpy as np

    from quadland.control.config import EstimateQualityConfig
    from quadland.messages import Attitude, StateEstimate
    from quadland.supervisor import estimate_problem

    config = EstimateQualityConfig(max_position_variance_m2=1.0, max_age_s=0.1)

    def estimate(z=0.5, variance=0.01, t=10.0, valid=True):
        covariance = np.eye(6) * 0.01
        covariance[2, 2] = variance
        return StateEstimate(t, np.array([0.0, 0.0, z]), np.zeros(3),
                             Attitude(t, 0.0, 0.0, 0.0), covariance, valid)  # fmt: skip

    assert estimate_problem(estimate(), 10.05, config) is None
    assert "no state estimate" in estimate_problem(None, 10.0, config)
    assert "invalid" in estimate_problem(estimate(valid=False), 10.0, config)
    assert "variances" in estimate_problem(estimate(variance=1.2), 10.0, config)
    # z − σ_z must stay above zero: 0.05 m with σ 0.1 m is not enough
    assert "sigma" in estimate_problem(estimate(z=0.05, variance=0.01), 10.0, config)
    assert "old" in estimate_problem(estimate(), 10.2, config)


def test_a_brief_poor_estimate_keeps_flying_a_long_one_hard_lands() -> None:
    """F2 waits for poor_for_s of poor estimates; meanwhile the latest estimate flies."""
    import numpy as np

    from quadland.control.config import default_control_config
    from quadland.messages import Attitude, StateEstimate
    from quadland.supervisor import Event, FlightState, OperatorCommand, Supervisor

    config = default_control_config()
    grace = config.estimate.poor_for_s
    supervisor = Supervisor(config)

    def estimate(t: float, valid: bool) -> StateEstimate:
        return StateEstimate(t, np.array([0.0, 0.0, 0.8]), np.zeros(3), Attitude(t, 0, 0, 0),
                             np.eye(6) * 1e-4, valid)  # fmt: skip

    supervisor.submit(OperatorCommand(Event.HOVER, points=((0.0, 0.0, 0.8),)))
    supervisor.machine.state = FlightState.HOVER  # airborne, closed loop
    t = 0.0
    for _ in range(10):
        t += 0.01
        supervisor.step(t, estimate(t, True))
    poor_start = t + 0.01
    while t < poor_start + 0.9 * grace:
        t += 0.01
        command = supervisor.step(t, estimate(t, False))
        assert supervisor.state is FlightState.HOVER
        assert command.thrust > 0.5 * config.vehicle.hover_thrust_n  # still flying closed loop
    while t < poor_start + 1.5 * grace:
        t += 0.01
        supervisor.step(t, estimate(t, False))
    assert supervisor.state is FlightState.HARD_LAND
