"""pythonfmu FMUs end cleanly in C hosts: no signal death at process exit (issue 25 item 4).

Before the guard owned the interpreter's lifetime (see "Process exit" in
``sea_fmu/fmu/guard_src/fmi2_guard.c``), fmusim and OMSimulator's CLI wrote complete
results and then died in exit(): ``free(): corrupted ...`` (rc 134) or SIGSEGV (rc 139)
in about one run in five, as the heap's layout decided (measured: SeaPlant in fmusim,
working directories of 1..50 characters: 9 of 50 runs). Two causes: pythonfmu 0.7
releases its ``shared_ptr<PyState>`` twice (static destructor, then ELF destructor on
the destroyed object), and its Py_Finalize at exit runs scipy's ``_uarray`` module
teardown, which frees a type its module dict still holds.

Here SeaPlant (it imports scipy) runs 50 times in each host, from working directories
whose names are 1..50 characters long (the length shifts the heap's layout, which is
what decided the crash), with libpython preloaded as ../shared/tools/README.md says; a
run passes when its exit code is 0 (no signal) and its result file has every row. One
valgrind run per host (``-k valgrind`` selects it, ``-k 'not valgrind'`` leaves it
out; 0.01 s of simulated time: start-up and exit are what valgrind checks) shows no
invalid read, write or free. Hosts absent: skipped with
the reason.
"""

from __future__ import annotations

import csv
import os
import re
import shutil
import subprocess
import sysconfig
from pathlib import Path

import pytest
from host_tools import FMUSIM, OMS

pytestmark = [pytest.mark.hosts, pytest.mark.slow]

ROOT = Path(__file__).resolve().parents[2]
LIBPYTHON = Path(sysconfig.get_config_var("LIBDIR") or "") / sysconfig.get_config_var(
    "LDLIBRARY")
STOP, STEP = 0.1, 0.001  # [s]; 100 steps
ROWS = 101  # results at 0, 1 ms, ..., 100 ms
RUNS = 50
# generous: one run takes about a second; a loaded 2-core machine may be 50x slower
TIMEOUT = 600


def _command(host: Path, fmu: Path, stop: float, result: str) -> list[str]:
    if host == FMUSIM:
        return [str(FMUSIM), "--interface-type", "cs", "--stop-time", str(stop),
                "--output-interval", str(STEP), "--output-file", result, str(fmu)]
    return [str(OMS), str(fmu), f"--stopTime={stop}", f"--resultFile={result}",
            "--tempDir=."]  # its default step is 1 ms


def _run(host: Path, fmu: Path, cwd: Path, stop: float = STOP, prefix: tuple[str, ...] = ()
         ) -> subprocess.CompletedProcess:
    env = dict(os.environ, LD_PRELOAD=str(LIBPYTHON))
    return subprocess.run([*prefix, *_command(host, fmu, stop, "out.csv")], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=TIMEOUT * (20 if prefix else 1))


def _rows(path: Path) -> list[list[str]]:
    with path.open() as f:
        return [row for row in csv.reader(f) if row]


def _host(name: str) -> Path:
    host = FMUSIM if name == "fmusim" else OMS
    if not host.is_file():
        pytest.skip(f"{name} not found at {host} (see ../shared/tools/README.md)")
    if not LIBPYTHON.is_file():
        pytest.skip(f"no shared libpython at {LIBPYTHON} to preload (Python built without "
                    "--enable-shared)")
    return host


@pytest.fixture(scope="module")
def plant(tmp_path_factory) -> Path:
    from sea_fmu.fmu.build import build_fmus, guard_status

    if guard_status()[0] is None:
        pytest.skip(f"no guard library: {guard_status()[1]}")
    return build_fmus(tmp_path_factory.mktemp("fmus"), names=["SeaPlant"])["SeaPlant"]


@pytest.mark.parametrize("name", ["fmusim", "omsimulator"])
def test_no_signal_death_at_exit_whatever_the_heap_layout(name, plant, tmp_path):
    host = _host(name)
    failures = []
    for length in range(1, RUNS + 1):
        cwd = tmp_path / ("d" * length)
        cwd.mkdir()
        run = _run(host, plant, cwd)
        out = cwd / "out.csv"
        rows = _rows(out) if out.is_file() else []
        if run.returncode != 0 or len(rows) != ROWS + 1:
            failures.append(f"cwd of {length} chars: rc {run.returncode}, {len(rows)} lines; "
                            f"{(run.stderr or run.stdout)[-300:]}")
    assert not failures, "\n".join(failures)


#: valgrind's own false positives in the dynamic loader (SSE string reads past a strdup'd
#: rpath) are not the FMU's; everything else reported counts.
_LOADER = re.compile(r"\b(is_dst|_dl_dst_count|_dl_dst_substitute|_dl_map_object)\b")


def _invalid_accesses(log: str) -> list[str]:
    blocks = re.split(r"\n==\d+== \n", log)
    return [b for b in blocks if re.search(r"Invalid (read|write|free)", b)
            and not _LOADER.search(b)]


@pytest.mark.parametrize("name", ["fmusim", "omsimulator"])
def test_valgrind_sees_no_invalid_access_at_exit(name, plant, tmp_path):
    host = _host(name)
    valgrind = shutil.which("valgrind")
    if valgrind is None:
        pytest.skip("valgrind is not installed")
    run = _run(host, plant, tmp_path, stop=0.01,
               prefix=(valgrind, "--error-exitcode=0", "--num-callers=30"))
    assert run.returncode == 0, run.stderr[-2000:]
    assert len(_rows(tmp_path / "out.csv")) == 11 + 1
    bad = _invalid_accesses(run.stderr)
    assert not bad, "\n\n".join(bad)[:6000]
