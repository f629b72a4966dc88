"""Hardware-in-the-loop: the UDP protocol between the bridge and a rig.

The ``SeaPlantBridge`` FMU replaces the ``SeaPlant`` FMU by a rig (the real
actuator, or :class:`~sea_fmu.hil.rig.VirtualRig` serving
:class:`~sea_fmu.core.plant.SeaPlantModel`) that it talks to with one UDP
datagram exchange per communication step.

Protocol version 2 (current)
----------------------------
All fields little-endian, no padding (``struct`` formats below). On a link with
a pre-shared key every datagram is followed by a 16-byte tag (see
*Authentication*); without a key there is no tag.

Request, bridge -> rig, :data:`REQUEST` = ``<IHHQddddd`` (56 bytes, 72 with the tag):

====  ========  ==========  =====================================================
byte  type      field       meaning
====  ========  ==========  =====================================================
0     uint32    seq         HELLO: 0; then +1 per datagram of the session
                            (mod 2**32)
4     uint16    version     protocol version, :data:`PROTOCOL_VERSION` (2)
6     uint16    flags       0 step, :data:`FLAG_HELLO` (1), :data:`FLAG_STOP` (2);
                            any other value is malformed
8     uint64    session     HELLO: a random nonce of the bridge; otherwise the
                            session id the rig gave in its HELLO reply
16    float64   t           communication point, start of the step [s]
24    float64   h           communication step size [s], 0 < h <= :data:`H_MAX`
                            (0 with HELLO/STOP, ignored)
32    float64   omega_d     velocity command, held over [t, t + h] [rad/s]
40    float64   phi_L_in    prescribed load angle (load_mode 1) [rad]
48    float64   tau_h       human torque on the handle (load_mode 2) [N.m]
56    16 bytes  tag         keyed links only: HMAC-SHA256 of bytes 0..55
====  ========  ==========  =====================================================

Reply, rig -> bridge, :data:`REPLY` = ``<IHHQQddddddddI`` (92 bytes, 108 with the tag):

====  ========  ==========  =====================================================
byte  type      field       meaning
====  ========  ==========  =====================================================
0     uint32    seq         sequence number of the request answered
4     uint16    version     protocol version (2)
6     uint16    reserved    0
8     uint64    session     the session id (in the HELLO reply: the new one,
                            random, chosen by the rig, never 0)
16    uint64    nonce       HELLO reply: the nonce of the HELLO it answers;
                            0 otherwise
24    float64   t           time of the measurement, t + h of the request [s]
32    float64   tau_L_meas  measured spring torque [N.m]
40    float64   phi_A       winch angle [rad]
48    float64   phi_L       load angle [rad]
56    float64   omega_L     load speed [rad/s]
64    float64   tau_L       true spring torque (a real rig sends tau_L_meas) [N.m]
72    float64   omega_A     winch speed [rad/s]
80    float64   omega_cmd   command after the rig's saturation [rad/s]
88    uint32    status      0 = OK, else bits: :data:`STATUS_STOPPED` (0),
                            :data:`STATUS_REPLAY` (1), :data:`STATUS_TIME_GAP` (2),
                            :data:`STATUS_BAD_INPUT` (3), :data:`STATUS_NOT_STEPPED` (4)
92    16 bytes  tag         keyed links only: HMAC-SHA256 of bytes 0..91
====  ========  ==========  =====================================================

Status bits: *stopped* — the rig stopped safely and holds ``omega_d = 0``
(STOP, ``max_steps``, its watchdog, a failed plant step); *replay* — the
stored reply of a repeated ``seq``; *time gap* — the request's ``t`` was not
the rig's time (a request was lost), the rig stepped anyway; *bad input* —
the request was refused (``h`` out of range, a non-finite value, the plant
refused it); *not stepped* — the rig did not execute this step request (set
with *bad input* and *stopped*).

Session rules (what the rig does)
---------------------------------
1. A session is opened by a HELLO when none is open. It is bound to the peer
   (IPv4 address, UDP port) the HELLO came from and to a random 64-bit session
   id that the rig draws (:mod:`secrets`) and returns in its HELLO reply,
   together with the HELLO's nonce. The rig may reset its model; it replies
   with its current outputs without stepping.
2. Every later datagram must come from that peer and carry that session id.
   Anything else — another peer (a HELLO, a STOP or a step alike), or the
   right peer with another id — is dropped and counted, never answered, and
   never resets, steps or stops the session. A HELLO from the bound peer with
   the same nonce is a retransmission (the stored HELLO reply is sent again);
   with a new nonce it restarts the session (new id).
3. Sequence window: with ``d = (seq - last) mod 2**32``, a request with
   ``1 <= d <=`` :data:`SEQ_WINDOW` is new (a gap of lost requests then shows
   as a time gap), ``d = 0`` is answered from the stored reply (*replay*), any
   other ``seq`` (older, or far ahead) is dropped and counted.
4. ``h`` must satisfy ``0 < h <=`` :data:`H_MAX` and ``t`` must be finite, else
   the reply has *bad input* and *not stepped* and the plant is untouched.
5. STOP ends the session: ``omega_d = 0`` held, no reply.
6. Watchdog: when no new datagram of the session has been accepted for
   ``timeout`` seconds — because the controller is silent *or* because the rig
   is still busy with one request — the rig stops safely and the session ends.
   Replays do not refresh it. Pacing a reply to the wall clock does not count
   as busy.
7. Every datagram is handled inside its own error boundary: nothing a
   datagram contains ends the rig with a traceback.
8. Sessions one after another: once a session has ended (STOP, watchdog) the
   rig is free; the next HELLO, from any peer, opens a new session from rest
   (the virtual rig resets its plant and re-seeds its noise). While one is
   open, a HELLO from another peer is dropped (rule 2): a second controller
   waits, failing to start with a message, until the first one's session ends.

What the bridge checks: a reply is the one awaited only if its tag (keyed),
session id and ``seq`` match (the HELLO reply: ``seq`` 0 and the nonce);
older ``seq`` of the session are counted late, everything else is dropped
and counted. Of the reply to a step it requires no *stopped*, *time gap*,
*bad input* or *not stepped* bit and a time within :func:`reply_time_ok` of
``t + h``, else it sends STOP and fails the step. It refuses non-finite
inputs and ``h`` outside ``(0, H_MAX]`` without sending anything.

Authentication
--------------
With a pre-shared key (:func:`load_key`: a file of at least
:data:`KEY_MIN_BYTES` bytes) every datagram carries ``tag =
HMAC-SHA256(key, datagram)[:16]`` over all the bytes before it (truncated to
:data:`TAG_SIZE` = 16 bytes = 128 bits). A datagram with a missing or wrong
tag is dropped and counted by both ends before any field is acted on
(compared with :func:`hmac.compare_digest`). Request and reply differ in size,
so one cannot be taken for the other. A rig binds a non-loopback address only
with a key; the bridge likewise talks to a non-loopback rig only with a key.

Security model
--------------
The rig obeys only the controller that opened its session: datagrams from
another peer (address and port), with another 64-bit session id, or with a
sequence number outside the window are dropped and counted, never answered,
and never reset, step or stop the session; ``h`` is bounded, every datagram
is handled in its own error boundary, and a watchdog stops the rig safely
(``omega_d = 0``) whatever one request costs. Without a key this holds on
loopback only, which is the only place a rig or a bridge accepts an
unauthenticated link: there, other local processes cannot send from the
bridge's port, and the bridge's socket is connected to the rig, so the
kernel drops datagrams from any other source; the session id travels in
clear and is not a secret, so a process that can forge source addresses
(raw sockets, i.e. root) is not stopped. With a pre-shared key (``--key-file``
on the rig, ``key_file`` on the bridge; needed for any non-loopback address)
every datagram of both directions carries an HMAC-SHA256 tag (128 bits) over
all its bytes, so nobody without the key can open, steer, stop or reset a
session or forge a measurement. Not protected: confidentiality (datagrams
are in clear), availability (anyone who can reach the port can flood it, or
open a session before the controller does — the controller then fails to
start, with a message), and replay of the *last* request of a session,
which is answered from the stored reply without a second plant step (older
requests, and datagrams of earlier sessions, are dropped; replays do not
re-arm the watchdog). Integrity without a key: a datagram altered on the way
is caught only where it breaks the protocol's own fields (size, version,
flags, session id, ``seq``, the reply's time and status bits: dropped and
counted, or a failed step); a measurement or a command altered is *not*
detected and would be applied (``tests/hil/test_hil_faults.py`` shows it). That is
acceptable only on loopback, where datagrams are copied in the kernel's memory
and nothing alters them in transit; on any path that can alter datagrams (a
network, a proxy, a serial tunnel) use the key, which refuses every altered
datagram before any field is acted on. A lost or refused (altered) request
is never applied: the rig then misses that step and answers the next request
with the *time gap* bit, which fails the run. The key file must be a regular file of 16 to 4096
bytes (its trailing newline is not part of the key) that other users cannot
read or write; group access is allowed, to share a key between accounts.

Protocol version 1 (superseded, no longer served)
-------------------------------------------------
Version 1 had no session id, no tag and no sequence window: any local
process could reset, steer or stop the rig. A version 2 rig drops
version 1 datagrams (counted as malformed, logged with the version), so an
FMU built by an older sea-fmu fails to start its session; rebuild it.

Request, :data:`REQUEST_V1` = ``<IHHddddd`` (48 bytes):

====  ========  ==========  =====================================================
byte  type      field       meaning
====  ========  ==========  =====================================================
0     uint32    seq         sequence number, +1 per datagram of a session
4     uint16    version     1
6     uint16    flags       HELLO (bit 0), STOP (bit 1)
8     float64   t           communication point, start of the step [s]
16    float64   h           communication step size [s] (0 with HELLO/STOP)
24    float64   omega_d     velocity command, held over [t, t + h] [rad/s]
32    float64   phi_L_in    prescribed load angle (load_mode 1) [rad]
40    float64   tau_h       human torque on the handle (load_mode 2) [N.m]
====  ========  ==========  =====================================================

Reply, :data:`REPLY_V1` = ``<IHHddddddddI`` (76 bytes):

====  ========  ==========  =====================================================
byte  type      field       meaning
====  ========  ==========  =====================================================
0     uint32    seq         sequence number of the request answered
4     uint16    version     1
6     uint16    reserved    0
8     float64   t           time of the measurement, t + h of the request [s]
16    float64   tau_L_meas  measured spring torque [N.m]
24..  float64   ...         phi_A, phi_L, omega_L, tau_L, omega_A, omega_cmd
                            (as in version 2, bytes 40..87)
72    uint32    status      bits 0..3 as in version 2 (no *not stepped*)
====  ========  ==========  =====================================================

In version 1 a HELLO (seq 0) from anyone re-armed the rig and reset its
model; a STOP from anyone ended the session; a repeated ``seq`` was answered
from the stored reply and any ``seq`` "older" (mod 2**31) than the last was
ignored, so one far-ahead ``seq`` blocked every later request.
"""

from __future__ import annotations

import hashlib
import hmac
import ipaddress
import math
import os
import socket
import stat
import struct
from dataclasses import dataclass

from ..core.errors import SeaFmuError
from ..core.plant import OUTPUT_NAMES

__all__ = ["PROTOCOL_VERSION", "REQUEST", "REPLY", "REQUEST_V1", "REPLY_V1", "TAG_SIZE",
           "H_MAX", "SEQ_WINDOW", "KEY_MIN_BYTES", "KEY_MAX_BYTES", "Request", "Reply",
           "encode_request", "decode_request", "encode_reply", "decode_reply", "load_key",
           "check_key", "reply_time_ok", "status_text", "HilError", "ProtocolError",
           "AuthenticationError", "KeyFileError", "BridgeTimeoutError", "BridgeInputError",
           "RigStoppedError", "RigStatusError", "is_loopback", "FLAG_HELLO", "FLAG_STOP",
           "STATUS_OK", "STATUS_STOPPED", "STATUS_REPLAY", "STATUS_TIME_GAP",
           "STATUS_BAD_INPUT", "STATUS_NOT_STEPPED", "STATUS_FAILS_STEP", "REPLY_VALUES"]

PROTOCOL_VERSION = 2
#: Request datagram: seq, version, flags, session, t, h, omega_d, phi_L_in, tau_h.
REQUEST = struct.Struct("<IHHQddddd")
#: Reply datagram: seq, version, reserved, session, nonce, t, 7 plant values, status.
REPLY = struct.Struct("<IHHQQddddddddI")
#: Version 1 layouts (documentation and the test that a v2 rig drops them).
REQUEST_V1 = struct.Struct("<IHHddddd")
REPLY_V1 = struct.Struct("<IHHddddddddI")

#: Bytes of the HMAC-SHA256 tag kept (128 bits; RFC 2104 section 5 allows truncation).
TAG_SIZE = 16
#: Largest communication step a rig executes [s]. Bounds the work of one request
#: (h_max / max_substep RK4 substeps: 1e4 at the plant's default 0.1 ms) and is far
#: above any torque-loop step (the paper's is 1 ms).
H_MAX = 1.0
#: Largest forward jump of ``seq`` accepted (lost requests); see the session rules.
SEQ_WINDOW = 16
#: Key file size bounds [bytes] (after the trailing newline is removed).
KEY_MIN_BYTES = 16
KEY_MAX_BYTES = 4096
#: Tolerance of the reply time: |t_reply - (t + h)| <= REPLY_TIME_HFRAC h + REPLY_TIME_RTOL |t + h|
#: (the same as the FMUs' tolerance on a communication point).
REPLY_TIME_HFRAC = 1e-6
REPLY_TIME_RTOL = 1e-9

FLAG_HELLO = 1
FLAG_STOP = 2
STATUS_OK = 0
STATUS_STOPPED = 1
STATUS_REPLAY = 2
STATUS_TIME_GAP = 4
STATUS_BAD_INPUT = 8
STATUS_NOT_STEPPED = 16
#: Bits of a step reply that make the bridge fail the step.
STATUS_FAILS_STEP = STATUS_STOPPED | STATUS_TIME_GAP | STATUS_BAD_INPUT | STATUS_NOT_STEPPED
_STATUS_NAMES = ((STATUS_STOPPED, "stopped"), (STATUS_REPLAY, "replay"),
                 (STATUS_TIME_GAP, "time gap"), (STATUS_BAD_INPUT, "bad input"),
                 (STATUS_NOT_STEPPED, "not stepped"))

#: Plant values of a reply, in datagram order (all in :data:`~sea_fmu.core.plant.OUTPUT_NAMES`).
REPLY_VALUES = ("tau_L_meas", "phi_A", "phi_L", "omega_L", "tau_L", "omega_A", "omega_cmd")
assert set(REPLY_VALUES) == set(OUTPUT_NAMES)

_SEQ_MOD = 1 << 32
_U64 = 1 << 64


class HilError(SeaFmuError):
    """Base of the hardware-in-the-loop errors."""


class ProtocolError(HilError, ValueError):
    """A datagram is malformed (wrong size, version or flags)."""


class AuthenticationError(ProtocolError):
    """A datagram's authentication tag is missing or wrong."""


class KeyFileError(HilError, ValueError):
    """The pre-shared key file cannot be used (missing, too short, readable by others...)."""


class BridgeTimeoutError(HilError, TimeoutError):
    """The rig did not answer ``max_missed`` steps in a row; omega_d = 0 was sent."""


class BridgeInputError(HilError, ValueError):
    """A step's input cannot be sent (not finite, or ``h`` out of range); nothing was sent."""


class RigStoppedError(HilError, RuntimeError):
    """The rig reports that it stopped safely (it holds omega_d = 0)."""


class RigStatusError(HilError, RuntimeError):
    """The rig's reply to a step reports an error or has the wrong time; STOP was sent."""


@dataclass(frozen=True)
class Request:
    """A decoded request datagram (fields as in the module table, SI units)."""

    seq: int
    flags: int
    t: float
    h: float
    omega_d: float
    phi_L_in: float = 0.0
    tau_h: float = 0.0
    session: int = 0


@dataclass(frozen=True)
class Reply:
    """A decoded reply datagram; ``values`` maps :data:`REPLY_VALUES` to floats."""

    seq: int
    t: float
    values: dict[str, float]
    status: int = STATUS_OK
    session: int = 0
    nonce: int = 0


def _tag(key: bytes, body: bytes) -> bytes:
    return hmac.new(key, body, hashlib.sha256).digest()[:TAG_SIZE]


def _seal(body: bytes, key: bytes | None) -> bytes:
    return body + _tag(key, body) if key else body


def _open(data: bytes, layout: struct.Struct, key: bytes | None, what: str) -> bytes:
    """The body of ``data`` after the version, size and tag checks."""
    data = bytes(data)
    if len(data) < 8:
        raise ProtocolError(f"{what} of {len(data)} bytes, expected {layout.size}"
                            + (f" + {TAG_SIZE}" if key else ""))
    version = int.from_bytes(data[4:6], "little")
    if version != PROTOCOL_VERSION:
        old = (" (version 1 is no longer served: rebuild the SeaPlantBridge FMU with this "
               "sea-fmu)") if version == 1 else ""
        raise ProtocolError(f"{what} of protocol version {version}, expected "
                            f"{PROTOCOL_VERSION}{old}")
    n = layout.size
    if key:
        if len(data) == n:
            raise AuthenticationError(f"{what} without an authentication tag (this end has a "
                                      "key; does the other?)")
        if len(data) != n + TAG_SIZE:
            raise ProtocolError(f"{what} of {len(data)} bytes, expected {n} + {TAG_SIZE}")
        body, tag = data[:n], data[n:]
        if not hmac.compare_digest(tag, _tag(key, body)):
            raise AuthenticationError(f"{what} with a wrong authentication tag (another key, "
                                      "or altered)")
        return body
    if len(data) == n + TAG_SIZE:
        raise ProtocolError(f"{what} with an authentication tag, but this end has no key")
    if len(data) != n:
        raise ProtocolError(f"{what} of {len(data)} bytes, expected {n}")
    return data


def encode_request(req: Request, key: bytes | None = None) -> bytes:
    """Pack ``req`` as a :data:`REQUEST` datagram (tagged if ``key`` is given)."""
    return _seal(REQUEST.pack(req.seq % _SEQ_MOD, PROTOCOL_VERSION, req.flags,
                              req.session % _U64, req.t, req.h, req.omega_d, req.phi_L_in,
                              req.tau_h), key)


def decode_request(data: bytes, key: bytes | None = None) -> Request:
    """Unpack a :data:`REQUEST` datagram, checking its tag if ``key`` is given.

    Raises
    ------
    AuthenticationError
        If ``key`` is given and the tag is missing or wrong.
    ProtocolError
        If the size, the version or the flags are wrong.
    """
    seq, _, flags, session, t, h, w, p, th = REQUEST.unpack(_open(data, REQUEST, key, "request"))
    if flags not in (0, FLAG_HELLO, FLAG_STOP):
        raise ProtocolError(f"request with flags {flags:#x}: expected 0, HELLO ({FLAG_HELLO}) "
                            f"or STOP ({FLAG_STOP})")
    return Request(seq, flags, t, h, w, p, th, session)


def encode_reply(rep: Reply, key: bytes | None = None) -> bytes:
    """Pack ``rep`` as a :data:`REPLY` datagram (tagged if ``key`` is given)."""
    return _seal(REPLY.pack(rep.seq % _SEQ_MOD, PROTOCOL_VERSION, 0, rep.session % _U64,
                            rep.nonce % _U64, rep.t,
                            *(float(rep.values[k]) for k in REPLY_VALUES), rep.status), key)


def decode_reply(data: bytes, key: bytes | None = None) -> Reply:
    """Unpack a :data:`REPLY` datagram, checking its tag if ``key`` is given.

    Raises
    ------
    AuthenticationError
        If ``key`` is given and the tag is missing or wrong.
    ProtocolError
        If the size or the version is wrong.
    """
    seq, _, _, session, nonce, t, *vals, status = REPLY.unpack(_open(data, REPLY, key, "reply"))
    return Reply(seq, t, dict(zip(REPLY_VALUES, vals, strict=True)), status, session, nonce)


def status_text(status: int) -> str:
    """The names of the bits set in ``status`` ("ok" for 0), e.g. ``"stopped, not stepped"``."""
    names = [name for bit, name in _STATUS_NAMES if status & bit]
    rest = status & ~sum(bit for bit, _ in _STATUS_NAMES)
    if rest:
        names.append(f"unknown bits {rest:#x}")
    return ", ".join(names) or "ok"


def reply_time_ok(t_reply: float, t_end: float, h: float) -> bool:
    """True if a reply's time ``t_reply`` is the step's end ``t_end = t + h`` [s].

    Tolerance ``REPLY_TIME_HFRAC h + REPLY_TIME_RTOL |t_end|`` (1e-6 of the step
    plus 1e-9 relative): the virtual rig computes ``t + h`` exactly as the bridge
    does, so it is exact there; a real rig's clock may round.
    """
    return abs(t_reply - t_end) <= REPLY_TIME_HFRAC * h + REPLY_TIME_RTOL * abs(t_end)


def check_key(key) -> bytes | None:
    """``key`` as bytes (``None`` or empty: no key).

    Raises
    ------
    KeyFileError
        If it is not bytes or shorter than :data:`KEY_MIN_BYTES`.
    """
    if key is None or key == b"":
        return None
    if not isinstance(key, bytes | bytearray):
        raise KeyFileError(f"the key must be bytes, got {type(key).__name__}")
    if not KEY_MIN_BYTES <= len(key) <= KEY_MAX_BYTES:
        raise KeyFileError(f"the key has {len(key)} bytes; it needs {KEY_MIN_BYTES} to "
                           f"{KEY_MAX_BYTES}")
    return bytes(key)


def load_key(path) -> bytes:
    """Read a pre-shared key file: its bytes without the trailing newline.

    The file must be a regular file of :data:`KEY_MIN_BYTES` to
    :data:`KEY_MAX_BYTES` bytes (after a trailing ``\\n`` or ``\\r\\n`` is removed)
    and, on POSIX, not readable or writable by other users (``chmod 600`` or
    ``640``). Create one with
    ``python -c "import secrets; print(secrets.token_hex(32))" > rig.key; chmod 600 rig.key``
    and give the same file to both ends.

    Raises
    ------
    KeyFileError
        If the file cannot be read or breaks one of the rules; the message names it.
    """
    path = os.fspath(path)
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    except OSError as exc:
        raise KeyFileError(f"key file {path}: {exc.strerror or exc}") from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise KeyFileError(f"key file {path}: not a regular file")
        if os.name == "posix" and st.st_mode & 0o007:
            raise KeyFileError(f"key file {path}: accessible by other users (mode "
                               f"{stat.S_IMODE(st.st_mode):o}); chmod o-rwx {path}")
        data = os.read(fd, KEY_MAX_BYTES + 3)
    except OSError as exc:
        raise KeyFileError(f"key file {path}: {exc.strerror or exc}") from None
    finally:
        os.close(fd)
    if data.endswith(b"\r\n"):
        data = data[:-2]
    elif data.endswith(b"\n"):
        data = data[:-1]
    if not KEY_MIN_BYTES <= len(data) <= KEY_MAX_BYTES:
        raise KeyFileError(f"key file {path}: {len(data)} bytes of key, needs {KEY_MIN_BYTES} "
                           f"to {KEY_MAX_BYTES}")
    return data


def is_loopback(host: str) -> bool:
    """True if ``host`` (a name or an address) resolves to loopback addresses only."""
    try:
        infos = socket.getaddrinfo(host, None, socket.AF_INET, socket.SOCK_DGRAM)
    except OSError:
        return False
    return bool(infos) and all(ipaddress.ip_address(i[4][0]).is_loopback for i in infos)


def _check_port(port, allow_zero: bool) -> int:
    if isinstance(port, bool) or not isinstance(port, int) \
            or not (0 if allow_zero else 1) <= port <= 65535:
        low = 0 if allow_zero else 1
        raise HilError(f"port must be an integer in {low}..65535, got {port!r}")
    return port


def _check_positive(name: str, value) -> float:
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise HilError(f"{name} must be a number, got {value!r}") from None
    if not (math.isfinite(value) and value > 0.0):
        raise HilError(f"{name} must be finite and > 0, got {value!r}")
    return value
