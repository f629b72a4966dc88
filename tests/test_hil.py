"""Hardware-in-the-loop: the SeaPlantBridge FMU against the virtual rig, on loopback.

Reference: the SeaPlant FMU in the same closed loop (SeaController FMU, load
fixed, 2-DOF, tau_ref = 0.033 sin(2 pi 2 t) N.m, Fig. 9 of the paper), stepped
by the same fmpy loop (controller first, then the plant, h = Ts = 1 ms).

Tolerance: *bit-identical*. The rig runs the same SeaPlantModel code on the
same inputs (t, h, omega_d, phi_L_in, tau_h travel as IEEE float64, unchanged),
one plant step per request, with the same noise generator and seed; its
outputs come back as float64. Any difference would be a protocol bug, so the
test asserts equality, not a tolerance. Every socket is on 127.0.0.1 and every
wait is bounded by a timeout.
"""

from __future__ import annotations

import math
import socket
import threading
from pathlib import Path

import fmpy
import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)

from sea_fmu.core.interface import SEA_PLANT, SEA_PLANT_BRIDGE
from sea_fmu.core.plant import SeaPlantModel
from sea_fmu.fmu.build import fmu_path
from sea_fmu.hil import protocol as hil
from sea_fmu.hil.bridge import BridgeClient
from sea_fmu.hil.protocol import (
    FLAG_STOP,
    REPLY_VALUES,
    STATUS_STOPPED,
    HilError,
    ProtocolError,
    Reply,
    Request,
)
from sea_fmu.hil.rig import VirtualRig

H = 1e-3           # step = controller sample time [s]
AMP, FREQ = 0.033, 2.0   # Fig. 9: 0.033 N.m at 2 Hz
OUTPUTS = ("tau_L", "tau_L_meas", "phi_A", "omega_A", "phi_L", "omega_L", "omega_cmd")
LOOPBACK = "127.0.0.1"
FMI_DISCARD = 2    # the strongest status a pythonfmu slave returns safely (seafmu_slave_base)


class Inst:
    """One FMU instance driven by fmpy, with its log captured."""

    _n = 0

    def __init__(self, fmu, params=None):
        Inst._n += 1
        self.md, self.vr = fmu["md"], {v.name: v.valueReference
                                       for v in fmu["md"].modelVariables}
        self.types = {v.name: v.type for v in fmu["md"].modelVariables}
        self.messages: list[tuple[int, str]] = []
        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(
            lambda env, inst, status, cat, msg: self.messages.append((status, msg.decode())))
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(fmpy.calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(fmpy.free)
        self._cb = cb
        self.f = FMU2Slave(guid=self.md.guid, unzipDirectory=fmu["dir"],
                           modelIdentifier=self.md.coSimulation.modelIdentifier,
                           instanceName=f"i{Inst._n}")
        self.f.instantiate(callbacks=cb, loggingOn=True)
        self.f.setupExperiment(startTime=0.0)
        self.f.enterInitializationMode()
        for name, value in (params or {}).items():
            setter = {"Real": self.f.setReal, "Integer": self.f.setInteger,
                      "String": self.f.setString, "Boolean": self.f.setBoolean}[self.types[name]]
            setter([self.vr[name]], [value])
        self.f.exitInitializationMode()

    def get(self, names):
        return self.f.getReal([self.vr[n] for n in names])

    def get_int(self, name):
        return self.f.getInteger([self.vr[name]])[0]

    def set(self, **values):
        self.f.setReal([self.vr[n] for n in values], list(values.values()))

    def log(self) -> str:
        return "\n".join(m for _, m in self.messages)

    def free(self):
        self.f.terminate()
        self.f.freeInstance()


def _load(path, tmp):
    return {"md": read_model_description(str(path)), "path": path,
            "dir": extract(str(path), unzipdir=tmp)}


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    root = tmp_path_factory.mktemp("hil")
    return {"SeaPlant": _load(fmu_path("SeaPlant"), str(root / "plant")),
            "SeaController": _load(fmu_path("SeaController"), str(root / "ctrl")),
            "SeaPlantBridge": _load(fmu_path("SeaPlantBridge", root / "out"), str(root / "bridge"))}


def closed_loop(plant: Inst, ctrl: Inst, n: int) -> np.ndarray:
    """Controller then plant each step (Gauss-Seidel), t = k h; plant outputs at t0 + k h."""
    out = np.empty((n + 1, len(OUTPUTS)))
    out[0] = plant.get(OUTPUTS)
    for k in range(n):
        t = k * H
        y = dict(zip(OUTPUTS, out[k]))
        ctrl.set(tau_ref=AMP * math.sin(2 * math.pi * FREQ * t), tau_meas=y["tau_L_meas"],
                 phi_L_meas=y["phi_L"])
        ctrl.f.doStep(t, H)
        plant.set(omega_d=ctrl.get(["omega_d"])[0])
        plant.f.doStep(t, H)
        out[k + 1] = plant.get(OUTPUTS)
    return out


def bridge_params(rig, **extra):
    return {"host": LOOPBACK, "port": rig.port, "timeout": 0.5, "max_missed": 3, **extra}


@pytest.mark.parametrize("noise_variance", [0.0, 0.01], ids=["clean", "fig9-noise"])
def test_bridge_and_rig_reproduce_the_plant_fmu_bit_for_bit(fmus, noise_variance):
    n = 1000  # 1 s = two periods of the sine
    plant_params = {"noise_variance": noise_variance, "seed": 7}
    ref_plant = Inst(fmus["SeaPlant"], plant_params)
    ref = closed_loop(ref_plant, Inst(fmus["SeaController"]), n)
    rig = VirtualRig(SeaPlantModel(noise_variance=noise_variance, seed=7), timeout=2.0).start()
    bridge = Inst(fmus["SeaPlantBridge"], bridge_params(rig))
    got = closed_loop(bridge, Inst(fmus["SeaController"]), n)
    bridge.free()
    report = rig.join()
    assert np.array_equal(got, ref), np.abs(got - ref).max()
    assert np.abs(ref[:, 0]).max() > 0.02  # the loop did track the 0.033 N.m sine
    assert report.steps == n and report.stopped and "STOP" in report.reason
    assert rig.command == 0.0


def test_dropped_replies_are_counted_and_tolerated(fmus):
    n, every = 300, 50
    rig = VirtualRig(timeout=2.0, drop_every=every).start()
    bridge = Inst(fmus["SeaPlantBridge"], bridge_params(rig, timeout=0.05))
    out = closed_loop(bridge, Inst(fmus["SeaController"]), n)
    missed = bridge.get_int("replies_missed")
    bridge.free()
    report = rig.join()
    assert report.dropped == n // every == missed
    assert np.isfinite(out).all() and report.steps == n
    assert "no reply from the rig" in bridge.log() and "outputs held" in bridge.log()


def test_late_replies_are_counted_and_discarded():
    # timeout < delay < 2 timeout: step k times out, the late reply k arrives
    # while the bridge waits for step k + 1, whose reply is then in time
    rig = VirtualRig(timeout=2.0, delay_every=10, delay=0.15).start()
    with BridgeClient(LOOPBACK, rig.port, timeout=0.1, max_missed=3) as client:
        client.hello()
        replies = [client.exchange(k * H, H, 1.0) for k in range(45)]
        client.stop()
    rig.join()
    assert sum(r is None for r in replies) == 4 == client.stats.missed
    # each late reply is seen (and discarded) while waiting for the next step's
    assert client.stats.late == 4 and client.stats.lost == 0
    assert all(r.seq == k + 1 for k, r in enumerate(replies) if r is not None)


class SilentRig:
    """Answers HELLO and the first ``answer`` steps like a rig, then goes silent.

    Records every datagram it receives (bounded: it stops after ``limit`` seconds).
    """

    def __init__(self, answer: int, limit: float = 5.0):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((LOOPBACK, 0))
        self.sock.settimeout(0.05)
        self.port = self.sock.getsockname()[1]
        self.answer, self.limit = answer, limit
        self.received: list[Request] = []
        self._done = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self):
        plant = SeaPlantModel()
        steps = 0
        for _ in range(int(self.limit / 0.05)):
            if self._done.is_set():
                break
            try:
                data, peer = self.sock.recvfrom(2048)
            except TimeoutError:
                continue
            req = hil.decode_request(data)
            self.received.append(req)
            if req.flags or steps < self.answer:
                if not req.flags:
                    plant.step(req.t, req.h, req.omega_d)
                    steps += 1
                vals = {k: getattr(plant, k) for k in REPLY_VALUES}
                self.sock.sendto(hil.encode_reply(Reply(req.seq, plant.time, vals)), peer)

    def close(self):
        self._done.set()
        self._thread.join(2.0)
        self.sock.close()


def test_silent_rig_makes_the_bridge_fail_with_zero_command(fmus):
    rig = SilentRig(answer=20)
    bridge = Inst(fmus["SeaPlantBridge"],
                  {"host": LOOPBACK, "port": rig.port, "timeout": 0.02, "max_missed": 3})
    ctrl = Inst(fmus["SeaController"])
    with pytest.raises(FMICallException) as info:
        closed_loop(bridge, ctrl, 100)
    assert info.value.status == FMI_DISCARD
    log = bridge.log()
    assert "3 steps in a row" in log and "max_missed = 3" in log and "omega_d = 0" in log
    assert bridge.get_int("replies_missed") == 3
    with pytest.raises(FMICallException):  # the failed bridge stays failed
        bridge.f.doStep(23 * H, H)
    rig.close()
    steps = [r for r in rig.received if r.flags == 0]
    assert len(steps) == 23 and any(r.omega_d != 0.0 for r in steps)
    last = rig.received[-1]
    assert last.flags & FLAG_STOP and last.omega_d == 0.0
    bridge.free()


def test_bridge_without_a_rig_fails_at_initialisation(fmus):
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind((LOOPBACK, 0))  # a bound port nobody answers on
    port = sock.getsockname()[1]
    bridge = Inst(fmus["SeaPlantBridge"],
                  {"host": LOOPBACK, "port": port, "timeout": 0.02, "max_missed": 2})
    assert "cannot start the HIL session" in bridge.log() and "HELLO" in bridge.log()
    with pytest.raises(FMICallException):
        bridge.f.doStep(0.0, H)
    bridge.free()
    sock.close()


def test_rig_stops_safely_when_the_controller_goes_silent():
    rig = VirtualRig(timeout=0.2, wait=5.0).start()
    with BridgeClient(LOOPBACK, rig.port, timeout=0.5) as client:
        client.hello()
        for k in range(20):
            client.exchange(k * H, H, 5.0)
        assert rig.command == 5.0
        report = rig.join(timeout=3.0)  # the controller is now silent
    assert report.stopped and "silent" in report.reason and report.steps == 20
    assert rig.command == 0.0
    rig.close()


def test_rig_answers_stopped_after_max_steps_and_the_client_stops():
    rig = VirtualRig(timeout=0.5, max_steps=5).start()
    with BridgeClient(LOOPBACK, rig.port, timeout=0.5) as client:
        client.hello()
        for k in range(5):
            client.exchange(k * H, H, 1.0)
        with pytest.raises(hil.RigStoppedError, match="stopped safely"):
            client.exchange(5 * H, H, 1.0)
    report = rig.join()
    assert report.steps == 5 and rig.command == 0.0 and "max_steps" in report.reason


@pytest.mark.parametrize("req", [
    Request(0, hil.FLAG_HELLO, 0.0, 0.0, 0.0),
    Request(1, 0, 0.001, 1e-3, -50.0, 0.25, -1.5),
    Request(2**32 - 1, FLAG_STOP, 1e9, 0.0, 0.0, -0.0, 5e-324),
])
def test_request_round_trip(req):
    data = hil.encode_request(req)
    assert len(data) == hil.REQUEST.size == 48
    assert hil.decode_request(data) == req


@pytest.mark.parametrize("values", [dict.fromkeys(REPLY_VALUES, 0.0),
                                    {k: (i + 1) * math.pi * 10.0**-i
                                     for i, k in enumerate(REPLY_VALUES)}])
@pytest.mark.parametrize("status", [hil.STATUS_OK, STATUS_STOPPED | hil.STATUS_TIME_GAP])
def test_reply_round_trip(values, status):
    rep = Reply(12345, 0.125, values, status)
    data = hil.encode_reply(rep)
    assert len(data) == hil.REPLY.size == 76
    assert hil.decode_reply(data) == rep


def test_layout_is_little_endian_as_documented():
    data = hil.encode_request(Request(1, FLAG_STOP, 0.5, 0.0, 0.0))
    assert data[:4] == b"\x01\x00\x00\x00" and data[4:6] == b"\x01\x00"
    assert data[6:8] == b"\x02\x00"
    assert np.frombuffer(data[8:16], "<f8")[0] == 0.5


@pytest.mark.parametrize("data, words", [
    (b"\x00" * 47, "47 bytes"),
    (hil.REQUEST.pack(1, 9, 0, 0, 0, 0, 0, 0), "version 9"),
])
def test_malformed_requests_are_rejected(data, words):
    with pytest.raises(ProtocolError, match=words):
        hil.decode_request(data)


@pytest.mark.parametrize("host", ["10.0.0.1", "192.0.2.1", "0.0.0.0"])
def test_virtual_rig_refuses_non_loopback_hosts(host):
    with pytest.raises(HilError, match="loopback"):
        VirtualRig(host=host)


@pytest.mark.parametrize("kwargs, words", [
    ({"port": 0}, "port"), ({"port": 70000}, "port"), ({"timeout": 0.0}, "timeout"),
    ({"max_missed": 0}, "max_missed"),
])
def test_bridge_client_rejects_bad_parameters(kwargs, words):
    with pytest.raises(HilError, match=words):
        BridgeClient(LOOPBACK, **{"port": 50007, **kwargs})


def test_bridge_has_exactly_seaplants_inputs_and_outputs(fmus):
    table = [(v.name, v.causality, v.variability, v.type, v.unit) for v in SEA_PLANT]
    assert [(v.name, v.causality, v.variability, v.type, v.unit)
            for v in SEA_PLANT_BRIDGE[:len(SEA_PLANT)]] == table

    def io(md):
        return {(v.name, v.valueReference, v.causality, v.type, v.unit)
                for v in md.modelVariables if v.causality in ("input", "output")}

    assert io(fmus["SeaPlantBridge"]["md"]) == io(fmus["SeaPlant"]["md"])


def test_bridge_fmu_validates(fmus):
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(fmus["SeaPlantBridge"]["path"])) == []


def test_master_scenario_swaps_the_plant_for_the_bridge_by_one_path(fmus):
    """The project's master, same scenario; only the plant's path changes (plus the
    bridge's own host/port). Gauss-Seidel, controller first: bit-identical."""
    master = pytest.importorskip("sea_fmu.cosim.master")
    from sea_fmu.core.sources import Sine

    def run(plant_path, extra):
        m = master.Master(
            [master.InstanceConfig("controller", fmu_path("SeaController")),
             master.InstanceConfig("plant", plant_path, {"noise_variance": 0.01, "seed": 5,
                                                         **extra})],
            [master.Connection(("controller", "omega_d"), ("plant", "omega_d")),
             master.Connection(("plant", "tau_L_meas"), ("controller", "tau_meas")),
             master.Connection(("plant", "phi_L"), ("controller", "phi_L_meas"))],
            sources={("controller", "tau_ref"): Sine(AMP, FREQ)},
            record=[("plant", n) for n in OUTPUTS], stop=0.5, step=H)
        data = m.run()
        return np.column_stack([data[f"plant.{n}"] for n in OUTPUTS])

    ref = run(fmus["SeaPlant"]["path"], {})
    rig = VirtualRig(SeaPlantModel(noise_variance=0.01, seed=5), timeout=2.0).start()
    got = run(fmus["SeaPlantBridge"]["path"], {"host": LOOPBACK, "port": rig.port})
    report = rig.join()
    assert np.array_equal(got, ref)
    assert report.steps == 500 and rig.command == 0.0


@pytest.mark.parametrize("args, code, words", [
    (["--port", "0", "--wait", "0.3", "--fast"], 0, "no controller within 0.3 s"),
    (["--host", "10.0.0.1", "--wait", "0.3"], 2, "loopback addresses only"),
    (["--port", "0", "--wait", "0.3", "--timeout", "0"], 2, "timeout"),
])
def test_rig_command(args, code, words):
    typer = pytest.importorskip("typer")
    from typer.testing import CliRunner

    from sea_fmu.cli.rig import rig

    app = typer.Typer()
    app.command()(rig)
    app.command("noop")(lambda: None)  # two commands: "rig" is then a subcommand
    result = CliRunner().invoke(app, ["rig", *args])
    assert result.exit_code == code, result.output
    assert words in result.output


def test_scenario_file_swaps_the_plant_for_the_bridge(tmp_path):
    """The user's path: take scenarios/custom_plant.yaml, change the plant's ``fmu:`` to
    the bridge (and give it the rig's port), run both with sea_fmu.cosim.runner: same CSV."""
    import yaml

    from sea_fmu.cosim.runner import run

    root = Path(__file__).resolve().parents[1]
    doc = yaml.safe_load((root / "scenarios" / "custom_plant.yaml").read_text())
    plant = doc["instances"]["plant"]
    rig = VirtualRig(SeaPlantModel(noise_variance=plant["parameters"]["noise_variance"],
                                   seed=plant["parameters"]["seed"]), timeout=2.0).start()
    plant["fmu"] = "SeaPlantBridge"
    plant["parameters"].update(host=LOOPBACK, port=rig.port)
    swapped = tmp_path / "custom_plant_rig.yaml"
    swapped.write_text(yaml.safe_dump(doc))
    got = run(swapped, stop_time=0.3, write=False, progress=False)
    rig.join()
    ref = run(root / "scenarios" / "custom_plant.yaml", stop_time=0.3, write=False,
              progress=False)
    a, b = ref["default"].data, got["default"].data
    assert a.dtype.names == b.dtype.names
    for col in a.dtype.names:
        assert np.array_equal(a[col], b[col]), col
