"""Hardware-in-the-loop: the UDP protocol between the bridge and a rig.

The ``SeaPlantBridge`` FMU replaces the ``SeaPlant`` FMU by a rig (the real
actuator, or :class:`VirtualRig` serving :class:`~sea_fmu.core.plant.SeaPlantModel`)
that it talks to with one UDP datagram exchange per communication step.

Protocol (version 1)
--------------------
All fields little-endian, no padding (``struct`` formats below).

Request, bridge -> rig, :data:`REQUEST` = ``<IHHddddd`` (48 bytes):

====  ========  ==========  =====================================================
byte  type      field       meaning
====  ========  ==========  =====================================================
0     uint32    seq         sequence number, +1 per datagram of a session
4     uint16    version     protocol version, :data:`PROTOCOL_VERSION`
6     uint16    flags       :data:`FLAG_HELLO` (bit 0), :data:`FLAG_STOP` (bit 1)
8     float64   t           communication point, start of the step [s]
16    float64   h           communication step size [s] (0 with HELLO/STOP)
24    float64   omega_d     velocity command, held over [t, t + h] [rad/s]
32    float64   phi_L_in    prescribed load angle (load_mode 1) [rad]
40    float64   tau_h       human torque on the handle (load_mode 2) [N.m]
====  ========  ==========  =====================================================

Reply, rig -> bridge, :data:`REPLY` = ``<IHHddddddddI`` (76 bytes):

====  ========  ==========  =====================================================
byte  type      field       meaning
====  ========  ==========  =====================================================
0     uint32    seq         sequence number of the request answered
4     uint16    version     protocol version
6     uint16    reserved    0
8     float64   t           time of the measurement, t + h of the request [s]
16    float64   tau_L_meas  measured spring torque [N.m]
24    float64   phi_A       winch angle [rad]
32    float64   phi_L       load angle [rad]
40    float64   omega_L     load speed [rad/s]
48    float64   tau_L       true spring torque (a real rig sends tau_L_meas) [N.m]
56    float64   omega_A     winch speed [rad/s]
64    float64   omega_cmd   command after the rig's saturation [rad/s]
72    uint32    status      :data:`STATUS_STOPPED` (bit 0), :data:`STATUS_REPLAY`
                            (bit 1), :data:`STATUS_TIME_GAP` (bit 2),
                            :data:`STATUS_BAD_INPUT` (bit 3); 0 = OK
====  ========  ==========  =====================================================

The first five reply values after the time are those the issue asks for; the
last three complete SeaPlant's outputs. A HELLO request (seq 0) starts a
session: the rig re-arms, may reset its model, and replies with its current
outputs without stepping. A STOP request commands ``omega_d = 0`` and ends the
session. A rig answers a repeated ``seq`` with the stored reply (REPLAY) and
ignores older ones.
"""

from __future__ import annotations

import ipaddress
import math
import socket
import struct
from dataclasses import dataclass

from ..core.errors import SeaFmuError
from ..core.plant import OUTPUT_NAMES

__all__ = ["PROTOCOL_VERSION", "REQUEST", "REPLY", "Request", "Reply", "encode_request",
           "decode_request", "encode_reply", "decode_reply", "HilError", "ProtocolError",
           "BridgeTimeoutError", "RigStoppedError", "is_loopback", "FLAG_HELLO", "FLAG_STOP",
           "STATUS_OK", "STATUS_STOPPED", "STATUS_REPLAY", "STATUS_TIME_GAP",
           "STATUS_BAD_INPUT", "REPLY_VALUES"]

PROTOCOL_VERSION = 1
#: Request datagram: seq, version, flags, t, h, omega_d, phi_L_in, tau_h.
REQUEST = struct.Struct("<IHHddddd")
#: Reply datagram: seq, version, reserved, t, 8 plant values, status.
REPLY = struct.Struct("<IHHddddddddI")

FLAG_HELLO = 1
FLAG_STOP = 2
STATUS_OK = 0
STATUS_STOPPED = 1
STATUS_REPLAY = 2
STATUS_TIME_GAP = 4
STATUS_BAD_INPUT = 8

#: Plant values of a reply, in datagram order (all in :data:`~sea_fmu.core.plant.OUTPUT_NAMES`).
REPLY_VALUES = ("tau_L_meas", "phi_A", "phi_L", "omega_L", "tau_L", "omega_A", "omega_cmd")
assert set(REPLY_VALUES) == set(OUTPUT_NAMES)

_SEQ_MOD = 1 << 32


class HilError(SeaFmuError):
    """Base of the hardware-in-the-loop errors."""


class ProtocolError(HilError, ValueError):
    """A datagram is malformed (wrong size or version)."""


class BridgeTimeoutError(HilError, TimeoutError):
    """The rig did not answer ``max_missed`` steps in a row; omega_d = 0 was sent."""


class RigStoppedError(HilError, RuntimeError):
    """The rig reports that it stopped safely (it holds omega_d = 0)."""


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


@dataclass(frozen=True)
class Reply:
    """A decoded reply datagram; ``values`` maps :data:`REPLY_VALUES` to floats."""

    seq: int
    t: float
    values: dict[str, float]
    status: int = STATUS_OK


def encode_request(req: Request) -> bytes:
    """Pack ``req`` as a :data:`REQUEST` datagram."""
    return REQUEST.pack(req.seq % _SEQ_MOD, PROTOCOL_VERSION, req.flags, req.t, req.h,
                        req.omega_d, req.phi_L_in, req.tau_h)


def decode_request(data: bytes) -> Request:
    """Unpack a :data:`REQUEST` datagram.

    Raises
    ------
    ProtocolError
        If the size or the version is wrong.
    """
    if len(data) != REQUEST.size:
        raise ProtocolError(f"request of {len(data)} bytes, expected {REQUEST.size}")
    seq, version, flags, t, h, w, p, th = REQUEST.unpack(data)
    if version != PROTOCOL_VERSION:
        raise ProtocolError(f"request of protocol version {version}, "
                            f"expected {PROTOCOL_VERSION}")
    return Request(seq, flags, t, h, w, p, th)


def encode_reply(rep: Reply) -> bytes:
    """Pack ``rep`` as a :data:`REPLY` datagram."""
    return REPLY.pack(rep.seq % _SEQ_MOD, PROTOCOL_VERSION, 0, rep.t,
                      *(float(rep.values[k]) for k in REPLY_VALUES), rep.status)


def decode_reply(data: bytes) -> Reply:
    """Unpack a :data:`REPLY` datagram.

    Raises
    ------
    ProtocolError
        If the size or the version is wrong.
    """
    if len(data) != REPLY.size:
        raise ProtocolError(f"reply of {len(data)} bytes, expected {REPLY.size}")
    seq, version, _, t, *vals, status = REPLY.unpack(data)
    if version != PROTOCOL_VERSION:
        raise ProtocolError(f"reply of protocol version {version}, expected {PROTOCOL_VERSION}")
    return Reply(seq, t, dict(zip(REPLY_VALUES, vals, strict=True)), status)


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
