"""Tests of the human arm impedance model (sea_fmu.core.human)."""

from __future__ import annotations

import math

import pytest

from sea_fmu.core.errors import ParameterError
from sea_fmu.core.human import R_WINCH_DEFAULT, HumanArmModel
from sea_fmu.core.params import SeaParams

NAN = float("nan")
INF = float("inf")


def test_defaults_are_a_relaxed_arm_at_the_winch():
    # 200 N/m and 5 N.s/m at the handle, K = k r^2 with r from Table 1.
    arm = HumanArmModel()
    assert R_WINCH_DEFAULT == SeaParams().r_winch
    assert arm.K_h == pytest.approx(200.0 * 7.25e-3 ** 2, rel=1e-15)
    assert arm.B_h == pytest.approx(5.0 * 7.25e-3 ** 2, rel=1e-15)
    assert arm.frequency == 2.0            # paper Fig. 8: 2 Hz handle motion
    assert arm.pulse(0.0) == 0.0           # no pulse by default


# (amplitude, frequency, offset, t, phi, omega): closed form offset + A sin(2 pi f t)
INTENDED_CASES = [
    (0.5, 2.0, 0.1, 0.0, 0.1, 2 * math.pi * 2.0 * 0.5),
    (0.5, 2.0, 0.1, 0.125, 0.6, 0.0),         # quarter period: peak, at rest
    (0.5, 2.0, 0.1, 0.25, 0.1, -2 * math.pi * 2.0 * 0.5),
    (0.5, 2.0, 0.1, 0.375, -0.4, 0.0),
    (1.0, 0.0, -0.3, 7.0, -0.3, 0.0),         # f = 0: constant offset
    (-1.0, 1.0, 0.0, 0.25, -1.0, 0.0),        # negative amplitude flips the motion
]


@pytest.mark.parametrize("amplitude, frequency, offset, t, phi, omega", INTENDED_CASES)
def test_intended_motion(amplitude, frequency, offset, t, phi, omega):
    arm = HumanArmModel(amplitude=amplitude, frequency=frequency, offset=offset)
    got_phi, got_omega = arm.intended(t)
    assert got_phi == pytest.approx(phi, abs=1e-12)
    assert got_omega == pytest.approx(omega, abs=1e-12)


PULSE = dict(amplitude=0.0, pulse_time=1.0, pulse_amplitude=0.2, pulse_duration=0.1)

# pulse on for pulse_time <= t < pulse_time + pulse_duration (half-open)
PULSE_CASES = [
    (0.999, 0.0),
    (1.0, 0.2),
    (1.05, 0.2),
    (1.0999, 0.2),
    (1.1, 0.0),
    (5.0, 0.0),
]


@pytest.mark.parametrize("t, expected", PULSE_CASES)
def test_pulse_timing(t, expected):
    arm = HumanArmModel(K_h=0.0, B_h=0.0, **PULSE)
    assert arm.pulse(t) == expected
    assert arm.tau_h(t, phi_L=0.3, omega_L=-2.0) == expected


def test_zero_duration_pulse_never_fires():
    arm = HumanArmModel(pulse_time=1.0, pulse_amplitude=0.5, pulse_duration=0.0)
    assert arm.pulse(1.0) == 0.0


# (K_h, B_h, amplitude, frequency, t, phi_L, omega_L, pulse?) -> closed form
IMPEDANCE_CASES = [
    (0.01, 0.0, 0.0, 0.0, 0.0, 0.2, 0.0),     # pure spring: -K_h phi_L
    (0.0, 0.001, 0.0, 0.0, 0.0, 0.0, 3.0),    # pure damper: -B_h omega_L
    (0.01, 0.001, 0.5, 2.0, 0.1, 0.2, -1.0),  # both, around the sinusoid
    (0.01, 0.001, 0.5, 2.0, 1.02, 0.2, -1.0),  # inside the pulse
]


@pytest.mark.parametrize("K_h, B_h, amplitude, frequency, t, phi_L, omega_L", IMPEDANCE_CASES)
def test_impedance_law(K_h, B_h, amplitude, frequency, t, phi_L, omega_L):
    arm = HumanArmModel(K_h=K_h, B_h=B_h, amplitude=amplitude, frequency=frequency,
                        offset=0.05, pulse_time=1.0, pulse_amplitude=0.2, pulse_duration=0.1)
    w = 2 * math.pi * frequency
    phi_int = 0.05 + amplitude * math.sin(w * t)
    omega_int = w * amplitude * math.cos(w * t)
    pulse = 0.2 if 1.0 <= t < 1.1 else 0.0
    expected = K_h * (phi_int - phi_L) + B_h * (omega_int - omega_L) + pulse
    assert arm.tau_h(t, phi_L, omega_L) == pytest.approx(expected, rel=1e-12, abs=1e-15)


def test_stateless():
    arm = HumanArmModel()
    a = arm.tau_h(0.3, 0.1, 0.2)
    arm.tau_h(10.0, -5.0, 7.0)
    assert arm.tau_h(0.3, 0.1, 0.2) == a


BAD_PARAMETERS = [
    ("K_h", -0.01),
    ("K_h", NAN),
    ("B_h", -1e-4),
    ("amplitude", INF),
    ("frequency", -1.0),
    ("offset", NAN),
    ("pulse_time", NAN),
    ("pulse_amplitude", "large"),
    ("pulse_duration", -0.1),
    ("pulse_duration", True),
]


@pytest.mark.parametrize("field, value", BAD_PARAMETERS)
def test_bad_parameters(field, value):
    with pytest.raises(ParameterError, match=field) as exc:
        HumanArmModel(**{field: value})
    assert exc.value.field == field


def test_with_validates():
    arm = HumanArmModel()
    assert arm.with_(K_h=0.02).K_h == 0.02
    with pytest.raises(ParameterError, match="B_h"):
        arm.with_(B_h=-1.0)
    with pytest.raises(ParameterError, match="stiffness"):
        arm.with_(stiffness=1.0)


BAD_INPUTS = [
    ("t", dict(t=NAN)),
    ("t", dict(t=INF)),
    ("phi_L", dict(phi_L=NAN)),
    ("omega_L", dict(omega_L=-INF)),
]


@pytest.mark.parametrize("field, kwargs", BAD_INPUTS)
def test_bad_inputs(field, kwargs):
    args = dict(t=0.0, phi_L=0.0, omega_L=0.0) | kwargs
    with pytest.raises(ParameterError, match=field) as exc:
        HumanArmModel().tau_h(**args)
    assert exc.value.field == field


@pytest.mark.parametrize("method", ["intended", "pulse"])
def test_bad_time(method):
    with pytest.raises(ParameterError, match="t"):
        getattr(HumanArmModel(), method)(NAN)
