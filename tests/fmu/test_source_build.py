"""The native FMUs' ``sources/`` build on their own, with any C99 compiler and with CMake.

What a user on a platform without a binary does (or a tool that compiles source FMUs):
take only the files inside the FMU, compile the C files its ``modelDescription.xml``
lists in ``<SourceFiles>``, and load the library.

* The ``<SourceFiles>`` list is complete: it names every C file of ``sources/`` and
  only files that are there, and every ``#include "..."`` of ``sources/`` resolves
  inside ``sources/``.
* In a clean folder holding nothing but the FMU's ``sources/``, each available C
  compiler (``cc``, ``clang``) compiles the listed files with ``-std=c99
  -pedantic-errors -Wall`` without a warning; the three libraries, put in
  place of the shipped linux64 binaries, run the free-handle loop (all three FMUs) in
  the C test host and give the shipped binaries' trajectory within :data:`RTOL` of
  each signal's peak (measured: bit-identical; a compiler may contract or reorder
  differently at other optimisation levels or on other CPUs, hence a tolerance, at
  rounding level).
* ``docs/cmake/CMakeLists.txt`` does the same from the extracted FMU folder
  (``-DFMU_DIR=... -DFMU_INSTALL=ON``; SeaController, whose sources are the most and
  include a generated one), and with ``docs/cmake/mingw-w64-x86_64.cmake``
  cross-builds a win64 DLL that exports exactly the FMI 2.0 co-simulation API.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import zipfile
from pathlib import Path

import pytest
import waits
from c_host.hosting import (
    compile_host,
    far_columns,
    host_args,
    pe_exports,
    read_csv,
    run_host,
    session_native_fmus,
    unzip_fmus,
)
from native_harness import CASE_BY_NAME

from sea_fmu.fmu import crossbuild

fmpy = pytest.importorskip("fmpy")
from fmpy import read_model_description  # noqa: E402

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[2]
CMAKE_DIR = ROOT / "docs" / "cmake"
MODELS = ("SeaPlant", "SeaController", "HumanArm")
RTOL = 1e-12  # of each signal's peak; see the module notes
CASE = CASE_BY_NAME["free_handle_arm"]  # plant, controller and arm in one loop
C99 = ("-std=c99", "-pedantic-errors", "-Wall")

if shutil.which(os.environ.get("CC", "cc").split()[0]) is None:
    pytest.skip("no C compiler", allow_module_level=True)


def _clean_env() -> dict:
    """The environment without variables that add include or library folders."""
    drop = {"CPATH", "C_INCLUDE_PATH", "LIBRARY_PATH", "CFLAGS", "LDFLAGS"}
    return {k: v for k, v in os.environ.items() if k not in drop}


def source_files(fmu: Path) -> list[str]:
    md = read_model_description(str(fmu))
    return list(md.buildConfigurations[0].sourceFileSets[0].sourceFiles)


@pytest.fixture(scope="module")
def native_fmus(tmp_path_factory) -> dict[str, Path]:
    return session_native_fmus(tmp_path_factory)


@pytest.fixture(scope="module")
def shipped(native_fmus, tmp_path_factory) -> Path:
    """The FMUs as shipped, extracted side by side (the host runs in this folder)."""
    return unzip_fmus(native_fmus, tmp_path_factory.mktemp("shipped"))


@pytest.fixture(scope="module")
def host(tmp_path_factory) -> Path:
    return compile_host(tmp_path_factory.mktemp("host") / "sea_host")


@pytest.fixture(scope="module")
def reference(shipped, host):
    run_host(host, host_args(CASE, "reference.csv"), shipped)
    return read_csv(shipped / "reference.csv")


def clean_copy(fmu: Path, folder: Path, with_binaries: bool = False) -> Path:
    """``folder`` with the FMU's modelDescription.xml and sources/ (and nothing else)."""
    with zipfile.ZipFile(fmu) as z:
        for name in z.namelist():
            if name == "modelDescription.xml" or name.startswith("sources/") or (
                    with_binaries and name.startswith("binaries/")):
                z.extract(name, folder)
    return folder


# ----------------------------------------------------------------------------- the list
@pytest.mark.parametrize("model", MODELS)
def test_source_files_list_names_every_c_file_and_only_those(native_fmus, model):
    with zipfile.ZipFile(native_fmus[model]) as z:
        shipped = {n[len("sources/"):] for n in z.namelist() if n.startswith("sources/")}
    listed = source_files(native_fmus[model])
    assert len(listed) == len(set(listed))
    assert set(listed) == {n for n in shipped if n.endswith(".c")}


@pytest.mark.parametrize("model", MODELS)
def test_every_quoted_include_is_inside_sources(native_fmus, model):
    with zipfile.ZipFile(native_fmus[model]) as z:
        files = {n[len("sources/"):]: z.read(n).decode("utf-8") for n in z.namelist()
                 if n.startswith("sources/")}
    missing = sorted({f"{name}: {inc}" for name, text in files.items()
                      for inc in re.findall(r'^\s*#\s*include\s+"([^"]+)"', text, re.M)
                      if inc not in files})
    assert missing == []


# ----------------------------------------------------------------------------- any C99 cc
def _compilers() -> list:
    cc = os.environ.get("CC", "cc").split()
    out = [pytest.param(cc, id=Path(cc[0]).name)]
    if shutil.which("clang") and Path(cc[0]).name != "clang":
        out.append(pytest.param(["clang"], id="clang"))
    else:
        out.append(pytest.param(["clang"], id="clang", marks=pytest.mark.skip(
            reason="clang not installed (or it is $CC)")))
    return out


@pytest.mark.parametrize("cc", _compilers())
def test_sources_alone_compile_with_a_c99_compiler_and_run(native_fmus, host, reference,
                                                           tmp_path, cc):
    for model in MODELS:
        folder = clean_copy(native_fmus[model], tmp_path / model)
        src = folder / "sources"
        out = folder / "binaries" / "linux64" / f"{model}.so"
        out.parent.mkdir(parents=True)
        cmd = [*cc, *C99, "-O2", "-shared", "-fPIC", "-I", ".",
               *source_files(native_fmus[model]), "-o", str(out), "-lm"]
        run = subprocess.run(cmd, cwd=src, env=_clean_env(), capture_output=True, text=True,
                             timeout=300)
        assert run.returncode == 0, run.stderr
        assert "warning" not in run.stderr, run.stderr
    run_host(host, host_args(CASE, "rebuilt.csv"), tmp_path)
    header, ours = read_csv(tmp_path / "rebuilt.csv")
    assert header == reference[0]
    assert far_columns(header, ours, reference[1], RTOL) == []


# ----------------------------------------------------------------------------- CMake
def _cmake(source: Path, build: Path, *defs: str) -> None:
    generator = ["-G", "Ninja"] if shutil.which("ninja") else []
    for cmd in (["cmake", "-S", str(source), "-B", str(build), *generator, *defs],
                ["cmake", "--build", str(build)]):
        run = subprocess.run(cmd, env=_clean_env(), capture_output=True, text=True,
                             timeout=300)
        assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-3000:]


needs_cmake = pytest.mark.skipif(shutil.which("cmake") is None, reason="cmake not installed")


@needs_cmake
def test_cmake_builds_a_working_binary_from_the_fmu(native_fmus, host, reference, tmp_path):
    """SeaController (the most files, one generated); the other two as shipped."""
    model = "SeaController"
    folder = clean_copy(native_fmus[model], tmp_path / model)
    _cmake(CMAKE_DIR, tmp_path / "build", f"-DFMU_DIR={folder}", "-DFMU_INSTALL=ON",
           "-DCMAKE_BUILD_TYPE=Release")
    assert (folder / "binaries" / "linux64" / f"{model}.so").is_file()
    for other in ("SeaPlant", "HumanArm"):
        clean_copy(native_fmus[other], tmp_path / other, with_binaries=True)
    run_host(host, host_args(CASE, "cmake.csv"), tmp_path)
    header, ours = read_csv(tmp_path / "cmake.csv")
    assert far_columns(header, ours, reference[1], RTOL) == []


@needs_cmake
def test_cmake_refuses_a_folder_that_is_not_an_extracted_fmu(tmp_path):
    run = subprocess.run(["cmake", "-S", str(CMAKE_DIR), "-B", str(tmp_path / "b"),
                          f"-DFMU_DIR={tmp_path}"], capture_output=True, text=True,
                         timeout=waits.SUBPROCESS)
    assert run.returncode != 0
    assert "is not an extracted FMU" in " ".join(run.stderr.split())


@needs_cmake
def test_cmake_cross_builds_a_win64_dll_with_the_toolchain_file(native_fmus, tmp_path):
    if "win64" not in crossbuild.available():
        pytest.skip("; ".join(crossbuild.notes()))
    model = "SeaController"
    folder = clean_copy(native_fmus[model], tmp_path / model)
    _cmake(CMAKE_DIR, tmp_path / "build", f"-DFMU_DIR={folder}", "-DCMAKE_BUILD_TYPE=Release",
           f"-DCMAKE_TOOLCHAIN_FILE={CMAKE_DIR / 'mingw-w64-x86_64.cmake'}")
    dll = tmp_path / "build" / "binaries" / "win64" / f"{model}.dll"
    objdump = subprocess.run(["x86_64-w64-mingw32-objdump", "-p", str(dll)],
                             capture_output=True, text=True)
    assert objdump.returncode == 0, objdump.stderr
    assert pe_exports(objdump.stdout) == set(crossbuild.FMI2_CS_FUNCTIONS)


@needs_cmake
def test_fmpy_compiles_the_source_fmu_and_runs_it_like_the_shipped_one(native_fmus, tmp_path):
    """A tool that compiles source FMUs: fmpy's build_platform_binary (its own CMake)."""
    build = pytest.importorskip("fmpy.build")
    model = "SeaController"
    folder = clean_copy(native_fmus[model], tmp_path / model)
    (tmp_path / "build").mkdir()
    build.build_platform_binary(str(folder), build_dir=str(tmp_path / "build"))
    assert (folder / "binaries" / "linux64" / f"{model}.so").is_file()
    inputs = {"start_time": 0.0, "stop_time": 0.5, "output_interval": 1e-3,
              "start_values": {"tau_meas": 0.01}}
    ours, theirs = fmpy.simulate_fmu(str(folder), **inputs), fmpy.simulate_fmu(
        str(native_fmus[model]), **inputs)
    assert ours.dtype.names == theirs.dtype.names
    for name in ours.dtype.names:
        assert abs(ours[name] - theirs[name]).max() <= RTOL * abs(theirs[name]).max(), name
    assert abs(theirs["omega_d"]).max() > 0  # the controller did something
