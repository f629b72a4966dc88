"""Hardware-in-the-loop: the SeaPlantBridge FMU against the virtual rig, on loopback.

Reference: the SeaPlant FMU in the same closed loop (SeaController FMU, load
fixed, 2-DOF, tau_ref = 0.033 sin(2 pi 2 t) N.m, Fig. 9 of the paper), stepped
by the same fmpy loop (controller first, then the plant, h = Ts = 1 ms).

Waits: where a timeout is not what a test checks it is generous
(:mod:`waits`: the rig's watchdog as long as a host may run, a reply awaited 10 s),
and every test that checks a missed reply or a watchdog makes the event certain
(a reply dropped, withheld or never sent) and waits :data:`waits.MISS_TIMEOUT` for
it, so a busy machine cannot turn a reply in time into a missed one.

Tolerance: *bit-identical*. The rig runs the same SeaPlantModel code on the
same inputs (t, h, omega_d, phi_L_in, tau_h travel as IEEE float64, unchanged),
one plant step per request, with the same noise generator and seed; its
outputs come back as float64. Any difference would be a protocol bug, so the
test asserts equality, not a tolerance. Every socket is on 127.0.0.1 and every
wait is bounded by a timeout.

The attack tests send what another local process could:
a HELLO, a STOP, a far-ahead sequence number, a huge ``h``, a wrong key; each
asserts the documented outcome of protocol version 2 (sea_fmu.hil.protocol):
dropped and counted with the run unchanged, or refused with the reason.
"""

from __future__ import annotations

import json
import math
import os
import secrets
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import fmpy
import numpy as np
import pytest
import waits
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)

from sea_fmu.core.errors import ParameterError
from sea_fmu.core.interface import SEA_PLANT, SEA_PLANT_BRIDGE
from sea_fmu.core.plant import SeaPlantModel
from sea_fmu.fmu.build import fmu_path
from sea_fmu.hil import protocol as hil
from sea_fmu.hil.bridge import BridgeClient
from sea_fmu.hil.protocol import (
    FLAG_HELLO,
    FLAG_STOP,
    H_MAX,
    REPLY_VALUES,
    SEQ_WINDOW,
    STATUS_BAD_INPUT,
    STATUS_NOT_STEPPED,
    STATUS_STOPPED,
    STATUS_TIME_GAP,
    AuthenticationError,
    BridgeInputError,
    BridgeTimeoutError,
    HilError,
    KeyFileError,
    ProtocolError,
    Reply,
    Request,
    RigStatusError,
    RigStoppedError,
)
from sea_fmu.hil.rig import MAX_LOG, VirtualRig

pytestmark = pytest.mark.hil
pytestmark = [pytestmark, pytest.mark.slow]

ROOT = Path(__file__).resolve().parents[2]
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
        try:  # fmi2Error where the FMU's guard library is built (Linux), else logged only
            self.f.exitInitializationMode()
            self.init_failed = False
        except FMICallException:
            self.init_failed = True

    def get(self, names):
        return self.f.getReal([self.vr[n] for n in names])

    def get_int(self, name):
        return self.f.getInteger([self.vr[name]])[0]

    def set(self, **values):
        self.f.setReal([self.vr[n] for n in values], list(values.values()))

    def log(self) -> str:
        return "\n".join(m for _, m in self.messages)

    def free(self):
        try:  # not allowed after an fmi2Error where the guard enforces the FMI state machine
            self.f.terminate()
        except FMICallException:
            pass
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


def write_key(path: Path, key: bytes | None = None, mode: int = 0o600) -> Path:
    """A key file as a user makes one: hex text and a newline, ``chmod 600``."""
    path.write_bytes((key if key is not None else secrets.token_hex(32).encode()) + b"\n")
    os.chmod(path, mode)
    return path


@pytest.fixture
def key_file(tmp_path) -> Path:
    return write_key(tmp_path / "rig.key")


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
    """The bridge's settings for ``rig``: a reply awaited waits.REPLY_TIMEOUT (a missed one
    would hold the outputs and change the run)."""
    return {"host": LOOPBACK, "port": rig.port, "timeout": waits.REPLY_TIMEOUT, "max_missed": 3,
            **extra}


def rig_for(plant=None, **kwargs) -> VirtualRig:
    """A started virtual rig whose watchdog is not what the test checks: it outlives any
    pause of its controller (waits.RIG_WATCHDOG) and ends at the controller's STOP."""
    kwargs.setdefault("timeout", waits.RIG_WATCHDOG)
    kwargs.setdefault("wait", waits.RIG_FIRST_HELLO)
    return VirtualRig(plant, **kwargs).start()


@pytest.mark.parametrize("noise_variance, keyed", [(0.0, False), (0.01, False), (0.01, True)],
                         ids=["clean", "fig9-noise", "fig9-noise-keyed"])
def test_bridge_and_rig_reproduce_the_plant_fmu_bit_for_bit(fmus, tmp_path, noise_variance,
                                                            keyed):
    """Also with a pre-shared key: authentication changes no bit of the run."""
    n = 1000  # 1 s = two periods of the sine
    plant_params = {"noise_variance": noise_variance, "seed": 7}
    ref_plant = Inst(fmus["SeaPlant"], plant_params)
    ref = closed_loop(ref_plant, Inst(fmus["SeaController"]), n)
    key = write_key(tmp_path / "rig.key") if keyed else None
    rig = rig_for(SeaPlantModel(noise_variance=noise_variance, seed=7),
                  key=hil.load_key(key) if key else None)
    extra = {"key_file": str(key)} if key else {}
    bridge = Inst(fmus["SeaPlantBridge"], bridge_params(rig, **extra))
    got = closed_loop(bridge, Inst(fmus["SeaController"]), n)
    rejected = bridge.get_int("replies_rejected")
    bridge.free()
    report = rig.join(waits.JOIN)
    assert np.array_equal(got, ref), np.abs(got - ref).max()
    assert np.abs(ref[:, 0]).max() > 0.02  # the loop did track the 0.033 N.m sine
    assert report.steps == n and report.stopped and "STOP" in report.reason
    assert rig.command == 0.0
    assert report.rejected == 0 == rejected and report.bad_tag == 0


def test_dropped_replies_are_counted_and_tolerated(fmus):
    # each dropped reply costs the bridge's timeout; the others come within it
    n, every = 300, 100
    rig = rig_for(drop_every=every)
    bridge = Inst(fmus["SeaPlantBridge"], bridge_params(rig, timeout=waits.MISS_TIMEOUT))
    out = closed_loop(bridge, Inst(fmus["SeaController"]), n)
    missed = bridge.get_int("replies_missed")
    bridge.free()
    report = rig.join(waits.JOIN)
    assert report.dropped == n // every == missed
    assert np.isfinite(out).all() and report.steps == n
    assert "no reply from the rig" in bridge.log() and "outputs held" in bridge.log()


def test_late_replies_are_counted_and_discarded():
    # timeout T < delay = 1.5 T < 2 T: step k times out, the late reply k arrives while
    # the bridge waits for step k + 1 (the rig holds request k + 1 until it has sent
    # reply k), whose reply is then in time; the margins are T / 2 either side, so T is
    # waits.MISS_TIMEOUT, not a time a busy machine's scheduler may take
    timeout = waits.MISS_TIMEOUT
    rig = rig_for(reply_delay_every=10, reply_delay=1.5 * timeout)
    with BridgeClient(LOOPBACK, rig.port, timeout=timeout, max_missed=3) as client:
        client.hello()
        replies = [client.exchange(k * H, H, 1.0) for k in range(25)]
        client.stop()
    rig.join(waits.JOIN)
    assert sum(r is None for r in replies) == 2 == client.stats.missed
    # each late reply is seen (and discarded) while waiting for the next step's
    assert client.stats.late == 2 and client.stats.lost == 0 and client.stats.rejected == 0
    assert all(r.seq == k + 1 for k, r in enumerate(replies) if r is not None)


class FakeRig:
    """A scripted protocol-version-2 rig (a thread on a loopback port).

    Answers HELLO with a fixed session id; answers the k-th step request
    (k = 0, 1, ...) as ``script(k)`` says: ``None`` stays silent (no step),
    ``(status, t_shift)`` steps its plant and replies with that status and the
    time ``t + h + t_shift``. Records every request (bounded: ``limit`` seconds, as
    long as a rig's watchdog, :data:`waits.RIG_WATCHDOG`; :meth:`close` ends it).
    """

    SESSION = 0x5EA_F00D

    def __init__(self, script, key: bytes | None = None, limit: float = waits.RIG_WATCHDOG):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((LOOPBACK, 0))
        self.sock.settimeout(0.05)
        self.port = self.sock.getsockname()[1]
        self.script, self.key, self.limit = script, key, limit
        self.received: list[Request] = []
        self._done = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self):
        plant = SeaPlantModel()
        k = 0
        end = time.monotonic() + self.limit
        while not self._done.is_set() and time.monotonic() < end:
            try:
                data, peer = self.sock.recvfrom(2048)
                req = hil.decode_request(data[:hil.REQUEST.size])  # any tag ignored
            except (TimeoutError, ProtocolError):
                continue
            self.received.append(req)
            if req.flags == FLAG_HELLO:
                self._reply(plant, 0, plant.time, 0, peer, nonce=req.session)
            elif req.flags == 0:
                answer = self.script(k)
                k += 1
                if answer is not None:
                    status, shift = answer
                    plant.step(req.t, req.h, req.omega_d)
                    self._reply(plant, req.seq, plant.time + shift, status, peer)

    def _reply(self, plant, seq, t, status, peer, nonce=0):
        vals = {name: getattr(plant, name) for name in REPLY_VALUES}
        self.sock.sendto(hil.encode_reply(Reply(seq, t, vals, status, self.SESSION, nonce),
                                          self.key), peer)

    @property
    def steps(self) -> list[Request]:
        return [r for r in self.received if r.flags == 0]

    def close(self):
        """Stop the thread, then record what is still queued (e.g. a STOP just sent)."""
        self._done.set()
        self._thread.join(waits.JOIN)
        self.sock.setblocking(False)
        while True:
            try:
                data = self.sock.recv(2048)
            except BlockingIOError:
                break
            try:
                self.received.append(hil.decode_request(data[:hil.REQUEST.size]))
            except ProtocolError:
                pass
        self.sock.close()


def test_silent_rig_makes_the_bridge_fail_with_zero_command(fmus):
    rig = FakeRig(lambda k: (0, 0.0) if k < 20 else None)  # steps 20, 21, 22: certain misses
    bridge = Inst(fmus["SeaPlantBridge"], {"host": LOOPBACK, "port": rig.port,
                                           "timeout": waits.MISS_TIMEOUT, "max_missed": 3})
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
    assert len(rig.steps) == 23 and any(r.omega_d != 0.0 for r in rig.steps)
    last = rig.received[-1]
    assert last.flags == FLAG_STOP and last.omega_d == 0.0 and last.session == FakeRig.SESSION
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
    rig = rig_for(timeout=waits.WATCHDOG_FIRES)
    with BridgeClient(LOOPBACK, rig.port, timeout=waits.REPLY_TIMEOUT) as client:
        client.hello()
        for k in range(20):
            client.exchange(k * H, H, 5.0)
        assert rig.command == 5.0
        report = rig.join(waits.JOIN)  # the controller is now silent
    assert report.stopped and "silent" in report.reason and report.steps == 20
    assert rig.command == 0.0
    rig.close()


def test_rig_answers_stopped_after_max_steps_and_the_client_stops():
    rig = rig_for(max_steps=5)
    with BridgeClient(LOOPBACK, rig.port, timeout=waits.REPLY_TIMEOUT) as client:
        client.hello()
        for k in range(5):
            client.exchange(k * H, H, 1.0)
        with pytest.raises(RigStoppedError, match="stopped safely"):
            client.exchange(5 * H, H, 1.0)
    report = rig.join(waits.JOIN)
    assert report.steps == 5 and rig.command == 0.0 and "max_steps" in report.reason


# ----------------------------------------------------------------------------- datagrams
@pytest.mark.parametrize("req", [
    Request(0, FLAG_HELLO, 0.0, 0.0, 0.0, session=2**64 - 1),
    Request(1, 0, 0.001, 1e-3, -50.0, 0.25, -1.5, session=12345),
    Request(2**32 - 1, FLAG_STOP, 1e9, 0.0, 0.0, -0.0, 5e-324, session=1),
])
@pytest.mark.parametrize("key", [None, b"k" * 16], ids=["no-key", "key"])
def test_request_round_trip(req, key):
    data = hil.encode_request(req, key)
    assert len(data) == hil.REQUEST.size + (hil.TAG_SIZE if key else 0)
    assert hil.REQUEST.size == 56 and hil.TAG_SIZE == 16
    assert hil.decode_request(data, key) == req


@pytest.mark.parametrize("values", [dict.fromkeys(REPLY_VALUES, 0.0),
                                    {k: (i + 1) * math.pi * 10.0**-i
                                     for i, k in enumerate(REPLY_VALUES)}])
@pytest.mark.parametrize("status", [hil.STATUS_OK, STATUS_STOPPED | STATUS_TIME_GAP])
@pytest.mark.parametrize("key", [None, b"k" * 16], ids=["no-key", "key"])
def test_reply_round_trip(values, status, key):
    rep = Reply(12345, 0.125, values, status, session=2**63 + 5, nonce=7)
    data = hil.encode_reply(rep, key)
    assert len(data) == hil.REPLY.size + (hil.TAG_SIZE if key else 0)
    assert hil.REPLY.size == 92
    assert hil.decode_reply(data, key) == rep


def test_layout_is_little_endian_as_documented():
    data = hil.encode_request(Request(1, FLAG_STOP, 0.5, 0.0, 0.0, session=0x0102030405060708))
    assert data[:4] == b"\x01\x00\x00\x00" and data[4:6] == b"\x02\x00"
    assert data[6:8] == b"\x02\x00"
    assert data[8:16] == bytes(range(8, 0, -1))
    assert np.frombuffer(data[16:24], "<f8")[0] == 0.5
    rep = hil.encode_reply(Reply(3, 0.25, dict.fromkeys(REPLY_VALUES, 1.0), 16, 9, 11))
    assert rep[8:16] == (9).to_bytes(8, "little") and rep[16:24] == (11).to_bytes(8, "little")
    assert np.frombuffer(rep[24:32], "<f8")[0] == 0.25 and rep[88:92] == b"\x10\x00\x00\x00"
    key = b"0123456789abcdef"
    tagged = hil.encode_request(Request(1, 0, 0.0, H, 0.0, session=3), key)
    import hashlib
    import hmac
    assert tagged[56:] == hmac.new(key, tagged[:56], hashlib.sha256).digest()[:16]


@pytest.mark.parametrize("data, key, error, words", [
    (b"\x00" * 47, None, ProtocolError, "version 0"),
    (b"\x00" * 5, None, ProtocolError, "5 bytes"),
    (hil.REQUEST.pack(1, 9, 0, 0, 0, 0, 0, 0, 0), None, ProtocolError, "version 9"),
    (hil.REQUEST_V1.pack(0, 1, FLAG_HELLO, 0, 0, 0, 0, 0), None, ProtocolError,
     "version 1 is no longer served"),
    (hil.REQUEST.pack(1, 2, 3, 0, 0, 0, 0, 0, 0), None, ProtocolError, "flags 0x3"),
    (hil.REQUEST.pack(1, 2, 0, 0, 0, 0, 0, 0, 0) + b"x", None, ProtocolError, "57 bytes"),
    (hil.encode_request(Request(1, 0, 0, H, 0), b"a" * 16), None, ProtocolError, "no key"),
    (hil.encode_request(Request(1, 0, 0, H, 0)), b"a" * 16, AuthenticationError, "without"),
    (hil.encode_request(Request(1, 0, 0, H, 0), b"b" * 16), b"a" * 16, AuthenticationError,
     "wrong authentication tag"),
])
def test_malformed_requests_are_rejected(data, key, error, words):
    with pytest.raises(error, match=words):
        hil.decode_request(data, key)


@pytest.mark.parametrize("byte", [0, 7, 8, 30, 55, 56, 71])
def test_any_altered_byte_of_a_keyed_datagram_fails_its_tag(byte):
    key = b"s" * 32
    data = bytearray(hil.encode_request(Request(4, 0, 0.004, H, 2.0, session=99), key))
    data[byte] ^= 0x01
    with pytest.raises(ProtocolError):  # the tag, or the version field if byte 4..5
        hil.decode_request(bytes(data), key)


# ----------------------------------------------------------------------------- attacks
def raw_step(client: BridgeClient, t=0.0, h=H, omega_d=1.0, seq=None, session=None,
             flags=0) -> int:
    """Send a step datagram through the client's own socket (its peer address)."""
    if seq is None:
        client._seq = seq = (client._seq + 1) % 2**32
    sess = client.session if session is None else session
    client._sock.send(hil.encode_request(Request(seq, flags, t, h, omega_d, session=sess),
                                         client.key))
    return seq


def nothing_received(sock: socket.socket) -> bool:
    sock.setblocking(False)
    try:
        sock.recv(2048)
    except BlockingIOError:
        return True
    return False


def reference_run(n: int) -> list[Reply]:
    rig = rig_for()
    with BridgeClient(LOOPBACK, rig.port, timeout=waits.REPLY_TIMEOUT) as client:
        client.hello()
        out = [client.exchange(k * H, H, 5.0 * math.sin(k)) for k in range(n)]
        client.stop()
    rig.join(waits.JOIN)
    return out


ATTACKS = {
    # name: (from another socket?, what the attacker sends, counter that counts it)
    "foreign HELLO": (True, lambda c: Request(0, FLAG_HELLO, 0, 0, 0, session=1), "foreign"),
    "foreign STOP with the session id": (
        True, lambda c: Request(c._seq + 1, FLAG_STOP, 0, 0, 0, session=c.session), "foreign"),
    "foreign step with the session id": (
        True, lambda c: Request(c._seq + 1, 0, 0.005, H, -50.0, session=c.session), "foreign"),
    "foreign far-ahead seq": (
        True, lambda c: Request(2**31, 0, 0.005, H, 0.0, session=c.session), "foreign"),
    "STOP with a wrong session id": (
        False, lambda c: Request(c._seq + 1, FLAG_STOP, 0, 0, 0, session=c.session ^ 1),
        "wrong_session"),
    "far-ahead seq": (
        False, lambda c: Request(c._seq + 2**31, 0, 0.005, H, -50.0, session=c.session),
        "out_of_window"),
    "seq just past the window": (
        False, lambda c: Request(c._seq + SEQ_WINDOW + 1, 0, 0.005, H, -50.0,
                                 session=c.session), "out_of_window"),
    "old seq": (
        False, lambda c: Request(c._seq - 1, FLAG_STOP, 0, 0, 0, session=c.session),
        "out_of_window"),
}


@pytest.mark.parametrize("name", list(ATTACKS))
def test_attack_is_dropped_counted_and_the_session_goes_on_unchanged(name):
    """Mid-session, one datagram from an intruder (or a forged one from the bridge's
    own port): no reply, no reset, no stop, no step; the replies are those of the
    run without it, bit for bit."""
    foreign, make, counter = ATTACKS[name]
    n = 10
    ref = reference_run(n)
    rig = rig_for()
    intruder = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    intruder.bind((LOOPBACK, 0))
    with BridgeClient(LOOPBACK, rig.port, timeout=waits.REPLY_TIMEOUT) as client:
        client.hello()
        got = [client.exchange(k * H, H, 5.0 * math.sin(k)) for k in range(5)]
        data = hil.encode_request(make(client))
        if foreign:
            intruder.sendto(data, (LOOPBACK, rig.port))
        else:
            client._sock.send(data)
        got += [client.exchange(k * H, H, 5.0 * math.sin(k)) for k in range(5, n)]
        assert rig.command == 5.0 * math.sin(n - 1) and not rig.report.stopped
        client.stop()
    report = rig.join(waits.JOIN)
    assert [r.values for r in got] == [r.values for r in ref]
    assert getattr(report, counter) == 1 == report.rejected
    assert report.refused_hellos == (name == "foreign HELLO")
    assert report.steps == n and "controller sent STOP" in report.reason
    assert client.stats.rejected == 0 and client.stats.late == 0
    assert nothing_received(intruder)
    intruder.close()


def test_a_repeated_hello_gets_the_same_reply_and_a_new_nonce_restarts():
    rig = rig_for()
    with BridgeClient(LOOPBACK, rig.port, timeout=waits.REPLY_TIMEOUT) as client:
        first = client.hello()
        for k in range(3):
            client.exchange(k * H, H, 10.0)
        client._sock.send(hil.encode_request(Request(0, FLAG_HELLO, 0, 0, 0,
                                                     session=first.nonce)))
        client._sock.settimeout(waits.REPLY_TIMEOUT)
        again = hil.decode_reply(client._sock.recv(2048))
        assert again == first and rig.report.replays == 1  # stored reply: no reset
        assert client.exchange(3 * H, H, 10.0).t == 4 * H
        second = client.hello()  # a new nonce: a new session, plant reset
        assert second.session != first.session and second.t == 0.0
        assert second.values == first.values
        client.stop()
    report = rig.join(waits.JOIN)
    assert report.steps == 4 and report.rejected == 0


@pytest.mark.parametrize("t, h", [(0.0, 5000.0), (0.0, 1e12), (0.0, H_MAX * (1 + 1e-15)),
                                  (0.0, 0.0), (0.0, -H), (0.0, math.nan), (0.0, math.inf),
                                  (math.nan, H), (-math.inf, H)])
def test_bad_time_or_step_is_refused_without_stepping_or_stalling(t, h):
    """Reply at once with bad input + not stepped; the rig keeps serving (h = 5000 s
    stalled the v1 rig for 96 s, h = 1e12 killed it with a MemoryError)."""
    rig = rig_for()
    with BridgeClient(LOOPBACK, rig.port, timeout=waits.REPLY_TIMEOUT) as client:
        client.hello()
        client.exchange(0.0, H, 3.0)
        seq = raw_step(client, t=t, h=h)
        rep = client._receive(seq)
        assert rep is not None and rep.status == STATUS_BAD_INPUT | STATUS_NOT_STEPPED
        assert rep.t == H  # the plant did not move
        assert client.exchange(H, H, 3.0).t == 2 * H  # and goes on
        client.stop()
    report = rig.join(waits.JOIN)
    assert report.steps == 2 and report.bad_input == 1 and report.errors == 0
    assert "refused" in report.log[0]
    assert f"h = {h!r} s is outside" in report.log[0] or "is not finite" in report.log[0]


@pytest.mark.parametrize("h", [5000.0, 1e12, H_MAX * 2, math.nan])
def test_bridge_client_refuses_a_step_the_rig_would_refuse_and_sends_nothing(h):
    rig = rig_for()
    with BridgeClient(LOOPBACK, rig.port, timeout=waits.REPLY_TIMEOUT) as client:
        client.hello()
        with pytest.raises(BridgeInputError, match="nothing was sent"):
            client.exchange(0.0, h, 1.0)
        assert client.stats.sent == 0
        client.stop()
    assert rig.join(waits.JOIN).requests == 2  # HELLO and STOP


class FailingPlant(SeaPlantModel):
    """Raises ``error`` from its ``fail_at``-th step (0-based), like a broken plant."""

    def __init__(self, error: BaseException, fail_at: int = 2):
        super().__init__()
        self.error, self.fail_at, self.calls = error, fail_at, 0

    def step(self, *args, **kwargs):
        self.calls += 1
        if self.calls > self.fail_at:
            raise self.error
        super().step(*args, **kwargs)


@pytest.mark.parametrize("error, stops", [
    (ParameterError("h", "more substeps than the plant allows"), False),
    (MemoryError(), True),
    (OverflowError("math range error"), True),
    (ZeroDivisionError("float division by zero"), True),
])
def test_a_plant_error_never_kills_the_rig(error, stops):
    """A refused step (ParameterError) is answered with bad input and the session
    goes on; anything else leaves the plant's state unknown: the rig stops safely.
    serve() returns normally either way (no traceback)."""
    rig = VirtualRig(FailingPlant(error), timeout=waits.RIG_WATCHDOG)
    raised: list[BaseException] = []

    def serve():
        try:
            rig.serve()
        except BaseException as exc:  # noqa: BLE001 - what the test looks for
            raised.append(exc)

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    with BridgeClient(LOOPBACK, rig.port, timeout=waits.REPLY_TIMEOUT) as client:
        client.hello()
        client.exchange(0.0, H, 1.0)
        client.exchange(H, H, 1.0)
        expected = RigStoppedError if stops else RigStatusError
        with pytest.raises(expected, match="bad input"):
            client.exchange(2 * H, H, 1.0)
    thread.join(waits.JOIN)
    report = rig.report
    assert not raised and not thread.is_alive()
    assert report.steps == 2 and rig.command == 0.0 and report.stopped
    if stops:
        assert type(error).__name__ in report.reason and report.errors == 1
    else:
        assert report.bad_input == 1 and "substeps" in report.log[0]
    rig.close()


class BlockingPlant(SeaPlantModel):
    """Its third step blocks until ``release`` is set: a request that costs too much."""

    def __init__(self):
        super().__init__()
        self.release, self.entered, self.calls = threading.Event(), threading.Event(), 0

    def step(self, *args, **kwargs):
        self.calls += 1
        if self.calls == 3:
            self.entered.set()
            self.release.wait(waits.JOIN)
        super().step(*args, **kwargs)


def test_the_watchdog_stops_the_rig_while_a_request_is_still_being_computed():
    plant = BlockingPlant()
    rig = rig_for(plant, timeout=waits.WATCHDOG_FIRES)
    with BridgeClient(LOOPBACK, rig.port, timeout=waits.REPLY_TIMEOUT) as client:
        client.hello()
        client.exchange(0.0, H, 7.0)
        client.exchange(H, H, 7.0)
        assert rig.command == 7.0
        seq = raw_step(client, t=2 * H, omega_d=7.0)
        assert plant.entered.wait(waits.JOIN)
        waits.until(lambda: rig.report.stopped)  # the watchdog fires after WATCHDOG_FIRES
        assert not plant.release.is_set()  # the step is still blocked ...
        assert rig.report.stopped and rig.command == 0.0  # ... and the rig stopped safely
        assert "busy" in rig.report.reason and "watchdog" in rig.report.reason
        plant.release.set()
        rep = client._receive(seq)
    report = rig.join(waits.JOIN)
    assert rep is not None and rep.status & STATUS_STOPPED
    assert rig.command == 0.0 and not rig._thread.is_alive()
    assert report.steps == 3


def test_foreign_datagrams_do_not_keep_the_watchdog_alive():
    rig = rig_for(timeout=waits.WATCHDOG_FIRES)
    intruder = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sent = [0]

    def intrude() -> bool:  # the controller is silent; the intruder is not
        if rig.report.stopped:
            return True
        sent[0] += 1
        intruder.sendto(hil.encode_request(Request(sent[0] + 1, 0, H, H, 4.0,
                                                   session=client.session)),
                        (LOOPBACK, rig.port))
        return False

    with BridgeClient(LOOPBACK, rig.port, timeout=waits.REPLY_TIMEOUT) as client:
        client.hello()
        client.exchange(0.0, H, 4.0)
        waits.until(intrude)
    report = rig.join(waits.JOIN)
    intruder.close()
    assert report.stopped and "silent" in report.reason and rig.command == 0.0
    assert report.steps == 1 and report.foreign >= 1


def test_version_1_and_garbage_datagrams_are_dropped_counted_and_logged_boundedly():
    rig = rig_for()
    sender = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sender.sendto(hil.REQUEST_V1.pack(0, 1, FLAG_HELLO, 0, 0, 0, 0, 0), (LOOPBACK, rig.port))
    for size in range(MAX_LOG + 10):
        sender.sendto(bytes([0xA5]) * size, (LOOPBACK, rig.port))
    with BridgeClient(LOOPBACK, rig.port, timeout=waits.REPLY_TIMEOUT) as client:
        client.hello()  # served after the flood: the datagrams are handled in order
        client.stop()
    report = rig.join(waits.JOIN)
    assert report.bad == 1 + MAX_LOG + 10 and report.errors == 0
    assert "version 1 is no longer served" in report.log[0]
    assert len(report.log) == MAX_LOG + 1 and "not kept" in report.log[-1]
    assert nothing_received(sender)
    sender.close()


# ----------------------------------------------------------------------------- keys
@pytest.mark.parametrize("rig_key, client_key, counter", [
    (b"A" * 32, b"B" * 32, "bad_tag"),
    (b"A" * 32, None, "bad_tag"),
    (None, b"A" * 32, "bad"),
])
def test_a_wrong_or_missing_key_is_dropped_and_counted(rig_key, client_key, counter):
    rig = rig_for(key=rig_key)
    # every HELLO (or its reply) is dropped for its key: three certain misses
    with BridgeClient(LOOPBACK, rig.port, timeout=0.05, max_missed=3, key=client_key) as client:
        with pytest.raises(BridgeTimeoutError, match="same key"):
            client.hello()
    waits.until(lambda: rig.report.rejected >= 3)  # the rig has handled the third HELLO
    rig.stop()
    report = rig.join(waits.JOIN)
    assert getattr(report, counter) == 3 == report.rejected
    assert report.requests == 0 and report.steps == 0
    assert "authentication tag" in report.log[0]


def test_the_bridge_drops_replies_with_a_wrong_tag():
    rig = FakeRig(lambda k: (0, 0.0), key=b"B" * 32)
    # the replies come but are dropped for their tag: two certain misses; the client waits
    # MISS_TIMEOUT so that each reply is read (and counted) within its HELLO's wait
    with BridgeClient(LOOPBACK, rig.port, timeout=waits.MISS_TIMEOUT, max_missed=2,
                      key=b"A" * 32) as client:
        with pytest.raises(BridgeTimeoutError):
            client.hello()
    rig.close()
    assert client.stats.bad_tag == 2 == client.stats.rejected


@pytest.mark.parametrize("content, mode, words", [
    (b"x" * 15, 0o600, "15 bytes of key"),
    (b"x" * (hil.KEY_MAX_BYTES + 1), 0o600, "needs 16"),
    (b"x" * 32, 0o604, "accessible by other users"),
    (b"x" * 32, 0o602, "accessible by other users"),
    (None, None, "No such file"),
])
def test_unusable_key_files_are_refused(tmp_path, content, mode, words):
    path = tmp_path / "rig.key"
    if content is not None:
        path.write_bytes(content)
        os.chmod(path, mode)
    with pytest.raises(KeyFileError, match=words):
        hil.load_key(path)


@pytest.mark.parametrize("path", [".", "/dev/zero"])
def test_a_key_file_must_be_a_regular_file(tmp_path, path):
    with pytest.raises(KeyFileError, match="not a regular file"):
        hil.load_key(tmp_path if path == "." else path)


@pytest.mark.parametrize("content, key", [(b"k" * 16 + b"\n", b"k" * 16),
                                          (b"k" * 20 + b"\r\n", b"k" * 20),
                                          (b"\n" + b"k" * 16, b"\n" + b"k" * 16)])
@pytest.mark.parametrize("mode", [0o600, 0o640, 0o400])
def test_key_file_is_its_bytes_without_the_trailing_newline(tmp_path, content, key, mode):
    path = tmp_path / "rig.key"
    path.write_bytes(content)
    os.chmod(path, mode)
    assert hil.load_key(path) == key


# ----------------------------------------------------------------------------- bridge FMU
@pytest.mark.parametrize("name", ["omega_d", "phi_L_in", "tau_h"])
@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
def test_bridge_refuses_non_finite_inputs_and_sends_nothing(fmus, name, value):
    rig = rig_for()
    bridge = Inst(fmus["SeaPlantBridge"], bridge_params(rig))
    bridge.set(**{name: value})
    with pytest.raises(FMICallException) as info:
        bridge.f.doStep(0.0, H)
    assert info.value.status == FMI_DISCARD
    assert f"{name} = {value!r} at t = 0.0 s is not finite" in bridge.log()
    assert "nothing was sent" in bridge.log()
    assert rig.report.requests == 1 and rig.report.steps == 0  # the HELLO only
    assert bridge.get(["tau_L", "omega_cmd"]) == [0.0, 0.0]  # the outputs at t = 0 kept
    bridge.free()  # fmi2Terminate: STOP
    report = rig.join(waits.JOIN)
    assert report.steps == 0 and "STOP" in report.reason


@pytest.mark.parametrize("status, shift, words", [
    (STATUS_TIME_GAP, 0.0, "time gap"),
    (STATUS_BAD_INPUT | STATUS_NOT_STEPPED, 0.0, "bad input, not stepped"),
    (STATUS_NOT_STEPPED, 0.0, "not stepped"),
    (STATUS_STOPPED, 0.0, "stopped safely"),
    (0, H, "instead of t + h"),
    (0, -1e-5 * H, "instead of t + h"),
])
def test_rig_error_bits_or_a_wrong_time_fail_the_bridge_step(fmus, status, shift, words):
    fail_at = 3
    rig = FakeRig(lambda k: (status, shift) if k == fail_at else (0, 0.0))
    bridge = Inst(fmus["SeaPlantBridge"], bridge_params(rig))
    for k in range(fail_at):
        bridge.f.doStep(k * H, H)
    with pytest.raises(FMICallException) as info:
        bridge.f.doStep(fail_at * H, H)
    assert info.value.status == FMI_DISCARD
    assert words in bridge.log() and f"t = {fail_at * H!r} s" in bridge.log()
    assert bridge.get_int("rig_status") == status
    with pytest.raises(FMICallException):  # failed for good
        bridge.f.doStep((fail_at + 1) * H, H)
    rig.close()
    assert rig.received[-1].flags == FLAG_STOP  # omega_d = 0 sent
    bridge.free()


def test_a_reply_time_within_the_stated_tolerance_is_accepted():
    shift = 0.5 * hil.REPLY_TIME_HFRAC * H
    rig = FakeRig(lambda k: (0, shift))
    with BridgeClient(LOOPBACK, rig.port, timeout=waits.REPLY_TIMEOUT) as client:
        client.hello()
        assert all(client.exchange(k * H, H, 0.0) is not None for k in range(3))
    rig.close()


# ----------------------------------------------------------------------------- Fig. 9 + intruder
INTRUDER = r"""
import json, select, socket, sys
from sea_fmu.hil.protocol import FLAG_HELLO, FLAG_STOP, REQUEST_V1, Request, encode_request
port = int(sys.argv[1])
rig = ("127.0.0.1", port)
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
s.bind(("127.0.0.1", 0))
print("ready", flush=True)
sys.stdin.readline()  # "go": the rig is inside its step at t = 0.5 s
for req in (Request(0, FLAG_HELLO, 0.0, 0.0, 0.0, session=42),    # take over the rig
            Request(1, FLAG_STOP, 0.0, 0.0, 0.0),                  # stop it
            Request(2**31, 0, 0.5, 1e-3, 50.0),                    # far-ahead seq
            Request(1, 0, 0.5, 1e12, 50.0)):                       # huge h
    s.sendto(encode_request(req), rig)
s.sendto(REQUEST_V1.pack(0, 1, FLAG_HELLO, 0.0, 0.0, 0.0, 0.0, 0.0), rig)  # a v1 HELLO
print("sent", flush=True)
got = []
while True:   # listen until the test closes our stdin (bounded: 30 s)
    ready, _, _ = select.select([s, sys.stdin], [], [], 30.0)
    if not ready or sys.stdin in ready:
        break
    got.append(len(s.recv(2048)))
print(json.dumps(got), flush=True)
"""


class HookedPlant(SeaPlantModel):
    """Calls ``hook()`` once, inside the step that reaches ``at`` seconds."""

    def __init__(self, at: float, hook, **kwargs):
        super().__init__(**kwargs)
        self.at, self.hook = at, hook

    def step(self, *args, **kwargs):
        super().step(*args, **kwargs)
        if self.hook is not None and self.time >= self.at:
            hook, self.hook = self.hook, None
            hook()


@pytest.fixture(scope="module")
def fig9(tmp_path_factory):
    """scenarios/load_fixed_sine.yaml, variant two_dof, 1.5 s: the SeaPlant run and the
    same scenario with the plant swapped to SeaPlantBridge (a function of the rig port)."""
    import yaml

    from sea_fmu.cosim.runner import run

    path = ROOT / "scenarios" / "load_fixed_sine.yaml"
    ref = run(path, stop_time=1.5, write=False, progress=False, variants=["two_dof"])
    doc = yaml.safe_load(path.read_text())
    plant = doc["instances"]["plant"]
    plant["fmu"] = "SeaPlantBridge"
    folder = tmp_path_factory.mktemp("fig9")

    def bridged(port: int):
        plant["parameters"].update(host=LOOPBACK, port=port, timeout=waits.REPLY_TIMEOUT)
        swapped = folder / f"load_fixed_sine_rig_{port}.yaml"
        swapped.write_text(yaml.safe_dump(doc))
        return run(swapped, stop_time=1.5, write=False, progress=False, variants=["two_dof"])

    return ref["two_dof"], bridged, plant["parameters"]


@pytest.mark.parametrize("intruder", [False, True], ids=["alone", "intruder-mid-run"])
def test_fig9_bridged_run_is_unchanged_by_an_intruder_process(fig9, intruder):
    """Another process sends a HELLO, a STOP, a far-ahead step, a huge-h step and a
    version-1 HELLO to the rig at t = 0.5 s of a bridged Fig. 9 run. With protocol
    v1 the HELLO reset the plant and the run still exited 0 with a tracking RMS of
    0.0194 N.m instead of 0.0054 N.m; now every datagram is dropped and counted,
    the intruder receives nothing, and the run is bit-identical to the SeaPlant run."""
    ref, bridged, params = fig9
    proc = None

    def attack():  # inside the rig's step: the intruder is running already, so the
        # step waits only for its datagrams, not for a Python to start (~5 s at load 15)
        proc.stdin.write("go\n")
        proc.stdin.flush()
        assert proc.stdout.readline().strip() == "sent"  # its datagrams are queued

    plant = HookedPlant(0.5, attack if intruder else None,
                        noise_variance=params["noise_variance"], seed=params["seed"])
    rig = rig_for(plant)
    if intruder:
        proc = subprocess.Popen([sys.executable, "-c", INTRUDER, str(rig.port)],
                                stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
        assert proc.stdout.readline().strip() == "ready"
    try:
        got = bridged(rig.port)["two_dof"]
    finally:
        if proc is not None:
            # closes its stdin: it reports
            out, _ = proc.communicate("", timeout=waits.SUBPROCESS)
    report = rig.join(waits.JOIN)
    for col in ref.data.dtype.names:
        assert np.array_equal(got.data[col], ref.data[col]), col
    rms = got.metrics["tracking"]["rms_error"]
    assert rms == ref.metrics["tracking"]["rms_error"] and 0.0 < rms < 0.01
    assert report.steps == 1500 and "controller sent STOP" in report.reason
    if intruder:
        assert json.loads(out.splitlines()[-1]) == []  # no byte of plant data
        assert report.foreign == 4 and report.refused_hellos == 1 and report.bad == 1
    else:
        assert report.rejected == 0


# ----------------------------------------------------------------------------- set-up
@pytest.mark.parametrize("host", ["10.0.0.1", "192.0.2.1", "0.0.0.0"])
def test_virtual_rig_refuses_non_loopback_hosts_without_a_key(host):
    with pytest.raises(HilError, match="not a loopback address.*pre-shared key"):
        VirtualRig(host=host)


def test_virtual_rig_with_a_key_may_bind_elsewhere_and_names_a_bind_failure():
    # 192.0.2.1 (TEST-NET-1) is on no interface: the bind fails, with the address named
    with pytest.raises(HilError, match=r"cannot bind udp://192\.0\.2\.1:0"):
        VirtualRig(host="192.0.2.1", key=b"k" * 16)


@pytest.mark.parametrize("kwargs, words", [
    ({"port": 0}, "port"), ({"port": 70000}, "port"), ({"timeout": 0.0}, "timeout"),
    ({"max_missed": 0}, "max_missed"), ({"host": "192.0.2.1"}, "not a loopback address"),
    ({"key": b"short"}, "5 bytes"), ({"key": "a" * 16}, "must be bytes"),
])
def test_bridge_client_rejects_bad_parameters(kwargs, words):
    with pytest.raises(HilError, match=words):
        BridgeClient(**{"host": LOOPBACK, "port": 50007, **kwargs})


def test_bridge_fmu_with_a_bad_key_file_fails_at_initialisation(fmus, tmp_path):
    path = write_key(tmp_path / "rig.key", mode=0o644)
    bridge = Inst(fmus["SeaPlantBridge"], {"host": LOOPBACK, "port": 50007,
                                           "key_file": str(path)})
    assert "bad parameter" in bridge.log() and "accessible by other users" in bridge.log()
    with pytest.raises(FMICallException):
        bridge.f.doStep(0.0, H)
    bridge.free()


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
    rig = rig_for(SeaPlantModel(noise_variance=0.01, seed=5))
    got = run(fmus["SeaPlantBridge"]["path"], {"host": LOOPBACK, "port": rig.port,
                                               "timeout": waits.REPLY_TIMEOUT})
    report = rig.join(waits.JOIN)
    assert np.array_equal(got, ref)
    assert report.steps == 500 and rig.command == 0.0


@pytest.mark.parametrize("args, code, words", [
    (["--port", "0", "--wait", "0.3", "--fast"], 0, "no controller within 0.3 s"),
    (["--port", "0", "--wait", "0.3", "--fast", "--key-file", "{key}"], 0, "HMAC key"),
    (["--host", "10.0.0.1", "--wait", "0.3"], 2, "pre-shared key (sea-fmu rig --key-file)"),
    (["--host", "192.0.2.1", "--port", "0", "--wait", "0.3", "--key-file", "{key}"], 2,
     "cannot bind udp://192.0.2.1:0"),
    (["--port", "0", "--wait", "0.3", "--key-file", "{loose}"], 2, "accessible by other users"),
    (["--port", "0", "--wait", "0.3", "--key-file", "{missing}"], 2, "No such file"),
    (["--port", "0", "--wait", "0.3", "--timeout", "0"], 2, "timeout"),
])
def test_rig_command(tmp_path, args, code, words):
    typer = pytest.importorskip("typer")
    from typer.testing import CliRunner

    from sea_fmu.cli.rig import rig

    files = {"key": str(write_key(tmp_path / "rig.key")),
             "loose": str(write_key(tmp_path / "loose.key", mode=0o666)),
             "missing": str(tmp_path / "missing.key")}
    app = typer.Typer()
    app.command()(rig)
    app.command("noop")(lambda: None)  # two commands: "rig" is then a subcommand
    result = CliRunner().invoke(app, ["rig", *(a.format(**files) for a in args)])
    assert result.exit_code == code, result.output
    assert words in result.output


def test_scenario_file_swaps_the_plant_for_the_bridge(tmp_path):
    """The user's path: take scenarios/custom_plant.yaml, change the plant's ``fmu:`` to
    the bridge (and give it the rig's port), run both with sea_fmu.cosim.runner: same CSV."""
    import yaml

    from sea_fmu.cosim.runner import run

    doc = yaml.safe_load((ROOT / "scenarios" / "custom_plant.yaml").read_text())
    plant = doc["instances"]["plant"]
    rig = rig_for(SeaPlantModel(noise_variance=plant["parameters"]["noise_variance"],
                                seed=plant["parameters"]["seed"]))
    plant["fmu"] = "SeaPlantBridge"
    plant["parameters"].update(host=LOOPBACK, port=rig.port, timeout=waits.REPLY_TIMEOUT)
    swapped = tmp_path / "custom_plant_rig.yaml"
    swapped.write_text(yaml.safe_dump(doc))
    got = run(swapped, stop_time=0.3, write=False, progress=False)
    rig.join(waits.JOIN)
    ref = run(ROOT / "scenarios" / "custom_plant.yaml", stop_time=0.3, write=False,
              progress=False)
    a, b = ref["default"].data, got["default"].data
    assert a.dtype.names == b.dtype.names
    for col in a.dtype.names:
        assert np.array_equal(a[col], b[col]), col
