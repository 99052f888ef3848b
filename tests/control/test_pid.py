"""PID per axis: terms, derivative on measurement, anti-windup."""

from __future__ import annotations

import math

from quadland.control.config import PidGains
from quadland.control.pid import PidController


def test_terms_of_one_update():
    pid = PidController(PidGains(kp=2.0, ki=0.5, kd=0.3, integral_limit=10.0, output_limit=100.0))
    terms = pid.update(setpoint=1.0, measurement=0.25, measurement_rate=0.4, dt=0.1)
    assert math.isclose(terms.proportional, 2.0 * 0.75)
    assert math.isclose(terms.integral, 0.5 * 0.75 * 0.1)
    assert math.isclose(terms.derivative, -0.3 * 0.4)
    assert math.isclose(terms.output, terms.proportional + terms.integral + terms.derivative)


def test_setpoint_jump_gives_no_derivative_kick():
    pid = PidController(PidGains(kp=1.0, kd=2.0, output_limit=100.0))
    before = pid.update(setpoint=0.0, measurement=0.0, measurement_rate=0.1, dt=0.01)
    after = pid.update(setpoint=5.0, measurement=0.0, measurement_rate=0.1, dt=0.01)
    assert after.derivative == before.derivative == -0.2
    # the set-point's own rate is feed-forward on the derivative
    moving = pid.update(
        setpoint=5.0, measurement=0.0, measurement_rate=0.1, dt=0.01, setpoint_rate=0.6
    )
    assert math.isclose(moving.derivative, 2.0 * 0.5)


def test_integral_stops_while_output_saturated():
    gains = PidGains(kp=10.0, ki=1.0, integral_limit=5.0, output_limit=1.0)
    pid = PidController(gains)
    for _ in range(1000):  # 10 s with a large error: the output is clipped throughout
        terms = pid.update(setpoint=1.0, measurement=0.0, measurement_rate=0.0, dt=0.01)
        assert terms.saturated and terms.output == 1.0
    assert pid.error_integral == 0.0
    # as soon as the error reverses, the output follows it: no wound-up integral to unwind
    terms = pid.update(setpoint=-0.05, measurement=0.0, measurement_rate=0.0, dt=0.01)
    assert terms.output < 0


def test_integral_unwinds_while_saturated_if_the_error_pulls_back():
    pid = PidController(PidGains(kp=0.0, ki=1.0, integral_limit=5.0, output_limit=100.0))
    pid.error_integral = 3.0
    pid.update(setpoint=-1.0, measurement=0.0, measurement_rate=0.0, dt=0.5, hold_integral=True)
    assert math.isclose(pid.error_integral, 2.5)
    pid.update(setpoint=1.0, measurement=0.0, measurement_rate=0.0, dt=0.5, hold_integral=True)
    assert math.isclose(pid.error_integral, 2.5)


def test_integral_term_is_clamped():
    gains = PidGains(kp=0.0, ki=2.0, integral_limit=0.3, output_limit=10.0)
    pid = PidController(gains)
    for _ in range(500):
        terms = pid.update(setpoint=0.1, measurement=0.0, measurement_rate=0.0, dt=0.1)
    assert math.isclose(terms.integral, 0.3)
    assert not terms.saturated


def test_integral_removes_a_constant_disturbance_on_a_double_integrator():
    pid = PidController(PidGains(kp=4.0, ki=2.0, kd=4.0, integral_limit=2.0, output_limit=5.0))
    position, velocity, dt, disturbance = 0.0, 0.0, 0.01, -0.7  # m/s²
    for _ in range(3000):
        command = pid.update(setpoint=1.0, measurement=position, measurement_rate=velocity, dt=dt)
        velocity += (command.output + disturbance) * dt
        position += velocity * dt
    assert abs(position - 1.0) < 1e-3
    assert math.isclose(pid.update(1.0, position, velocity, dt).integral, 0.7, abs_tol=1e-2)
