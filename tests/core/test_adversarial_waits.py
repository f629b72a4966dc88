"""Adversarial cases of issue 22's last gaps: waits, the rig's settings, ``Ts``.

* **Every wait returns to the signal handler** (:mod:`sea_fmu.core.waiting`): a
  ``sea-fmu sweep`` of long native runs (2 samples x 2 variants of 3e7 steps, each
  run a minute or more here) is sent SIGTERM (to the sweep alone, as a job scheduler
  does) or SIGINT (to its process group, as Ctrl-C does) once its workers are busy:
  exit 143 / 130 within 30 s of the signal (measured 3 s at load 13; the bound is
  far above that and far below a run), and the evidence that it did not wait for a
  batch is the journal: its header and not one row. The journal is then resumable
  (``--resume`` accepts it and is interrupted the same way). Dask local likewise.
  A compiler run (:func:`waiting.run_process`) ends on a deferred SIGTERM and kills
  the compiler; ``sea-fmu build --native`` with a compiler that never finishes
  exits 143 / 130 and leaves no FMU and no compiler process behind.
* **The rig's timing settings are bounded** (:func:`sea_fmu.hil.rig.check_rig_timing`,
  one rule for ``sea-fmu rig`` and ``sea-fmu rig --native``): past the limit exit 2
  naming setting, limit and value; at the limit accepted.
* **One ``Ts`` rule** (:func:`sea_fmu.core.controller.check_sample_time`):
  ``ControllerConfig``, ``sea-fmu design`` and ``sea-fmu build --native --set`` refuse
  alike with the same words, and the native controller's C holds the same bounds;
  ``build --native`` refuses defaults whose design ``sea-fmu design`` refuses, with
  its words.

Every CLI case runs ``sea-fmu`` in a fresh interpreter and checks exit code, the
culprit named and no traceback. Waits: 300 s (``waits.SUBPROCESS``) for a child to
start its work on a loaded 2-core machine; they end as soon as the work has started.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from waits import SUBPROCESS, until

from sea_fmu.core import waiting
from sea_fmu.core.controller import TS_RANGE, ControllerConfig
from sea_fmu.core.errors import ParameterError
from sea_fmu.cosim.interrupt import deferred
from sea_fmu.hil import rig
from sea_fmu.hil.rig import VirtualRig

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[2]
HAVE_CC = os.name == "posix" and shutil.which(os.environ.get("CC", "cc")) is not None
#: Longest a signalled command may take to exit [s]: the handler runs within one
#: WAIT_SLICE (0.1 s), then workers are killed and files closed (3 s measured at load
#: 13); a command that waited for its work instead would take minutes here.
EXIT_WITHIN = 30.0


def cli(*args, **kwargs) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "sea_fmu.cli", *map(str, args)],
                          capture_output=True, text=True, timeout=SUBPROCESS, **kwargs)


def _foreground_signals() -> None:
    # a terminal's foreground job: SIGINT and SIGTERM at their defaults even when this
    # suite was started with them ignored (nohup, a background job: SigIgn 0x7)
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


def _background_signals() -> None:
    # a shell's background job (or nohup): SIGINT ignored from the start
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


def start(*args, cwd: Path, env: dict | None = None, background: bool = False
          ) -> subprocess.Popen:
    """``sea-fmu ARGS`` in its own process group (SIGINT to the group is a Ctrl-C), with
    the signals of a foreground job (of a background job if ``background``)."""
    return subprocess.Popen([sys.executable, "-m", "sea_fmu.cli", *map(str, args)],
                            cwd=cwd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, start_new_session=True,
                            preexec_fn=_background_signals if background
                            else _foreground_signals)


def descendants(pid: int) -> list[int]:
    """Every process below ``pid`` (Linux /proc; a child is listed under the thread that
    started it: Dask's are started by its event loop's thread)."""
    out, todo = [], [pid]
    while todo:
        p = todo.pop()
        kids = []
        for task in Path(f"/proc/{p}/task").glob("*") if Path(f"/proc/{p}").exists() else ():
            try:
                kids += [int(k) for k in (task / "children").read_text().split()]
            except OSError:
                continue
        out += kids
        todo += kids
    return out


def cpu_seconds(pid: int) -> float:
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return 0.0
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def signal_and_wait(proc: subprocess.Popen, signum: int, group: bool) -> tuple[int, float, str]:
    """Send ``signum`` (to the process group if ``group``); the exit code, the seconds it
    took and stderr."""
    t0 = time.monotonic()
    if group:
        os.killpg(proc.pid, signum)
    else:
        proc.send_signal(signum)
    try:
        _, err = proc.communicate(timeout=SUBPROCESS)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()
        pytest.fail(f"ignored {signal.Signals(signum).name} for {SUBPROCESS:g} s")
    return proc.returncode, time.monotonic() - t0, err


def assert_interrupted(rc: int, elapsed: float, err: str, signum: int) -> None:
    assert rc == 128 + signum, err
    assert elapsed < EXIT_WITHIN, f"took {elapsed:.1f} s after the signal"
    how = "interrupted" + ("" if signum == signal.SIGINT else " (SIGTERM)")
    assert how in err and "Traceback" not in err, err


# ============================================================== sweep: signals while runs run
def long_sweep(tmp_path: Path, stop: float = 30000.0) -> Path:
    """scenarios/robustness.yaml with ``stop`` / 1 ms steps a run (3e7 by default, kept
    every 50 ms: 10 MB a run)."""
    text = (ROOT / "scenarios" / "robustness.yaml").read_text()
    text, n = re.subn(r"(?m)^time: .*$", f"time: {{start: 0.0, stop: {stop!r}, step: 0.001, "
                      "output_interval: 0.05}", text)
    assert n == 1
    path = tmp_path / "long.yaml"
    path.write_text(text)
    return path


def busy_workers(proc: subprocess.Popen, n: int, cpu: float) -> list[int]:
    """The sweep's worker processes once ``n`` of them have used ``cpu`` s each."""
    found: list[int] = []

    def ready() -> bool:
        found[:] = [p for p in descendants(proc.pid) if cpu_seconds(p) >= cpu]
        return len(found) >= n or proc.poll() is not None

    assert until(ready, SUBPROCESS, poll=0.2) and proc.poll() is None, proc.communicate()
    return list(found)


def journal_rows(out: Path) -> list[dict]:
    """rows.jsonl's lines after the header, each whole JSON (none half-written)."""
    lines = (out / "rows.jsonl").read_text().splitlines()
    header = json.loads(lines[0])
    assert header["journal"] == "sea-fmu sweep journal"
    return [json.loads(line) for line in lines[1:]]


def interrupt_sweep(tmp_path: Path, out: Path, args: list, signum: int, group: bool,
                    cpu: float) -> None:
    proc = start("sweep", long_sweep(tmp_path), "--native", "--samples", 2, "--workers", 2,
                 "--out", out, "--no-plots", *args, cwd=tmp_path)
    workers = busy_workers(proc, 2, cpu)
    rc, elapsed, err = signal_and_wait(proc, signum, group)
    assert_interrupted(rc, elapsed, err, signum)
    assert f"the finished rows are in {out}/rows.jsonl; --resume continues" in err
    # it did not wait for a batch: no run had finished, and none is written after
    assert journal_rows(out) == []
    assert sorted(p.name for p in out.iterdir()) == ["rows.jsonl"]  # no table, no sweep.json
    assert until(lambda: not any(alive(p) for p in workers), SUBPROCESS), "workers outlived it"


@pytest.mark.skipif(not HAVE_CC or not sys.platform.startswith("linux"),
                    reason="native FMUs and /proc")
def test_a_sweep_acts_on_sigterm_and_sigint_while_its_workers_run(tmp_path):
    out = tmp_path / "out"
    # forked workers inherit the caller's imports: 0.5 s of CPU each is the run itself
    interrupt_sweep(tmp_path, out, [], signal.SIGTERM, group=False, cpu=0.5)
    # the journal the killed sweep left is continued, and Ctrl-C ends that one alike
    interrupt_sweep(tmp_path, out, ["--resume"], signal.SIGINT, group=True, cpu=0.5)


def finished_unstopped(proc: subprocess.Popen) -> None:
    """``proc`` ends by itself with exit 0, not interrupted."""
    try:
        _, err = proc.communicate(timeout=SUBPROCESS)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        pytest.fail(f"it did not finish within {SUBPROCESS:g} s: {proc.communicate()}")
    assert proc.returncode == 0 and "interrupted" not in err, err


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="/proc")
def test_a_run_started_with_sigint_ignored_keeps_ignoring_it_while_it_steps(tmp_path):
    """``sea-fmu run`` as a background job (SIGINT ignored from the start) given a Ctrl-C
    to its process group while it steps: it goes on and writes its results. Before, the
    run's deferral installed a handler for it, so the run stopped as interrupted (exit
    130) although the process ignored SIGINT before and after the run. A 60 s pythonfmu
    run (60,000 steps, seconds here)."""
    text = (ROOT / "scenarios" / "load_fixed_sine.yaml").read_text()
    assert "stop: 5.0" in text
    (tmp_path / "long.yaml").write_text(text.replace("stop: 5.0", "stop: 60.0", 1))
    out = tmp_path / "out"
    proc = start("run", tmp_path / "long.yaml", "--out", out, "--no-plots", cwd=tmp_path,
                 background=True)
    # stepping: past the imports and the FMUs' instantiation (~1.5 s of CPU here)
    assert until(lambda: cpu_seconds(proc.pid) >= 3.0 or proc.poll() is not None,
                 SUBPROCESS, poll=0.2)
    os.killpg(proc.pid, signal.SIGINT)
    finished_unstopped(proc)
    assert (out / "metrics.json").is_file()


@pytest.mark.skipif(not HAVE_CC or not sys.platform.startswith("linux"),
                    reason="native FMUs and /proc")
def test_a_sweep_started_with_sigint_ignored_ignores_it_in_its_workers_too(tmp_path):
    """The workers' side of the rule above: a sweep started with SIGINT ignored, given a
    Ctrl-C to its process group (twice) while its workers run, neither stops nor fails
    a row (the workers note the caller's SIGINT as ignored before they ignore it while
    idle). Runs of 3e6 steps (seconds each)."""
    out = tmp_path / "out"
    proc = start("sweep", long_sweep(tmp_path, stop=3000.0), "--native", "--samples", 2,
                 "--workers", 2, "--out", out, "--no-plots", cwd=tmp_path, background=True)
    busy_workers(proc, 2, 0.5)
    for _ in range(2):
        os.killpg(proc.pid, signal.SIGINT)
        time.sleep(0.2)
    finished_unstopped(proc)
    rows = journal_rows(out)
    assert len(rows) == 4, rows
    assert [row["status"] for row in rows] == ["ok"] * 4, [row["error"] for row in rows]


@pytest.mark.skipif(not HAVE_CC or not sys.platform.startswith("linux"),
                    reason="native FMUs and /proc")
def test_a_dask_local_sweep_acts_on_sigterm(tmp_path):
    pytest.importorskip("distributed")
    # spawned Dask workers import numpy, scipy, fmpy and distributed first (~2-3 s CPU)
    interrupt_sweep(tmp_path, tmp_path / "out", ["--dask", "local"], signal.SIGTERM,
                    group=False, cpu=4.0)


def test_wait_for_waits_in_slices_and_raises_on_a_deferred_signal():
    slices = []
    assert waiting.wait_for(lambda s: slices.append(s), 0.35) is None
    assert slices and max(slices) <= waiting.WAIT_SLICE
    assert waiting.wait_for(lambda s: len(slices) > 5 and "done" or slices.append(s)) == "done"
    with deferred() as d:
        d(signal.SIGTERM, None)
        with pytest.raises(waiting.SignalPending) as info:
            waiting.wait_for(lambda s: pytest.fail("waited with a signal pending"))
        d.flag[0] = 0  # handled here: the deferral does not raise on leaving
    assert info.value.signum == signal.SIGTERM and isinstance(info.value, KeyboardInterrupt)


class _Raised(Exception):
    pass


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_held_signals_delivers_a_signal_after_the_block_not_inside_it(signum):
    def raising(sig, frame):
        raise _Raised(sig)

    previous = signal.signal(signum, raising)
    after = []
    try:
        with pytest.raises(_Raised) as caught:
            with waiting.held_signals():
                os.kill(os.getpid(), signum)
                os.kill(os.getpid(), signum)  # twice: delivered once
                after.append("the block ran to its end")
        assert signal.getsignal(signum) is raising  # restored
        with waiting.held_signals():
            pass  # nothing held: nothing raised
    finally:
        signal.signal(signum, previous)
    assert caught.value.args == (signum,) and after == ["the block ran to its end"]


def test_run_process_ends_on_a_deferred_sigterm_and_kills_the_child(tmp_path):
    marker = tmp_path / "pid"
    script = f"echo $$ > {marker}; exec sleep 600"
    timer = threading.Timer(0.0, lambda: until(marker.exists, SUBPROCESS)
                            and os.kill(os.getpid(), signal.SIGTERM))
    with pytest.raises(waiting.SignalPending) as info:
        with deferred():
            timer.start()
            waiting.run_process(["sh", "-c", script], timeout=600)
    timer.join()
    assert info.value.signum == signal.SIGTERM
    assert not alive(int(marker.read_text())), "the child was left running"


def test_run_process_is_subprocess_run_otherwise(tmp_path):
    done = waiting.run_process(["sh", "-c", "echo out; echo err >&2; exit 3"], timeout=60,
                               cwd=tmp_path)
    assert (done.returncode, done.stdout, done.stderr) == (3, "out\n", "err\n")
    with pytest.raises(subprocess.TimeoutExpired):
        waiting.run_process(["sleep", "600"], timeout=0.3)


SLOW_CC = """#!/bin/sh
# a C compiler that answers --version and never finishes a compilation
case "$1" in --version) echo "slow-cc 1.0"; exit 0;; esac
echo $$ >> "{marker}"
exec sleep 600
"""


@pytest.mark.skipif(os.name != "posix" or not sys.platform.startswith("linux"),
                    reason="a shell script as the compiler, /proc")
@pytest.mark.parametrize("signum, group", [(signal.SIGTERM, False), (signal.SIGINT, True)],
                         ids=["TERM", "INT-group"])
def test_a_first_native_build_acts_on_a_signal_during_the_compiler(tmp_path, signum, group):
    marker = tmp_path / "cc.pid"
    cc = tmp_path / "slow-cc"
    cc.write_text(SLOW_CC.format(marker=marker))
    cc.chmod(0o755)
    env = {**os.environ, "CC": str(cc), "SEA_FMU_CACHE": str(tmp_path / "cache"),
           "SEA_FMU_WIN64_CC": "none"}
    out = tmp_path / "fmus"
    proc = start("build", "--native", "--out", out, cwd=tmp_path, env=env)
    assert until(marker.exists, SUBPROCESS, poll=0.1), proc.communicate()
    rc, elapsed, err = signal_and_wait(proc, signum, group)
    assert_interrupted(rc, elapsed, err, signum)
    pids = [int(p) for p in marker.read_text().split()]
    assert until(lambda: not any(alive(p) for p in pids), SUBPROCESS), "a compiler outlived it"
    assert not out.exists() or not list(out.rglob("*.fmu"))


# ============================================================== the rig's timing settings
RIG_REFUSALS = [
    (["--timeout", "600.5"], "timeout: must be <= 600 s (MAX_RIG_TIMEOUT"),
    (["--timeout", "1e9"], "timeout: must be <= 600 s (MAX_RIG_TIMEOUT"),
    (["--wait", "86401"], "wait: must be <= 86400 s (MAX_RIG_WAIT"),
    (["--wait", "1e300"], "wait: must be <= 86400 s (MAX_RIG_WAIT"),
    (["--reply-delay", "60.001"], "reply_delay: must be <= 60 s (MAX_REPLY_DELAY"),
    (["--reply-delay", "1e9"], "reply_delay: must be <= 60 s (MAX_REPLY_DELAY"),
    (["--wait", "0"], "wait: must be > 0, got 0"),
    (["--reply-delay", "-1"], "reply_delay: must be >= 0, got -1"),
]
RIGS = [pytest.param([], id="python"),
        pytest.param(["--native"], id="native",
                     marks=pytest.mark.skipif(not HAVE_CC, reason="no C compiler"))]


@pytest.mark.parametrize("native", RIGS)
@pytest.mark.parametrize("args, words", RIG_REFUSALS, ids=lambda a: " ".join(a)
                         if isinstance(a, list) else "")
def test_the_rig_refuses_unbounded_timing(args, words, native):
    r = cli("rig", "--fast", *native, *(["--wait", "1"] if "--wait" not in args else []), *args)
    assert r.returncode == 2, r.stdout + r.stderr
    assert words in r.stderr and "Traceback" not in r.stderr, r.stderr
    assert "listening" not in r.stdout  # refused before it binds


@pytest.mark.parametrize("native", RIGS)
def test_the_rig_accepts_its_limits(native):
    r = cli("rig", "--fast", *native, "--timeout", rig.MAX_RIG_TIMEOUT,
            "--reply-delay", rig.MAX_REPLY_DELAY, "--reply-delay-every", 5, "--wait", 0.2)
    assert r.returncode == 0 and "no controller within 0.2 s" in r.stdout, r.stdout + r.stderr
    assert "safe stop after 600 s without a request" in r.stdout


@pytest.mark.parametrize("kwargs, field", [
    ({"timeout": rig.MAX_RIG_TIMEOUT * (1 + 1e-15)}, "timeout"),
    ({"wait": rig.MAX_RIG_WAIT * 2}, "wait"),
    ({"reply_delay": rig.MAX_REPLY_DELAY + 1e-9}, "reply_delay"),
    ({"reply_delay": True}, "reply_delay"),
])
def test_one_rule_for_both_rigs_in_the_library(kwargs, field):
    from sea_fmu.hil.native_rig import rig_command
    from sea_fmu.hil.rig import rig_plant

    with pytest.raises(ParameterError) as python:
        VirtualRig(**kwargs)
    with pytest.raises(ParameterError) as native:
        rig_command(rig_plant(), **kwargs)
    assert python.value.field == native.value.field == field
    assert str(python.value) == str(native.value)


def test_the_reply_delay_limit_leaves_room_for_a_late_reply_to_any_bridge():
    from sea_fmu.hil.bridge import MAX_TIMEOUT

    assert rig.MAX_REPLY_DELAY > MAX_TIMEOUT  # a reply can still come late, not only lost
    assert rig.MAX_RIG_TIMEOUT >= 300.0  # the tests' rigs outlive a busy host (waits.py)


# ============================================================== Ts: one rule
TS_BAD = [("1e-30", "Ts: must be >= 1e-06, got 1e-30"),
          ("5e-7", "Ts: must be >= 1e-06, got 5e-07"),
          ("2", "Ts: must be <= 1, got 2"),
          ("1e300", "Ts: must be <= 1, got 1e+300"),
          ("0", "Ts: must be > 0, got 0")]


@pytest.mark.parametrize("value, words", TS_BAD)
def test_controller_config_refuses_ts_out_of_range(value, words):
    with pytest.raises(ParameterError, match="^" + re.escape(words) + "$"):
        ControllerConfig(Ts=float(value))


@pytest.mark.parametrize("value", [TS_RANGE[0], 1e-3, TS_RANGE[1]])
def test_controller_config_accepts_the_range_itself(value):
    assert ControllerConfig(Ts=value).Ts == value


@pytest.mark.parametrize("command", ["design", "build"])
@pytest.mark.parametrize("value, words", TS_BAD[:3])
def test_design_and_build_refuse_ts_alike(tmp_path, command, value, words):
    extra = ["--native", "--out", tmp_path / "fmus"] if command == "build" else []
    r = cli(command, *extra, "--set", f"Ts={value}", cwd=tmp_path)
    assert r.returncode == 2, r.stdout + r.stderr
    assert words in r.stderr and "Traceback" not in r.stderr, r.stderr
    assert not (tmp_path / "fmus").exists() or not list((tmp_path / "fmus").iterdir())


def test_the_native_controller_holds_the_same_ts_bounds():
    text = (ROOT / "sea_fmu" / "fmu" / "c" / "model" / "sea_controller_model.c").read_text()
    low = float(re.search(r"#define SC_TS_MIN (\S+)", text).group(1))
    high = float(re.search(r"#define SC_TS_MAX (\S+)", text).group(1))
    assert (low, high) == TS_RANGE


@pytest.mark.skipif(not HAVE_CC, reason="no C compiler")
@pytest.mark.parametrize("Ts, words", [(1e-7, "Ts: must be >= 1e-06, got 1e-07"),
                                       (2.0, "Ts: must be <= 1, got 2")])
def test_the_native_controller_refuses_ts_out_of_range_in_the_same_words(Ts, words):
    from fmpy.fmi1 import FMICallException
    from native_harness import Slave, errors

    from sea_fmu.fmu.native import native_fmu_path

    with pytest.raises(ParameterError, match="^" + re.escape(words) + "$"):
        ControllerConfig(Ts=Ts)  # the core's words
    s = Slave(native_fmu_path("SeaController"), params={"Ts": Ts}, initialise=False)
    s.fmu.setupExperiment(startTime=0.0)
    s.fmu.enterInitializationMode()
    with pytest.raises(FMICallException):
        s.fmu.exitInitializationMode()
    assert any(words in m for m in errors(s)), errors(s)
    s.fmu.freeInstance()


@pytest.mark.parametrize("settings", [
    ["T_d=1e-6", "pade_order=4"],      # below the order-4 Pade approximant's delay range
    ["Kp=1e5"],                        # a PI whose loop sampled at 1 ms is unstable
    ["T_d=1e-5", "pade_order=3"],
])
def test_build_refuses_defaults_whose_design_is_refused_in_designs_words(tmp_path, settings):
    sets = [a for s in settings for a in ("--set", s)]
    design = cli("design", *sets, cwd=tmp_path)
    assert design.returncode == 2 and "Traceback" not in design.stderr, design.stderr
    reason = design.stderr.strip().removeprefix("sea-fmu: ")
    build = cli("build", "--native", "--out", tmp_path / "fmus", *sets, cwd=tmp_path)
    assert build.returncode == 2, build.stdout + build.stderr
    assert reason in build.stderr and "Traceback" not in build.stderr, build.stderr
    culprit = settings[0].split("=")[0] if "Kp" not in settings[0] else "Ts"
    assert f"  {culprit}: " in build.stderr
    assert not (tmp_path / "fmus").exists() or not list((tmp_path / "fmus").iterdir())
