"""Tests of the nonlinear SEA plant (sea_fmu.core.plant) vs the linear model and closed forms."""

from __future__ import annotations

import json
import math

import control
import numpy as np
import pytest
from scipy import signal

from sea_fmu.core.errors import ParameterError
from sea_fmu.core.model import load_tf, plant_tf
from sea_fmu.core.params import MechanismParams, SeaParams
from sea_fmu.core.plant import (
    MAX_SUBSTEPS,
    OUTPUT_NAMES,
    RK4_MARGIN,
    RK4_RADIUS,
    LoadMode,
    NonFiniteError,
    SeaPlantModel,
    mode_polynomials,
    substep_count,
    substep_limit,
)

SEA = SeaParams()                       # paper Table 1
IDEAL = MechanismParams(encoder_resolution=0.0)
R = SEA.r_winch
K_LIN = SEA.K_s / (2 * R * R)           # linear stiffness of one spring [N/m]


def ideal_plant(load_mode=LoadMode.FIXED, **kw) -> SeaPlantModel:
    return SeaPlantModel(SEA, kw.pop("mech", IDEAL), load_mode=load_mode, **kw)


def run(plant: SeaPlantModel, h: float, n: int, omega_d, phi_L_in=None, tau_h=None):
    """Step ``n`` times; the input callables take the step index; return outputs per step."""
    rows = []
    for i in range(n):
        plant.step(i * h, h, omega_d(i),
                   0.0 if phi_L_in is None else phi_L_in(i),
                   0.0 if tau_h is None else tau_h(i))
        rows.append(plant.outputs())
    return rows


def tension(e: float, mech: MechanismParams) -> float:
    """Independent closed form of a cable tension [N] (sea_fmu/core/plant.py)."""
    k = K_LIN
    travel = mech.spring_max_length - mech.spring_free_length
    return k * max(e, 0.0) + mech.stop_stiffness_ratio * k * max(e - travel, 0.0)


# --------------------------------------------------------------------------- basics
def test_load_mode_codes():
    assert [int(m) for m in (LoadMode.FIXED, LoadMode.PRESCRIBED, LoadMode.FREE)] == [0, 1, 2]


def test_outputs_valid_after_construction():
    plant = SeaPlantModel()
    out = plant.outputs()
    assert tuple(out) == OUTPUT_NAMES
    assert all(v == 0.0 for v in out.values())


@pytest.mark.parametrize("load_mode", list(LoadMode))
def test_reset_is_an_equilibrium(load_mode):
    # z0 = tau_L0 / K_iv: with omega_d = 0 the motor stays where it is.
    plant = ideal_plant(load_mode)
    plant.reset(phi_A0=0.5, phi_L0=0.1)
    assert plant.tau_L == pytest.approx(SEA.K_s * 0.4, rel=1e-12)   # eq. (2)
    if load_mode == LoadMode.FREE:
        return  # the handle is pulled by the spring: not an equilibrium of the load
    run(plant, 1e-3, 500, lambda i: 0.0, phi_L_in=lambda i: 0.1)
    assert plant.phi_A == pytest.approx(0.5, abs=1e-12)
    assert plant.omega_A == pytest.approx(0.0, abs=1e-12)


# --------------------------------------------------------------------------- linear model
@pytest.mark.parametrize("h", [1e-4, 1e-3, 1e-2])
def test_fixed_load_step_matches_P(h):
    """tau_L for a 1 rad/s command step equals the step response of P(s)."""
    t_end = 1.0                      # phi_A reaches ~1 rad, far from slack (9.4 rad)
    n = round(t_end / h)
    plant = ideal_plant()
    tau = np.array([row["tau_L"] for row in run(plant, h, n, lambda i: 1.0)])
    t = h * np.arange(n + 1)                 # control simulates from T[0] as time 0
    ref = np.asarray(control.step_response(plant_tf(SEA), T=t).outputs)[1:]
    err = np.max(np.abs(tau - ref)) / np.max(np.abs(ref))
    assert err < 1e-4


@pytest.mark.parametrize("h", [1e-4, 1e-3, 1e-2])
def test_prescribed_load_matches_G_zoh(h):
    """Held phi_L_in: tau_L(t_{n+1}) = C x[n+1] + D u[n] of G(s) discretised with ZOH.

    The plant holds phi_L_in[n] over [t_n, t_{n+1}), exactly the ZOH assumption, so
    the only difference is the RK4 error (dt <= 0.1 ms): tolerance 1e-7 of the peak.
    """
    n = round(1.0 / h)
    u = 0.2 * np.sin(2 * np.pi * 2.0 * h * np.arange(n))
    plant = ideal_plant(LoadMode.PRESCRIBED)
    rows = run(plant, h, n, lambda i: 0.0, phi_L_in=lambda i: float(u[i]))
    tau = np.array([row["tau_L"] for row in rows])

    G = load_tf(SEA)
    A, B, C, D = signal.tf2ss(G.num[0][0], G.den[0][0])
    Ad, Bd, _, _, _ = signal.cont2discrete((A, B, C, D), h, method="zoh")
    x = np.zeros(A.shape[0])
    ref = np.empty(n)
    for i in range(n):
        x = Ad @ x + Bd[:, 0] * u[i]
        ref[i] = (C @ x)[0] + D[0, 0] * u[i]
    assert np.max(np.abs(tau - ref)) < 1e-7 * np.max(np.abs(ref))
    assert [row["phi_L"] for row in rows] == list(u)


def test_prescribed_omega_L_is_backward_difference():
    h = 1e-3
    phi = [0.1, 0.3, 0.2, 0.2]
    plant = ideal_plant(LoadMode.PRESCRIBED)
    rows = run(plant, h, len(phi), lambda i: 0.0, phi_L_in=lambda i: phi[i])
    expected = [0.0] + [(phi[i] - phi[i - 1]) / h for i in range(1, len(phi))]
    assert [row["omega_L"] for row in rows] == expected


def test_fixed_load_ignores_phi_L_in():
    plant = ideal_plant(LoadMode.FIXED)
    plant.reset(phi_L0=0.25)
    rows = run(plant, 1e-3, 10, lambda i: 1.0, phi_L_in=lambda i: 5.0, tau_h=lambda i: 1.0)
    assert all(row["phi_L"] == 0.25 and row["omega_L"] == 0.0 for row in rows)


def test_free_handle_settles_against_constant_human_torque():
    # Static balance of the handle (J_L domega_L = tau_L + tau_h - b_L omega_L = 0):
    # tau_L -> -tau_h; the servo integrator holds the motor still.
    tau_h = 0.05
    plant = ideal_plant(LoadMode.FREE)
    run(plant, 1e-3, 5000, lambda i: 0.0, tau_h=lambda i: tau_h)
    assert plant.tau_L == pytest.approx(-tau_h, rel=1e-6)
    assert plant.omega_L == pytest.approx(0.0, abs=1e-6)
    assert plant.phi_L - plant.phi_A == pytest.approx(tau_h / SEA.K_s, rel=1e-6)


# --------------------------------------------------------------------------- nonlinearities
@pytest.mark.parametrize("omega_d", [80.0, -80.0])
def test_command_saturation(omega_d):
    """|omega_d| = 80 > omega_max = 50: omega_cmd = +-50, the motor settles at +-50.

    Free handle, so the load follows and the springs stay in their linear range
    (steady deflection b_L * 50 / K_s = 0.2 rad).
    """
    plant = ideal_plant(LoadMode.FREE)
    run(plant, 1e-3, 3000, lambda i: omega_d)
    expected = math.copysign(SEA.omega_max, omega_d)
    assert plant.omega_cmd == expected
    assert plant.omega_A == pytest.approx(expected, abs=1e-4)
    assert plant.omega_L == pytest.approx(expected, abs=1e-3)
    assert plant.tau_L == pytest.approx(MechanismParams().b_L * expected, rel=1e-3)


SLACK_MECH = MechanismParams(encoder_resolution=0.0, spring_pretension=20e-3)
DEFAULT_MECH = IDEAL          # pretension = half the travel (68.5 mm, paper)

# (mech, deflection delta = r (phi_A - phi_L) [m], slack side, stop side)
SPRING_CASES = [
    (SLACK_MECH, 0.010, 0, 0),     # both taut: tau_L = K_s (phi_A - phi_L)
    (SLACK_MECH, 0.040, 2, 0),     # side 2 slack, side 1 alone: half the stiffness
    (SLACK_MECH, -0.040, 1, 0),
    (SLACK_MECH, 0.125, 2, 1),     # e1 = 145 mm > travel 137 mm: end stop
    (DEFAULT_MECH, 0.060, 0, 0),
    (DEFAULT_MECH, 0.080, 2, 1),   # half-travel pretension: slack and stop together
    (DEFAULT_MECH, -0.080, 1, 2),
]


@pytest.mark.parametrize("mech, delta, slack, stop", SPRING_CASES)
def test_spring_torque_closed_form(mech, delta, slack, stop):
    """tau_L = r (T1 - T2), T_i = k max(e_i, 0) + k_stop max(e_i - travel, 0)."""
    plant = SeaPlantModel(SEA, mech)
    plant.reset(phi_A0=delta / R)
    e0 = mech.spring_pretension
    expected = R * (tension(e0 + delta, mech) - tension(e0 - delta, mech))
    assert plant.tau_L == pytest.approx(expected, rel=1e-12)
    assert (plant.slack, plant.at_stop) == (slack, stop)
    if slack == 0 and stop == 0:
        assert plant.tau_L == pytest.approx(SEA.K_s * delta / R, rel=1e-12)


def test_slack_halves_the_stiffness_dynamically():
    """Wind the motor past the slack point: beyond it tau_L = r k (e0 + delta)."""
    plant = ideal_plant(mech=SLACK_MECH)
    slack_angle = SLACK_MECH.spring_pretension / R          # 2.76 rad
    rows = run(plant, 1e-3, 1000, lambda i: 5.0)            # phi_A reaches ~5 rad
    assert rows[-1]["phi_A"] > 1.5 * slack_angle
    for row in rows:
        delta = R * row["phi_A"]
        if delta > SLACK_MECH.spring_pretension:
            assert row["tau_L"] == pytest.approx(
                R * K_LIN * (SLACK_MECH.spring_pretension + delta), rel=1e-12)
    assert plant.slack == 2
    # the slack value of tau_L at the kink: both cables' pretension on one side
    assert R * K_LIN * 2 * SLACK_MECH.spring_pretension == pytest.approx(
        SEA.K_s * slack_angle, rel=1e-12)


# --------------------------------------------------------------------------- numerics
def _input_signals(h_hold, gain=1.0):
    """Inputs piecewise constant on an ``h_hold`` grid, so every h dividing it holds them.

    ``gain = 2.5`` drives every load mode through the slack kink of SLACK_MECH.
    """
    def omega_d(t):
        k = math.floor(t / h_hold + 1e-9)
        return gain * (8.0 * math.sin(2 * math.pi * 1.5 * k * h_hold)
                       + (4.0 if k % 7 < 3 else -4.0))

    def phi_L_in(t):
        return gain * 0.3 * math.sin(2 * math.pi * 2.0 * math.floor(t / h_hold + 1e-9) * h_hold)

    def tau_h(t):
        return gain * 0.1 * math.cos(2 * math.pi * 3.0 * math.floor(t / h_hold + 1e-9) * h_hold)

    return omega_d, phi_L_in, tau_h


def _run_grid(plant, h, t_end, hold=1e-2, gain=1.0):
    """Outputs (rows: the ``hold`` grid, columns: OUTPUT_NAMES) and the set of slack flags."""
    omega_d, phi_L_in, tau_h = _input_signals(hold, gain)
    rows, flags = [], set()
    for i in range(round(t_end / h)):
        t = i * h
        plant.step(t, h, omega_d(t), phi_L_in(t), tau_h(t))
        rows.append([getattr(plant, name) for name in OUTPUT_NAMES])
        flags.add(plant.slack)
    every = round(hold / h)
    return np.array(rows[every - 1::every]), flags


# (mechanism, input gain, whether a cable goes slack during the run)
KINK_CASES = [pytest.param(IDEAL, 1.0, False, id="linear"),
              pytest.param(SLACK_MECH, 2.5, True, id="slack")]


@pytest.mark.parametrize("load_mode", list(LoadMode))
@pytest.mark.parametrize("mech, gain, goes_slack", KINK_CASES)
def test_step_size_independence(load_mode, mech, gain, goes_slack):
    """h = 0.1 ms and h = 10 ms give the same outputs at common times.

    Both use RK4 substeps of 0.1 ms, so they differ by rounding and by the order of
    the linear-map chunks only: tolerance 1e-9 of the largest value of each output.
    The slack case drives the springs through their kinks. In PRESCRIBED mode
    omega_L is the backward difference over h, which depends on h by definition,
    so it is left out there.
    """
    fine, flags = _run_grid(ideal_plant(load_mode, mech=mech), 1e-4, 2.0, gain=gain)
    coarse, _ = _run_grid(ideal_plant(load_mode, mech=mech), 1e-2, 2.0, gain=gain)
    assert (flags != {0}) == goes_slack
    if load_mode == LoadMode.PRESCRIBED:
        keep = [i for i, name in enumerate(OUTPUT_NAMES) if name != "omega_L"]
        fine, coarse = fine[:, keep], coarse[:, keep]
    scale = np.maximum(np.max(np.abs(fine), axis=0), 1e-12)
    assert np.all(np.abs(fine - coarse) <= 1e-9 * scale)


@pytest.mark.parametrize("load_mode", list(LoadMode))
@pytest.mark.parametrize("mech, gain, goes_slack", KINK_CASES)
def test_substep_converged(load_mode, mech, gain, goes_slack):
    """Refining the RK4 substep from 0.1 ms to 25 us changes the result by < 1e-6 of the peak.

    Linear range: RK4 error ~ (dt |lambda|)^4 with |lambda| < 60 rad/s, far below 1e-8;
    across the slack kink RK4 loses its order locally, hence the looser bound.
    """
    a, _ = _run_grid(ideal_plant(load_mode, mech=mech), 1e-3, 2.0, gain=gain)
    b, _ = _run_grid(ideal_plant(load_mode, mech=mech, max_substep=2.5e-5), 1e-3, 2.0,
                     gain=gain)
    scale = np.maximum(np.max(np.abs(b), axis=0), 1e-12)
    tol = 1e-6 if goes_slack else 1e-8
    assert np.all(np.abs(a - b) <= tol * scale)


@pytest.mark.parametrize("load_mode", list(LoadMode))
@pytest.mark.parametrize("mech, gain, goes_slack", KINK_CASES)
@pytest.mark.parametrize("h", [1e-3, 2.5e-3, 1e-2])
def test_linear_map_fast_path_equals_substep_rk4(load_mode, mech, gain, goes_slack, h):
    """The precomputed linear maps are the same RK4: agreement to rounding (1e-10 of peak)."""
    slow = ideal_plant(load_mode, mech=mech)
    slow._use_linear_map = False
    a, _ = _run_grid(ideal_plant(load_mode, mech=mech), h, 2.0, gain=gain)
    b, _ = _run_grid(slow, h, 2.0, gain=gain)
    scale = np.maximum(np.max(np.abs(b), axis=0), 1e-12)
    assert np.all(np.abs(a - b) <= 1e-10 * scale)


# --------------------------------------------------------------------------- sensor
@pytest.mark.parametrize("resolution", [5e-6, 1e-4])
def test_quantisation_bound(resolution):
    """Each extension is off by <= res/2, so |tau_L_meas - tau_L| <= r k res (linear range)."""
    plant = SeaPlantModel(SEA, MechanismParams(encoder_resolution=resolution))
    rows = run(plant, 1e-3, 2000, lambda i: 2.0 * math.sin(2 * math.pi * i * 1e-3))
    err = np.array([row["tau_L_meas"] - row["tau_L"] for row in rows])
    bound = R * K_LIN * resolution
    assert np.max(np.abs(err)) <= bound * (1 + 1e-9)
    assert np.max(np.abs(err)) > 0.25 * bound       # the quantisation is really applied


def test_no_quantisation_without_resolution():
    plant = ideal_plant()
    rows = run(plant, 1e-3, 200, lambda i: 1.0)
    assert all(abs(row["tau_L_meas"] - row["tau_L"]) < 1e-15 for row in rows)


NOISE_VAR = 0.01   # paper Fig. 9: white Gaussian noise of variance 0.01


def _noise_samples(seed: int, n: int) -> np.ndarray:
    plant = ideal_plant(noise_variance=NOISE_VAR, seed=seed)
    first = plant.tau_L_meas                   # sample 0 is drawn at reset
    rows = run(plant, 1e-3, n, lambda i: 0.0)  # at rest: tau_L = 0 exactly
    return np.array([first] + [row["tau_L_meas"] for row in rows])


def test_noise_statistics():
    n = 20000
    x = _noise_samples(3, n)
    # std of the sample mean sigma/sqrt(n), of the sample variance sigma^2 sqrt(2/n): 5 sigma
    assert abs(np.mean(x)) < 5 * math.sqrt(NOISE_VAR / n)
    assert abs(np.var(x) - NOISE_VAR) < 5 * NOISE_VAR * math.sqrt(2 / n)


def test_noise_is_one_pcg64_draw_per_step():
    x = _noise_samples(7, 100)
    ref = math.sqrt(NOISE_VAR) * np.random.Generator(np.random.PCG64(7)).standard_normal(101)
    assert np.array_equal(x, ref)


def test_noise_seeds():
    assert np.array_equal(_noise_samples(1, 50), _noise_samples(1, 50))
    assert not np.allclose(_noise_samples(1, 50), _noise_samples(2, 50))


def test_reset_reseeds_noise():
    plant = ideal_plant(noise_variance=NOISE_VAR, seed=5)
    a = [row["tau_L_meas"] for row in run(plant, 1e-3, 20, lambda i: 0.0)]
    plant.reset()
    b = [row["tau_L_meas"] for row in run(plant, 1e-3, 20, lambda i: 0.0)]
    assert a == b


# --------------------------------------------------------------------------- rollback
def _busy_plant(load_mode):
    return SeaPlantModel(SEA, MechanismParams(), load_mode=load_mode,
                         noise_variance=NOISE_VAR, seed=11)


def _continue(plant, start, m, h=1e-3):
    omega_d, phi_L_in, tau_h = _input_signals(h)
    return [tuple(row.values()) for row in run_from(plant, start, m, h, omega_d, phi_L_in, tau_h)]


def run_from(plant, start, m, h, omega_d, phi_L_in, tau_h):
    rows = []
    for i in range(start, start + m):
        t = i * h
        plant.step(t, h, omega_d(t), phi_L_in(t), tau_h(t))
        rows.append(plant.outputs())
    return rows


@pytest.mark.parametrize("load_mode", list(LoadMode))
def test_rollback_replays_bit_identically(load_mode):
    plant = _busy_plant(load_mode)
    _continue(plant, 0, 300)
    state = plant.get_state()
    saved_outputs = plant.outputs()
    first = _continue(plant, 300, 200)
    plant.set_state(state)
    assert plant.outputs() == saved_outputs
    assert _continue(plant, 300, 200) == first
    # the state is plain data: a JSON round trip restores it too
    plant.set_state(json.loads(json.dumps(state)))
    assert _continue(plant, 300, 200) == first


@pytest.mark.parametrize("load_mode", list(LoadMode))
def test_bytes_round_trip_replays_bit_identically(load_mode):
    plant = _busy_plant(load_mode)
    _continue(plant, 0, 300)
    blob = plant.to_bytes()
    clone = SeaPlantModel.from_bytes(blob)
    assert clone.outputs() == plant.outputs()
    assert _continue(clone, 300, 200) == _continue(plant, 300, 200)


def test_state_is_a_snapshot():
    plant = _busy_plant(LoadMode.FREE)
    state = plant.get_state()
    copy = json.loads(json.dumps(state))
    _continue(plant, 0, 10)
    assert state == copy


# --------------------------------------------------------------------------- validation
BAD_PARAMETERS = [
    ("noise_variance", dict(noise_variance=-0.1)),
    ("noise_variance", dict(noise_variance=float("nan"))),
    ("seed", dict(seed=-1)),
    ("seed", dict(seed=1.5)),
    ("seed", dict(seed=True)),
    ("load_mode", dict(load_mode=3)),
    ("load_mode", dict(load_mode=1.0)),
    ("load_mode", dict(load_mode="free")),
    ("max_substep", dict(max_substep=0.0)),
    ("max_substep", dict(max_substep=float("inf"))),
    ("sea", dict(sea={"J_A": 1.0})),
    ("mech", dict(mech=None)),
]


@pytest.mark.parametrize("field, kwargs", BAD_PARAMETERS)
def test_bad_parameters(field, kwargs):
    with pytest.raises(ParameterError, match=field) as exc:
        SeaPlantModel(**kwargs)
    assert exc.value.field == field


@pytest.mark.parametrize("field, kwargs", [
    ("J_A", dict(J_A=-1.0)),
    ("omega_max", dict(omega_max=0.0)),
    ("r_winch", dict(r_winch=float("nan"))),
])
def test_bad_sea_parameters(field, kwargs):
    with pytest.raises(ParameterError, match=field):
        SeaParams(**kwargs)


NAN = float("nan")
BAD_INPUTS = [
    ("omega_d", dict(omega_d=NAN)),
    ("omega_d", dict(omega_d=float("inf"))),
    ("phi_L_in", dict(phi_L_in=NAN)),
    ("tau_h", dict(tau_h=-float("inf"))),
    ("t", dict(t=NAN)),
    ("h", dict(h=0.0)),
    ("h", dict(h=-1e-3)),
    ("h", dict(h=NAN)),
]


@pytest.mark.parametrize("load_mode", list(LoadMode))
@pytest.mark.parametrize("field, kwargs", BAD_INPUTS)
def test_bad_inputs(load_mode, field, kwargs):
    plant = ideal_plant(load_mode)
    before = plant.get_state()
    args = dict(t=0.0, h=1e-3, omega_d=0.0, phi_L_in=0.0, tau_h=0.0) | kwargs
    with pytest.raises(ParameterError, match=field) as exc:
        plant.step(**args)
    assert exc.value.field == field
    assert isinstance(exc.value, ValueError)
    assert plant.get_state() == before           # a rejected step changes nothing


@pytest.mark.parametrize("field, kwargs", [("phi_A0", dict(phi_A0=NAN)),
                                           ("phi_L0", dict(phi_L0=float("inf")))])
def test_bad_reset(field, kwargs):
    with pytest.raises(ParameterError, match=field):
        ideal_plant().reset(**kwargs)


def test_huge_but_finite_inputs_are_accepted():
    plant = ideal_plant(LoadMode.PRESCRIBED)
    plant.step(0.0, 1e-3, 1e308, 1.0, 1e308)   # the fast finiteness sum overflows
    assert plant.omega_cmd == SEA.omega_max


@pytest.mark.parametrize("state", [
    {},
    {"version": 99},
    "not a dict",
])
def test_bad_state(state):
    with pytest.raises(ParameterError, match="state"):
        ideal_plant().set_state(state)


def test_state_from_other_load_mode_rejected():
    state = ideal_plant(LoadMode.FREE).get_state()
    with pytest.raises(ParameterError, match="load_mode"):
        ideal_plant(LoadMode.FIXED).set_state(state)


@pytest.mark.parametrize("data", [b"", b"{}", b"\xff\xfe", b'{"params": 1}'])
def test_bad_bytes(data):
    with pytest.raises(ParameterError, match="state"):
        SeaPlantModel.from_bytes(data)


# --------------------------------------------------------------------------- limits
def _rk4(z):
    """The RK4 stability polynomial R(z) = 1 + z + z^2/2 + z^3/6 + z^4/24."""
    return 1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24


def _linearised_A(sea: SeaParams, mech: MechanismParams, load_mode, K: float) -> np.ndarray:
    """State matrix of the plant with tangent spring stiffness K (the model docstring)."""
    cs, cw, cz = K / sea.J_A, (sea.K_pv + sea.b_f) / sea.J_A, sea.K_iv / sea.J_A
    if load_mode == LoadMode.FREE:
        sl, bl = K / mech.J_L, mech.b_L / mech.J_L
        return np.array([[0, 1, 0, 0, 0], [-cs, -cw, cz, cs, 0], [0, -1, 0, 0, 0],
                         [0, 0, 0, 0, 1], [sl, 0, 0, -sl, -bl]], dtype=float)
    return np.array([[0, 1, 0], [-cs, -cw, cz], [0, -1, 0]], dtype=float)


@pytest.mark.parametrize("load_mode", list(LoadMode))
@pytest.mark.parametrize("sea", [SEA, SeaParams(K_s=5.0, J_A=1e-5)], ids=["paper", "stiff"])
def test_mode_polynomials_are_the_linearised_plant(load_mode, sea):
    """The roots of each polynomial, plus 0, are the eigenvalues of the state matrix."""
    mech = MechanismParams()
    states = mode_polynomials(sea, mech, load_mode)
    assert len(states) == 5
    for _, K, poly in states:
        eig = np.sort_complex(np.linalg.eigvals(_linearised_A(sea, mech, load_mode, K)))
        roots = np.sort_complex(np.append(np.roots(poly), 0.0))
        scale = np.max(np.abs(eig))
        assert np.allclose(roots, eig, rtol=0, atol=1e-9 * scale)


def test_rk4_radius_is_the_stability_boundary_in_the_left_half_plane():
    """|R(z)| <= 1 on the left half-disc of radius RK4_RADIUS, and not on a slightly larger one."""
    theta = np.linspace(np.pi / 2, 3 * np.pi / 2, 4001)
    rho = np.linspace(0.0, RK4_RADIUS, 401)[:, None]
    assert np.max(np.abs(_rk4(rho * np.exp(1j * theta)))) <= 1.0 + 1e-12
    assert np.max(np.abs(_rk4(1.0002 * RK4_RADIUS * np.exp(1j * theta)))) > 1.0
    assert abs(_rk4(-2.785)) < 1.0 < abs(_rk4(-2.786))  # the real-axis limit, for reference


@pytest.mark.parametrize("load_mode", list(LoadMode))
def test_substep_limit_is_the_fastest_mode_with_the_margin(load_mode):
    sea, mech = SeaParams(K_s=5.0), MechanismParams()
    lim = substep_limit(sea, mech, load_mode)
    top = max(np.max(np.abs(np.roots(poly))) for _, _, poly in mode_polynomials(sea, mech,
                                                                               load_mode))
    assert abs(lim.eigenvalue) == pytest.approx(top, rel=1e-12)
    assert lim.max_substep == pytest.approx(RK4_RADIUS / (RK4_MARGIN * top), rel=1e-12)
    assert "end stop" in lim.springs      # the stop's stiffness is the fastest here
    # the limit is what RK4 needs: the substep at the limit is stable on every mode,
    # twice the limit is at the boundary of the (left half-disc) bound
    for _, _, poly in mode_polynomials(sea, mech, load_mode):
        assert np.all(np.abs(_rk4(np.roots(poly) * lim.max_substep)) <= 1.0)


@pytest.mark.parametrize("load_mode", list(LoadMode))
@pytest.mark.parametrize("change", [dict(K_s=1.0e6), dict(J_A=1.0e-15)],
                         ids=["K_s=1e6", "J_A=1e-15"])
def test_unresolvable_parameters_are_refused_naming_the_limit(load_mode, change):
    """These make RK4 unstable (NaN at 9 ms): refused, never published as 0."""
    sea = SEA.with_(**change)
    lim = substep_limit(sea, IDEAL, load_mode)
    with pytest.raises(ParameterError) as info:
        SeaPlantModel(sea, IDEAL, load_mode=load_mode)
    assert info.value.field == "max_substep"
    text = str(info.value)
    assert f"RK4 substep limit is {lim.max_substep:.4g} s" in text
    assert "margin 2" in text and lim.springs in text


@pytest.mark.parametrize("load_mode", list(LoadMode))
def test_just_inside_the_limit_runs_finite_and_just_outside_is_refused(load_mode):
    sea = SEA.with_(K_s=50.0)            # 1000 x the paper's springs: the limit binds
    mech = MechanismParams()
    lim = substep_limit(sea, mech, load_mode).max_substep
    with pytest.raises(ParameterError, match=f"limit is {lim:.4g} s"):
        SeaPlantModel(sea, mech, load_mode=load_mode, max_substep=1.01 * lim)
    plant = SeaPlantModel(sea, mech, load_mode=load_mode, max_substep=0.99 * lim)
    # drive into the end stops: full command against a handle moved far (or free)
    rows = run(plant, 1e-3, 300, lambda i: 50.0 if (i // 50) % 2 else -50.0,
               phi_L_in=lambda i: 12.0 * math.sin(2 * math.pi * 2.0 * i * 1e-3))
    values = np.array([[row[k] for k in OUTPUT_NAMES] for row in rows])
    assert np.all(np.isfinite(values))


@pytest.mark.parametrize("h, max_substep", [(1.0e4, 1e-4), (1e-3, 1e-12)])
def test_too_many_substeps_are_refused_before_any_work(h, max_substep):
    """``max_substep: 1e-12`` or a 1e4 s step is refused, not a minute's hang."""
    plant = ideal_plant(max_substep=max_substep)
    before = plant.get_state()
    with pytest.raises(ParameterError) as info:
        plant.step(0.0, h, 1.0)
    assert info.value.field == "h"
    assert f"at most {MAX_SUBSTEPS} are allowed per step" in str(info.value)
    assert plant.get_state() == before
    assert substep_count(MAX_SUBSTEPS * max_substep, max_substep) == MAX_SUBSTEPS


@pytest.mark.parametrize("load_mode, inputs", [
    (LoadMode.PRESCRIBED, dict(phi_L_in=1e308)),
    (LoadMode.FREE, dict(tau_h=1e308)),
])
def test_a_non_finite_step_is_refused_and_changes_nothing(load_mode, inputs):
    """``phi_L_in`` of 1e308 is refused, never published as garbage, then NaN."""
    plant = ideal_plant(load_mode)
    run(plant, 1e-3, 10, lambda i: 1.0)
    before, outputs = plant.get_state(), plant.outputs()
    args = dict(t=0.01, h=1e-3, omega_d=1.0, phi_L_in=0.0, tau_h=0.0) | inputs
    with pytest.raises(NonFiniteError) as info:
        plant.step(**args)
    assert info.value.variable in ("z", *OUTPUT_NAMES)
    assert info.value.time == pytest.approx(0.011)
    assert isinstance(info.value, FloatingPointError)
    name, value = next(iter(inputs.items()))
    assert f"{name} = {value!r}" in str(info.value) and "the step is refused" in str(info.value)
    assert plant.get_state() == before and plant.outputs() == outputs
    plant.step(0.01, 1e-3, 1.0)           # and the plant goes on from where it was
    assert all(math.isfinite(v) for v in plant.outputs().values())


def test_the_quantiser_does_not_turn_nan_into_zero():
    """``round(e/res)*res if e > 0.0 else 0.0`` made tau_L_meas 0.0 from a NaN state."""
    plant = SeaPlantModel(load_mode=LoadMode.PRESCRIBED)
    plant._pa = math.nan               # a state gone bad (what an unstable RK4 did)
    with pytest.raises(NonFiniteError, match="tau_L|phi_A"):
        plant.step(0.0, 1e-3, 0.0)
    assert plant.tau_L_meas == 0.0 and plant.time == 0.0   # nothing published


@pytest.mark.parametrize("path, value", [(("x", "omega_A"), math.nan),
                                         (("outputs", "tau_L_meas"), math.inf),
                                         (("flags", "slack"), 7)])
def test_state_with_bad_values_is_refused(path, value):
    plant = _busy_plant(LoadMode.FREE)
    state = json.loads(json.dumps(plant.get_state()))
    state[path[0]][path[1]] = value
    before = plant.get_state()
    with pytest.raises(ParameterError, match="state"):
        plant.set_state(state)
    assert plant.get_state() == before
