"""The native SeaPlantBridge: the pythonfmu bridge's records, rules and
messages in a C FMU that needs no Python in the host.

* ``scenarios/hil_bridge.yaml`` (both variants, 0.5 s) against ``sea-fmu rig`` (Python)
  and ``sea-fmu rig --native`` (C): the native bridge's record equals the pythonfmu
  bridge's bit for bit, with the pythonfmu controller (Python master) and with the
  native one (every instance native: the compiled loop steps it);
* the key file is read by the FMU with :func:`sea_fmu.hil.protocol.load_key`'s rules
  (regular file, not accessible by others, 16..4096 bytes): each refusal's text is
  load_key's own; ``timeout``, ``max_missed``, ``port`` and a non-loopback host
  without a key are refused with :func:`sea_fmu.hil.bridge.check_settings`' and the
  client's texts; a keyed run equals the unkeyed one bit for bit;
* beyond ``max_missed`` (every reply lost from a step on, by tests/udp_fault_proxy.py)
  the run fails naming the time and the counts and the rig sees the STOP; a SIGINT
  while the native bridge waits (inside one call of the compiled loop) ends the run
  as interrupted, the bridge naming the signal;
* the FMI calls that need no rig: FMU states refused (canGetAndSetFMUstate false),
  strings set and read back, a too long one refused;
* ``fmusim`` and OMSimulator's CLI run the native bridge against ``sea-fmu rig`` with
  no libpython in their process (``/proc/<pid>/maps`` read while they run, ``ldd``),
  skipped with the reason where the tools are absent.
"""

from __future__ import annotations

import csv
import math
import os
import re
import signal
import socket
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest
import waits
import yaml
from host_tools import FMUSIM, OMS
from oms_ssp import write_ssp
from rig_process import RIG_COMMANDS, RigProcess
from udp_fault_proxy import FaultProxy, Faults

pytestmark = pytest.mark.hil
pytestmark = [pytestmark, pytest.mark.slow]

ROOT = Path(__file__).resolve().parents[2]
SCENARIO = ROOT / "scenarios" / "hil_bridge.yaml"
STOP = 0.5  # [s] of the Fig. 9 loop: 500 steps per variant
#: The rigs: today's Python rig and the C rig library's reference rig.
RIGS = {"python": RIG_COMMANDS["python"], "c": [*RIG_COMMANDS["python"], "--native"]}


@pytest.fixture(scope="module", params=list(RIGS), ids=list(RIGS))
def rig(request):
    """One rig process per module and rig command, serving session after session."""
    with RigProcess(RIGS[request.param], "--fig9-noise", "--seed", "1") as r:
        yield r


@pytest.fixture(scope="module")
def bridge_fmu() -> Path:
    from sea_fmu.fmu.native import native_fmu_path

    return native_fmu_path("SeaPlantBridge")


def scenario(tmp_path: Path, port: int, native_plant: bool, native_controller: bool,
             name: str = "hil", **parameters) -> Path:
    doc = yaml.safe_load(SCENARIO.read_text())
    doc["instances"]["plant"]["parameters"].update(port=port, **parameters)
    doc["instances"]["plant"]["native"] = native_plant
    doc["instances"]["controller"]["native"] = native_controller
    path = tmp_path / f"{name}_{int(native_plant)}{int(native_controller)}.yaml"
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


def run_scenario(path: Path, stop: float = STOP, variants=None):
    from sea_fmu.cosim.runner import run

    return run(path, stop_time=stop, write=False, progress=False, plots=False,
               variants=variants)


@pytest.mark.parametrize("native_controller", [False, True], ids=["py-controller",
                                                                  "native-controller"])
def test_the_native_bridge_gives_the_pythonfmu_bridges_records_bit_for_bit(
        rig, native_controller, tmp_path):
    ref = run_scenario(scenario(tmp_path, rig.port, False, native_controller))
    got = run_scenario(scenario(tmp_path, rig.port, True, native_controller))
    for variant in ("two_dof", "pi"):
        a, b = ref[variant].data, got[variant].data
        assert a.dtype.names == b.dtype.names and a.shape == b.shape == (501,)
        for col in a.dtype.names:
            assert np.array_equal(a[col], b[col]), (variant, col)
        # the loop did something: the sine reached the spring, the noise the sensor
        assert np.max(np.abs(b["plant.tau_L"])) > 0.01
        assert not np.array_equal(b["plant.tau_L"], b["plant.tau_L_meas"])
        assert got[variant].engine == ("compiled" if native_controller else "python")


def test_sea_fmu_run_native_uses_the_native_bridge(rig, tmp_path):
    """``sea-fmu run --native`` on hil_bridge.yaml (pythonfmu in the file): the scenario's
    --native copy selects the native controller and the native bridge, and both variants
    run through the rig, exit 0, the CSVs written whole (51 rows of 0.05 s)."""
    path = scenario(tmp_path, rig.port, False, False)
    out = tmp_path / "out"
    run = subprocess.run([sys.executable, "-m", "sea_fmu.cli", "run", str(path), "--native",
                          "--stop-time", "0.05", "--out", str(out), "--no-plots"],
                         capture_output=True, text=True, timeout=waits.SUBPROCESS)
    assert run.returncode == 0, run.stdout + run.stderr
    for variant in ("two_dof", "pi"):
        rows = (out / f"{variant}.csv").read_text().splitlines()
        assert len(rows) == 1 + 51, variant
    from sea_fmu.cosim.scenario.load import load_scenario

    native = load_scenario(path).with_native()
    assert native.instances["plant"].native and native.instances["controller"].native


def test_a_keyed_native_bridge_equals_the_unkeyed_one(tmp_path, bridge_fmu):
    key = tmp_path / "rig.key"
    key.write_text("5a" * 32 + "\n")
    key.chmod(0o600)
    with RigProcess(RIGS["c"], "--fig9-noise", "--seed", "1", "--key-file", str(key)) as keyed, \
            RigProcess(RIGS["c"], "--fig9-noise", "--seed", "1") as plain:
        a = run_scenario(scenario(tmp_path, keyed.port, True, True, "k", key_file=str(key)),
                         0.2, ["two_dof"])["two_dof"].data
        b = run_scenario(scenario(tmp_path, plain.port, True, True), 0.2,
                         ["two_dof"])["two_dof"].data
        for col in a.dtype.names:
            assert np.array_equal(a[col], b[col]), col


# ----------------------------------------------------------------------------- refusals
def _instantiate(fmu: Path, strings=None, integers=None, reals=None, initialise=True):
    """The native bridge through fmpy, up to exitInitializationMode (or, with
    ``initialise=False``, just instantiated): (ok, log, slave, value references)."""
    import fmpy
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import (
        FMU2Slave,
        fmi2CallbackAllocateMemoryTYPE,
        fmi2CallbackFreeMemoryTYPE,
        fmi2CallbackFunctions,
        fmi2CallbackLoggerTYPE,
    )

    md = read_model_description(fmu)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    log: list[str] = []

    def logger(env, name, status, category, message):
        log.append(message.decode())

    callbacks = fmi2CallbackFunctions()
    callbacks.logger = fmi2CallbackLoggerTYPE(logger)
    callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(fmpy.calloc)
    callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(fmpy.free)
    slave = FMU2Slave(guid=md.guid, unzipDirectory=extract(fmu),
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName="plant")
    slave.instantiate(loggingOn=False, callbacks=callbacks)
    slave._keep_callbacks = callbacks
    for name, value in (strings or {}).items():
        slave.setString([vr[name]], [value])
    for name, value in (integers or {}).items():
        slave.setInteger([vr[name]], [value])
    for name, value in (reals or {}).items():
        slave.setReal([vr[name]], [value])
    if not initialise:
        return True, log, slave, vr
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    try:
        slave.exitInitializationMode()
        ok = True
    except Exception:
        ok = False
    return ok, log, slave, vr


def _key_cases(tmp_path: Path) -> dict[str, Path]:
    cases = {}
    for name, text, mode in (("short", "abc\n", 0o600), ("others", "ab" * 20, 0o644),
                             ("long", "k" * 4097, 0o600)):
        p = tmp_path / f"{name}.key"
        p.write_text(text)
        p.chmod(mode)
        cases[name] = p
    cases["missing"] = tmp_path / "none.key"
    cases["directory"] = tmp_path
    return cases


@pytest.mark.parametrize("case", ["short", "others", "long", "missing", "directory"])
def test_the_key_file_is_refused_by_load_keys_rules_and_words(bridge_fmu, tmp_path, case):
    from sea_fmu.hil.protocol import KeyFileError, load_key

    path = _key_cases(tmp_path)[case]
    with pytest.raises(KeyFileError) as err:
        load_key(path)
    ok, log, slave, _ = _instantiate(bridge_fmu, strings={"key_file": str(path)})
    slave.freeInstance()
    assert not ok
    assert f"bad parameter: {err.value}" in log, log


@pytest.mark.parametrize("field, value", [("timeout", 0.0), ("timeout", 31.0),
                                          ("max_missed", 0), ("max_missed", 1001)])
def test_timeout_and_max_missed_are_refused_by_check_settings_words(bridge_fmu, field, value):
    from sea_fmu.hil.bridge import BridgeSettingError, check_settings

    settings = {"timeout": 0.1, "max_missed": 3, field: value}
    with pytest.raises(BridgeSettingError) as err:
        check_settings(**settings)
    kind = "reals" if field == "timeout" else "integers"
    ok, log, slave, _ = _instantiate(bridge_fmu, **{kind: {field: value}})
    slave.freeInstance()
    assert not ok and f"bad parameter: {err.value}" in log, log


def test_a_remote_host_without_a_key_and_a_bad_port_are_refused(bridge_fmu):
    from sea_fmu.hil.bridge import BridgeClient
    from sea_fmu.hil.protocol import HilError

    for kwargs, strings, integers in (({"host": "192.0.2.1"}, {"host": "192.0.2.1"}, {}),
                                      ({"port": 0}, {}, {"port": 0})):
        with pytest.raises(HilError) as err:
            BridgeClient(**kwargs)
        ok, log, slave, _ = _instantiate(bridge_fmu, strings=strings, integers=integers)
        slave.freeInstance()
        assert not ok and f"bad parameter: {err.value}" in log, log


def test_fmi_calls_without_a_rig(bridge_fmu):
    """No rig on the port: the HELLOs go unanswered (the pythonfmu bridge's text); the
    strings read back as set; a too long one and the FMU-state calls are refused."""
    free = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    free.bind(("127.0.0.1", 0))   # a port nobody answers on (this socket never reads)
    port = free.getsockname()[1]
    try:
        ok, log, slave, vr = _instantiate(bridge_fmu, integers={"port": port, "max_missed": 2},
                                          reals={"timeout": 0.05})
    finally:
        free.close()
    assert not ok
    assert (f"cannot start the HIL session: no answer from the rig at 127.0.0.1:{port} to 2 "
            "HELLO requests (timeout 0.05 s each)") in log[-1], log
    slave.reset()
    slave.setString([vr["host"]], ["localhost"])
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    assert slave.getString([vr["host"], vr["key_file"]]) == [b"localhost", b""]
    with pytest.raises(Exception):
        slave.setString([vr["host"]], ["h" * 300])
    assert "host: a value of 300 bytes is too long (at most 255)" in log[-1], log
    slave.reset()
    with pytest.raises(Exception):
        slave.getFMUstate()
    assert "canGetAndSetFMUstate is false: the state of a hardware rig cannot be saved" \
        in log[-1], log
    slave.freeInstance()


OUT_OF_ORDER = [  # (label, with a session, call, the core's message)
    ("doStep before initialisation", False, lambda s, vr: s.doStep(0.0, 1e-3),
     "fmi2DoStep must not be called in the instantiated state"),
    ("getReal before initialisation", False, lambda s, vr: s.getReal([vr["tau_L"]]),
     "fmi2GetReal must not be called in the instantiated state"),
    ("terminate before initialisation", False, lambda s, vr: s.terminate(),
     "fmi2Terminate must not be called in the instantiated state"),
    ("doStep at the wrong time", True, lambda s, vr: s.doStep(0.5, 1e-3),
     "doStep at currentCommunicationPoint = 0.5 s, but the FMU is at t = 0.001 s"),
    ("a step longer than H_MAX", True, lambda s, vr: s.doStep(1e-3, 2.0),
     "doStep at t = 0.001 s rejected: h = 2.0 s at t = 0.001 s is outside (0, 1] s, the "
     "largest step a rig executes (H_MAX); nothing was sent"),
    ("a non-finite input", True,
     lambda s, vr: (s.setReal([vr["omega_d"]], [math.nan]), s.doStep(1e-3, 1e-3)),
     "input omega_d must be finite, got nan"),
    ("a fixed parameter while stepping", True, lambda s, vr: s.setInteger([vr["port"]], [1]),
     "fmi2SetInteger: port is a fixed parameter: it cannot change after initialisation"),
    ("the host while stepping", True, lambda s, vr: s.setString([vr["host"]], ["x"]),
     "fmi2SetString: host is a fixed parameter: it cannot change after initialisation"),
    ("terminate twice", True, lambda s, vr: (s.terminate(), s.terminate()),
     "fmi2Terminate must not be called in the terminated state"),
    ("get a state while stepping", True, lambda s, vr: s.getFMUstate(),
     "canGetAndSetFMUstate is false"),
]


@pytest.mark.parametrize("label, session, call, message", OUT_OF_ORDER,
                         ids=[c[0] for c in OUT_OF_ORDER])
def test_a_call_not_allowed_now_is_an_error_with_a_reason(rig, bridge_fmu, label, session,
                                                          call, message):
    """The FMI state machine of the core, with the bridge's own refusals; a session the
    host leaves (terminate, or freeInstance after an error) ends with the bridge's STOP
    at the rig."""
    from fmpy.fmi1 import FMICallException

    ok, log, slave, vr = _instantiate(bridge_fmu, integers={"port": rig.port},
                                      reals={"timeout": waits.REPLY_TIMEOUT},
                                      initialise=session)
    assert ok, log
    ended = re.compile(r"ended: controller sent STOP at t = 0\.001 s; 1 steps")
    before = len(ended.findall(rig.output))
    if session:
        slave.doStep(0.0, 1e-3)   # one good step: the session is up
    with pytest.raises(FMICallException) as info:
        call(slave, vr)
    assert info.value.status == 3, log     # fmi2Error
    assert message in log[-1], log
    slave.freeInstance()
    if session:   # the STOP of terminate (or of freeInstance) reached the rig
        assert waits.until(lambda: len(ended.findall(rig.output)) == before + 1), rig.output


# ----------------------------------------------------------------------------- failures
def test_beyond_max_missed_the_native_run_fails_naming_time_and_counts(tmp_path):
    """Every reply from the 21st datagram on lost (the HELLO's, then steps 0..19): the
    3rd missed step in a row (t = 0.022 s) fails the run, naming its time and the counts
    in the pythonfmu bridge's words; the rig's session ends on the bridge's STOP."""
    from sea_fmu.cosim.plan import SimulationError

    with RigProcess(RIGS["c"], "--fig9-noise", "--seed", "1") as rig:
        proxy = FaultProxy(("127.0.0.1", rig.port),
                           to_bridge=Faults(loss=1.0, skip=21, max_faults=3), seed=1,
                           lifetime=waits.SUBPROCESS)
        with proxy:
            path = scenario(tmp_path, proxy.port, True, True, timeout=waits.MISS_TIMEOUT)
            with pytest.raises(SimulationError) as err:
                run_scenario(path, 0.1, ["two_dof"])
            assert waits.until(lambda: rig.session_line(proxy.rig_facing_port) is not None)
            line = rig.session_line(proxy.rig_facing_port)
    msg = str(err.value)
    assert f"at t = {22e-3!r} s" in msg and "sent omega_d = 0" in msg, msg
    assert "for 3 steps in a row (max_missed = 3" in msg, msg
    assert "3 missed (3 lost, 0 late) of 23 steps, 0 duplicate, 0 rejected (0 bad tag)" \
        in msg, msg
    assert "controller sent STOP" in line and "; 23 steps" in line, line


@pytest.mark.parametrize("native_controller", [False, True], ids=["python-master",
                                                                  "compiled-loop"])
def test_sigint_ends_the_native_bridges_wait(tmp_path, native_controller):
    """Every reply after the HELLO's lost, the bridge's timeout 30 s, max_missed 3: a
    SIGINT while step 0 waits (inside one FMI call of the Python master, or one call of
    the compiled loop) ends the wait at once: the bridge sends its STOP at t = 0 after
    1 step (had the wait not seen the signal, the 3rd missed step would have sent it
    after 3), and the run ends as interrupted (exit 130, no traceback)."""
    from udp_fault_proxy import TO_BRIDGE

    with RigProcess(RIGS["c"], "--fig9-noise", "--seed", "1") as rig:
        proxy = FaultProxy(("127.0.0.1", rig.port), to_bridge=Faults(loss=1.0, skip=1),
                           seed=1, lifetime=waits.SUBPROCESS)
        with proxy:
            path = scenario(tmp_path, proxy.port, True, native_controller, timeout=30.0)
            proc = subprocess.Popen([sys.executable, "-m", "sea_fmu.cli", "run", str(path),
                                     "--stop-time", "0.01", "--out", str(tmp_path / "out")],
                                    stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
            # the reply of step 0 dropped: the bridge is waiting for it now
            assert waits.until(lambda: proxy.count(TO_BRIDGE, "loss") >= 1, waits.SUBPROCESS)
            proc.send_signal(signal.SIGINT)
            out, _ = proc.communicate(timeout=waits.SUBPROCESS)
            assert waits.until(lambda: rig.session_line(proxy.rig_facing_port) is not None)
            line = rig.session_line(proxy.rig_facing_port)
    assert proc.returncode == 130, out
    assert "Traceback" not in out and "interrupted" in out, out
    # t = 0: the STOP of the interrupted wait (a STOP of freeInstance after a missed
    # step 0 would say t = 0.001 s)
    assert re.search(r"controller sent STOP at t = 0(\.0)? s; 1 steps", line), line


# ----------------------------------------------------------------------------- C hosts
def _no_python_mapped(proc: subprocess.Popen, library: str) -> list[str]:
    """The process's mapped files while it runs, once ``library`` is loaded."""
    maps = Path(f"/proc/{proc.pid}/maps")
    deadline = time.monotonic() + waits.SUBPROCESS
    while time.monotonic() < deadline and proc.poll() is None:
        try:
            text = maps.read_text()
        except OSError:
            break
        if library in text:
            return sorted({line.split()[-1] for line in text.splitlines()
                           if len(line.split()) >= 6})
        time.sleep(0.01)
    pytest.fail(f"{library} was not seen loaded in pid {proc.pid}")


def _ldd(path: Path) -> str:
    return subprocess.run(["ldd", str(path)], capture_output=True, text=True).stdout


def _realtime_rig(*args: str) -> subprocess.Popen:
    """``sea-fmu rig`` paced in real time (so a host's run lasts its simulated time)."""
    proc = subprocess.Popen([*RIGS["python"], "--port", "0", "--sessions", "1",
                             "--timeout", str(waits.RIG_WATCHDOG), "--wait",
                             str(waits.RIG_FIRST_HELLO), "--fig9-noise", "--seed", "1", *args],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    lines = []
    while not lines or not re.search(r"listening on udp://127\.0\.0\.1:\d+", lines[-1]):
        lines.append(proc.stdout.readline())
        assert lines[-1], "".join(lines)
    proc.port = int(re.search(r":(\d+)", lines[-1].split("udp://")[1]).group(1))
    return proc


@pytest.mark.skipif(not FMUSIM.is_file(), reason=f"fmusim not found at {FMUSIM} "
                    "(../shared/tools/fmusim, see ../shared/tools/README.md)")
@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_fmusim_runs_the_native_bridge_with_no_python_in_the_host(bridge_fmu, tmp_path,
                                                                  version):
    """fmusim (Reference-FMUs, C) runs the bridge alone (omega_d = 0), FMI 2.0 and 3.0,
    against a real-time ``sea-fmu rig`` for 1 s; no libpython is mapped in fmusim's
    process while it runs; the record is the rig's plant at rest plus its seeded noise:
    equal to a Python BridgeClient session with the same inputs on the same rig command,
    to the CSV's digits."""
    from sea_fmu.fmu.native3 import build_fmi3_fmus
    from sea_fmu.hil.bridge import BridgeClient

    if version == "3.0":
        bridge_fmu = build_fmi3_fmus(names=["SeaPlantBridge"])["SeaPlantBridge"]
    assert "libpython" not in _ldd(FMUSIM)
    lib = bridge_fmu_library(bridge_fmu, tmp_path)
    assert "libpython" not in _ldd(lib)
    rig = _realtime_rig()
    out = tmp_path / "fmusim.csv"
    env = {"PATH": "/usr/bin:/bin"}   # no PYTHON* variables, no venv
    proc = subprocess.Popen([str(FMUSIM), "--interface-type", "cs", "--stop-time", "1",
                             "--output-interval", "0.001", "--start-value", "port",
                             str(rig.port), "--start-value", "timeout", "5",
                             "--output-file", str(out), str(bridge_fmu)], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    mapped = _no_python_mapped(proc, "SeaPlantBridge.so")
    log, _ = proc.communicate(timeout=waits.SUBPROCESS)
    rig_out, _ = rig.communicate(timeout=waits.SUBPROCESS)
    assert proc.returncode == 0, log
    assert not [m for m in mapped if "python" in m.lower()], mapped
    assert "controller sent STOP at t = 1" in rig_out, rig_out
    with out.open() as f:
        rows = list(csv.reader(f))
    header = [h.strip('"') for h in rows[0]]
    data = np.array([[float(x) for x in row] for row in rows[1:]])
    meas = data[:, header.index("tau_L_meas")]
    with RigProcess(RIGS["python"], "--fig9-noise", "--seed", "1") as ref_rig, \
            BridgeClient(port=ref_rig.port, timeout=waits.REPLY_TIMEOUT) as client:
        first = client.hello()
        ref = [first.values["tau_L_meas"]]
        ref += [client.exchange(k * 1e-3, 1e-3, 0.0).values["tau_L_meas"] for k in range(1000)]
        client.stop(1.0)
    assert len(meas) == 1001 and np.std(meas) > 1e-3   # the seeded sensor noise
    np.testing.assert_allclose(meas, ref, rtol=1e-14, atol=1e-15)


def bridge_fmu_library(fmu: Path, tmp_path: Path) -> Path:
    with zipfile.ZipFile(fmu) as z:
        member = next(n for n in z.namelist() if n.endswith("/SeaPlantBridge.so"))
        z.extract(member, tmp_path / "x")
    return tmp_path / "x" / member


@pytest.mark.skipif(not OMS.is_file(), reason=f"OMSimulator not found at {OMS} "
                    "(../shared/tools/omsimulator, see ../shared/tools/README.md)")
def test_omsimulator_runs_controller_and_native_bridge_with_no_python(bridge_fmu, tmp_path):
    """OMSimulator's CLI runs native controller + native bridge (an SSP) against a
    real-time ``sea-fmu rig`` for 1 s with no libpython mapped in its process; the rig
    served the whole run and saw the STOP; the record moved (the rig's noise fed back)."""
    from sea_fmu.fmu.native import native_fmu_path

    stop = 1.0
    rig = _realtime_rig()
    components = {
        "controller": ("SeaController", {"tau_meas": "input", "phi_L_meas": "input",
                                         "omega_d": "output"}, {"Ts": ("Real", 0.001)}),
        "plant": ("SeaPlantBridge", {"omega_d": "input", "tau_L_meas": "output",
                                     "phi_L": "output", "tau_L": "output"},
                  {"port": ("Integer", rig.port), "timeout": ("Real", 5.0)})}
    connections = (("controller", "omega_d", "plant", "omega_d"),
                   ("plant", "tau_L_meas", "controller", "tau_meas"),
                   ("plant", "phi_L", "controller", "phi_L_meas"))
    ssp = write_ssp(tmp_path / "loop.ssp", {
        "SeaController": native_fmu_path("SeaController"), "SeaPlantBridge": bridge_fmu},
        components, connections, stop)
    env = {k: v for k, v in os.environ.items() if not k.startswith(("PYTHON", "VIRTUAL_ENV"))}
    proc = subprocess.Popen([str(OMS), ssp.name, f"--stopTime={stop}", "--resultFile=r.csv",
                             f"--tempDir={tmp_path}"], cwd=tmp_path, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    mapped = _no_python_mapped(proc, "SeaPlantBridge.so")
    log, _ = proc.communicate(timeout=waits.SUBPROCESS)
    rig_out, _ = rig.communicate(timeout=waits.SUBPROCESS)
    assert proc.returncode == 0, log
    assert not re.search(r"^error:", log, re.MULTILINE), log
    assert not [m for m in mapped if "libpython" in m], mapped
    assert "controller sent STOP" in rig_out, rig_out
    with (tmp_path / "r.csv").open() as f:
        rows = list(csv.reader(f))
    header = [h.strip().strip('"') for h in rows[0]]
    data = np.array([[float(x) for x in row] for row in rows[1:]])
    assert data[-1, header.index("time")] == pytest.approx(stop)
    assert np.std(data[:, header.index("loop.root.plant.tau_L_meas")]) > 1e-3
    assert np.all(np.isfinite(data))
