"""Helpers of the tests that build and run the C test host ``sea_host.c`` (not a test
module): compile it for this machine or for win64, lay out extracted FMUs for it,
compare the trajectories it writes, and read the export and import tables of a win64
binary from ``x86_64-w64-mingw32-objdump -p``."""

from __future__ import annotations

import os
import re
import subprocess
import zipfile
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import waits

from sea_fmu.fmu.native import build_native_fmus, header_dir

HOST_SOURCE = Path(__file__).resolve().with_name("sea_host.c")
_BUILT: dict[str, dict[str, Path]] = {}


def session_native_fmus(tmp_path_factory) -> dict[str, Path]:
    """The native FMUs built once per test session in its own temporary folder.

    Not the per-version cache: another process (another checkout, another version of
    the sources) may rewrite that while the tests read it.
    """
    base = str(tmp_path_factory.getbasetemp())
    if base not in _BUILT:
        _BUILT[base] = build_native_fmus(tmp_path_factory.mktemp("native_fmus"), names=None)
    return _BUILT[base]


def compile_host(exe: Path, cc: Sequence[str] | None = None, windows: bool = False) -> Path:
    """``exe`` built from ``sea_host.c`` with ``cc`` (default ``$CC`` or ``cc``).

    ``windows``: ``cc`` is a win64 cross compiler (no ``-ldl``, static libgcc).
    """
    cc = list(cc) if cc is not None else os.environ.get("CC", "cc").split()
    libs = ["-static-libgcc", "-lm"] if windows else ["-ldl", "-lm"]
    cmd = [*cc, "-std=c99", "-O2", "-Wall", "-I", str(header_dir("2.0")), str(HOST_SOURCE),
           "-o", str(exe), *libs]
    run = subprocess.run(cmd, capture_output=True, text=True, timeout=waits.SUBPROCESS)
    assert run.returncode == 0, run.stderr
    return exe


def unzip_fmus(fmus: dict[str, Path], root: Path) -> Path:
    """The FMUs extracted side by side as ``root/<model>/`` (hosts run in ``root``)."""
    for name, path in fmus.items():
        with zipfile.ZipFile(path) as z:
            z.extractall(root / name)
        for lib in (root / name / "binaries").glob("*/*"):
            lib.chmod(0o755)
    return root


def host_args(case, out: str | None = None, arm: bool = False) -> list[str]:
    """Arguments of the host for a ``native_harness.Case``, FMUs in the working folder."""
    args = ["plant=SeaPlant", "controller=SeaController", *case.host_args()]
    if arm or case.arm is not None:
        args.append("arm=HumanArm")
    return args + ([f"out={out}"] if out else [])


def run_host(exe: Path, args: Sequence[str], cwd: Path, prefix: Sequence[str] = (),
             env: dict | None = None) -> subprocess.CompletedProcess:
    """Run the host (under ``prefix``, e.g. a Wine command) in ``cwd``; must succeed."""
    run = subprocess.run([*prefix, str(exe), *args], cwd=cwd, env=env, capture_output=True,
                         text=True, timeout=waits.SUBPROCESS)
    assert run.returncode == 0, (run.stdout + run.stderr)[-3000:]
    return run


def read_csv(path: Path) -> tuple[list[str], np.ndarray]:
    """Header and data of a CSV the host wrote."""
    with open(path, encoding="utf-8") as f:
        header = f.readline().strip().split(",")
    return header, np.loadtxt(path, delimiter=",", skiprows=1)


def far_columns(header: Sequence[str], ours: np.ndarray, ref: np.ndarray,
                rtol: float) -> list[str]:
    """Columns where ``max |ours - ref| > rtol * max |ref|``, with both numbers."""
    assert ours.shape == ref.shape, (ours.shape, ref.shape)
    peak = np.max(np.abs(ref), axis=0)
    err = np.max(np.abs(ours - ref), axis=0)
    return [f"{col}: {e:.3g} of peak {p:.3g}" for col, e, p in zip(header, err, peak)
            if not e <= rtol * p]


def pe_exports(text: str) -> set[str]:
    """Names of the export table in ``objdump -p`` output ("[   0] fmi2CancelStep")."""
    table = text.split("[Ordinal/Name Pointer] Table", 1)[1].split("\n\n", 1)[0]
    return set(re.findall(r"^\s*\[\s*\d+\]\s+(\S+)\s*$", table, re.M))


def pe_imports(text: str) -> dict[str, list[str]]:
    """DLL name -> imported function names, from ``objdump -p`` output."""
    out: dict[str, list[str]] = {}
    for block in text.split("\tDLL Name: ")[1:]:
        name, _, rest = block.partition("\n")
        body = rest.split("\n\n", 1)[0]
        out[name.strip()] = re.findall(r"^\s*[0-9a-f]+\s+\d+\s+(\S+)\s*$", body, re.M)
    return out
