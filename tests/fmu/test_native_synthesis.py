"""The native SeaController's synthesis in C against the Python core.

``tests/c_synth/synth_driver.c`` drives the C design (``sea_synthesis.c``, ``poly.c``,
``sea_linalg.c`` of ``sea_fmu/fmu/c/model``) from stdin; these tests compare what it
designs with :class:`sea_fmu.core.controller.SeaControllerModel`, the pythonfmu
controller's core:

* every polynomial (``d_rho, d_lk, p, q, n1, c, G1, G2, C_L, f``) within ``1e-9`` of its
  largest coefficient, every discrete block ``[A B; C D]`` within ``1e-9`` of its
  largest entry, on Table 1 (both structures, both discretisations, both compensators),
  on other plants, weights and delays, and on a hypothesis corpus;
* the same refusals with the same message (imaginary-axis roots, ``a`` and ``b`` not
  coprime, ``P(0) = 0``, an unstable loop, a delay its approximant misses, bad values);
* the roots against numpy's;
* the native FMU retuned by its host: between runs (``fmi2Reset``, new parameters) its
  trajectories are the core's to ``1e-9`` of their range; a tunable parameter (in a build
  whose interface marks one tunable: the released interface marks none, as the pythonfmu
  controller) changed between steps gives the design of the new value from the next step;
* the native SeaPlant delays the command by ``T_d`` as the core plant does (the
  closed loops with a delay are in ``tests/fmu/test_native.py``);
* the C code compiles warning-free with ``-Wall -Wextra -std=c99 -pedantic`` and the driver
  runs clean under ``-fsanitize=address,undefined``.

Why the corpus stays inside the ranges it draws from: the Sylvester system of the
Diophantine equation has a condition number of 1e8 to 1e10 there, and numpy's own
solution is only that accurate (measured against an exact rational solve: up to 2e-9 off
beyond these ranges, and C within the same distance of the exact one). Likewise the ZOH
of the observable canonical form of high-order blocks (Pade order 3-4 of a short delay)
is ill-conditioned in both implementations; the corpus uses order 1-2 for T_d < 5 ms.
"""

from __future__ import annotations

import dataclasses
import math
import os
import shutil
import subprocess
import warnings
import zipfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

fmpy = pytest.importorskip("fmpy")
from native_harness import Slave, errors  # noqa: E402
from synth_driver import (  # noqa: E402
    CC,
    DEFAULTS,
    SYNTH_SOURCES,
    WARNINGS,
    Driver,
    c_design,
    compile_driver,
    request,
)

from sea_fmu.core import interface  # noqa: E402
from sea_fmu.core.controller import ControllerConfig, SeaControllerModel  # noqa: E402
from sea_fmu.core.impedance import compensator  # noqa: E402
from sea_fmu.core.params import DesignWeights  # noqa: E402
from sea_fmu.core.synthesis import h2_two_dof, spectral_factor  # noqa: E402
from sea_fmu.fmu import native  # noqa: E402
from sea_fmu.fmu.native import build_native_fmus  # noqa: E402

pytestmark = pytest.mark.slow

if shutil.which(CC[0]) is None:
    pytest.skip("no C compiler", allow_module_level=True)

SANITIZE = ("-fsanitize=address,undefined", "-fno-omit-frame-pointer",
            "-fno-sanitize-recover=all", "-g", "-O1")
RTOL = 1e-9
IDENTIFIED = {"J_A": 7.6e-4, "b_f": 0.0071, "K_s": 0.0512, "K_pv": 0.0431, "K_iv": 1.262}


# ----------------------------------------------------------------------------- the driver
@pytest.fixture(scope="module")
def plain_exe(tmp_path_factory) -> Path:
    return compile_driver(tmp_path_factory.mktemp("synth") / "synth_driver")


@pytest.fixture(scope="module")
def driver(plain_exe):
    d = Driver(plain_exe)
    yield d
    code, err = d.close()
    assert code == 0, err


def core_model(values: dict) -> SeaControllerModel:
    """The core controller of ``values`` (scipy's ill-conditioning notes silenced)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return SeaControllerModel(ControllerConfig.from_values(values))


def core_design(values: dict) -> dict | str:
    """What the pythonfmu SeaController's core designs for ``values``, or its refusal."""
    try:
        model = core_model(values)
    except ValueError as exc:
        return str(exc)
    cfg = model.config
    d = model.design
    CL = compensator(d, cfg.compensator_kind, cfg.I_d, cfg.compensator_cutoff_hz)
    out = {"p": d.p, "n1": d.n1, "q": d.q, "c": d.char_poly, "G1_num": d.G1.num,
           "G1_den": d.G1.den, "G2_num": d.G2.num, "G2_den": d.G2.den, "CL_num": CL.num,
           "CL_den": CL.den, "f": model.torque.f, "a": d.plant.den, "b": d.plant.num}
    out.update(d.spectral)
    out["torque"] = (model.torque.A, model.torque.B, model.torque.C[0],
                     np.array(model.torque.feedthrough))
    for name in ("compensator", "velocity"):
        block = getattr(model, name)
        out[name] = (block.A, block.B.reshape(-1, 1), block.C[0], np.array([block.D]))
    return out


def _poly_error(ours, theirs) -> float:
    ours, theirs = np.atleast_1d(ours), np.atleast_1d(theirs)
    n = max(ours.size, theirs.size)  # leading rounding residue may be trimmed on one side
    ours = np.concatenate([np.zeros(n - ours.size), ours])
    theirs = np.concatenate([np.zeros(n - theirs.size), theirs])
    return float(np.max(np.abs(ours - theirs)) / np.max(np.abs(theirs)))


def _block_error(ours, theirs) -> float:
    def matrix(block):
        A, B, C, D = block
        n, k = A.shape[0], np.size(D)
        M = np.zeros((n + 1, n + k))
        M[:n, :n], M[:n, n:], M[n, :n], M[n, n:] = A, np.reshape(B, (n, k)), C, D
        return M
    a, b = matrix(ours), matrix(theirs)
    assert a.shape == b.shape
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


def assert_same_design(driver: Driver, values: dict) -> dict | str:
    """The C design equals the core's to RTOL, or both refuse with the same reason."""
    full = DEFAULTS | values
    ours, theirs = c_design(driver, full), core_design(full)
    if isinstance(theirs, str) or isinstance(ours, str):
        assert ours == theirs, values
        return ours
    bad = []
    for key, ref in theirs.items():
        err = (_block_error(ours[key], ref) if isinstance(ref, tuple)
               else _poly_error(ours[key], ref))
        if not err <= RTOL:
            bad.append(f"{key}: {err:.3g}")
    assert not bad, f"{values}: " + ", ".join(bad)
    return ours


# ----------------------------------------------------------------------------- designs
TABLE_1 = [{"structure": s, "method": m, "compensator_kind": k}
           for s in (0, 1) for m in (0, 1) for k in (0, 1)]
OTHERS = [
    IDENTIFIED,
    IDENTIFIED | {"structure": 1, "method": 1, "Kp": 120.0, "Ki": 60.0},
    {"rho": 1e-4}, {"rho": 5e-3, "method": 1}, {"lam": 2.0, "k": 0.5},
    {"k": 3.0, "compensator_kind": 1, "compensator_cutoff_hz": 30.0},
    {"J_A": 1.2e-3, "K_s": 0.1, "Ts": 5e-4, "T_f": 1e-3, "method": 1},
    {"b_f": 0.0, "K_pv": 0.08, "K_iv": 2.5, "Ts": 2e-3},
    {"T_d": 1.5e-3}, {"T_d": 1.5e-3, "pade_order": 1, "method": 1},
    {"T_d": 0.01, "pade_order": 3}, {"T_d": 0.02, "pade_order": 4, "structure": 1},
    IDENTIFIED | {"T_d": 4e-3, "rho": 1e-3},
]


@pytest.mark.parametrize("values", TABLE_1, ids=lambda v: "s{structure}m{method}k{compensator_kind}"
                         .format(**v))
def test_table_1_designs_equal_the_core(driver, values):
    assert not isinstance(assert_same_design(driver, values), str)


@pytest.mark.parametrize("values", OTHERS, ids=lambda v: ",".join(f"{k}={v[k]:g}" for k in v))
def test_other_plants_weights_and_delays_equal_the_core(driver, values):
    assert not isinstance(assert_same_design(driver, values), str)


def _log_uniform(center: float, decades: float):
    return st.floats(-decades, decades).map(lambda e: center * 10.0 ** e)


SEA_DESIGNS = st.fixed_dictionaries({
    "J_A": _log_uniform(6.9e-4, 0.5), "b_f": _log_uniform(0.0059, 0.5),
    "K_s": _log_uniform(0.0484, 0.5), "K_pv": _log_uniform(0.0457, 0.5),
    "K_iv": _log_uniform(1.3455, 0.5), "rho": st.floats(-4.5, -2.0).map(lambda e: 10.0 ** e),
    "lam": _log_uniform(1.0, 0.5), "k": _log_uniform(1.0, 0.5),
    "Kp": st.floats(1.0, 3.0).map(lambda e: 10.0 ** e),
    "Ki": st.floats(0.0, 3.0).map(lambda e: 10.0 ** e),
    "Ts": st.floats(-4.0, -2.5).map(lambda e: 10.0 ** e),
    "T_f": st.floats(-3.5, -1.5).map(lambda e: 10.0 ** e),
    "compensator_cutoff_hz": st.floats(1.0, 3.0).map(lambda e: 10.0 ** e),
    "I_d": st.floats(0.0, 0.1), "structure": st.integers(0, 1),
    "compensator_kind": st.integers(0, 1), "method": st.integers(0, 1),
    "T_d": st.one_of(st.just(0.0), st.floats(5e-4, 5e-3)), "pade_order": st.integers(1, 2),
})


@settings(max_examples=60, deadline=None, derandomize=True)
@given(values=SEA_DESIGNS)
def test_corpus_of_plants_and_weights_equals_the_core(driver, values):
    assert_same_design(driver, values)


# ----------------------------------------------------------------------------- refusals
def _coprime_J_A(K_pv: float, K_iv: float, b_f: float, K_s: float) -> float:
    """The J_A for which a(s) has b's root -K_iv/K_pv (a, b not coprime)."""
    x = K_iv / K_pv
    return ((b_f + K_pv) * x - (K_s + K_iv)) / x ** 2


SEA = {n: DEFAULTS[n] for n in ("b_f", "K_s", "K_pv", "K_iv")}
REFUSALS = [
    ({"J_A": _coprime_J_A(**SEA)}, "a(s) and b(s) are not coprime: common root"),
    ({"structure": 1, "Ki": 0.0}, "the PI loop with Kp=204, Ki=0 is unstable"),
    ({"structure": 1, "Kp": 2000.0, "T_d": 0.01}, "is unstable for the input delay T_d = 0.01 s"),
    ({"T_d": 0.05}, "T_d: the order-2 Pade approximant"),
    ({"T_d": 2e-3, "compensator_kind": 1}, "G1 has zeros in the closed right half plane"),
    ({"T_d": 0.1}, "T_d: must be <= 0.05, got 0.1"),
    ({"pade_order": 5}, "pade_order: must be <= 4, got 5"),
    ({"rho": -1.0}, "rho: must be > 0, got -1"),
    ({"method": 2}, "method: must be one of 0 tustin, 1 zoh; got 2"),
]


@pytest.mark.parametrize("values, words", REFUSALS, ids=[w for _, w in REFUSALS])
def test_refusals_are_the_cores_with_its_reason(driver, values, words):
    """The C design refuses what the core refuses, in the same words (the checks the C
    driver does not make, the parameter values, are the FMU's: see the FMU test)."""
    full = DEFAULTS | values
    theirs = core_design(full)
    assert isinstance(theirs, str) and words in theirs
    if any(word in words for word in ("must be", "method:")):
        return  # parameter checks: sea_controller_model.c, tested through the FMU
    assert c_design(driver, full) == theirs


@pytest.fixture(scope="module")
def fmus(native_fmus) -> dict:
    return native_fmus  # the session's native FMUs (conftest), built once


@pytest.mark.parametrize("values, words", REFUSALS, ids=[w for _, w in REFUSALS])
def test_the_fmu_refuses_at_initialisation_with_the_cores_reason(fmus, values, words):
    s = Slave(fmus["SeaController"], params=values, initialise=False)
    s.fmu.setupExperiment(startTime=0.0)
    s.fmu.enterInitializationMode()
    with pytest.raises(Exception, match="fmi2ExitInitializationMode"):
        s.fmu.exitInitializationMode()
    reason = core_design(DEFAULTS | values)
    # the pythonfmu controller logs "bad parameter: <the core's message>"
    assert f"bad parameter: {reason}" in errors(s)[-1], (errors(s), reason)
    s.fmu.freeInstance()


@pytest.mark.parametrize("even, words", [
    ([1.0, 0.0, 5.0, 0.0, 4.0], "roots on the imaginary axis"),      # (s^2 + 1)(s^2 + 4)
    ([1.0, 0.0, -3.0, 0.0, 2.0], None),                               # (s^2 - 1)(s^2 - 2)
    ([1.0, 2.0, 1.0], "has odd powers of s"),
    ([1.0, 0.0, 0.0, 1.0], "degree 3 is odd"),
    ([1.0, 0.0, 1.0], "leading coefficient has the wrong sign"),
    ([-1.0, 0.0, 4.0], None),                                         # (2 - s)(2 + s)
])
def test_spectral_factor_and_its_refusals_equal_the_core(driver, even, words):
    lines = driver.ask(f"spectral {len(even)} " + " ".join(map(repr, even)))
    try:
        d = spectral_factor(np.array(even), "x")
    except ValueError as exc:
        assert words is not None and words in str(exc)
        ours = lines[0].removeprefix("error ")
        if "imaginary axis" in words:  # the same roots, maybe in another order
            roots = lambda text: sorted(text.partition("(")[2].partition(")")[0].split(", "))  # noqa: E731
            assert roots(ours) == roots(str(exc)) and ours.startswith("x: roots on the")
        else:
            assert ours == str(exc)
        return
    assert words is None
    assert _poly_error([float(x) for x in lines[0].split()[2:]], d) <= 1e-14


@pytest.mark.parametrize("a, b, words", [
    ([1.0, 3.0, 2.0, 0.0], [1.0, 1.0], "not coprime: common root -1"),
    ([1.0, 3.0, 2.0, 1.0], [2.0, 0.0], "b(0) = 0"),
    ([1.0, 2.0, 5.0], [1.0, 1.0, 3.0], "strictly proper"),
])
def test_h2_refusals_for_any_plant_equal_the_core(driver, a, b, words):
    with pytest.raises(ValueError) as info:
        h2_two_dof(np.array(a), np.array(b), DesignWeights())
    assert words in str(info.value)
    lines = driver.ask(f"h2 {len(a)} {' '.join(map(repr, a))} {len(b)} {' '.join(map(repr, b))}"
                       " 0.0005 1.0 1.0")
    assert lines == [f"error {info.value}"]


# ----------------------------------------------------------------------------- roots
def test_roots_equal_numpys_on_random_polynomials(driver):
    """Degrees 1-14, roots spread over 7 decades, real and complex pairs (numpy's roots
    are the reference; both are measured against the roots the polynomial was built from)."""
    rng = np.random.default_rng(15)
    worst = 0.0
    for _ in range(300):
        true, degree = [], int(rng.integers(1, 15))
        while len(true) < degree:
            r = -10.0 ** rng.uniform(-3.0, 4.0)
            if rng.random() < 0.5:
                z = complex(r, abs(r) * rng.uniform(0.1, 3.0) * rng.choice([-1, 1]))
                true += [z, z.conjugate()]
            else:
                true.append(r)
        coeffs = np.real(np.poly(true)) * 10.0 ** rng.uniform(-6, 3)
        request = f"roots {coeffs.size} " + " ".join(repr(float(c)) for c in coeffs)
        line = driver.ask(request)[0].split()
        count, values = int(line[1]), [float(x) for x in line[3:]]
        ours = np.array(values[0::2]) + 1j * np.array(values[1::2])
        assert count == coeffs.size - 1
        theirs = np.roots(coeffs)
        powers = np.arange(coeffs.size - 1, -1, -1)
        for z in ours:  # backward error: an exact root of coefficients off by ~1 rounding
            scale = np.sum(np.abs(coeffs) * np.abs(z) ** powers)
            assert abs(np.polyval(coeffs, z)) <= 1e-15 * scale, (coeffs, z)
        for z in true:
            e_ours = np.min(np.abs(ours - z)) / abs(z)
            e_numpy = np.min(np.abs(theirs - z)) / abs(z)
            # as accurate as numpy's (the conditioning of the root), never much worse
            assert e_ours <= max(10 * e_numpy, 1e-12), (true, z)
            worst = max(worst, e_ours)
    assert worst < 1e-6


# ----------------------------------------------------------------------------- the FMU
NAMES = ("tau_ref", "phi_L_ref", "tau_meas", "phi_L_meas")


def _inputs(k: int, Ts: float) -> list[float]:
    t = k * Ts
    return [0.015 * math.sin(2 * math.pi * 2 * t), 0.3 * math.sin(2 * math.pi * 1.3 * t),
            0.012 * math.cos(2 * math.pi * 3 * t), 0.4 * math.sin(2 * math.pi * 0.7 * t)]


def _run_fmu(s: Slave, n: int, Ts: float, k0: int = 0) -> np.ndarray:
    rows = []
    for k in range(k0, k0 + n):
        s.fmu.setReal([s.vr[name] for name in NAMES], _inputs(k, Ts))
        s.fmu.doStep(k * Ts, Ts)
        rows.append(s.get("omega_d", "tau_d"))
    return np.array(rows)


def _run_core(model: SeaControllerModel, n: int, Ts: float, k0: int = 0) -> np.ndarray:
    rows = []
    for k in range(k0, k0 + n):
        model.step(*_inputs(k, Ts))
        rows.append([model.omega_d, model.tau_d])
    return np.array(rows)


def _assert_trajectory(ours: np.ndarray, theirs: np.ndarray) -> None:
    span = np.ptp(theirs, axis=0)
    assert np.all(span > 0)
    assert np.all(np.max(np.abs(ours - theirs), axis=0) <= RTOL * span)


RUNS = [
    {"mode": 1, "I_d": 0.0677, "B_d": 1e-4},
    IDENTIFIED | {"mode": 1, "I_d": 0.05, "rho": 1e-3, "method": 1, "compensator_kind": 1},
    IDENTIFIED | {"structure": 1, "Kp": 150.0, "Ki": 80.0, "Ts": 5e-4, "T_f": 1e-3},
    {"T_d": 2e-3, "rho": 8e-4, "mode": 1, "I_d": 0.04},
]


def test_the_host_retunes_the_fmu_between_runs(fmus):
    """One instance, reset between runs, with another design each time: each run is the
    core's controller for those parameters (what the pythonfmu controller runs)."""
    s = Slave(fmus["SeaController"], initialise=False)
    for values in RUNS:
        s.set(values)
        s.initialise()
        Ts = (DEFAULTS | values)["Ts"]
        ours = _run_fmu(s, 400, Ts)
        theirs = _run_core(core_model(DEFAULTS | values), 400, Ts)
        _assert_trajectory(ours, theirs)
        s.fmu.reset()
    s.fmu.freeInstance()


def test_design_parameters_are_as_in_the_pythonfmu_controller(fmus):
    """Causality and variability of every parameter are the interface's (the pythonfmu
    controller's): the native FMU declares no parameter fixed at build time."""
    md = fmpy.read_model_description(str(fmus["SeaController"]))
    ours = {v.name: (v.causality, v.variability) for v in md.modelVariables}
    for v in interface.variables("SeaController"):
        assert ours[v.name] == (v.causality, v.variability), v.name
    assert native.BUILD_FIXED == ()
    assert set(native.DESIGN_PARAMETERS) <= set(ours)


@pytest.fixture(scope="module")
def tunable_fmu(tmp_path_factory, monkeypatch_module) -> Path:
    """A controller built from an interface whose rho and I_d are tunable."""
    model = interface.MODELS["SeaController"]
    table = tuple(dataclasses.replace(v, variability="tunable") if v.name in ("rho", "I_d")
                  else v for v in model.table)
    monkeypatch_module.setitem(interface.MODELS, "SeaController",
                               dataclasses.replace(model, table=table))
    path = build_native_fmus(tmp_path_factory.mktemp("tunable"), names=["SeaController"],
                             force=True)["SeaController"]
    monkeypatch_module.undo()
    return path


@pytest.fixture(scope="module")
def monkeypatch_module():
    mp = pytest.MonkeyPatch()
    yield mp
    mp.undo()


def test_a_tunable_parameter_changed_between_steps_redesigns_at_the_next_step(tunable_fmu):
    """With rho tunable, a new rho set between steps is designed for at the next doStep,
    the controller keeping its states: the core controller of the new rho continued from
    the old one's state."""
    Ts = DEFAULTS["Ts"]
    first = {"mode": 1, "I_d": 0.0677}
    s = Slave(tunable_fmu, params=first)
    core = core_model(DEFAULTS | first)
    _assert_trajectory(_run_fmu(s, 200, Ts), _run_core(core, 200, Ts))
    s.fmu.setReal([s.vr["rho"]], [2e-3])
    retuned = core_model(DEFAULTS | first | {"rho": 2e-3})
    retuned.set_state(core.get_state())
    _assert_trajectory(_run_fmu(s, 200, Ts, 200), _run_core(retuned, 200, Ts, 200))
    s.fmu.setReal([s.vr["rho"]], [-1.0])  # a refused value: the step fails saying why
    s.fmu.setReal([s.vr[name] for name in NAMES], _inputs(400, Ts))
    with pytest.raises(Exception, match="fmi2DoStep"):
        s.fmu.doStep(400 * Ts, Ts)
    assert "rho: must be > 0, got -1" in errors(s)[-1]
    s.fmu.freeInstance()


# ----------------------------------------------------------------------------- delayed plant
def _plant_run(s: Slave, core, steps: list[float], t0: float = 0.0) -> tuple[float, float]:
    from sea_fmu.core.plant import OUTPUT_NAMES

    vr = [s.vr[n] for n in ("omega_d", "phi_L_in", "tau_h")]
    out = [s.vr[n] for n in OUTPUT_NAMES]
    t, err, peak = t0, 0.0, 0.0
    for h in steps:
        u = [30 * math.sin(2 * math.pi * 3 * t), 0.2 * math.sin(2 * math.pi * t),
             0.01 * math.cos(5 * t)]
        s.fmu.setReal(vr, u)
        s.fmu.doStep(t, h)
        core.step(t, h, *u)
        ref = np.array([core.outputs()[n] for n in OUTPUT_NAMES])
        err = max(err, float(np.max(np.abs(np.array(s.fmu.getReal(out)) - ref))))
        peak = max(peak, float(np.max(np.abs(ref))))
        t += h
    return err, peak


@pytest.mark.parametrize("load_mode", [0, 1, 2])
@pytest.mark.parametrize("T_d, steps", [(1.5e-3, [1e-3]), (0.0123, [1e-3, 2e-3, 5e-4])],
                         ids=["1.5ms", "12.3ms-variable-h"])
def test_the_native_plant_delays_the_command_as_the_core(native_fmus, load_mode, T_d, steps):
    """The native SeaPlant with T_d splits a step at the delayed switching instants as the
    core plant does (same segments, same RK4): the same trajectory to rounding."""
    from sea_fmu.core.params import SeaParams
    from sea_fmu.core.plant import SeaPlantModel

    s = Slave(native_fmus["SeaPlant"], params={"T_d": T_d, "load_mode": load_mode})
    core = SeaPlantModel(sea=SeaParams(T_d=T_d), load_mode=load_mode)
    err, peak = _plant_run(s, core, steps * (300 // len(steps)))
    assert err <= 1e-11 * peak
    s.free()


def test_a_delay_longer_than_the_native_delay_line_is_refused_naming_h(native_fmus):
    s = Slave(native_fmus["SeaPlant"], params={"T_d": 0.05, "max_substep": 1e-5})
    h, k = 1e-5, 0
    with pytest.raises(Exception, match="fmi2DoStep"):
        for k in range(2000):
            s.fmu.doStep(k * h, h)
    # T_d / h = 5000 > 1022: refused at the first step, the rule validate checks
    # (tests/cosim/test_adversarial_validate.py), not when the 1025th command does not fit
    assert k == 0
    assert "h: the delay T_d = 0.05 s holds more than 1022 commands" in errors(s)[-1]
    s.fmu.freeInstance()


def test_a_delayed_plant_state_rolls_back_with_its_delay_line(native_fmus):
    """The pending commands are part of the FMU state: a serialised state restored gives
    the same continuation bit for bit."""
    s = Slave(native_fmus["SeaPlant"], params={"T_d": 0.0123})
    vr = [s.vr["omega_d"]]
    for k in range(50):
        s.fmu.setReal(vr, [20.0 * math.sin(0.3 * k)])
        s.fmu.doStep(k * 1e-3, 1e-3)
    blob = s.fmu.serializeFMUstate(s.fmu.getFMUstate())

    def continuation():
        rows = []
        for k in range(50, 80):
            s.fmu.setReal(vr, [0.0])
            s.fmu.doStep(k * 1e-3, 1e-3)
            rows.append(s.get("tau_L", "omega_A"))
        return rows

    first = continuation()
    s.fmu.setFMUstate(s.fmu.deSerializeFMUstate(blob))
    assert continuation() == first
    assert first[0] != first[-1]  # the pending commands still act after the command is 0
    s.free()


# ----------------------------------------------------------------------------- sanitizers
def test_the_synthesis_runs_clean_under_address_and_undefined_sanitizers(plain_exe, tmp_path):
    """The driver built with -fsanitize=address,undefined designs Table 1, other plants
    and the refusals with no report and the answers of the plain build."""
    exe = compile_driver(tmp_path / "synth_sanitized", SANITIZE)
    plain = Driver(plain_exe)
    env = dict(os.environ, ASAN_OPTIONS="detect_leaks=1:abort_on_error=0",
               UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1")
    sanitized = Driver(exe, env=env)
    requests = [request(DEFAULTS | v) for v in (*TABLE_1, *OTHERS, *(r for r, _ in REFUSALS))]
    requests += ["spectral 5 1.0 0.0 5.0 0.0 4.0", "roots 4 1.0 -6.0 11.0 -6.0",
                 "h2 4 1.0 3.0 2.0 0.0 2 1.0 1.0 0.0005 1.0 1.0"]
    for line in requests:
        assert sanitized.ask(line) == plain.ask(line), line
    code, err = sanitized.close()
    assert code == 0 and "runtime error" not in err and "AddressSanitizer" not in err, err
    plain.close()


def test_the_native_controller_sources_compile_warning_free(fmus, tmp_path):
    """Every C file of the native SeaController, as shipped in its sources/, with
    -Wall -Wextra -std=c99 -pedantic -Werror."""
    src = tmp_path / "src"
    with zipfile.ZipFile(fmus["SeaController"]) as z:
        z.extractall(src)
    md = fmpy.read_model_description(str(fmus["SeaController"]))
    files = md.buildConfigurations[0].sourceFileSets[0].sourceFiles
    assert set(SYNTH_SOURCES) <= set(files)
    run = subprocess.run([*CC, *WARNINGS, "-O2", "-shared", "-fPIC", "-I", str(src / "sources"),
                          *(str(src / "sources" / f) for f in files), "-o",
                          str(tmp_path / "c.so"), "-lm"], capture_output=True, text=True)
    assert run.returncode == 0 and not run.stderr.strip(), run.stderr
