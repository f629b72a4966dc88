"""Hardware-in-the-loop: the UDP protocol, the bridge client and a virtual rig.

The ``SeaPlantBridge`` FMU replaces the ``SeaPlant`` FMU by a rig (the real
actuator, or :class:`VirtualRig` serving :class:`~sea_fmu.plant.SeaPlantModel`)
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
import threading
import time
from dataclasses import dataclass, field

from sea_fmu.errors import SeaFmuError
from sea_fmu.plant import OUTPUT_NAMES, SeaPlantModel

__all__ = ["PROTOCOL_VERSION", "REQUEST", "REPLY", "Request", "Reply", "encode_request",
           "decode_request", "encode_reply", "decode_reply", "HilError", "ProtocolError",
           "BridgeTimeoutError", "RigStoppedError", "BridgeStats", "BridgeClient",
           "RigReport", "VirtualRig", "is_loopback", "FLAG_HELLO", "FLAG_STOP",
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

#: Plant values of a reply, in datagram order (all in :data:`~sea_fmu.plant.OUTPUT_NAMES`).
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


# --------------------------------------------------------------------------- bridge
@dataclass
class BridgeStats:
    """Counters of a :class:`BridgeClient` session.

    Attributes
    ----------
    sent : int
        Step requests sent.
    received : int
        Replies accepted (matching sequence number, in time).
    missed : int
        Steps whose reply did not come within the timeout.
    late : int
        Replies that arrived after their step timed out (discarded); the lost
        ones are ``missed - late``.
    in_a_row : int
        Current run of consecutive missed steps.
    max_in_a_row : int
        Longest run of consecutive missed steps.
    """

    sent: int = 0
    received: int = 0
    missed: int = 0
    late: int = 0
    in_a_row: int = 0
    max_in_a_row: int = 0

    @property
    def lost(self) -> int:
        """Replies never seen (missed and not arrived late) [1]."""
        return self.missed - self.late


class BridgeClient:
    """The controller side of the HIL link: one datagram exchange per step.

    Parameters
    ----------
    host : str
        Rig address (a real rig may be on a LAN; the tests use 127.0.0.1 only).
    port : int
        Rig UDP port.
    timeout : float
        How long to wait for the reply of one step [s].
    max_missed : int
        Steps in a row without a reply that are tolerated; at the
        ``max_missed``-th the client sends a STOP (omega_d = 0) and raises.

    Raises
    ------
    HilError
        If a parameter is invalid or the host cannot be resolved.

    Notes
    -----
    A missed step (no reply in time) is tolerated below ``max_missed`` in a
    row: :meth:`exchange` returns ``None`` and the caller holds its last
    outputs. Replies with an older sequence number are counted as late and
    discarded; the rig never sees a retransmission, so a lost reply costs one
    step of stale measurements, not a repeated plant step.
    """

    def __init__(self, host: str = "127.0.0.1", port: int = 50007, timeout: float = 0.1,
                 max_missed: int = 3):
        self.port = _check_port(port, allow_zero=False)
        self.timeout = _check_positive("timeout", timeout)
        if isinstance(max_missed, bool) or not isinstance(max_missed, int) or max_missed < 1:
            raise HilError(f"max_missed must be an integer >= 1, got {max_missed!r}")
        self.max_missed = max_missed
        self.host = str(host)
        try:
            addr = socket.getaddrinfo(self.host, self.port, socket.AF_INET, socket.SOCK_DGRAM)
        except OSError as exc:
            raise HilError(f"cannot resolve the rig host {self.host!r}: {exc}") from None
        self.address = addr[0][4]
        self.stats = BridgeStats()
        self.last_sent: Request | None = None
        self.last_status = STATUS_OK
        self._seq = 0
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._sock.connect(self.address)

    # -- low level
    def _send(self, req: Request) -> None:
        self.last_sent = req
        try:
            self._sock.send(encode_request(req))
        except OSError:
            pass  # a refused/unreachable port shows up as a missing reply

    def _receive(self, seq: int) -> Reply | None:
        """The reply of ``seq`` within the timeout, counting late ones; None if missed."""
        deadline = time.monotonic() + self.timeout
        while True:
            left = deadline - time.monotonic()
            if left <= 0.0:
                return None
            self._sock.settimeout(left)
            try:
                data = self._sock.recv(2048)
            except TimeoutError:
                return None
            except OSError:  # ICMP port unreachable on loopback: no rig yet
                time.sleep(min(left, 0.005))
                continue
            try:
                rep = decode_reply(data)
            except ProtocolError:
                continue  # not ours: ignore
            if rep.seq == seq % _SEQ_MOD:
                return rep
            self.stats.late += 1

    def hello(self) -> Reply:
        """Start a session: the rig re-arms and returns its current outputs.

        Tries ``max_missed`` times.

        Raises
        ------
        BridgeTimeoutError
            If the rig does not answer.
        RigStoppedError
            If the rig answers that it is stopped.
        """
        self._seq = 0
        for _ in range(self.max_missed):
            self._send(Request(0, FLAG_HELLO, 0.0, 0.0, 0.0))
            rep = self._receive(0)
            if rep is not None:
                self._check_status(rep, 0.0)
                self.last_status = rep.status
                return rep
        raise BridgeTimeoutError(
            f"no answer from the rig at {self.host}:{self.port} to {self.max_missed} "
            f"HELLO requests (timeout {self.timeout:g} s each); is the rig running?")

    def exchange(self, t: float, h: float, omega_d: float, phi_L_in: float = 0.0,
                 tau_h: float = 0.0) -> Reply | None:
        """Send the command of step ``[t, t + h]`` and wait for the measurement at ``t + h``.

        Returns
        -------
        Reply or None
            The rig's reply, or ``None`` if it did not come in time (tolerated
            while fewer than ``max_missed`` steps in a row are missed).

        Raises
        ------
        BridgeTimeoutError
            At the ``max_missed``-th missed step in a row, after sending a STOP
            datagram (omega_d = 0).
        RigStoppedError
            If the rig reports that it stopped (after sending a STOP).
        """
        self._seq = (self._seq + 1) % _SEQ_MOD
        self._send(Request(self._seq, 0, t, h, omega_d, phi_L_in, tau_h))
        self.stats.sent += 1
        rep = self._receive(self._seq)
        if rep is None:
            s = self.stats
            s.missed += 1
            s.in_a_row += 1
            s.max_in_a_row = max(s.max_in_a_row, s.in_a_row)
            if s.in_a_row >= self.max_missed:
                self.stop(t)
                raise BridgeTimeoutError(
                    f"no reply from the rig at {self.host}:{self.port} for {s.in_a_row} "
                    f"steps in a row (max_missed = {self.max_missed}, timeout "
                    f"{self.timeout:g} s) at t = {t!r} s; sent omega_d = 0 "
                    f"({s.missed} missed, {s.late} late of {s.sent} steps)")
            return None
        self.stats.received += 1
        self.stats.in_a_row = 0
        self.last_status = rep.status
        self._check_status(rep, t)
        return rep

    def _check_status(self, rep: Reply, t: float) -> None:
        if rep.status & STATUS_STOPPED:
            self.stop(t)
            raise RigStoppedError(f"the rig at {self.host}:{self.port} reports it stopped "
                                  f"safely (status {rep.status}) at t = {t!r} s; sent "
                                  "omega_d = 0")

    def stop(self, t: float = 0.0) -> None:
        """Send a STOP datagram: omega_d = 0, end of the session (no reply awaited)."""
        self._seq = (self._seq + 1) % _SEQ_MOD
        self._send(Request(self._seq, FLAG_STOP, t, 0.0, 0.0))

    def close(self) -> None:
        """Close the socket."""
        self._sock.close()

    def __enter__(self) -> BridgeClient:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


# --------------------------------------------------------------------------- virtual rig
@dataclass
class RigReport:
    """What a :class:`VirtualRig` session did.

    Attributes
    ----------
    steps : int
        Plant steps made.
    requests : int
        Datagrams received (valid ones).
    dropped : int
        Replies dropped on purpose (``drop_every``).
    delayed : int
        Replies delayed on purpose (``delay_every``).
    replays : int
        Repeated sequence numbers answered from the stored reply.
    time_gaps : int
        Requests whose ``t`` was not the rig's time (a lost request).
    stopped : bool
        The rig stopped safely (omega_d = 0 held).
    reason : str
        Why the session ended.
    overruns : int
        Real-time mode: replies sent after their wall-clock instant.
    """

    steps: int = 0
    requests: int = 0
    dropped: int = 0
    delayed: int = 0
    replays: int = 0
    time_gaps: int = 0
    stopped: bool = False
    reason: str = ""
    overruns: int = 0
    bad: int = 0
    log: list[str] = field(default_factory=list)


class VirtualRig:
    """A :class:`~sea_fmu.plant.SeaPlantModel` served as a rig on a loopback UDP port.

    One plant step per request, with the request's ``t``, ``h`` and inputs. In
    real time the reply of a step is sent at its wall-clock instant ``t + h``
    (measured from the first step), as a sampled rig would; otherwise as soon
    as computed. When no request comes for ``timeout`` seconds after the
    session started (or a STOP comes), the rig stops safely: it holds
    ``omega_d = 0`` and :meth:`serve` returns; a request that comes in the
    same session after a stop (``max_steps``) is answered with
    :data:`STATUS_STOPPED` and never steps the plant.

    Parameters
    ----------
    plant : SeaPlantModel, optional
        The model served (default: paper parameters, load fixed).
    host : str
        Loopback address to bind (anything else is refused).
    port : int
        UDP port; 0 picks a free one (see :attr:`address`).
    realtime : bool
        Pace replies to the wall clock.
    timeout : float
        Silence that stops the rig safely [s].
    wait : float or None
        How long to wait for the first request [s]; ``None`` waits forever.
    reset_on_hello : bool
        Reset the plant (at rest, angles 0) when a session starts.
    drop_every, delay_every : int
        Test modes: drop (resp. delay by ``delay`` seconds) every N-th reply; 0 off.
    delay : float
        Delay of the delayed replies [s].
    max_steps : int or None
        Stop (safely) after this many plant steps.

    Raises
    ------
    HilError
        If the host is not a loopback address or a parameter is invalid.
    """

    def __init__(self, plant: SeaPlantModel | None = None, host: str = "127.0.0.1",
                 port: int = 0, realtime: bool = False, timeout: float = 1.0,
                 wait: float | None = 10.0, reset_on_hello: bool = True, drop_every: int = 0,
                 delay_every: int = 0, delay: float = 0.0, max_steps: int | None = None):
        if not is_loopback(host):
            raise HilError(f"the virtual rig binds loopback addresses only; {host!r} is not")
        self.plant = plant if plant is not None else SeaPlantModel()
        self.realtime = bool(realtime)
        self.timeout = _check_positive("timeout", timeout)
        self.wait = None if wait is None else _check_positive("wait", wait)
        self.reset_on_hello = reset_on_hello
        self.drop_every, self.delay_every = int(drop_every), int(delay_every)
        self.delay = float(delay)
        self.max_steps = max_steps
        self.command = 0.0  # command held by the servo [rad/s]
        self.report = RigReport()
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._sock.bind((host, _check_port(port, allow_zero=True)))
        self.address: tuple[str, int] = self._sock.getsockname()
        self._halt = threading.Event()
        self._thread: threading.Thread | None = None
        self._last: tuple[int, bytes] | None = None
        self._replies = 0
        self._t_rig: float | None = None   # rig time after the last step [s]
        self._wall0: float | None = None   # real time: wall clock of t = 0 [s]
        self._end = False

    @property
    def port(self) -> int:
        """The bound UDP port."""
        return self.address[1]

    # -- session
    def _outputs_reply(self, seq: int, status: int) -> Reply:
        p = self.plant
        return Reply(seq, p.time, {k: getattr(p, k) for k in REPLY_VALUES}, status)

    def _safe_stop(self, reason: str) -> None:
        self.command = 0.0
        if not self.report.stopped:
            self.report.stopped = True
            self.report.reason = reason

    def _handle(self, req: Request, peer) -> None:
        rep = self.report
        if req.flags & FLAG_STOP:
            self._safe_stop(f"controller sent STOP at t = {req.t!r} s")
            self._end = True
            return
        if rep.stopped:
            self._send(encode_reply(self._outputs_reply(req.seq, STATUS_STOPPED)), peer)
            return
        if req.flags & FLAG_HELLO:
            if self.reset_on_hello:
                self.plant.reset()
            self._last, self._t_rig, self._wall0 = None, None, None
            self._send(encode_reply(self._outputs_reply(req.seq, STATUS_OK)), peer)
            return
        if self._last is not None and req.seq == self._last[0]:
            rep.replays += 1
            self._send(self._last[1], peer)
            return
        if self._last is not None and (req.seq - self._last[0]) % _SEQ_MOD > _SEQ_MOD // 2:
            return  # older than the last: ignore
        status = STATUS_OK
        if self._t_rig is not None and abs(req.t - self._t_rig) > 1e-9 * max(1.0, abs(req.t)):
            status |= STATUS_TIME_GAP
            rep.time_gaps += 1
        try:
            self.plant.step(req.t, req.h, req.omega_d, req.phi_L_in, req.tau_h)
        except SeaFmuError as exc:
            rep.bad += 1
            rep.log.append(f"seq {req.seq}: {exc}")
            self._send(encode_reply(self._outputs_reply(req.seq, status | STATUS_BAD_INPUT)),
                       peer)
            return
        self.command = self.plant.omega_cmd
        rep.steps += 1
        self._t_rig = req.t + req.h
        data = encode_reply(self._outputs_reply(req.seq, status))
        self._last = (req.seq, data)
        if self.realtime:
            if self._wall0 is None:
                self._wall0 = time.monotonic() - req.t
            due = self._wall0 + req.t + req.h
            late = due - time.monotonic()
            if late > 0:
                time.sleep(late)
            elif late < -1e-3:
                rep.overruns += 1
        self._replies += 1
        n = self._replies
        if self.drop_every and n % self.drop_every == 0:
            rep.dropped += 1
        elif self.delay_every and n % self.delay_every == 0:
            rep.delayed += 1
            time.sleep(self.delay)  # the next request waits in the socket buffer
            self._send(data, peer)
        else:
            self._send(data, peer)
        if self.max_steps is not None and rep.steps >= self.max_steps:
            self._safe_stop(f"max_steps = {self.max_steps} reached")

    def _send(self, data: bytes, peer) -> None:
        try:
            self._sock.sendto(data, peer)
        except OSError as exc:
            self.report.log.append(f"send to {peer}: {exc}")

    def serve(self) -> RigReport:
        """Serve one session; return when it ends (silence, STOP or :meth:`stop`).

        The loop is bounded: it polls every 50 ms at most and ends after
        ``wait`` seconds without a first request, or ``timeout`` seconds of
        silence once a session is running. The command is 0 when it returns.
        """
        self._t_rig = self._wall0 = None
        started = time.monotonic()
        last_rx: float | None = None
        rep = self.report
        try:
            self._end = False
            while not self._halt.is_set() and not self._end:
                now = time.monotonic()
                if last_rx is None:
                    if self.wait is not None and now - started > self.wait:
                        rep.reason = f"no controller within {self.wait:g} s"
                        break
                    limit = 0.05
                else:
                    silent = now - last_rx
                    if silent >= self.timeout:
                        self._safe_stop(f"controller silent for {silent:.3f} s "
                                        f"(timeout {self.timeout:g} s)")
                        break  # after a max_steps stop: the controller has gone
                    limit = min(0.05, self.timeout - silent)
                self._sock.settimeout(max(limit, 1e-4))
                try:
                    data, peer = self._sock.recvfrom(2048)
                except TimeoutError:
                    continue
                except OSError:
                    continue
                try:
                    req = decode_request(data)
                except ProtocolError as exc:
                    rep.bad += 1
                    rep.log.append(str(exc))
                    continue
                last_rx = time.monotonic()
                rep.requests += 1
                self._handle(req, peer)
            if self._halt.is_set() and not rep.stopped:
                self._safe_stop("rig stopped by its operator")
        finally:
            self.command = 0.0
        return rep

    # -- threading helpers (tests, embedding)
    def start(self) -> VirtualRig:
        """Serve in a daemon thread; see :meth:`stop` and :meth:`join`."""
        self._thread = threading.Thread(target=self.serve, name="sea-fmu-virtual-rig",
                                        daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        """Ask :meth:`serve` to end (within 50 ms); the command goes to 0."""
        self._halt.set()

    def join(self, timeout: float = 5.0) -> RigReport:
        """Wait for the serving thread to end (bounded); return the report."""
        if self._thread is not None:
            self._thread.join(timeout)
        return self.report

    def close(self) -> None:
        """Stop, join and close the socket."""
        self.stop()
        self.join()
        self._sock.close()

    def __enter__(self) -> VirtualRig:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
