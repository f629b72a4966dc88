"""The portable C of the HIL link (sea_fmu/hil/c) and the C rig (``sea-fmu rig --native``).

* SHA-256 and HMAC-SHA256 against the published vectors: FIPS 180-4's examples
  (NIST "SHA256.pdf": "abc", the 448-bit message, one million 'a') and RFC 4231's
  test cases 1-7 (case 5 truncated to 128 bits as the RFC prints it), through a
  small C driver (tests/c_hil/hil_driver.c) compiled with ``-std=c99 -pedantic
  -Wall -Wextra -Werror``.
* The protocol v2 packets: the same fields give the same bytes in C and in
  sea_fmu/hil/protocol.py, each decodes the other's, and malformed datagrams are
  refused alike (same class, same message).
* The C rig against the pythonfmu bridge: a scenario run through ``sea-fmu run``
  with the bridge against ``sea-fmu rig --native`` and against ``sea-fmu rig``.
  Tolerance: *bit for bit against the plant each rig serves*. The C rig serves the
  native plant code (sea_plant_model.c, the native SeaPlant FMU's), the Python rig
  the Python SeaPlantModel, and those two implementations are not bit-identical
  (their RK4 chunk maps round differently: test_native compares them at rtol 1e-12;
  measured here 2.8e-16 rad/s on a 5 rad/s command) and draw sensor noise from
  different generators (sea_plant_model.h). So the bridged run against the C rig
  equals the scenario with the native SeaPlant FMU bit for bit, the one against
  the Python rig equals it with the pythonfmu SeaPlant bit for bit, and the two
  bridged runs agree within 1e-9 of each column's range with the noise off.
* The attacks of tests/hil/test_hil.py against the C rig: datagrams from another socket
  or process, foreign session ids, replays, out-of-window sequence numbers, bad or
  missing tags, truncated and oversized datagrams, bad t or h, the watchdog.

Waits: :mod:`waits` (generous where the wait is a safety net, certain events where a
miss or a watchdog is what is tested). The C rig is a subprocess; its report is the
JSON file it writes when its session ends.
"""

from __future__ import annotations

import contextlib
import csv
import math
import os
import random
import secrets
import shutil
import signal
import socket
import struct
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest
import waits
import yaml
from test_hil import ATTACKS as HIL_ATTACKS
from test_hil import nothing_received, raw_step

from sea_fmu.hil import protocol as hil
from sea_fmu.hil.bridge import BridgeClient
from sea_fmu.hil.native_rig import C_DIR, NativeRig, rig_program
from sea_fmu.hil.protocol import (
    FLAG_HELLO,
    FLAG_STOP,
    REPLY_VALUES,
    STATUS_BAD_INPUT,
    STATUS_NOT_STEPPED,
    STATUS_STOPPED,
    AuthenticationError,
    BridgeTimeoutError,
    ProtocolError,
    Reply,
    Request,
    RigStoppedError,
)
from sea_fmu.hil.rig import MAX_LOG, rig_plant

ROOT = Path(__file__).resolve().parents[2]
H = 1e-3
LOOPBACK = "127.0.0.1"
CFLAGS = ["-std=c99", "-pedantic", "-Wall", "-Wextra", "-Werror"]

pytestmark = pytest.mark.skipif(os.name != "posix" or shutil.which(os.environ.get("CC", "cc"))
                                is None, reason="needs a POSIX system with a C compiler")
pytestmark = [pytestmark, pytest.mark.hil, pytest.mark.slow]


# ----------------------------------------------------------------------------- the driver
class Driver:
    """tests/c_hil/hil_driver.c, compiled once; one command line in, one answer line out."""

    def __init__(self, exe: Path):
        self.proc = subprocess.Popen([str(exe)], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     text=True)

    def ask(self, *words) -> str:
        self.proc.stdin.write(" ".join(map(str, words)) + "\n")
        self.proc.stdin.flush()
        return self.proc.stdout.readline().strip()

    def close(self):
        self.proc.stdin.close()
        self.proc.wait(waits.SUBPROCESS)


def compile_c(sources, out: Path, extra=()) -> Path:
    cc = os.environ.get("CC", "cc").split()
    cmd = [*cc, *CFLAGS, *extra, "-I", str(C_DIR), *map(str, sources), "-o", str(out), "-lm"]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=waits.SUBPROCESS)
    assert proc.returncode == 0, proc.stderr
    return out


@pytest.fixture(scope="module")
def driver(tmp_path_factory):
    exe = compile_c([ROOT / "tests" / "c_hil" / "hil_driver.c", C_DIR / "sha256.c",
                     C_DIR / "hil_protocol.c", C_DIR / "sea_rig.c"],
                    tmp_path_factory.mktemp("drv") / "hil_driver")
    d = Driver(exe)
    yield d
    d.close()


def hx(data: bytes) -> str:
    return data.hex() or "-"


def bits(x: float) -> str:
    return struct.pack("<d", x)[::-1].hex()


def unbits(text: str) -> float:
    return struct.unpack("<d", bytes.fromhex(text)[::-1])[0]


def test_every_c_file_is_strict_c99_clean(tmp_path):
    """The library, the POSIX rig (with the plant model) and the driver compile with
    -std=c99 -pedantic -Wall -Wextra -Werror (the POSIX rig with _POSIX_C_SOURCE)."""
    model = ROOT / "sea_fmu" / "fmu" / "c" / "model"
    sources = sorted(C_DIR.glob("*.c"))
    assert {p.name for p in sources} == {"sha256.c", "hil_protocol.c", "sea_rig.c",
                                         "rig_posix.c"}
    compile_c([*sources, model / "sea_plant_model.c"], tmp_path / "rig",
              ["-O2", "-D_POSIX_C_SOURCE=200809L", "-I", str(model)])
    for lib in ("sha256.c", "hil_protocol.c", "sea_rig.c"):  # no POSIX needed
        compile_c([C_DIR / lib], tmp_path / f"{lib}.o", ["-c"])


# ----------------------------------------------------------------------------- SHA-256, HMAC
# FIPS 180-4 / NIST CSRC "SHA256.pdf" example values
FIPS = [
    ("abc", b"abc", "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"),
    ("448-bit", b"abcdbcdecdefdefgefghfghighijhijkijkljklmklmnlmnomnopnopq",
     "248d6a61d20638b8e5c026930c3e6039a33ce45964ff2167f6ecedd419db06c1"),
    ("empty", b"", "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855"),
]
MILLION_A = "cdc76e5c9914fb9281a1c7e284d73e67f1809a48a497200e046d39ccc7112cd0"

# RFC 4231 section 4, HMAC-SHA-256 (case 5: the RFC gives the first 128 bits)
RFC4231 = [
    (1, b"\x0b" * 20, b"Hi There",
     "b0344c61d8db38535ca8afceaf0bf12b881dc200c9833da726e9376c2e32cff7"),
    (2, b"Jefe", b"what do ya want for nothing?",
     "5bdcc146bf60754e6a042426089575c75a003f089d2739839dec58b964ec3843"),
    (3, b"\xaa" * 20, b"\xdd" * 50,
     "773ea91e36800e46854db8ebd09181a72959098b3ef8c122d9635514ced565fe"),
    (4, bytes(range(1, 26)), b"\xcd" * 50,
     "82558a389a443c0ea4cc819899f2083a85f0faa3e578f8077a2e3ff46729665b"),
    (5, b"\x0c" * 20, b"Test With Truncation", "a3b6167473100ee06e0c796c2955552b"),
    (6, b"\xaa" * 131, b"Test Using Larger Than Block-Size Key - Hash Key First",
     "60e431591ee0b67f0d8a26aacbf5b77f8e0bc6213728c5140546040f0ee37f54"),
    (7, b"\xaa" * 131, b"This is a test using a larger than block-size key and a larger "
     b"than block-size data. The key needs to be hashed before being used by the HMAC "
     b"algorithm.", "9b09ffa71b942fcb27635fbcd5b0e944bfdc63644f0713938a7f51535c3a35e2"),
]


@pytest.mark.parametrize("name, message, digest", FIPS, ids=[f[0] for f in FIPS])
def test_sha256_fips_180_4_examples(driver, name, message, digest):
    assert driver.ask("sha", hx(message)) == digest


def test_sha256_of_one_million_a(driver):
    assert driver.ask("sharep", "61", 10**6) == MILLION_A


@pytest.mark.parametrize("case, key, data, mac", RFC4231, ids=[f"rfc4231-{c[0]}"
                                                               for c in RFC4231])
def test_hmac_sha256_rfc_4231(driver, case, key, data, mac):
    assert driver.ask("hmac", hx(key), hx(data)).startswith(mac)


def test_sha256_and_hmac_agree_with_python_on_every_length_around_the_blocks(driver):
    """Lengths 0..200 (every padding case: 55, 56, 63, 64 ...) and keys of 1..140 bytes."""
    import hashlib
    import hmac

    rng = random.Random(4231)
    for n in range(201):
        msg = rng.randbytes(n)
        assert driver.ask("sha", hx(msg)) == hashlib.sha256(msg).hexdigest(), n
        key = rng.randbytes(1 + n % 140)
        assert driver.ask("hmac", hx(key), hx(msg)) == hmac.new(key, msg, "sha256").hexdigest()


# ----------------------------------------------------------------------------- packets
KEYS = [None, b"k" * 16, secrets.token_bytes(4096)]
REQUESTS = [
    Request(0, FLAG_HELLO, 0.0, 0.0, 0.0, session=2**64 - 1),
    Request(1, 0, 0.001, 1e-3, -50.0, 0.25, -1.5, session=12345),
    Request(2**32 - 1, FLAG_STOP, 1e9, 0.0, 0.0, -0.0, 5e-324, session=1),
    Request(7, 0, math.inf, -math.inf, math.nan, 1.7976931348623157e308, -2.2e-308, 2**63),
]


def c_request(driver, req: Request, key) -> bytes:
    return bytes.fromhex(driver.ask("ereq", hx(key or b""), req.seq, req.flags, req.session,
                                    *map(bits, (req.t, req.h, req.omega_d, req.phi_L_in,
                                                req.tau_h))))


def c_reply(driver, rep: Reply, key) -> bytes:
    return bytes.fromhex(driver.ask("erep", hx(key or b""), rep.seq, rep.session, rep.nonce,
                                    bits(rep.t), *(bits(rep.values[k]) for k in REPLY_VALUES),
                                    rep.status))


def fields(values) -> list:
    """Floats by their bits (NaN == NaN), the rest as is."""
    return [bits(v) if isinstance(v, float) else v for v in values]


def c_decoded_request(driver, data: bytes, key):
    words = driver.ask("dreq", hx(key or b""), hx(data)).split(" ", 2)
    if words[0] == "err":
        return int(words[1]), words[2]
    ok, seq, flags, session, *vals = driver.ask("dreq", hx(key or b""), hx(data)).split()
    return Request(int(seq), int(flags), *map(unbits, vals), session=int(session))


def c_decoded_reply(driver, data: bytes, key):
    words = driver.ask("drep", hx(key or b""), hx(data)).split()
    if words[0] == "err":
        return int(words[1]), " ".join(words[2:])
    _, seq, session, nonce, t, *vals, status = words
    return Reply(int(seq), unbits(t), dict(zip(REPLY_VALUES, map(unbits, vals), strict=True)),
                 int(status), int(session), int(nonce))


@pytest.mark.parametrize("req", REQUESTS)
@pytest.mark.parametrize("key", KEYS, ids=["no-key", "key-16", "key-4096"])
def test_request_bytes_are_those_of_protocol_py_and_decode_both_ways(driver, req, key):
    ours = c_request(driver, req, key)
    assert ours == hil.encode_request(req, key)
    back = hil.decode_request(ours, key)
    assert fields(vars(back).values()) == fields(vars(req).values())
    got = c_decoded_request(driver, hil.encode_request(req, key), key)
    assert fields(vars(got).values()) == fields(vars(req).values())


REPLIES = [
    Reply(0, 0.0, dict.fromkeys(REPLY_VALUES, 0.0), 0, session=2**64 - 1, nonce=2**64 - 2),
    Reply(12345, 0.125, {k: (i + 1) * math.pi * 10.0**-i for i, k in enumerate(REPLY_VALUES)},
          STATUS_STOPPED | STATUS_NOT_STEPPED, session=2**63 + 5, nonce=7),
    Reply(2**32 - 1, -0.0, dict(zip(REPLY_VALUES, (math.nan, math.inf, -math.inf, 5e-324,
                                                   -0.0, 1e308, -1e-300), strict=True)),
          2**32 - 1, session=1, nonce=0),
]


@pytest.mark.parametrize("rep", REPLIES)
@pytest.mark.parametrize("key", KEYS, ids=["no-key", "key-16", "key-4096"])
def test_reply_bytes_are_those_of_protocol_py_and_decode_both_ways(driver, rep, key):
    ours = c_reply(driver, rep, key)
    assert ours == hil.encode_reply(rep, key)

    def flat(r):
        return fields([r.seq, r.t, *r.values.values(), r.status, r.session, r.nonce])

    assert flat(hil.decode_reply(ours, key)) == flat(rep)
    assert flat(c_decoded_reply(driver, hil.encode_reply(rep, key), key)) == flat(rep)


def test_random_fields_give_the_same_bytes_in_c_and_python(driver):
    rng = random.Random(2)
    for i in range(300):
        key = rng.choice([None, rng.randbytes(rng.randint(16, 200))])
        raw = [struct.unpack("<d", rng.randbytes(8))[0] for _ in range(8)]  # any bits
        req = Request(rng.getrandbits(32), rng.choice([0, 1, 2]), *raw[:5],
                      session=rng.getrandbits(64))
        assert c_request(driver, req, key) == hil.encode_request(req, key), i
        rep = Reply(rng.getrandbits(32), raw[5], dict(zip(REPLY_VALUES, [
            struct.unpack("<d", rng.randbytes(8))[0] for _ in REPLY_VALUES], strict=True)),
            rng.getrandbits(32), rng.getrandbits(64), rng.getrandbits(64))
        assert c_reply(driver, rep, key) == hil.encode_reply(rep, key), i


def _malformed():
    k16 = b"a" * 16
    body = hil.REQUEST.pack(1, 2, 0, 0, 0, 0, 0, 0, 0)
    return [
        (b"", None), (b"\x00" * 5, None), (b"\x00" * 5, k16), (b"\x00" * 47, None),
        (hil.REQUEST.pack(1, 9, 0, 0, 0, 0, 0, 0, 0), None),
        (hil.REQUEST_V1.pack(0, 1, FLAG_HELLO, 0, 0, 0, 0, 0), None),
        (hil.REQUEST.pack(1, 2, 3, 0, 0, 0, 0, 0, 0), None),
        (hil.REQUEST.pack(1, 2, 0x8000, 0, 0, 0, 0, 0, 0), None),
        (body + b"x", None), (body + b"x", k16), (body * 3, None),
        (hil.encode_request(Request(1, 0, 0, H, 0), k16), None),
        (hil.encode_request(Request(1, 0, 0, H, 0)), k16),
        (hil.encode_request(Request(1, 0, 0, H, 0), b"b" * 16), k16),
        (hil.encode_request(Request(1, 0, 0, H, 0), k16)[:-1] + b"\x00", k16),
        (hil.encode_reply(Reply(1, 0, dict.fromkeys(REPLY_VALUES, 0.0))), None),
    ]


@pytest.mark.parametrize("data, key", _malformed())
def test_malformed_requests_are_refused_alike_with_the_same_words(driver, data, key):
    try:
        hil.decode_request(data, key)
    except AuthenticationError as exc:
        expected = (2, str(exc))
    except ProtocolError as exc:
        expected = (1, str(exc))
    assert c_decoded_request(driver, data, key) == expected


@pytest.mark.parametrize("byte", [0, 4, 8, 30, 55, 56, 71])
def test_any_altered_byte_of_a_keyed_request_fails_in_c(driver, byte):
    key = b"s" * 32
    data = bytearray(hil.encode_request(Request(4, 0, 0.004, H, 2.0, session=99), key))
    data[byte] ^= 0x01
    code, _ = c_decoded_request(driver, bytes(data), key)
    assert code in (1, 2)  # the tag, or the version field if byte 4..5


def test_the_c_rigs_messages_print_floats_as_python_repr(driver):
    """sea_rig_repr, used in the rig's messages ("t = 0.001 s", "h = 1e+12 s"): Python's
    repr of every double tried (round numbers, both notations and their edges, random
    bits, non-finite)."""
    rng = random.Random(5)
    values = [0.0, -0.0, 1.0, 0.1, 1e-3, 1e-4, 1e-5, 1.5e-5, 5000.0, 1e12, 1e15, 1e16,
              123456789012345.6, 9999999999999998.0, 1e22, 5e-324, 2.2250738585072014e-308,
              1.7976931348623157e308, math.pi, -2.5, 0.30000000000000004, math.inf,
              -math.inf, math.nan, hil.H_MAX * (1 + 1e-15)]
    values += [struct.unpack("<d", rng.randbytes(8))[0] for _ in range(300)]
    values += [rng.randint(0, 10**6) * 10.0**rng.randint(-8, 20) for _ in range(300)]
    for x in values:
        assert driver.ask("repr", bits(x)) == repr(x), x


# ----------------------------------------------------------------------------- the C rig
def native_rig(values=None, **settings) -> NativeRig:
    """A started C rig whose watchdog is not what the test checks (see waits)."""
    settings.setdefault("timeout", waits.RIG_WATCHDOG)
    settings.setdefault("wait", waits.RIG_FIRST_HELLO)
    return NativeRig(rig_plant(values), start_timeout=waits.SUBPROCESS, **settings)


@pytest.fixture(scope="module", autouse=True)
def program():
    return rig_program()  # compiled (or found in the cache) once, before any timing


def client_for(rig, **kw) -> BridgeClient:
    kw.setdefault("timeout", waits.REPLY_TIMEOUT)
    return BridgeClient(LOOPBACK, rig.port, **kw)


def reference_run(n: int) -> list[Reply]:
    with native_rig() as rig, client_for(rig) as client:
        client.hello()
        out = [client.exchange(k * H, H, 5.0 * math.sin(k)) for k in range(n)]
        client.stop()
        rig.join(waits.JOIN)
    return out


@pytest.fixture(scope="module")
def reference():
    return reference_run(10)


ATTACKS = {
    **HIL_ATTACKS,  # tests/hil/test_hil.py's, and three more
    "step with a wrong session id": (
        False, lambda c: Request(c._seq + 1, 0, 0.005, H, -50.0, session=c.session ^ 2**63),
        "wrong_session"),
    "truncated datagram": (False, lambda c: hil.encode_request(
        Request(c._seq + 1, FLAG_STOP, 0, 0, 0, session=c.session))[:40], "bad"),
    "oversized datagram": (True, lambda c: b"\x00\x00\x00\x00\x02\x00" + b"\xff" * 3000, "bad"),
}


@pytest.mark.parametrize("name", list(ATTACKS))
def test_attack_on_the_c_rig_is_dropped_counted_and_the_session_goes_on(reference, name):
    """Mid-session, one datagram from an intruder (or a forged one from the bridge's own
    port): no reply, no reset, no stop, no step; the replies are those of the run without
    it, bit for bit."""
    foreign, make, counter = ATTACKS[name]
    n = len(reference)
    intruder = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    intruder.bind((LOOPBACK, 0))
    with native_rig() as rig, client_for(rig) as client:
        client.hello()
        got = [client.exchange(k * H, H, 5.0 * math.sin(k)) for k in range(5)]
        data = make(client)
        data = data if isinstance(data, bytes) else hil.encode_request(data)
        if foreign:
            intruder.sendto(data, (LOOPBACK, rig.port))
        else:
            client._sock.send(data)
        got += [client.exchange(k * H, H, 5.0 * math.sin(k)) for k in range(5, n)]
        client.stop()
        report = rig.join(waits.JOIN)
    assert [r.values for r in got] == [r.values for r in reference]
    assert getattr(report, counter) == 1 == report.rejected
    assert report.refused_hellos == (name == "foreign HELLO")
    assert report.steps == n and "controller sent STOP" in report.reason and report.stopped
    assert rig.command == 0.0
    assert client.stats.rejected == 0 and client.stats.late == 0
    assert nothing_received(intruder)
    intruder.close()


def test_a_replayed_step_gets_the_stored_reply_and_does_not_step():
    with native_rig() as rig, client_for(rig) as client:
        client.hello()
        client.exchange(0.0, H, 3.0)
        seq = raw_step(client, t=H, omega_d=3.0)
        client._sock.settimeout(waits.REPLY_TIMEOUT)
        first = client._sock.recv(2048)
        raw_step(client, t=H, omega_d=-40.0, seq=seq)  # the same seq, other contents
        again = client._sock.recv(2048)
        assert again == first and hil.decode_reply(again).t == 2 * H
        assert client.exchange(2 * H, H, 3.0).t == 3 * H
        client.stop()
        report = rig.join(waits.JOIN)
    assert report.replays == 1 and report.steps == 3 and report.rejected == 0


def test_a_repeated_hello_gets_the_same_reply_and_a_new_nonce_restarts():
    with native_rig() as rig, client_for(rig) as client:
        first = client.hello()
        for k in range(3):
            client.exchange(k * H, H, 10.0)
        client._sock.send(hil.encode_request(Request(0, FLAG_HELLO, 0, 0, 0,
                                                     session=first.nonce)))
        client._sock.settimeout(waits.REPLY_TIMEOUT)
        again = hil.decode_reply(client._sock.recv(2048))
        assert again == first
        assert client.exchange(3 * H, H, 10.0).t == 4 * H
        second = client.hello()  # a new nonce: a new session, plant reset
        assert second.session != first.session and second.t == 0.0
        assert second.values == first.values
        client.stop()
        report = rig.join(waits.JOIN)
    assert report.steps == 4 and report.rejected == 0 and report.replays == 1
    assert "session restarted" in report.log[0]


@pytest.mark.parametrize("t, h", [(0.0, 5000.0), (0.0, 1e12), (0.0, hil.H_MAX * (1 + 1e-15)),
                                  (0.0, 0.0), (0.0, -H), (0.0, math.nan), (0.0, math.inf),
                                  (math.nan, H), (-math.inf, H)])
def test_bad_time_or_step_is_refused_without_stepping(t, h):
    with native_rig() as rig, client_for(rig) as client:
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
    assert f"h = {h!r} s is outside" in report.log[0] or \
        f"t = {t!r} s is not finite" in report.log[0]


def test_a_step_the_plant_refuses_is_answered_bad_input_and_the_session_goes_on():
    """max_substep = 5e-6 s: a 0.9 s step needs 180000 RK4 substeps, more than the plant
    allows (SEA_PLANT_MAX_SUBSTEPS = 1e5): refused, the plant untouched (as a
    ParameterError of the Python plant is, test_hil)."""
    with native_rig({"max_substep": 5e-6}) as rig, client_for(rig) as client:
        client.hello()
        client.exchange(0.0, H, 1.0)
        seq = raw_step(client, t=H, h=0.9)
        rep = client._receive(seq)
        assert rep.status == STATUS_BAD_INPUT | STATUS_NOT_STEPPED and rep.t == H
        assert client.exchange(H, H, 1.0).t == 2 * H
        client.stop()
        report = rig.join(waits.JOIN)
    assert report.steps == 2 and report.bad_input == 1 and "substeps" in report.log[0]


@pytest.mark.parametrize("rig_key, client_key, counter", [
    (b"A" * 32, b"B" * 32, "bad_tag"),
    (b"A" * 32, None, "bad_tag"),
    (None, b"A" * 32, "bad"),
])
def test_a_wrong_or_missing_key_is_dropped_and_counted(tmp_path, rig_key, client_key, counter):
    settings = {}
    if rig_key is not None:
        path = tmp_path / "rig.key"
        path.write_bytes(rig_key + b"\n")
        os.chmod(path, 0o600)
        settings = {"key_file": path, "key": hil.load_key(path)}
    with native_rig(**settings) as rig:
        # every HELLO (or its reply) is dropped for its key: three certain misses
        with client_for(rig, timeout=0.05, max_missed=3, key=client_key) as client:
            with pytest.raises(BridgeTimeoutError, match="same key"):
                client.hello()
        rig.stop()
        report = rig.join(waits.JOIN)
    assert getattr(report, counter) == 3 == report.rejected
    assert report.requests == 0 and report.steps == 0
    assert "authentication tag" in report.log[0]
    assert "interrupted (SIGINT)" in report.reason


def test_a_keyed_session_with_the_c_rig_runs(tmp_path):
    path = tmp_path / "rig.key"
    path.write_bytes(secrets.token_hex(32).encode() + b"\n")
    os.chmod(path, 0o600)
    key = hil.load_key(path)
    with native_rig(key_file=path, key=key) as rig, client_for(rig, key=key) as client:
        client.hello()
        out = [client.exchange(k * H, H, 2.0) for k in range(20)]
        client.stop()
        report = rig.join(waits.JOIN)
    assert all(r is not None for r in out) and report.steps == 20 and report.bad_tag == 0


def test_garbage_and_version_1_datagrams_are_dropped_and_logged_boundedly():
    sender = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    with native_rig() as rig:
        sender.sendto(hil.REQUEST_V1.pack(0, 1, FLAG_HELLO, 0, 0, 0, 0, 0), (LOOPBACK, rig.port))
        for size in range(MAX_LOG + 10):
            sender.sendto(bytes([0xA5]) * size, (LOOPBACK, rig.port))
        with client_for(rig) as client:
            client.hello()  # served after the flood: the datagrams are handled in order
            client.stop()
        report = rig.join(waits.JOIN)
    assert report.bad == 1 + MAX_LOG + 10 and report.errors == 0
    assert "version 1 is no longer served" in report.log[0]
    assert len(report.log) == MAX_LOG + 1 and "not kept" in report.log[-1]
    assert nothing_received(sender)
    sender.close()


INTRUDER = r"""
import json, select, socket, sys
from sea_fmu.hil.protocol import FLAG_HELLO, FLAG_STOP, REQUEST_V1, Request, encode_request
rig = ("127.0.0.1", int(sys.argv[1]))
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
s.bind(("127.0.0.1", 0))
for req in (Request(0, FLAG_HELLO, 0.0, 0.0, 0.0, session=42),
            Request(1, FLAG_STOP, 0.0, 0.0, 0.0, session=int(sys.argv[2])),
            Request(2**31, 0, 0.5, 1e-3, 50.0, session=int(sys.argv[2])),
            Request(1, 0, 0.5, 1e12, 50.0)):
    s.sendto(encode_request(req), rig)
s.sendto(REQUEST_V1.pack(0, 1, FLAG_HELLO, 0.0, 0.0, 0.0, 0.0, 0.0), rig)
print("sent", flush=True)
got = []
while True:   # listen until the test closes our stdin (bounded: 30 s)
    ready, _, _ = select.select([s, sys.stdin], [], [], 30.0)
    if not ready or sys.stdin in ready:
        break
    got.append(len(s.recv(2048)))
print(json.dumps(got), flush=True)
"""


def test_another_process_cannot_take_over_stop_or_steer_the_c_rig(reference):
    """Another process (with the session id, which travels in clear) sends a HELLO, a STOP,
    a far-ahead step, a huge-h step and a version-1 HELLO mid-session: all dropped and
    counted, it receives nothing, and the session's replies are unchanged."""
    import json

    n = len(reference)
    with native_rig() as rig, client_for(rig) as client:
        client.hello()
        got = [client.exchange(k * H, H, 5.0 * math.sin(k)) for k in range(5)]
        proc = subprocess.Popen([sys.executable, "-c", INTRUDER, str(rig.port),
                                 str(client.session)], stdin=subprocess.PIPE,
                                stdout=subprocess.PIPE, text=True)
        assert proc.stdout.readline().strip() == "sent"
        got += [client.exchange(k * H, H, 5.0 * math.sin(k)) for k in range(5, n)]
        out, _ = proc.communicate("", timeout=waits.SUBPROCESS)
        client.stop()
        report = rig.join(waits.JOIN)
    assert [r.values for r in got] == [r.values for r in reference]
    assert json.loads(out.splitlines()[-1]) == []
    assert report.foreign == 4 and report.refused_hellos == 1 and report.bad == 1
    assert report.steps == n and "controller sent STOP" in report.reason


def test_the_c_rig_stops_safely_when_the_controller_goes_silent():
    with native_rig(timeout=waits.WATCHDOG_FIRES) as rig, client_for(rig) as client:
        client.hello()
        for k in range(20):
            client.exchange(k * H, H, 5.0)
        report = rig.join(waits.JOIN)  # the controller is now silent: the rig ends
    assert report.stopped and "controller silent for" in report.reason and report.steps == 20
    assert rig.command == 0.0 and rig.proc.returncode == 0


def test_foreign_datagrams_do_not_keep_the_c_rig_watchdog_alive():
    intruder = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    with native_rig(timeout=waits.WATCHDOG_FIRES) as rig, client_for(rig) as client:
        client.hello()
        client.exchange(0.0, H, 4.0)
        sent = 0
        while rig.proc.poll() is None and sent < 10**6:  # the controller is silent
            sent += 1
            intruder.sendto(hil.encode_request(Request(sent + 1, 0, H, H, 4.0,
                                                       session=client.session)),
                            (LOOPBACK, rig.port))
            waits.until(lambda: rig.proc.poll() is not None, limit=0.01)
        report = rig.join(waits.JOIN)
    intruder.close()
    assert report.stopped and "silent" in report.reason and rig.command == 0.0
    assert report.steps == 1 and report.foreign >= 1


def test_the_c_rig_answers_stopped_after_max_steps():
    with native_rig(max_steps=5) as rig, client_for(rig) as client:
        client.hello()
        for k in range(5):
            client.exchange(k * H, H, 1.0)
        with pytest.raises(RigStoppedError, match="stopped safely"):
            client.exchange(5 * H, H, 1.0)
        report = rig.join(waits.JOIN)
    assert report.steps == 5 and rig.command == 0.0 and "max_steps = 5" in report.reason


def test_dropped_replies_are_counted_and_tolerated():
    n, every = 30, 10
    with native_rig(drop_every=every) as rig, \
            client_for(rig, timeout=waits.MISS_TIMEOUT, max_missed=3) as client:
        client.hello()
        out = [client.exchange(k * H, H, 1.0) for k in range(n)]
        client.stop()
        report = rig.join(waits.JOIN)
    assert report.dropped == n // every == client.stats.missed == sum(r is None for r in out)
    assert report.steps == n


def test_late_replies_are_counted_and_discarded():
    """The test mode --reply-delay as test_hil's: timeout T < delay = 1.5 T < 2 T, so two
    certain misses whose replies arrive during the next step's wait (counted late)."""
    timeout = waits.MISS_TIMEOUT
    with native_rig(reply_delay_every=10, reply_delay=1.5 * timeout) as rig, \
            client_for(rig, timeout=timeout, max_missed=3) as client:
        client.hello()
        replies = [client.exchange(k * H, H, 1.0) for k in range(25)]
        client.stop()
        report = rig.join(waits.JOIN)
    assert sum(r is None for r in replies) == 2 == client.stats.missed == report.delayed
    assert client.stats.late == 2 and client.stats.lost == 0 and client.stats.rejected == 0
    assert all(r.seq == k + 1 for k, r in enumerate(replies) if r is not None)


def test_a_real_time_session_runs_and_paces_without_time_gaps():
    """realtime: each reply at its wall-clock instant t + h; what is checked is the run
    (every reply, no time gap), not the lateness (overruns depend on the machine)."""
    n = 50
    with native_rig(realtime=True) as rig, client_for(rig) as client:
        client.hello()
        out = [client.exchange(k * H, H, 2.0) for k in range(n)]
        client.stop()
        report = rig.join(waits.JOIN)
    assert [r.t for r in out] == [k * H + H for k in range(n)]  # t + h, as the rig adds
    assert report.steps == n and report.time_gaps == 0 and report.overruns <= n


def test_sessions_follow_one_another_each_from_rest():
    """Session rule 8: after a STOP the C rig is free; the next HELLO (another socket)
    opens a session from rest whose replies equal the first's bit for bit."""
    with native_rig({"noise_variance": 0.01, "seed": 3}, sessions=2) as rig:
        runs = []
        for _ in range(2):
            with client_for(rig) as client:
                first = client.hello()
                runs.append([first, *(client.exchange(k * H, H, 5.0 * math.sin(k))
                                      for k in range(20))])
                client.stop()
        report = rig.join(waits.JOIN)
    assert [r.values for r in runs[0]] == [r.values for r in runs[1]]
    assert runs[0][0].session != runs[1][0].session
    assert report.steps == 20 and "--sessions 2 served" in rig.output
    assert rig.output.count("ended: controller sent STOP") == 2


# ----------------------------------------------------------------------------- scenarios
def _records(folder: Path) -> dict[str, np.ndarray]:
    with (folder / "two_dof.csv").open() as f:
        rows = list(csv.reader(f))
    return {name: np.array([float(r[i]) for r in rows[1:]]) for i, name in enumerate(rows[0])}


def _sea_fmu(*args, **kw):
    return subprocess.Popen([sys.executable, "-m", "sea_fmu.cli", *map(str, args)], **kw)


def _run(scenario: Path, out: Path) -> dict[str, np.ndarray]:
    proc = _sea_fmu("run", scenario, "--out", out, "--stop-time", STOP, "--no-plots",
                    "--variant", "two_dof", stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                    text=True)
    text, _ = proc.communicate(timeout=waits.SUBPROCESS)
    assert proc.returncode == 0, text
    return _records(out)


def _bridged_run(tmp_path: Path, doc: dict, native: bool, name: str):
    """``sea-fmu rig [--native]`` on a free port, then the scenario through the bridge."""
    rig = _sea_fmu("rig", "--port", "0", "--fast", "--sessions", "1", "--timeout",
                   waits.RIG_WATCHDOG, "--wait", waits.RIG_FIRST_HELLO, "--seed", SEED,
                   "--noise-variance", NOISE[name],
                   *(["--native"] if native else []), stdout=subprocess.PIPE,
                   stderr=subprocess.PIPE, text=True)
    try:
        line = ""
        while "listening on udp://" not in line:
            line = rig.stdout.readline()
            assert line, rig.stderr.read()
        port = int(line.split("udp://", 1)[1].split()[0].rsplit(":", 1)[1])
        plant = doc["instances"]["plant"]
        plant["fmu"] = "SeaPlantBridge"
        plant["parameters"] = {"host": LOOPBACK, "port": port, "timeout": waits.REPLY_TIMEOUT}
        path = tmp_path / f"{name}_{'c' if native else 'py'}.yaml"
        path.write_text(yaml.safe_dump(doc))
        got = _run(path, tmp_path / path.stem)
        out, err = rig.communicate(timeout=waits.SUBPROCESS)  # ends at the bridge's STOP
    finally:
        if rig.poll() is None:
            rig.kill()
            rig.communicate()
    assert rig.returncode == 0, err
    assert f"ended: controller sent STOP at t = {STOP} s; {int(round(float(STOP) / H))} steps" \
        in out and "--sessions 1 served" in out
    return got


STOP = "0.5"
SEED = 1
NOISE = {"clean": "0", "fig9-noise": "0.01"}


@pytest.mark.parametrize("name", list(NOISE))
def test_bridged_scenario_against_both_rigs_matches_each_rigs_plant_bit_for_bit(tmp_path,
                                                                                 name):
    """scenarios/load_fixed_sine.yaml (Fig. 9, two_dof, 0.5 s), plant parameters of the
    rigs; `sea-fmu run` with the pythonfmu bridge against `sea-fmu rig --native` gives the
    record of the scenario with the native SeaPlant FMU, bit for bit; against `sea-fmu
    rig` that of the pythonfmu SeaPlant, bit for bit; with the noise off the two bridged
    records agree within 1e-9 of each column's range (two implementations of the plant)."""
    doc = yaml.safe_load((ROOT / "scenarios" / "load_fixed_sine.yaml").read_text())
    doc["instances"]["plant"]["parameters"] = {"load_mode": 0, "seed": SEED,
                                               "noise_variance": float(NOISE[name])}
    refs = {}
    for native in (True, False):
        ref = yaml.safe_load(yaml.safe_dump(doc))
        ref["instances"]["plant"]["native"] = native
        path = tmp_path / f"ref_{name}_{native}.yaml"
        path.write_text(yaml.safe_dump(ref))
        refs[native] = _run(path, tmp_path / path.stem)
    got_c = _bridged_run(tmp_path, yaml.safe_load(yaml.safe_dump(doc)), True, name)
    got_py = _bridged_run(tmp_path, yaml.safe_load(yaml.safe_dump(doc)), False, name)
    assert list(got_c) == list(refs[True]) == list(got_py)
    for col in got_c:
        assert np.array_equal(got_c[col], refs[True][col]), col
        assert np.array_equal(got_py[col], refs[False][col]), col
    assert np.abs(got_c["plant.tau_L"]).max() > 0.02  # the loop tracked the 0.033 N.m sine
    if name == "clean":
        for col in got_c:
            span = np.ptp(got_py[col]) or 1.0
            assert np.abs(got_c[col] - got_py[col]).max() <= 1e-9 * span, col


# ----------------------------------------------------------------------------- the command
@pytest.mark.parametrize("args, code, words", [
    (["--port", "0", "--wait", "0.3", "--fast"], 0, "no controller within 0.3 s"),
    (["--port", "0", "--wait", "0.3", "--fast", "--key-file", "{key}"], 0, "HMAC key"),
    (["--port", "0", "--wait", "0.3", "--set", "J_A=9e-4", "--delay", "0.001"], 0,
     "J_A=0.0009, T_d=0.001"),
    (["--host", "10.0.0.1", "--wait", "0.3"], 2, "pre-shared key (sea-fmu rig --key-file)"),
    (["--port", "0", "--wait", "0.3", "--key-file", "{loose}"], 2, "accessible by other users"),
    (["--port", "0", "--wait", "0.3", "--timeout", "0"], 2, "timeout"),
    (["--port", "0", "--wait", "0.3", "--set", "J_A=-1"], 2, "J_A"),
    (["--port", "0", "--wait", "0.3", "--set", "nope=1"], 2, "not a parameter of SeaPlant"),
])
def test_rig_native_command(tmp_path, args, code, words):
    files = {"key": tmp_path / "rig.key", "loose": tmp_path / "loose.key"}
    for path, mode in ((files["key"], 0o600), (files["loose"], 0o666)):
        path.write_bytes(secrets.token_hex(32).encode() + b"\n")
        os.chmod(path, mode)
    proc = _sea_fmu("rig", "--native", *(a.format(**files) for a in args),
                    stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    out, err = proc.communicate(timeout=waits.SUBPROCESS)
    assert proc.returncode == code, out + err
    assert words in out + err and "Traceback" not in err
    if code == 0:
        assert "native C" in out and "rig stopped" in out


class _Interrupted(Exception):
    """What a handler that raises (Python's for SIGINT, the CLI's for SIGTERM) raises; a
    KeyboardInterrupt would end pytest."""


@contextlib.contextmanager
def signalled_starts(monkeypatch, sig, inside_popen=True):
    """``subprocess.Popen`` records every process it starts (the list yielded) and, with
    ``inside_popen``, sends ``sig`` to this process before returning (Python runs the
    handler there, inside Popen); ``sig``'s handler raises :class:`_Interrupted`. Any
    process still running at the end is killed (what the old code left behind)."""
    started = []

    class Recorded(subprocess.Popen):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            started.append(self)
            if inside_popen:
                os.kill(os.getpid(), sig)

    def interrupted(signum, frame):
        raise _Interrupted(signum)

    monkeypatch.setattr(subprocess, "Popen", Recorded)
    previous = signal.signal(sig, interrupted)
    try:
        yield started
    finally:
        signal.signal(sig, previous)
        for proc in started:
            if proc.poll() is None:
                proc.kill()
                proc.wait()


@pytest.mark.parametrize("signame", ["SIGTERM", "SIGINT"])
def test_a_signal_while_the_native_rig_starts_is_passed_on_not_lost(monkeypatch, signame):
    """A SIGTERM (or Ctrl-C) that reaches ``sea-fmu rig --native`` while ``Popen`` is still
    starting the C rig (seen on a loaded machine: the rig already listening, the CLI not
    yet forwarding) is held and passed on: the rig ends and its exit code is returned. It
    used to raise out of ``Popen`` and leave the rig running with nobody to stop it (the
    test's ``communicate`` then waited 300 s for the rig's pipes)."""
    from sea_fmu.cli import rig as rig_cli

    sig = getattr(signal, signame)
    child = ("import signal, sys, time\n"
             "signal.signal(signal.SIGTERM, lambda s, f: sys.exit(3))\n"
             "signal.signal(signal.SIGINT, lambda s, f: sys.exit(3))\n"
             "time.sleep(60)\nsys.exit(9)\n")
    with signalled_starts(monkeypatch, sig) as started:
        code = rig_cli._run_native([sys.executable, "-c", child])
    assert code in (3, -sig), code  # its handler, or the signal before it set one
    assert started and started[0].returncode == code


@pytest.mark.parametrize("signame", ["SIGINT", "SIGTERM"])
@pytest.mark.parametrize("where", ["in Popen", "waiting for it to listen"])
def test_a_signal_while_a_native_rig_starts_stops_that_rig(monkeypatch, signame, where):
    """A Ctrl-C or SIGTERM while ``NativeRig`` starts the C rig (inside ``Popen``, or in the
    wait for its "listening" line) reaches the caller as the caller's handler raises it,
    and the rig is stopped, reaped and its folder removed: the signal used to raise out
    of ``__init__`` with the rig running and no object to close it."""
    sig = getattr(signal, signame)

    def first_line(self, limit):
        os.kill(os.getpid(), sig)  # a signal in the wait: its handler raises here
        pytest.fail("the signal's handler did not raise")

    if where != "in Popen":
        monkeypatch.setattr(NativeRig, "_first_line", first_line)
    folders = set(Path(tempfile.gettempdir()).glob("sea-fmu-rig-*"))
    with signalled_starts(monkeypatch, sig, inside_popen=where == "in Popen") as started:
        with pytest.raises(_Interrupted) as caught:
            native_rig(wait=waits.SUBPROCESS)
        assert len(started) == 1 and started[0].poll() is not None, "the rig was left running"
    assert caught.value.args == (sig,)
    assert set(Path(tempfile.gettempdir()).glob("sea-fmu-rig-*")) <= folders


def test_a_native_rig_that_exits_at_start_is_reported_with_its_own_words(monkeypatch):
    from sea_fmu.hil import native_rig as module

    script = "import sys; sys.stderr.write('rig_posix: cannot bind udp port\\n'); sys.exit(2)"
    real = module.rig_command

    def failing_program(*args, **kwargs):
        real(*args, **kwargs)  # the settings checked as before
        return [sys.executable, "-c", script]

    monkeypatch.setattr(module, "rig_command", failing_program)
    with pytest.raises(module.NativeRigError, match="did not start.*cannot bind udp port"):
        native_rig()


def test_rig_native_ends_at_sigterm_with_a_safe_stop():
    import signal

    proc = _sea_fmu("rig", "--native", "--port", "0", stdout=subprocess.PIPE,
                    stderr=subprocess.PIPE, text=True)
    assert "plant: SeaPlant's defaults" in proc.stdout.readline()
    assert "listening on udp://" in proc.stdout.readline()
    proc.send_signal(signal.SIGTERM)
    out, err = proc.communicate(timeout=waits.SUBPROCESS)
    assert "interrupted (SIGTERM)" in out and "command held at omega_d = 0" in out, out + err
    assert "Traceback" not in err
