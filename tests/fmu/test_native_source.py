"""The native SignalSource: sea_fmu/fmu/c/model/signal_source_fmu.c.

Every kind the SignalSource FMU has, FMI 2.0 and 3.0 from the same C file, against
``sea_fmu.core.sources`` (the reference, which the pythonfmu SignalSource calls) on the
communication grid ``t0 + n h``:

* constant, step, ramp and the linear-chirp polynomial are bit-identical (the same IEEE
  operations in the same order);
* sine and chirp differ only by the C library's ``sin``/``expm1`` against numpy's:
  within ``SIN_TOL`` of the amplitude (a few ulp of |y| <= 1: glibc and numpy's own
  SIMD sine are both correctly rounded to within 1 ulp; measured 0 or 1 ulp here);
* noise is drawn by sea_noise.h's generator (splitmix64 + Box-Muller), not
  numpy's PCG64 + ziggurat, as documented there: same seed -> the same sequence in
  FMI 2.0 and 3.0 and run after run, mean and variance those asked for (checked with
  bounds of 5 standard errors), a different seed a different sequence.

The native copy carries the scenario's values as compiled-in start values
(``builder.build_fmu(..., starts=...)``), so no host needs to set them; a bad value
is refused at initialisation, naming the parameter. Tables and sums (kinds 6 and 7) are
data, compiled into a copy as ``signal_source_program.h``
(:mod:`sea_fmu.fmu.signal_program`): a table is numpy.interp's operations (bit-identical),
a sum adds its terms in the reference's order (bit-identical without sine terms, within
``SIN_TOL`` of each sine's amplitude with them); each noise term has its own seed.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from sea_fmu.core import sources
from sea_fmu.fmu import builder, signal_program

pytestmark = pytest.mark.slow  # each case compiles an FMU (seconds)
fmpy = pytest.importorskip("fmpy")
if shutil.which("cc") is None and shutil.which("gcc") is None:
    pytest.skip("no C compiler", allow_module_level=True)

H = 1e-3
STOP = 0.5
#: sin/expm1 of libm vs numpy: an absolute bound for |y| <= 1 (1 ulp of 1 is 2.2e-16).
SIN_TOL = 4.5e-16

CASES = {
    "constant": ({"kind": 0, "value": -0.25}, sources.Constant(-0.25), 0.0),
    "step": ({"kind": 1, "height": 0.02, "offset": -0.1, "start": 0.1},
             sources.Step(0.02, -0.1, 0.1), 0.0),
    "ramp": ({"kind": 2, "height": 0.5, "duration": 0.3, "offset": 0.1, "start": 0.05},
             sources.Ramp(0.5, 0.3, 0.1, 0.05), 0.0),
    "sine": ({"kind": 3, "amplitude": 0.033, "frequency": 2.0, "phase": 0.3, "offset": 0.01,
              "start": 0.02}, sources.Sine(0.033, 2.0, 0.3, 0.01, 0.02), SIN_TOL),
    "chirp_linear": ({"kind": 4, "amplitude": 1.0, "f0": 0.0, "f1": 5.0, "duration": 0.4,
                      "method": 0, "start": 0.05},
                     sources.Chirp(1.0, 0.0, 5.0, 0.4, "linear", 0.0, 0.0, 0.05), SIN_TOL),
    "chirp_log": ({"kind": 4, "amplitude": 1.0, "f0": 0.5, "f1": 20.0, "duration": 0.4,
                   "method": 1, "phase": 0.1},
                  sources.Chirp(1.0, 0.5, 20.0, 0.4, "logarithmic", 0.1), SIN_TOL),
}


def _build(tmp: Path, version: str, starts: dict, program=None, tag: str = "") -> Path:
    tag = tag or "_".join(f"{k}{v}" for k, v in sorted(starts.items())).replace(".", "p")
    replace = ({signal_program.HEADER: signal_program.program_header(program).encode()}
               if program is not None else None)
    return builder.build_fmu("SignalSource", version, tmp / f"SignalSource_{version}_{tag}.fmu",
                             builder.resolve_settings(None), starts=starts, replace=replace)


def _run(fmu: Path, stop: float = STOP) -> np.ndarray:
    res = fmpy.simulate_fmu(str(fmu), stop_time=stop, step_size=H, output_interval=H,
                            output=["y"], fmi_type="CoSimulation")
    return res


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    return tmp_path_factory.mktemp("native_source")


@pytest.mark.parametrize("version", ["2.0", "3.0"])
@pytest.mark.parametrize("case", list(CASES))
def test_native_source_equals_the_reference_on_the_grid(folder, case, version):
    starts, ref, tol = CASES[case]
    res = _run(_build(folder, version, starts))
    n = np.arange(len(res))
    expected = ref.values(0.0 + n * H)
    assert len(res) == round(STOP / H) + 1
    err = np.abs(res["y"] - expected)
    if tol == 0.0:
        assert np.array_equal(res["y"], expected), (case, float(err.max()))
    else:
        assert err.max() <= tol, (case, float(err.max()))
        assert np.count_nonzero(err) <= len(err) // 2, case  # mostly bit-identical


def test_noise_is_reproducible_and_has_the_asked_moments(folder):
    starts = {"kind": 5, "std": 0.1, "offset": 0.5, "seed": 7}
    a2 = _run(_build(folder, "2.0", starts), stop=2.0)["y"]
    a3 = _run(_build(folder, "3.0", starts), stop=2.0)["y"]
    again = _run(_build(folder, "2.0", starts), stop=2.0)["y"]
    other = _run(_build(folder, "2.0", {**starts, "seed": 8}), stop=2.0)["y"]
    assert np.array_equal(a2, a3) and np.array_equal(a2, again)
    assert not np.array_equal(a2, other)
    n = len(a2)
    assert abs(a2.mean() - 0.5) < 5 * 0.1 / np.sqrt(n)
    # variance of a sample variance of normals: 2 s^4 / (n - 1)
    assert abs(a2.var(ddof=1) - 0.01) < 5 * np.sqrt(2 / (n - 1)) * 0.01
    assert len(np.unique(a2)) == n  # one new draw per communication point


@pytest.mark.parametrize("starts, culprit", [
    ({"kind": 9}, "kind"),
    ({"kind": 2, "duration": 0.0}, "duration"),
    ({"kind": 3, "frequency": -1.0}, "frequency"),
    ({"kind": 4, "method": 1, "f0": 0.0, "f1": 2.0}, "f0"),
    ({"kind": 5, "std": -0.1}, "std"),
])
def test_bad_parameters_are_refused_naming_them(folder, starts, culprit):
    messages = _refusal(_build(folder, "2.0", starts))
    assert any(culprit in m for m in messages), messages


def _refusal(fmu: Path) -> list[str]:
    """The messages the FMU logs as its simulation fails (it must fail)."""
    messages = []

    def logger(*args):
        messages.append(args[-1].decode() if isinstance(args[-1], bytes) else str(args[-1]))

    with pytest.raises(Exception):
        fmpy.simulate_fmu(str(fmu), stop_time=0.01, step_size=H, debug_logging=True,
                          logger=logger)
    return messages


def test_a_native_copy_declares_its_compiled_starts(folder):
    import zipfile
    from xml.etree import ElementTree as ET

    fmu = _build(folder, "2.0", {"kind": 3, "amplitude": 0.033, "frequency": 2.0})
    with zipfile.ZipFile(fmu) as z:
        root = ET.fromstring(z.read("modelDescription.xml"))
        c = z.read("sources/model_variables.c").decode()
    starts = {sv.get("name"): sv[0].get("start") for sv in root.iter("ScalarVariable")}
    assert starts["kind"] == "3" and float(starts["amplitude"]) == 0.033
    assert '"amplitude", TYPE_REAL, CAUSALITY_PARAMETER, VARIABILITY_FIXED, 0.033,' in c
    with pytest.raises(builder.NativeBuildError, match="no variable nope"):
        builder.build_fmu("SignalSource", "2.0", folder / "x.fmu", {}, starts={"nope": 1})


def test_export_ssp_native_cli_gives_an_archive_with_no_python(tmp_path):
    """``sea-fmu export-ssp --native`` (a subprocess, as a user runs it) of the pythonfmu
    Fig. 9 scenario: every component a native C FMU built with the variant's values (the
    pi variant's Kp = 204 in the controller's C table and model description), nothing of
    pythonfmu in the archive, and the CLI says so; the same scenario without the flag
    names the pythonfmu components."""
    import io
    import re
    import subprocess
    import sys
    import zipfile

    scenario = Path(__file__).resolve().parents[2] / "scenarios" / "load_fixed_sine.yaml"
    out = tmp_path / "fig9.ssp"
    cmd = [sys.executable, "-m", "sea_fmu.cli", "export-ssp", str(scenario), "-v", "pi",
           "-o", str(out)]
    # generous: three native copies are compiled on a cold cache
    r = subprocess.run([*cmd, "--native"], capture_output=True, text=True, timeout=1800)
    assert r.returncode == 0, r.stderr
    assert "no Python in the archive" in r.stdout and "pythonfmu components" not in r.stdout
    with zipfile.ZipFile(out) as z:
        fmus = {n: z.read(n) for n in z.namelist() if n.endswith(".fmu")}
    assert sorted(fmus) == ["resources/controller.fmu", "resources/plant.fmu",
                            "resources/src_controller_tau_ref.fmu"]
    for name, data in fmus.items():
        with zipfile.ZipFile(io.BytesIO(data)) as f:
            members = f.namelist()
            assert not [m for m in members if m.endswith(".py") or "pythonfmu" in m], name
            assert "sources/model_variables.c" in members, name  # the native build's
            if name == "resources/controller.fmu":
                table = f.read("sources/model_variables.c").decode()
                md = f.read("modelDescription.xml").decode()
    assert '"Kp", TYPE_REAL, CAUSALITY_PARAMETER, VARIABILITY_FIXED, 204.0,' in table
    assert re.search(r'name="Kp"[^>]*>\s*<Real[^>]*start="204"', md), md[:2000]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=1800)
    assert r.returncode == 0, r.stderr
    assert ("pythonfmu components (a C/C++ host must load libpython): controller, plant, "
            "src_controller_tau_ref") in r.stdout


#: Compiled signals: (the source, its kind code, bound on |native - reference|).
_TABLE = sources.Table([0.0, 0.1, 0.25, 0.3, 0.45], [0.0, 1.0, -0.5, 0.25, 0.125],
                       offset=0.1, scale=2.0)
PROGRAMS = {
    "table": (_TABLE, 6, 0.0),
    "table_one_point": (sources.Table([0.2], [0.7], offset=-0.1), 6, 0.0),
    "sum": (sources.Sum([_TABLE, sources.Step(0.3, 0.0, 0.12),
                         sources.Sum([sources.Ramp(0.5, 0.2, 0.0, 0.1),
                                      sources.Constant(0.25)], offset=-0.2)], offset=0.01),
            7, 0.0),
    "sum_with_sine": (sources.Sum([sources.Sine(0.5, 3.0, 0.2, 0.0, 0.05),
                                   sources.Chirp(1.0, 0.5, 20.0, 0.4, "logarithmic", 0.1),
                                   _TABLE]), 7, 3 * SIN_TOL),
}


@pytest.mark.parametrize("version", ["2.0", "3.0"])
@pytest.mark.parametrize("case", list(PROGRAMS))
def test_compiled_table_and_sum_equal_the_reference_on_the_grid(folder, case, version):
    src, kind, tol = PROGRAMS[case]
    res = _run(_build(folder, version, {"kind": kind}, src, tag=case))
    expected = src.values(np.arange(len(res)) * H)
    err = np.abs(res["y"] - expected)
    if tol == 0.0:
        assert np.array_equal(res["y"], expected), (case, float(err.max()))
    else:
        assert err.max() <= tol, (case, float(err.max()))


def test_each_noise_term_of_a_sum_draws_from_its_own_seed(folder):
    """Two noise terms at seeds 7 and 8 plus a step: y - step is the sum of the two
    single-noise sources' sequences (each term its own generator, one draw per point)."""
    n7, n8 = sources.Noise(std=0.1, seed=7), sources.Noise(std=0.2, seed=8)
    step = sources.Step(1.0, 0.0, 0.25)
    both = _run(_build(folder, "2.0", {"kind": 7}, sources.Sum([n7, step, n8]), tag="noise2"))
    a = _run(_build(folder, "2.0", {"kind": 5, "std": 0.1, "seed": 7}))["y"]
    b = _run(_build(folder, "2.0", {"kind": 5, "std": 0.2, "seed": 8}))["y"]
    t = np.arange(len(a)) * H
    assert np.allclose(both["y"], (a + step.values(t)) + b, rtol=0, atol=1e-15)


@pytest.mark.parametrize("kind", [6, 7])
def test_a_table_or_sum_without_a_compiled_signal_is_refused(folder, kind):
    messages = _refusal(_build(folder, "2.0", {"kind": kind}))
    assert any("kind" in m and "carries none" in m for m in messages), messages


def test_the_shipped_program_header_is_the_generated_empty_one():
    shipped = builder.source_file(signal_program.HEADER).read_text()
    assert shipped == signal_program.program_header(None)


def test_replace_names_only_files_of_the_model(folder):
    with pytest.raises(builder.NativeBuildError, match="no C file nope.h"):
        builder.build_fmu("SignalSource", "2.0", folder / "y.fmu", {},
                          replace={"nope.h": b""})
