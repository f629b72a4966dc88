"""A virtual rig: :class:`~sea_fmu.core.plant.SeaPlantModel` served on a UDP port.

The protocol, its session rules and its security model are in :mod:`.protocol`.
The rig serves one session after another (a scenario's variants, a sweep's runs),
each from rest: :class:`VirtualRig` (``sessions``), ``sea-fmu rig --sessions N``.
The plant served need not be the model: :func:`rig_plant` builds it from any of
SeaPlant's parameters (:data:`RIG_PARAMETERS`, the FMU's names and units), a
parameter file (:func:`~sea_fmu.core.params.load_param_file`) and an input delay,
so a test or a user can stand up an actuator that differs from Table 1 in known
ways. Every wait of the rig (for a request, pacing a reply, a delayed reply of the
test modes, joining its threads) is made of slices of at most 0.1 s
(:mod:`sea_fmu.core.waiting`), so Ctrl-C and SIGTERM stop it at once.
"""

from __future__ import annotations

import inspect
import math
import secrets
import socket
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, fields
from typing import Any

from ..core.errors import ParameterError, SeaFmuError
from ..core.interface import SEA_PLANT
from ..core.params import (
    MechanismParams,
    SeaParams,
    check_integer,
    check_typed,
    check_value,
)
from ..core.plant import SeaPlantModel
from ..core.waiting import join_thread, wait_event
from .bridge import MAX_TIMEOUT
from .protocol import (
    _SEQ_MOD,
    FLAG_HELLO,
    FLAG_STOP,
    H_MAX,
    REPLY_VALUES,
    SEQ_WINDOW,
    STATUS_BAD_INPUT,
    STATUS_NOT_STEPPED,
    STATUS_OK,
    STATUS_STOPPED,
    STATUS_TIME_GAP,
    AuthenticationError,
    HilError,
    ProtocolError,
    Reply,
    Request,
    _check_port,
    check_key,
    decode_request,
    encode_reply,
    is_loopback,
)

__all__ = ["RigReport", "VirtualRig", "MAX_LOG", "RIG_PARAMETERS", "FIG9_NOISE_VARIANCE",
           "MAX_RIG_TIMEOUT", "MAX_RIG_WAIT", "MAX_REPLY_DELAY", "check_rig_timing",
           "RigPlant", "rig_plant"]

#: Messages kept in :attr:`RigReport.log` (a flood of bad datagrams cannot grow it further).
MAX_LOG = 100

#: Longest watchdog of a rig [s]: a silent controller leaves the plant running at most
#: this long before the safe stop. Longer than any pause of a host between the HELLO and
#: its first step (loading and initialising its other FMUs: over 5 s on a busy machine;
#: the tests' rigs use 300 s), short enough that a rig whose host died stops by itself.
MAX_RIG_TIMEOUT = 600.0
#: Longest finite wait for a HELLO with no session open [s]: a day; a longer one is
#: "until stopped", which is what no wait (``None``, the CLI's default) means.
MAX_RIG_WAIT = 86400.0
#: Longest test-mode reply delay [s]: twice the longest any bridge waits for a reply
#: (:data:`~sea_fmu.hil.bridge.MAX_TIMEOUT`), so a delayed reply can still come late to
#: every bridge; a longer one is missed by all of them, as a dropped reply
#: (``drop_every``) is, while it holds the rig's serving (``1e9`` held it for good).
MAX_REPLY_DELAY = 2.0 * MAX_TIMEOUT


def check_rig_timing(timeout, wait, reply_delay) -> tuple[float, float | None, float]:
    """A rig's ``timeout``, ``wait`` (``None``: forever) and ``reply_delay`` [s], checked.

    The one rule of :class:`VirtualRig` and the C rig
    (:func:`sea_fmu.hil.native_rig.rig_command`), so ``sea-fmu rig`` with or without
    ``--native`` refuses alike: finite numbers (:func:`~sea_fmu.core.params.check_value`),
    ``timeout`` and ``wait`` > 0, ``reply_delay`` >= 0, each at most its limit
    (:data:`MAX_RIG_TIMEOUT`, :data:`MAX_RIG_WAIT`, :data:`MAX_REPLY_DELAY`, reasons there).

    Raises
    ------
    ParameterError
        Naming the setting, its limit and the value.

    Examples
    --------
    >>> check_rig_timing(1.0, None, 0.0)
    (1.0, None, 0.0)
    >>> check_rig_timing(1.0, 10.0, 1e9)  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    sea_fmu.core.errors.ParameterError: reply_delay: must be <= 60 s (MAX_REPLY_DELAY: ...
    """
    def bounded(name, value, maximum, why, strict=True):
        v = check_value(name, value, strict=strict)
        if v > maximum:
            raise ParameterError(name, f"must be <= {maximum:g} s ({why}), got {v:g}")
        return v

    return (bounded("timeout", timeout, MAX_RIG_TIMEOUT, "MAX_RIG_TIMEOUT: the longest a "
                    "silent controller may leave the plant running"),
            None if wait is None else bounded(
                "wait", wait, MAX_RIG_WAIT, "MAX_RIG_WAIT: a day; no --wait waits until "
                "stopped"),
            bounded("reply_delay", reply_delay, MAX_REPLY_DELAY, "MAX_REPLY_DELAY: twice "
                    "the longest a bridge waits for a reply; a later reply is missed as a "
                    "dropped one is", strict=False))


#: Every parameter of the SeaPlant FMU, by name: what ``sea-fmu rig --set`` accepts.
RIG_PARAMETERS: dict[str, Any] = {v.name: v for v in SEA_PLANT if v.causality == "parameter"}
#: Variance of the sensor noise of the paper's Fig. 9 experiment [N.m^2] (white Gaussian
#: noise of variance 0.01 added to the torque feedback; scenarios/load_fixed_sine.yaml).
FIG9_NOISE_VARIANCE = 0.01


@dataclass(frozen=True)
class RigPlant:
    """What :func:`rig_plant` built: the plant and the angles a session starts from.

    Attributes
    ----------
    plant : SeaPlantModel
        The plant to serve.
    phi_A0, phi_L0 : float
        Initial winch and load angles [rad] (each session resets the plant to them).
    values : dict
        Every SeaPlant parameter of the plant, by name (the defaults included).
    """

    plant: SeaPlantModel
    phi_A0: float
    phi_L0: float
    values: dict[str, float | int]

    def differences(self) -> dict[str, float | int]:
        """The parameters that differ from the SeaPlant FMU's defaults (paper Table 1)."""
        return {name: value for name, value in self.values.items()
                if value != RIG_PARAMETERS[name].start}


def rig_plant(values: Mapping[str, Any] | None = None) -> RigPlant:
    """A plant from SeaPlant parameter values (names and units of the FMU).

    Parameters
    ----------
    values : mapping, optional
        ``name -> value`` for names of :data:`RIG_PARAMETERS` (``J_A``, ``b_f``,
        ``K_s``, ``K_pv``, ``K_iv``, ``T_d``, ``noise_variance``, ``load_mode``, ...);
        values may be numbers or strings (from ``--set NAME=VALUE``). Missing names
        take the FMU's defaults.

    Returns
    -------
    RigPlant

    Raises
    ------
    ParameterError
        Naming an unknown parameter, a malformed value (an Integer that is not whole)
        or the first value the plant refuses.

    Examples
    --------
    >>> built = rig_plant({"J_A": 9e-4, "T_d": "1.5e-3"})
    >>> built.plant.sea.J_A, built.plant.sea.T_d
    (0.0009, 0.0015)
    >>> sorted(built.differences())
    ['J_A', 'T_d']
    """
    merged: dict[str, float | int] = {name: v.start for name, v in RIG_PARAMETERS.items()}
    for name, raw in (values or {}).items():
        var = RIG_PARAMETERS.get(name)
        if var is None:
            raise ParameterError(name, "not a parameter of SeaPlant; known: "
                                 + ", ".join(RIG_PARAMETERS))
        merged[name] = _parameter_value(name, var.type, raw)
    sea = SeaParams(**{f.name: merged[f.name] for f in fields(SeaParams) if f.name in merged})
    mech = MechanismParams(**{f.name: merged[f.name] for f in fields(MechanismParams)})
    init = inspect.signature(SeaPlantModel.__init__).parameters
    kwargs = {n: merged[n] for n in init if n in merged}
    plant = SeaPlantModel(sea=sea, mech=mech, **kwargs)
    plant.reset(merged["phi_A0"], merged["phi_L0"])
    return RigPlant(plant, float(merged["phi_A0"]), float(merged["phi_L0"]), merged)


def _parameter_value(name: str, type_: str, raw: Any) -> float | int:
    """``raw`` (a number or ``--set`` text) as the Real or Integer the parameter is.

    :func:`sea_fmu.core.params.check_typed`, the check of every FMU parameter.
    """
    return check_typed(name, raw, type_, text=True)


@dataclass
class RigReport:
    """What a :class:`VirtualRig` session did.

    Attributes
    ----------
    steps : int
        Plant steps made.
    requests : int
        Datagrams of the session accepted (HELLO, steps, STOP; not replays).
    dropped : int
        Replies dropped on purpose (``drop_every``).
    delayed : int
        Replies sent late on purpose (``reply_delay_every``).
    replays : int
        Repeated sequence numbers (and repeated HELLOs) answered from the stored reply.
    time_gaps : int
        Requests whose ``t`` was not the rig's time (a lost request).
    stopped : bool
        The rig stopped safely (omega_d = 0 held).
    reason : str
        Why the session ended.
    overruns : int
        Real-time mode: replies sent after their wall-clock instant.
    bad : int
        Malformed datagrams dropped (size, version, flags).
    bad_tag : int
        Datagrams dropped because their authentication tag was missing or wrong.
    foreign : int
        Well-formed datagrams dropped because they came from another peer than the
        session's, or came when no session was open and were not a HELLO.
    refused_hellos : int
        Of ``foreign``: HELLOs from another peer while a session was open.
    wrong_session : int
        Datagrams from the session's peer with another session id (dropped).
    out_of_window : int
        Requests of the session whose ``seq`` was outside the window (dropped).
    bad_input : int
        Step requests refused with :data:`~.protocol.STATUS_BAD_INPUT` (``h`` out of
        range, ``t`` not finite, or refused by the plant); the plant did not step.
    errors : int
        Datagrams whose handling raised an unexpected exception (caught; a failed plant
        step also stops the rig safely).
    log : list of str
        The first :data:`MAX_LOG` messages about dropped or refused datagrams.
    peer : tuple or None
        ``(address, port)`` of the controller that opened the session (None: none did).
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
    bad_tag: int = 0
    foreign: int = 0
    refused_hellos: int = 0
    wrong_session: int = 0
    out_of_window: int = 0
    bad_input: int = 0
    errors: int = 0
    log: list[str] = field(default_factory=list)
    peer: tuple[str, int] | None = None

    @property
    def rejected(self) -> int:
        """Datagrams dropped without an answer (bad, bad tag, foreign, wrong session,
        out of window, errors) [1]."""
        return (self.bad + self.bad_tag + self.foreign + self.wrong_session
                + self.out_of_window + self.errors)

    def note(self, message: str) -> None:
        """Append ``message`` to :attr:`log` (the first :data:`MAX_LOG` only)."""
        if len(self.log) < MAX_LOG:
            self.log.append(message)
        elif len(self.log) == MAX_LOG:
            self.log.append("... (further messages not kept)")


class VirtualRig:
    """A :class:`~sea_fmu.core.plant.SeaPlantModel` served as a rig on a UDP port.

    One plant step per request, with the request's ``t``, ``h`` and inputs, for
    the one controller that opened the session (protocol version 2: peer and
    session id, sequence window, ``0 < h <=`` :data:`~.protocol.H_MAX`; see
    :mod:`.protocol`). In real time the reply of a step is sent at its
    wall-clock instant ``t + h`` (measured from the first step), as a sampled
    rig would; otherwise as soon as computed. A watchdog thread stops the rig
    safely (it holds ``omega_d = 0``) when no new request of the session has
    been accepted for ``timeout`` seconds, whether the controller is silent or
    the rig is still busy with one request; a STOP does the same. Either ends
    the session. A request that comes in the same session after a stop
    (``max_steps``, a failed plant step) is answered with
    :data:`~.protocol.STATUS_STOPPED` and never steps the plant.

    Sessions one after another: :meth:`serve` serves ``sessions`` sessions
    (``None``: until :meth:`stop`), each from rest (the plant reset to
    ``initial`` and its noise re-seeded, the command 0, a fresh
    :class:`RigReport`), so the same requests get the same replies bit for bit
    in every session. While a session is open a HELLO from another peer is
    dropped and counted (:attr:`RigReport.refused_hellos`), as the security
    model requires: the rig obeys only the controller that opened the session
    until that session ends (its STOP, or the watchdog when it went silent);
    the next HELLO from anyone then opens the next session. A HELLO from the
    session's own peer with a new nonce restarts that session (new id, plant
    reset; the same session and report; a stopped session stays stopped).

    Parameters
    ----------
    plant : SeaPlantModel, optional
        The model served (default: paper parameters, load fixed).
    host : str
        Address to bind: a loopback address, or any address with a ``key``.
    port : int
        UDP port; 0 picks a free one (see :attr:`address`).
    realtime : bool
        Pace replies to the wall clock.
    timeout : float
        Watchdog: time without a new accepted request that stops the rig safely [s].
    wait : float or None
        How long to wait for a HELLO while no session is open (at the start and
        after each session) before :meth:`serve` returns [s]; ``None`` waits
        forever.
    sessions : int or None
        Sessions :meth:`serve` serves before it returns (default 1); ``None``:
        until :meth:`stop` (or ``wait``).
    on_session_end : callable, optional
        Called with the finished :class:`RigReport` and its number (1, 2, ...)
        when a session ends, from the serving thread.
    reset_on_hello : bool
        Reset the plant (at rest, angles 0) when a session starts.
    drop_every, reply_delay_every : int
        Test modes: drop (resp. send ``reply_delay`` seconds late) every N-th reply;
        0 off. (Not the plant's input delay ``T_d``: that is a plant parameter.)
    reply_delay : float
        How late the delayed replies are sent [s].
    max_steps : int or None
        Stop (safely) after this many plant steps.
    initial : (float, float)
        Winch and load angles a session resets the plant to [rad].
    key : bytes or None
        Pre-shared key (:func:`~.protocol.load_key`): every datagram is then
        authenticated (HMAC-SHA256); ``None``: no key, loopback only.

    Raises
    ------
    HilError
        If the host is not a loopback address and there is no key, the key is too
        short, a parameter is invalid, or the address cannot be bound.
    """

    #: Longest sleep of the watchdog thread between checks [s].
    WATCH_PERIOD = 0.02

    def __init__(self, plant: SeaPlantModel | None = None, host: str = "127.0.0.1",
                 port: int = 0, realtime: bool = False, timeout: float = 1.0,
                 wait: float | None = 10.0, reset_on_hello: bool = True, drop_every: int = 0,
                 reply_delay_every: int = 0, reply_delay: float = 0.0,
                 max_steps: int | None = None, key: bytes | None = None,
                 initial: tuple[float, float] = (0.0, 0.0), sessions: int | None = 1,
                 on_session_end: Callable[[RigReport, int], None] | None = None):
        self.key = check_key(key)
        if self.key is None and not is_loopback(host):
            raise HilError(f"{host!r} is not a loopback address: a rig binds other "
                           "addresses only with a pre-shared key (sea-fmu rig --key-file), "
                           "which authenticates every datagram")
        self.plant = plant if plant is not None else SeaPlantModel()
        self.realtime = bool(realtime)
        self.timeout, self.wait, self.reply_delay = check_rig_timing(timeout, wait,
                                                                      reply_delay)
        self.reset_on_hello = reset_on_hello
        self.drop_every = check_integer("drop_every", drop_every, minimum=0)
        self.reply_delay_every = check_integer("reply_delay_every", reply_delay_every,
                                               minimum=0)
        self.initial = (check_value("phi_A0", initial[0], minimum=None),
                        check_value("phi_L0", initial[1], minimum=None))
        self.max_steps = max_steps
        self.sessions = None if sessions is None else check_integer("sessions", sessions,
                                                                    minimum=1)
        self.on_session_end = on_session_end
        self.command = 0.0  # command held by the servo [rad/s]
        self.report = RigReport()  # the session being served (or the last one)
        #: Reports of the sessions that ended, in order.
        self.finished: list[RigReport] = []
        port = _check_port(port, allow_zero=True)
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self._sock.bind((host, port))
        except OSError as exc:
            self._sock.close()
            raise HilError(f"cannot bind udp://{host}:{port}: {exc.strerror or exc}") from None
        self.address: tuple[str, int] = self._sock.getsockname()
        self._halt = threading.Event()
        self._lock = threading.Lock()
        self._thread: threading.Thread | None = None
        self._replies = 0
        self._end = False
        self._new_session_state()

    def _new_session_state(self) -> None:
        self._peer: tuple[str, int] | None = None   # the session's (address, port)
        self._session = 0                           # its id
        self._nonce: int | None = None              # the nonce of the HELLO that opened it
        self._hello_reply: bytes | None = None
        self._seq = 0                                # last accepted seq
        self._last: tuple[int, bytes] | None = None  # (seq, reply) of the last step request
        self._t_rig: float | None = None   # rig time after the last step [s]
        self._wall0: float | None = None   # real time: wall clock of t = 0 [s]
        self._deadline: float | None = None  # watchdog: monotonic time of the safe stop [s]
        self._last_rx: float | None = None   # monotonic time of the last accepted request [s]
        self._busy: float | None = None      # monotonic start of the plant step in progress

    @property
    def port(self) -> int:
        """The bound UDP port."""
        return self.address[1]

    # -- helpers
    def _outputs_reply(self, seq: int, status: int, nonce: int = 0) -> bytes:
        p = self.plant
        return encode_reply(Reply(seq, p.time, {k: getattr(p, k) for k in REPLY_VALUES},
                                  status, self._session, nonce), self.key)

    def _safe_stop(self, reason: str) -> None:
        with self._lock:
            self._stop_locked(reason)

    def _stop_locked(self, reason: str) -> None:
        self.command = 0.0
        if not self.report.stopped:
            self.report.stopped = True
            self.report.reason = reason

    def _accepted(self) -> None:
        """A new datagram of the session: re-arm the watchdog."""
        now = time.monotonic()
        self._last_rx = now
        self._deadline = now + self.timeout
        self.report.requests += 1

    def _send(self, data: bytes, peer) -> None:
        try:
            self._sock.sendto(data, peer)
        except OSError as exc:
            self.report.note(f"send to {peer}: {exc}")

    # -- one datagram
    def _datagram(self, data: bytes, peer) -> None:
        """Handle one datagram inside its error boundary: nothing in it ends the rig."""
        try:
            self._dispatch(data, peer)
        except Exception as exc:  # noqa: BLE001 - MemoryError, OverflowError, bugs: count, go on
            self.report.errors += 1
            try:
                self.report.note(f"datagram from {peer}: {type(exc).__name__}: {exc}")
            except Exception:  # noqa: BLE001 - e.g. no memory left to format the message
                pass

    def _dispatch(self, data: bytes, peer) -> None:
        rep = self.report
        try:
            req = decode_request(data, self.key)
        except AuthenticationError as exc:
            rep.bad_tag += 1
            rep.note(f"from {peer}: {exc}")
            return
        except ProtocolError as exc:
            rep.bad += 1
            rep.note(f"from {peer}: {exc}")
            return
        if peer != self._peer:
            if req.flags == FLAG_HELLO and self._peer is None:
                self._open_session(req, peer)
                return
            rep.foreign += 1
            if req.flags == FLAG_HELLO:
                rep.refused_hellos += 1
                rep.note(f"HELLO from {peer} refused: a session with {self._peer} is open")
            else:
                rep.note(f"datagram from {peer} dropped: "
                         + (f"the session is with {self._peer}" if self._peer else
                            "no session is open (a session starts with HELLO)"))
            return
        if req.flags == FLAG_HELLO:
            if req.session == self._nonce and self._hello_reply is not None:
                rep.replays += 1  # a retransmitted HELLO: same answer, no reset
                self._send(self._hello_reply, peer)
            else:
                self._open_session(req, peer)
            return
        if req.session != self._session:
            rep.wrong_session += 1
            rep.note(f"seq {req.seq} from {peer} dropped: wrong session id")
            return
        d = (req.seq - self._seq) % _SEQ_MOD
        if d == 0 and self._last is not None and self._last[0] == req.seq:
            rep.replays += 1  # answered, but does not re-arm the watchdog
            self._send(self._last[1], peer)
            return
        if not 1 <= d <= SEQ_WINDOW:
            rep.out_of_window += 1
            rep.note(f"seq {req.seq} from {peer} dropped: outside the window "
                     f"{self._seq + 1}..{self._seq + SEQ_WINDOW} (mod 2**32)")
            return
        self._seq = req.seq
        self._accepted()
        if req.flags == FLAG_STOP:
            self._safe_stop(f"controller sent STOP at t = {req.t!r} s")
            self._end = True
            return
        if rep.stopped:
            self._reply_step(req.seq, STATUS_STOPPED | STATUS_NOT_STEPPED, peer)
            return
        self._step(req, peer)

    def _open_session(self, req: Request, peer) -> None:
        rep = self.report
        restart = self._peer is not None
        self._new_session_state()
        self._peer, self._nonce = peer, req.session
        rep.peer = peer
        self._session = secrets.randbits(64) or 1
        self._accepted()
        if rep.stopped:
            status = STATUS_STOPPED
        else:
            status = STATUS_OK
            if self.reset_on_hello:
                self.plant.reset(*self.initial)
        if restart:
            rep.note(f"session restarted by a new HELLO from {peer}")
        self._hello_reply = self._outputs_reply(0, status, nonce=req.session)
        self._send(self._hello_reply, peer)

    def _reply_step(self, seq: int, status: int, peer) -> bytes:
        data = self._outputs_reply(seq, status)
        self._last = (seq, data)
        self._send(data, peer)
        return data

    def _refuse(self, req: Request, status: int, peer, why: str) -> None:
        self.report.bad_input += 1
        self.report.note(f"seq {req.seq} at t = {req.t!r} s refused: {why}")
        self._reply_step(req.seq, status | STATUS_BAD_INPUT | STATUS_NOT_STEPPED, peer)

    def _step(self, req: Request, peer) -> None:
        rep = self.report
        if not math.isfinite(req.t):
            self._refuse(req, STATUS_OK, peer, f"t = {req.t!r} s is not finite")
            return
        if not 0.0 < req.h <= H_MAX:
            self._refuse(req, STATUS_OK, peer,
                         f"h = {req.h!r} s is outside (0, {H_MAX:g}] s (H_MAX)")
            return
        status = STATUS_OK
        if self._t_rig is not None and abs(req.t - self._t_rig) > 1e-9 * max(1.0, abs(req.t)):
            status |= STATUS_TIME_GAP
            rep.time_gaps += 1
        self._busy = time.monotonic()
        try:
            self.plant.step(req.t, req.h, req.omega_d, req.phi_L_in, req.tau_h)
        except (SeaFmuError, ValueError) as exc:  # refused before any change (plant contract)
            self._refuse(req, status, peer, str(exc))
            return
        except Exception as exc:  # noqa: BLE001 - the plant's state is unknown: stop safely
            rep.errors += 1
            self._safe_stop(f"plant step at t = {req.t!r} s failed: {type(exc).__name__}: {exc}")
            self._reply_step(req.seq, STATUS_STOPPED | STATUS_BAD_INPUT | STATUS_NOT_STEPPED,
                             peer)
            return
        finally:
            self._busy = None
        with self._lock:
            if rep.stopped:  # the watchdog fired during the step
                status |= STATUS_STOPPED
            else:
                self.command = self.plant.omega_cmd
        rep.steps += 1
        self._t_rig = req.t + req.h
        data = self._outputs_reply(req.seq, status)
        self._last = (req.seq, data)
        if self.realtime:
            now = time.monotonic()
            if self._wall0 is None or status & STATUS_TIME_GAP:
                self._wall0 = now - req.t
            due = self._wall0 + req.t + req.h
            ahead = due - now
            if ahead > 0.0:  # pacing (at most h <= H_MAX) is not "busy" for the watchdog
                self._deadline = due + self.timeout
                wait_event(self._halt, ahead)
            elif ahead < -1e-3:
                rep.overruns += 1
        self._replies += 1
        n = self._replies
        if self.drop_every and n % self.drop_every == 0:
            rep.dropped += 1
        elif self.reply_delay_every and n % self.reply_delay_every == 0:
            rep.delayed += 1
            wait_event(self._halt, self.reply_delay)  # the next request waits in the buffer
            self._send(data, peer)
        else:
            self._send(data, peer)
        if self.max_steps is not None and rep.steps >= self.max_steps:
            self._safe_stop(f"max_steps = {self.max_steps} reached")

    # -- watchdog
    def _watch(self, done: threading.Event) -> None:
        while not done.wait(min(self.WATCH_PERIOD, self.timeout / 4.0)):
            with self._lock:  # the serving thread opens and ends sessions under it too
                deadline = self._deadline
                now = time.monotonic()
                if deadline is None or now <= deadline or self._end:
                    continue
                busy, last = self._busy, self._last_rx
                if busy is not None:
                    reason = (f"rig busy for {now - busy:.3f} s with one request (watchdog, "
                              f"timeout {self.timeout:g} s)")
                else:
                    silent = now - last if last is not None else self.timeout
                    reason = (f"controller silent for {silent:.3f} s (timeout "
                              f"{self.timeout:g} s)")
                self._stop_locked(reason)
                self._end = True

    def _end_session(self) -> None:
        """The session ended (STOP, watchdog): keep its report, be free for the next."""
        with self._lock:
            self.command = 0.0
            self._new_session_state()
            self._end = False
            finished = self.report
            self.finished.append(finished)
        if self.on_session_end is not None:
            try:
                self.on_session_end(finished, len(self.finished))
            except Exception as exc:  # noqa: BLE001 - a printer's error must not end the rig
                finished.note(f"on_session_end: {type(exc).__name__}: {exc}")

    def serve(self) -> RigReport:
        """Serve sessions until ``sessions`` have ended, :meth:`stop`, or ``wait``.

        Each session ends with the controller's STOP or the watchdog; the next
        one starts from rest with a new :attr:`report`. The loop is bounded: it
        polls every 50 ms at most and returns after ``wait`` seconds without a
        session open. The command is 0 when it returns.

        Returns
        -------
        RigReport
            The report of the last session (or of the wait that found none);
            :attr:`finished` has every ended session's.
        """
        self._new_session_state()
        self._end = False
        idle_since = time.monotonic()
        done = threading.Event()
        watchdog = threading.Thread(target=self._watch, args=(done,), daemon=True,
                                    name="sea-fmu-rig-watchdog")
        watchdog.start()
        try:
            while not self._halt.is_set():
                if self._end:
                    self._end_session()
                    if self.sessions is not None and len(self.finished) >= self.sessions:
                        break
                    self.report = RigReport()
                    self._replies = 0
                    idle_since = time.monotonic()
                    continue
                if self._peer is None and self.wait is not None \
                        and time.monotonic() - idle_since > self.wait:
                    self.report.reason = f"no controller within {self.wait:g} s"
                    break
                self._sock.settimeout(0.05)
                try:
                    data, peer = self._sock.recvfrom(2048)
                except OSError:  # timeout, or an ICMP error of an earlier send
                    continue
                self._datagram(data, peer)
            if self._halt.is_set():
                if not self.report.stopped:
                    self._safe_stop("rig stopped by its operator")
                if self._peer is not None:  # the session open now ends here
                    self._end_session()
        finally:
            done.set()
            join_thread(watchdog, 1.0)
            with self._lock:
                self.command = 0.0
        return self.report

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
            join_thread(self._thread, timeout)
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
