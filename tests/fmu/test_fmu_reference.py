"""Every FMU reproduces its Reference-FMUs cross-check files (tests/data/reference_fmus).

Each model's ``<Model>_ref.csv`` is a run of the core model
(tests/make_reference_fmus.py), with the inputs of ``<Model>_in.csv`` and the options of
``<Model>_ref.opt``. Here the FMUs run those files in the hosts that read them: fmpy
(pythonfmu FMU, native FMI 2.0 and FMI 3.0; SeaPlantME as FMI 2.0 and 3.0 model
exchange) and, where ``../shared/tools/fmusim`` is
present, Reference-FMUs' own ``fmusim`` (``--input-file``, ``--output-interval``,
``--stop-time``: the native FMUs, which need no Python in the host).

Tolerances, per output column, of its range over the run (max - min, or 1 where the
column is constant):

* **1e-12** for every co-simulation FMU's columns but the plant's ``tau_L_meas``: the
  pythonfmu FMUs run the same core code and the native ones the same algorithms in C, so
  what differs is the order of sums and libm's last bits (``sin``, ``exp``) on another
  machine or compiler.
  Measured here in fmpy: at most 7.8e-15 of range for the plant through saturation, slack
  and end stop (``tau_L`` up to 2.46 N.m; pythonfmu and native alike), 2.5e-15 for the
  native controller's ``omega_d``, 0 for the arm and the source. 1e-12 leaves a factor
  100 for another libm and is still far below a change of the model (measured: K_s
  0.1 % larger moves the plant's tau_L by 6.5e-4 of range, rho 0.1 % larger the
  controller's omega_d by 8.4e-4).
* **one encoder quantum** ``r k res`` (1.7e-5 N.m) for ``tau_L_meas``: it rounds each
  spring's extension to the encoder resolution, so a last-bit difference of the extension
  at a rounding boundary moves the reading by one quantum (measured: 0 here).
* **1e-6** for the model-exchange plant (SeaPlantME, fmpy's CVode at the ``RelTol`` 1e-9
  of its .opt) against the same co-simulation run: the difference is the solver's and
  RK4's truncation error, not rounding (measured 1.7e-7 of range on ``tau_L`` and
  ``omega_A``, 1.9e-8 on ``phi_A``, 0 on ``tau_L_meas`` and ``omega_cmd``: the sensor is
  sampled at the same instants); its ``_in.csv`` is a staircase (each change at a
  repeated time), since an ME host interpolates between rows (the grid's rows
  interpolated put ``omega_cmd`` 1 of range off). fmusim runs only the co-simulation
  FMUs here: its CVODE fails on SeaPlantME at the end stop (issue 25 item 5).

Not here: SeaPlantBridge (its outputs are a rig's, not a model's); pythonfmu FMUs in
fmusim, which needs libpython preloaded (issue 25 item 4). SignalSource's files are its
defaults (a constant 0): the .opt format carries no start values.
"""

from __future__ import annotations

import csv
import os
import shutil
import subprocess
from pathlib import Path

import make_reference_fmus as make
import numpy as np
import pytest
from host_tools import FMUSIM

from sea_fmu.core import interface

pytestmark = pytest.mark.slow

DATA = Path(__file__).resolve().parents[1] / "data" / "reference_fmus"
MODELS = sorted(p.name for p in DATA.iterdir() if p.is_dir())
RTOL = 1e-12
#: Model exchange: of range, against the co-simulation plant's run (module docstring).
ME_RTOL = 1e-6
KINDS = ("pythonfmu", "native 2.0", "native 3.0")
ME_KINDS = ("native 2.0 ME", "native 3.0 ME")
CASES = [(m, k) for m in MODELS for k in (ME_KINDS if m in make.ME_MODELS else KINDS)]


def read_opt(path: Path) -> dict[str, float]:
    out = {}
    for line in path.read_text(encoding="ascii").splitlines():
        if line.strip():
            key, _, value = line.partition(",")
            out[key.strip()] = float(value)
    return out


def read_csv(path: Path) -> np.ndarray:
    with path.open(encoding="ascii", newline="") as f:
        rows = list(csv.reader(f))
    names = [n.strip().strip('"') for n in rows[0]]
    data = np.array([[float(x) for x in r] for r in rows[1:]])
    return np.rec.fromarrays(data.T, names=names)


def files(model: str) -> tuple[dict, np.ndarray | None, np.ndarray]:
    folder = DATA / model
    opt = read_opt(folder / f"{model}_ref.opt")
    inp = folder / f"{model}_in.csv"
    return opt, (read_csv(inp) if inp.is_file() else None), read_csv(folder / f"{model}_ref.csv")


def tolerance(model: str, column: str, ref: np.ndarray) -> float:
    span = float(np.max(ref) - np.min(ref)) or 1.0
    if model in ("SeaPlant", "SeaPlantME") and column == "tau_L_meas":
        v = {x.name: x.start for x in interface.variables("SeaPlant")}
        k = v["K_s"] / (2 * v["r_winch"] ** 2)
        return v["r_winch"] * k * v["encoder_resolution"] * (1 + 1e-9)
    return (ME_RTOL if model in make.ME_MODELS else RTOL) * span


def compare(model: str, result, ref: np.ndarray, host: str) -> None:
    names = [n for n in ref.dtype.names if n != "time"]
    assert len(result) == len(ref), f"{host}: {len(result)} rows, reference {len(ref)}"
    assert np.allclose(result["time"], ref["time"], rtol=0, atol=1e-12)
    bad = []
    worst = (0.0, names[0])
    for name in names:
        err = float(np.max(np.abs(np.asarray(result[name], float) - ref[name])))
        tol = tolerance(model, name, ref[name])
        worst = max(worst, (err / max(float(np.ptp(ref[name])), 1e-300), name))
        if not err <= tol:
            where = int(np.argmax(np.abs(np.asarray(result[name], float) - ref[name])))
            bad.append(f"{name}: max error {err:.3g} > {tol:.3g} (t = {ref['time'][where]})")
    print(f"{model} in {host}: worst {worst[1]}, {worst[0]:.2g} of its range")  # (-rA)
    assert not bad, f"{model} in {host}: " + "; ".join(bad)


def test_the_files_are_the_core_models_run_now(tmp_path):
    """The committed files are what tests/make_reference_fmus.py writes from the core today
    (within 1e-12 of range, not byte for byte): a change of a model's physics or defaults
    fails here until the files are regenerated and the change is reviewed."""
    import make_reference_fmus as make

    assert sorted(make.MODELS) == MODELS
    for model in MODELS:
        fresh = make.write(model, tmp_path)
        for suffix in ("_in.csv", "_ref.csv"):
            path = DATA / model / f"{model}{suffix}"
            assert path.is_file() == (fresh / path.name).is_file(), path
            if not path.is_file():
                continue
            old, new = read_csv(path), read_csv(fresh / path.name)
            assert old.dtype.names == new.dtype.names
            assert len(old) == len(new) <= 1001, path  # a staircase _in.csv: 2 N + 1 rows
            for name in old.dtype.names:
                span = float(np.ptp(old[name])) or 1.0
                assert np.max(np.abs(old[name] - new[name])) <= RTOL * span, (path, name)
        assert read_opt(DATA / model / f"{model}_ref.opt") == read_opt(
            fresh / f"{model}_ref.opt")


def test_the_comparison_sees_an_error_beyond_the_tolerance():
    _, _, ref = files("SeaPlant")
    compare("SeaPlant", ref, ref, "itself")
    wrong = ref.copy()
    wrong["phi_A"][250] += 2e-12 * np.ptp(ref["phi_A"])
    with pytest.raises(AssertionError, match=r"phi_A: max error .* \(t = 0.25\)"):
        compare("SeaPlant", wrong, ref, "a changed row")
    quantum = tolerance("SeaPlant", "tau_L_meas", ref["tau_L_meas"])
    assert 1.6e-5 < quantum < 1.8e-5  # r K_s/(2 r^2) res = 0.0484 5e-6 / (2 0.00725) [N.m]
    wrong = ref.copy()
    wrong["tau_L_meas"][10] += 2 * quantum
    with pytest.raises(AssertionError, match="tau_L_meas"):
        compare("SeaPlant", wrong, ref, "two quanta off")


@pytest.fixture(scope="module")
def fmus() -> dict[tuple[str, str], Path]:
    from sea_fmu.fmu.build import build_fmus
    from sea_fmu.fmu.native import build_native_fmus
    from sea_fmu.fmu.native3 import build_fmi3_fmus, build_me_fmus

    cs = [m for m in MODELS if m not in make.ME_MODELS]
    out = {("pythonfmu", n): p for n, p in build_fmus(names=cs).items()}
    out.update({("native 2.0", n): p for n, p in build_native_fmus(names=cs).items()})
    out.update({("native 3.0", n): p for n, p in build_fmi3_fmus(names=cs).items()})
    for version, path in build_me_fmus(versions=["2.0", "3.0"]).items():
        out[f"native {version} ME", "SeaPlantME"] = path
    return out


def me_rows(model: str, result: np.ndarray, ref: np.ndarray,
            inputs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A model-exchange run's rows on the reference's grid, and the reference to hold them
    against.

    fmpy records a time twice where an event happens at it (the sensor's sample, an input
    change): the last row is the model at ``t_n`` after the event, with the inputs of
    ``t_n`` set and the sensor sampled. An output with direct feedthrough of an input that
    changes (``omega_cmd`` of ``omega_d``; interface ``feedthrough``) then shows the input
    of ``t_n``, which the co-simulation reference shows at ``t_(n+1)``, after the step it
    is held over: those columns are compared with the next reference row.
    """
    last = np.r_[result["time"][1:] != result["time"][:-1], True]
    result = result[last]
    n = np.round((result["time"] - ref["time"][0]) / (ref["time"][1] - ref["time"][0]))
    on_grid = np.abs(result["time"] - ref["time"][0] - n * (ref["time"][1] - ref["time"][0]))
    result = result[on_grid <= 1e-9 * ref["time"][-1]]
    assert len(result) == len(ref), f"{len(result)} grid rows, reference {len(ref)}"
    varying = {c for c in inputs.dtype.names[1:] if np.ptp(inputs[c]) > 0}
    feed = interface.NATIVE_ONLY[model].feedthrough
    shifted = ref.copy()
    aligned = result.copy()
    for name in ref.dtype.names[1:]:
        if varying & set(feed.get(name, ())):
            shifted[name][:-1] = ref[name][1:]
            aligned[name][-1] = shifted[name][-1]  # the last row has no next step
    return aligned, shifted


@pytest.mark.parametrize("model, kind", CASES, ids=[f"{m}-{k}" for m, k in CASES])
def test_fmpy_reproduces_the_reference(fmus, model, kind):
    from fmpy import simulate_fmu

    opt, inputs, ref = files(model)
    me = kind in ME_KINDS
    extra = {"fmi_type": "ModelExchange", "solver": "CVode"} if me else {}
    result = simulate_fmu(str(fmus[kind, model]), start_time=opt["StartTime"],
                          stop_time=opt["StopTime"], step_size=opt["StepSize"],
                          output_interval=opt["OutputInterval"],
                          relative_tolerance=opt["RelTol"], input=inputs,
                          output=[n for n in ref.dtype.names if n != "time"], **extra)
    if me:
        result, ref = me_rows(model, result, ref, inputs)
    compare(model, result, ref, f"fmpy ({kind})")


@pytest.mark.skipif(not (FMUSIM.is_file() and os.access(FMUSIM, os.X_OK)),
                    reason=f"fmusim is not at {FMUSIM}")
@pytest.mark.parametrize("kind", ("native 2.0", "native 3.0"))
@pytest.mark.parametrize("model", [m for m in MODELS if m not in make.ME_MODELS])
def test_fmusim_reproduces_the_reference(fmus, model, kind, tmp_path):
    opt, inputs, ref = files(model)
    out = tmp_path / "out.csv"
    cmd = [str(FMUSIM), "--interface-type", "cs", "--start-time", repr(opt["StartTime"]),
           "--stop-time", repr(opt["StopTime"]), "--output-interval",
           repr(opt["OutputInterval"]), "--tolerance", repr(opt["RelTol"]),
           "--output-file", str(out)]
    if inputs is not None:
        cmd += ["--input-file", str(DATA / model / f"{model}_in.csv")]
    fmu = tmp_path / f"{model}.fmu"
    shutil.copyfile(fmus[kind, model], fmu)
    # a run of 500 steps of a native FMU: seconds; no timeout a busy machine can trip
    run = subprocess.run([*cmd, str(fmu)], capture_output=True, text=True, cwd=tmp_path)
    assert run.returncode == 0, run.stdout + run.stderr
    compare(model, read_csv(out), ref, f"fmusim ({kind})")
