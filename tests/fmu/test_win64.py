"""win64 binaries of the native FMUs: cross-built with mingw-w64 and run under Wine.

What is checked
---------------
* Every native FMU carries ``binaries/win64/<model>.dll`` beside the linux64 one, and
  nothing else changes: the same build with the cross compiler switched off
  (``SEA_FMU_WIN64_CC=none``) gives the same ``modelDescription.xml``, ``sources/``
  and linux64 binary, byte for byte. The DLL is the one its own ``sources/`` give.
* The DLL's export table (``x86_64-w64-mingw32-objdump -p``) is exactly the FMI 2.0
  co-simulation API, the same set the linux64 binary exports, and its import table
  names only Windows system DLLs (:data:`sea_fmu.fmu.crossbuild.SYSTEM_DLLS`).
* Under ``wine64``, the C test host (``tests/c_host/sea_host.c`` cross-built for
  win64, ``LoadLibrary``/``GetProcAddress``) runs paper Fig. 9 (load fixed, 0.033 N.m
  at 2 Hz with the sensor noise on, 2-DOF and PI) and the impedance task at
  I_d = 1.0 K_s with the compensator, as the scenario files define them, and the
  trajectories agree with the linux64 host on the linux64 binaries within
  :data:`RTOL` of each signal's peak; the state round trip (restore and deserialise
  into fresh instances, bit-identical) and the hostile call matrix give under Wine
  what they give on Linux.

Tolerance
---------
Both binaries are compiled by GCC 12 from the same sources for x86-64 with SSE2
doubles and no FMA, so the arithmetic is the same IEEE operations in the same order.
What differs is the C library: ``sin``, ``cos``, ``log``, ``pow``, ``atan2``, ``log2``
(the host's reference signals, the arm's motion, the plant's Box-Muller noise, the
controller's design at initialisation) come from mingw-w64's static libmingwex in the
win64 builds and from glibc on Linux, and do not always round alike (``hypot`` is
msvcrt's ``_hypot``: Wine's here, Microsoft's on Windows). For instance mingw-w64's
``sin`` (x87 ``fsin``) of the double nearest pi is 0x1.1a6p-53, glibc's
0x1.1a62633145c07p-53, so the 2 Hz reference differs by 4e-22 N.m at t = 0.25 s, where
the first difference of Fig. 9 appears. The loops are stable, so such differences stay
at rounding level: measured at most 2.4e-14 of the peak (impedance, ``omega_cmd``),
1.7e-15 for Fig. 9, 88 to 100 % of the samples bit-identical (each run prints its
figures: ``.venv/bin/pytest tests/fmu/test_win64.py -k trajectory -rA``). ``RTOL = 1e-12``
leaves a factor 40 and is six orders below the 1e-6 the native FMUs are held to against
the core models (``tests/fmu/test_native.py``).

The tests skip, saying why, when there is no mingw-w64 cross compiler or no Wine
(``.ci/run`` installs both from the Debian packages ``gcc-mingw-w64-x86-64`` and
``wine64``). Wine runs in a fresh ``WINEPREFIX`` per test session (the first start
makes the prefix, a few seconds), with ``WINEDEBUG=-all``.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pytest
import waits
import yaml
from c_host.hosting import (
    compile_host,
    far_columns,
    host_args,
    pe_exports,
    pe_imports,
    read_csv,
    run_host,
    session_native_fmus,
    unzip_fmus,
)
from native_harness import Case, H

from sea_fmu.fmu import crossbuild
from sea_fmu.fmu.native import build_native_fmus

pytestmark = pytest.mark.wine
pytestmark = [pytestmark, pytest.mark.slow]

TESTS = Path(__file__).resolve().parents[1]
ROOT = TESTS.parent
MODELS = ("SeaPlant", "SeaController", "HumanArm")
RTOL = 1e-12  # of each signal's peak; see the module notes
OBJDUMP = "x86_64-w64-mingw32-objdump"

WIN64_CC = crossbuild.available().get("win64")
if shutil.which(os.environ.get("CC", "cc").split()[0]) is None:
    pytest.skip("no C compiler", allow_module_level=True)
if WIN64_CC is None:
    pytest.skip("win64 tests skipped: " + "; ".join(crossbuild.notes())
                + " (.ci/run installs it with apt-get)", allow_module_level=True)


def _wine() -> list[str] | None:
    """The command that runs a win64 program: $SEA_FMU_WINE, wine64, Debian's, or wine."""
    if os.environ.get("SEA_FMU_WINE"):
        command = os.environ["SEA_FMU_WINE"].split()
        return command if shutil.which(command[0]) else None
    for candidate in ("wine64", "/usr/lib/wine/wine64", "wine"):
        path = shutil.which(candidate)
        if path:
            return [path]
    return None


# ----------------------------------------------------------------------------- cases
def scenario_case(file: str, variant: str, label: str | None = None) -> Case:
    """The closed loop of ``scenarios/<file>`` (one variant, one sweep value) as a Case.

    Only what the C host can drive is accepted: controller first (Gauss-Seidel), a
    sine ``controller.tau_ref`` and/or ``plant.phi_L_in``, ``phi_L_ref`` zero.
    """
    doc = yaml.safe_load((ROOT / "scenarios" / file).read_text(encoding="utf-8"))
    assert doc["time"]["step"] == H and doc["time"]["start"] == 0.0, file
    assert list(doc["instances"])[:2] == ["controller", "plant"], file
    params = {name: dict(doc["instances"][name].get("parameters", {}))
              for name in ("controller", "plant")}
    overrides = dict(doc["variants"][variant])
    for sweep in doc.get("grid", []):
        if label is not None:
            overrides[sweep["param"]] = sweep["values"][sweep["labels"].index(label)]
    for key, value in overrides.items():
        instance, name = key.split(".")
        params[instance][name] = value
    tau, phi = ("none", 0.0, 0.0, 0.0), ("none", 0.0, 0.0)
    for target, source in doc["sources"].items():
        if target == "controller.tau_ref" and source["kind"] == "sine":
            tau = ("sine", float(source["amplitude"]), float(source["frequency"]), 0.0)
        elif target == "plant.phi_L_in" and source["kind"] == "sine":
            phi = ("sine", float(source["amplitude"]), float(source["frequency"]))
        elif target == "controller.phi_L_ref" and source == {"kind": "constant", "value": 0.0}:
            pass
        else:
            raise AssertionError(f"{file}: the C host cannot drive {target}: {source}")
    name = f"{Path(file).stem}_{variant}" + (f"_{label}" if label else "")
    return Case(name, plant=params["plant"], controller=params["controller"], tau=tau,
                phi=phi, stop=float(doc["time"]["stop"]))


# Paper Fig. 9 (load fixed, sine, noise on) for both structures; the impedance task at
# I_d = 1.0 K_s with the paper's compensator (as in scenarios/robustness_impedance.yaml).
CASES = [scenario_case("load_fixed_sine.yaml", "two_dof"),
         scenario_case("load_fixed_sine.yaml", "pi"),
         scenario_case("impedance.yaml", "compensated", "Id_1.0Ks")]


# ----------------------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def fmus(tmp_path_factory) -> dict[str, Path]:
    return session_native_fmus(tmp_path_factory)


@pytest.fixture(scope="module")
def unzipped(fmus, tmp_path_factory) -> Path:
    """The three FMUs extracted side by side as <root>/<model>/ (hosts run in <root>)."""
    return unzip_fmus(fmus, tmp_path_factory.mktemp("win64_unzipped"))


@pytest.fixture(scope="module")
def hosts(tmp_path_factory) -> dict[str, Path]:
    """The C host for this machine and for win64 (static libgcc, like the FMUs)."""
    out = tmp_path_factory.mktemp("win64_hosts")
    return {"linux64": compile_host(out / "sea_host"),
            "win64": compile_host(out / "sea_host.exe", WIN64_CC, windows=True)}


@pytest.fixture(scope="session")
def wine(tmp_path_factory):
    """A fresh Wine prefix: ``{"prefix": command to put before a program, "env": ...}``."""
    command = _wine()
    if command is None:
        pytest.skip("Wine tests skipped: no wine64 on the PATH or in /usr/lib/wine (Debian: "
                    "apt-get install wine64; .ci/run installs it), and SEA_FMU_WINE does not "
                    "name one")
    env = {**os.environ, "WINEPREFIX": str(tmp_path_factory.mktemp("wineprefix")),
           "WINEDEBUG": "-all", "WINEDLLOVERRIDES": "mscoree,mshtml="}
    yield {"prefix": command, "env": env}
    server = shutil.which("wineserver") or next(
        (p for p in ("/usr/lib/wine/wineserver64", "/usr/lib/wine/wineserver")
         if os.access(p, os.X_OK)), None)
    if server:  # ends this prefix's wineserver only
        subprocess.run([server, "-k"], env=env, capture_output=True, timeout=waits.SUBPROCESS)


# ----------------------------------------------------------------------------- the FMUs
@pytest.mark.parametrize("model", MODELS)
def test_every_native_fmu_carries_a_win64_dll(fmus, model):
    with zipfile.ZipFile(fmus[model]) as z:
        names = set(z.namelist())
        dll = z.read(f"binaries/win64/{model}.dll")
    assert {f"binaries/linux64/{model}.so", f"binaries/win64/{model}.dll"} <= names
    assert dll[:2] == b"MZ"


@pytest.fixture(scope="module")
def fmus_without_win64(tmp_path_factory) -> dict[str, Path]:
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv(crossbuild.WIN64.env, "none")
        assert crossbuild.available() == {}
        return build_native_fmus(tmp_path_factory.mktemp("no_win64"), names=None)


@pytest.mark.parametrize("model", MODELS)
def test_win64_dll_changes_nothing_else_in_the_fmu(fmus, fmus_without_win64, model):
    with zipfile.ZipFile(fmus[model]) as a, zipfile.ZipFile(fmus_without_win64[model]) as b:
        ours = {n: a.read(n) for n in a.namelist() if not n.startswith("binaries/win64/")}
        plain = {n: b.read(n) for n in b.namelist()}
    assert sorted(ours) == sorted(plain)
    changed = [n for n in ours if ours[n] != plain[n]]
    assert changed == []


@pytest.mark.parametrize("model", MODELS)
def test_win64_dll_is_what_the_fmus_own_sources_give(fmus, unzipped, model):
    """Same bytes from the shipped sources/ (reproducible: no timestamp, no symbols)."""
    from fmpy import read_model_description

    md = read_model_description(str(fmus[model]))
    sources = md.buildConfigurations[0].sourceFileSets[0].sourceFiles
    rebuilt = crossbuild.cross_binaries(model, unzipped / model / "sources", sources,
                                        cache=False)
    shipped = (unzipped / model / "binaries" / "win64" / f"{model}.dll").read_bytes()
    assert rebuilt == {f"binaries/win64/{model}.dll": shipped}


def test_a_rebuild_takes_the_kept_library_only_for_the_same_sources(unzipped, tmp_path,
                                                                     monkeypatch):
    from sea_fmu.fmu.build import CACHE_ENV

    monkeypatch.setenv(CACHE_ENV, str(tmp_path / "cache"))
    src = tmp_path / "sources"
    shutil.copytree(unzipped / "HumanArm" / "sources", src)
    files = sorted(p.name for p in src.glob("*.c"))
    member = "binaries/win64/HumanArm.dll"
    built = crossbuild.cross_binaries("HumanArm", src, files)[member]
    (kept,) = (tmp_path / "cache").rglob("*.dll")
    assert kept.read_bytes() == built
    kept.write_bytes(b"MZ kept")  # what the next call returns if it reads the cache
    assert crossbuild.cross_binaries("HumanArm", src, files)[member] == b"MZ kept"
    assert crossbuild.cross_binaries("HumanArm", src, files, cache=False)[member] == built
    with open(src / files[0], "a", encoding="utf-8") as f:
        f.write("\n/* another source */\n")
    assert crossbuild.cross_binaries("HumanArm", src, files)[member] == built
    assert len(list((tmp_path / "cache").rglob("*.dll"))) == 2


def _objdump(path: Path) -> str:
    if shutil.which(OBJDUMP) is None:
        pytest.skip(f"{OBJDUMP} not found (binutils-mingw-w64-x86-64)")
    run = subprocess.run([OBJDUMP, "-p", str(path)], capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    return run.stdout


@pytest.mark.parametrize("model", MODELS)
def test_win64_dll_exports_exactly_the_fmi_functions(unzipped, model):
    text = _objdump(unzipped / model / "binaries" / "win64" / f"{model}.dll")
    assert "file format pei-x86-64" in text
    assert pe_exports(text) == set(crossbuild.FMI2_CS_FUNCTIONS)


@pytest.mark.parametrize("model", MODELS)
def test_linux64_binary_exports_the_same_functions(unzipped, model):
    if shutil.which("nm") is None:
        pytest.skip("no nm")
    so = unzipped / model / "binaries" / "linux64" / f"{model}.so"
    run = subprocess.run(["nm", "-D", "--defined-only", str(so)], capture_output=True,
                         text=True)
    assert run.returncode == 0, run.stderr
    functions = {line.split()[-1] for line in run.stdout.splitlines()
                 if line.split()[1:2] == ["T"]}
    assert functions == set(crossbuild.FMI2_CS_FUNCTIONS)


def _is_system_dll(name: str) -> bool:
    low = name.lower()
    return low in crossbuild.SYSTEM_DLLS or low.startswith(crossbuild.SYSTEM_DLL_PREFIXES)


@pytest.mark.parametrize("model", MODELS)
def test_win64_dll_imports_only_windows_system_dlls(unzipped, model):
    imports = pe_imports(_objdump(unzipped / model / "binaries" / "win64" / f"{model}.dll"))
    assert imports, "no import table found"
    assert [d for d in imports if not _is_system_dll(d)] == []
    assert all(functions for functions in imports.values())


@pytest.mark.parametrize(("text", "ok"), [("KERNEL32.dll", True), ("msvcrt.dll", True),
                                          ("api-ms-win-crt-math-l1-1-0.dll", True),
                                          ("libgcc_s_seh-1.dll", False),
                                          ("libwinpthread-1.dll", False)])
def test_system_dll_rule(text, ok):
    assert _is_system_dll(text) is ok


# ----------------------------------------------------------------------------- crossbuild
def test_a_switched_off_target_builds_nothing_and_says_so(monkeypatch):
    monkeypatch.setenv(crossbuild.WIN64.env, "none")
    assert crossbuild.cross_binaries("SeaPlant", Path("/nonexistent"), ["x.c"]) == {}
    assert crossbuild.notes() == ("no win64 binaries: switched off by SEA_FMU_WIN64_CC='none'",)
    assert crossbuild.identity() == "win64:none"


def test_a_missing_cross_compiler_is_named_with_how_to_get_it(monkeypatch):
    monkeypatch.setenv(crossbuild.WIN64.env, "no-such-mingw-gcc")
    (note,) = crossbuild.notes()
    assert "'no-such-mingw-gcc' is not on the PATH" in note
    assert "gcc-mingw-w64-x86-64" in note and "SEA_FMU_WIN64_CC" in note


def test_a_failing_cross_compiler_raises_naming_target_and_error(monkeypatch, tmp_path):
    fake = tmp_path / "fake-mingw-gcc"
    fake.write_text("#!/bin/sh\nif [ \"$1\" = --version ]; then echo fake 1.0; exit 0; fi\n"
                    "echo 'fake: cannot compile' >&2; exit 1\n")
    fake.chmod(0o755)
    monkeypatch.setenv(crossbuild.WIN64.env, str(fake))
    with pytest.raises(crossbuild.CrossBuildError,
                       match=r"(?s)cross-compiling SeaPlant for win64 failed.*fake: cannot "
                             r"compile.*SEA_FMU_WIN64_CC=none"):
        crossbuild.cross_binaries("SeaPlant", tmp_path, ["x.c"])
    assert "fake 1.0" in crossbuild.identity()


# ----------------------------------------------------------------------------- under Wine
@pytest.fixture(scope="module")
def linux_runs(unzipped, hosts) -> dict:
    out = {}
    for case in CASES:
        run_host(hosts["linux64"], host_args(case, f"linux_{case.name}.csv"), unzipped)
        out[case.name] = read_csv(unzipped / f"linux_{case.name}.csv")
    return out


@pytest.mark.parametrize("case", CASES, ids=lambda c: c.name)
def test_wine_host_reproduces_the_linux64_trajectory(wine, unzipped, hosts, linux_runs, case):
    run_host(hosts["win64"], host_args(case, f"win64_{case.name}.csv"), unzipped, **wine)
    header, ours = read_csv(unzipped / f"win64_{case.name}.csv")
    ref_header, ref = linux_runs[case.name]
    assert header == ref_header
    rel = np.max(np.abs(ours - ref), axis=0) / np.max(np.abs(ref), axis=0).clip(1e-300)
    worst = int(np.argmax(rel))
    print(f"{case.name}: max |win64 - linux64| / peak = {rel[worst]:.3g} ({header[worst]}), "
          f"{np.mean(ours == ref):.1%} of the samples bit-identical")
    assert far_columns(header, ours, ref, RTOL) == []
    assert abs(ref[:, 1]).max() > 1e-3  # the loop did something


def test_wine_state_round_trip_is_bit_identical(wine, unzipped, hosts):
    run = run_host(hosts["win64"], [*host_args(CASES[0], arm=True), "mode=state"], unzipped,
                   **wine)
    assert "rolled back identical, deserialised identical" in run.stdout


def test_wine_hostile_calls_give_what_linux_gives(wine, unzipped, hosts):
    args = ["plant=SeaPlant", "controller=SeaController", "arm=HumanArm", "mode=hostile"]
    linux = subprocess.run([str(hosts["linux64"]), *args], cwd=unzipped, capture_output=True,
                           text=True, timeout=waits.SUBPROCESS)
    ours = run_host(hosts["win64"], args, unzipped, **wine)
    assert linux.returncode == 0, linux.stdout
    lines = ours.stdout.replace("\r\n", "\n").splitlines()
    assert [ln for ln in lines if ln.startswith("FAIL")] == []
    assert lines == linux.stdout.splitlines()
