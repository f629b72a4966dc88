"""The fmpy adapter (sea_fmu.cosim.fmi): the private fmpy API it relies on is still there.

``raw_functions`` reads fmpy's private ``FMU2Slave._functions``; these tests fail if
an fmpy release renames or drops it, and check that the installed fmpy is in the
range ``pyproject.toml`` declares (the range the suite runs with).
"""

from __future__ import annotations

import ctypes
import re
from importlib.metadata import version
from pathlib import Path

import pytest

from sea_fmu.cosim import fmi
from sea_fmu.fmu.native import build_native_fmus

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[2]


def _range() -> tuple[tuple[int, ...], tuple[int, ...]]:
    text = (ROOT / "pyproject.toml").read_text()
    m = re.search(r'"fmpy>=([0-9.]+),<([0-9.]+)"', text)
    assert m, "pyproject.toml pins fmpy to a range 'fmpy>=X,<Y'"
    return tuple(map(int, m.group(1).split("."))), tuple(map(int, m.group(2).split(".")))


def test_the_installed_fmpy_is_in_the_declared_range():
    low, high = _range()
    installed = tuple(int(x) for x in re.findall(r"\d+", version("fmpy"))[:3])
    assert low <= installed < high


def test_raw_functions_are_fmpys_ctypes_functions_and_step_an_instance():
    """Instantiate a native SeaPlant, take its raw functions and make one step through
    them: each is a ctypes function, and the statuses are fmi2OK."""
    info = fmi.model_info(build_native_fmus(names=["SeaPlant"])["SeaPlant"])
    fmu = fmi.instantiate(info, "plant")
    try:
        assert set(fmi.RAW_FUNCTIONS) <= set(fmu._functions)
        raw = fmi.raw_functions(fmu)
        for f in (raw.set_real, raw.get_real, raw.get_int, raw.get_bool, raw.do_step):
            assert isinstance(f, ctypes._CFuncPtr)
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        names = ["tau_L"]
        vr, buf = fmi.value_references(info, names), fmi.real_array(1)
        assert raw.do_step(raw.component, 0.0, 1e-3, 1) == 0
        assert raw.get_real(raw.component, vr, 1, buf) == 0
        assert buf[0] == pytest.approx(0.0, abs=1e-9)
        fmu.terminate()
    finally:
        fmu.freeInstance()


def test_messages_no_run_claims_go_to_the_handler_not_to_a_stream():
    got = []
    previous = fmi.set_unclaimed_handler(lambda *a: got.append(a))
    try:
        fmi._log_message(None, b"nobody", 3, b"logError", b"lost")
    finally:
        fmi.set_unclaimed_handler(previous)
    assert got == [("nobody", "Error", "logError", "lost")]


def test_without_a_handler_messages_go_to_fmpys_own_logger(capsys):
    """fmpy keeps one global logger pointer: an FMU fmpy runs itself in this process logs
    through sea-fmu's logger, which hands the message to fmpy's default printer."""
    previous = fmi.set_unclaimed_handler(None)
    try:
        fmi._log_message(None, b"nobody", 3, b"logError", b"lost")
    finally:
        fmi.set_unclaimed_handler(previous)
    assert "[ERROR] lost" in capsys.readouterr().out


def test_an_fmu_rewritten_in_place_is_checked_again(tmp_path, monkeypatch):
    """The archive check runs once per file version: a second read of the same file does
    not scan it again, and a file replaced at the same path (another size and mtime) is
    checked anew, so a too-large archive is refused even after a good one was read."""
    import os
    import shutil

    src = build_native_fmus(names=["SeaPlant"])["SeaPlant"]
    path = tmp_path / "SeaPlant.fmu"
    shutil.copyfile(src, path)
    calls = []
    monkeypatch.setattr(fmi, "check_fmu_file", lambda p: calls.append(p))
    fmi.model_info(path)
    fmi.model_info(path)
    assert len(calls) == 1
    monkeypatch.undo()
    with open(path, "ab") as f:
        f.write(b"\0" * 16)
    st = path.stat()
    os.utime(path, ns=(st.st_atime_ns, st.st_mtime_ns + 1_000_000))
    from sea_fmu.cosim import limits

    monkeypatch.setattr(limits, "MAX_FMU_BYTES", 1)
    with pytest.raises(fmi.FmuReadError, match="MAX_FMU_BYTES"):
        fmi.model_info(path)


#: The child: a sea-fmu FMU instance, then ``fmpy.simulate_fmu(logger=...)`` in the same
#: process (fmpy registers that logger with its logging library and frees it on return),
#: then the instance logs. Its message must reach sea-fmu's route, formatted.
_AFTER_SIMULATE_FMU = r"""
import ctypes, gc, sys
import fmpy
from sea_fmu.cosim import fmi

path = sys.argv[1]
fmu = fmi.instantiate(fmi.model_info(path), "ours")
theirs = []
fmpy.simulate_fmu(path, stop_time=0.01, logger=lambda *a: theirs.append(a))
gc.collect()
# reuse the freed logger's memory, as a long process does
keep = [ctypes.CFUNCTYPE(None)(lambda: None) for _ in range(2000)]
got = []
with fmi.log_route(["ours"], lambda *a: got.append(a)):
    raw = fmi.raw_functions(fmu)
    status = raw.do_step(raw.component, 0.0, 1e-3, 1)  # before initialisation
fmu.freeInstance()
print(status, len(theirs), got)
assert status != 0 and got and got[0][0] == "ours", (status, got)
assert "%" not in got[0][3] and "fmi2DoStep" in got[0][3], got
print("routed")
"""


def test_fmpys_own_logger_registration_cannot_take_or_free_sea_fmus_logger():
    """``fmpy.simulate_fmu(logger=f)`` in the same process once made every later message
    of sea-fmu's FMUs call fmpy's freed logger (a segfault of the pytest process after
    ~2,300 tests). In a child process, so that a regression kills the child, not the suite:
    the instance's message after such a run reaches sea-fmu's route, formatted."""
    import subprocess
    import sys

    path = build_native_fmus(names=["SeaPlant"])["SeaPlant"]
    done = subprocess.run([sys.executable, "-c", _AFTER_SIMULATE_FMU, str(path)],
                          capture_output=True, text=True)
    assert done.returncode == 0 and "routed" in done.stdout, (done.returncode, done.stdout,
                                                              done.stderr[-2000:])
