"""The controller side of the HIL link: :class:`BridgeClient`, one datagram exchange per step.

It runs inside the ``SeaPlantBridge`` FMU; the protocol (version 2: session id,
sequence window, optional HMAC key) is :mod:`.protocol`.
"""

from __future__ import annotations

import math
import secrets
import socket
import time
from dataclasses import dataclass

from .protocol import (
    _SEQ_MOD,
    FLAG_HELLO,
    FLAG_STOP,
    H_MAX,
    STATUS_FAILS_STEP,
    STATUS_OK,
    STATUS_STOPPED,
    AuthenticationError,
    BridgeInputError,
    BridgeTimeoutError,
    HilError,
    ProtocolError,
    Reply,
    Request,
    RigStatusError,
    RigStoppedError,
    _check_port,
    _check_positive,
    check_key,
    decode_reply,
    encode_request,
    is_loopback,
    reply_time_ok,
    status_text,
)

__all__ = ["BridgeStats", "BridgeClient"]


@dataclass
class BridgeStats:
    """Counters of a :class:`BridgeClient` session.

    Attributes
    ----------
    sent : int
        Step requests sent.
    received : int
        Replies accepted (matching session id and sequence number, in time).
    missed : int
        Steps whose reply did not come within the timeout.
    late : int
        Replies of the session that arrived after their step timed out (discarded);
        the lost ones are ``missed - late``.
    in_a_row : int
        Current run of consecutive missed steps.
    max_in_a_row : int
        Longest run of consecutive missed steps.
    rejected : int
        Datagrams dropped that were not a reply of this session: malformed, a
        wrong or missing tag, another session id or nonce, a ``seq`` never sent.
    bad_tag : int
        Of ``rejected``: those with a missing or wrong authentication tag.
    """

    sent: int = 0
    received: int = 0
    missed: int = 0
    late: int = 0
    in_a_row: int = 0
    max_in_a_row: int = 0
    rejected: int = 0
    bad_tag: int = 0

    @property
    def lost(self) -> int:
        """Replies never seen (missed and not arrived late) [1]."""
        return self.missed - self.late


class BridgeClient:
    """The controller side of the HIL link: one datagram exchange per step.

    Parameters
    ----------
    host : str
        Rig address: a loopback address, or any address with a ``key``.
    port : int
        Rig UDP port.
    timeout : float
        How long to wait for the reply of one step [s].
    max_missed : int
        Steps in a row without a reply that are tolerated; at the
        ``max_missed``-th the client sends a STOP (omega_d = 0) and raises.
    key : bytes or None
        Pre-shared key (:func:`~.protocol.load_key`), the rig's: every datagram is
        then authenticated (HMAC-SHA256); ``None``: no key, loopback rigs only.

    Raises
    ------
    HilError
        If a parameter is invalid, the host cannot be resolved, or it is not a
        loopback address and there is no key.

    Notes
    -----
    A missed step (no reply in time) is tolerated below ``max_missed`` in a
    row: :meth:`exchange` returns ``None`` and the caller holds its last
    outputs. Replies of the session with an older sequence number are counted
    as late and discarded; the rig never sees a retransmission, so a lost reply
    costs one step of stale measurements, not a repeated plant step. Any other
    datagram is dropped and counted (:attr:`BridgeStats.rejected`).
    """

    def __init__(self, host: str = "127.0.0.1", port: int = 50007, timeout: float = 0.1,
                 max_missed: int = 3, key: bytes | None = None):
        self.port = _check_port(port, allow_zero=False)
        self.timeout = _check_positive("timeout", timeout)
        if isinstance(max_missed, bool) or not isinstance(max_missed, int) or max_missed < 1:
            raise HilError(f"max_missed must be an integer >= 1, got {max_missed!r}")
        self.max_missed = max_missed
        self.key = check_key(key)
        self.host = str(host)
        if self.key is None and not is_loopback(self.host):
            raise HilError(f"the rig host {self.host!r} is not a loopback address: a rig "
                           "elsewhere needs a pre-shared key (key_file), so that every "
                           "datagram is authenticated")
        try:
            addr = socket.getaddrinfo(self.host, self.port, socket.AF_INET, socket.SOCK_DGRAM)
        except OSError as exc:
            raise HilError(f"cannot resolve the rig host {self.host!r}: {exc}") from None
        self.address = addr[0][4]
        self.stats = BridgeStats()
        self.last_sent: Request | None = None
        self.last_status = STATUS_OK
        self.session: int | None = None  # the rig's session id, after hello()
        self._seq = 0
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._sock.connect(self.address)  # the kernel drops datagrams from anyone else

    # -- low level
    def _send(self, req: Request) -> None:
        self.last_sent = req
        try:
            self._sock.send(encode_request(req, self.key))
        except OSError:
            pass  # a refused/unreachable port shows up as a missing reply

    def _receive(self, seq: int, nonce: int | None = None) -> Reply | None:
        """The reply of ``seq`` (or of the HELLO with ``nonce``) within the timeout.

        Counts late replies of the session and rejected datagrams; None if missed.
        """
        deadline = time.monotonic() + self.timeout
        stats = self.stats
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
                rep = decode_reply(data, self.key)
            except AuthenticationError:
                stats.rejected += 1
                stats.bad_tag += 1
                continue
            except ProtocolError:
                stats.rejected += 1
                continue
            if nonce is not None:  # waiting for the HELLO reply
                if rep.seq == 0 and rep.nonce == nonce and rep.session != 0:
                    return rep
                stats.rejected += 1
                continue
            if rep.session != self.session:
                stats.rejected += 1
                continue
            if rep.seq == seq % _SEQ_MOD:
                return rep
            if 0 < (seq - rep.seq) % _SEQ_MOD <= seq:  # an older one of this session
                stats.late += 1
            else:
                stats.rejected += 1

    def hello(self) -> Reply:
        """Start a session: the rig re-arms and returns its current outputs.

        Sends a HELLO with a fresh random nonce, up to ``max_missed`` times; the
        reply gives the session id every later datagram carries.

        Raises
        ------
        BridgeTimeoutError
            If the rig does not answer.
        RigStoppedError
            If the rig answers that it is stopped.
        """
        self._seq = 0
        self.session = None
        nonce = secrets.randbits(64) or 1
        req = Request(0, FLAG_HELLO, 0.0, 0.0, 0.0, session=nonce)
        for _ in range(self.max_missed):
            self._send(req)
            rep = self._receive(0, nonce=nonce)
            if rep is not None:
                self.session = rep.session
                self.last_status = rep.status
                if rep.status & STATUS_STOPPED:
                    self._stopped(rep, 0.0)
                return rep
        raise BridgeTimeoutError(
            f"no answer from the rig at {self.host}:{self.port} to {self.max_missed} "
            f"HELLO requests (timeout {self.timeout:g} s each); is the rig running, "
            "free (not serving another controller), speaking protocol version 2 and "
            "using the same key?")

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
        BridgeInputError
            If an input or ``t`` is not finite, or ``h`` is outside
            ``(0, H_MAX]``; nothing was sent.
        BridgeTimeoutError
            At the ``max_missed``-th missed step in a row, after sending a STOP
            datagram (omega_d = 0).
        RigStoppedError
            If the rig reports that it stopped (after sending a STOP).
        RigStatusError
            If the reply reports a time gap, a bad input or a step not made, or
            its time is not ``t + h`` (after sending a STOP).
        HilError
            Before :meth:`hello`.
        """
        if self.session is None:
            raise HilError("exchange before hello(): no session with the rig")
        for name, value in (("t", t), ("h", h), ("omega_d", omega_d), ("phi_L_in", phi_L_in),
                            ("tau_h", tau_h)):
            if not math.isfinite(value):
                raise BridgeInputError(f"{name} = {value!r} at t = {t!r} s is not finite; "
                                       "nothing was sent to the rig")
        if not 0.0 < h <= H_MAX:
            raise BridgeInputError(f"h = {h!r} s at t = {t!r} s is outside (0, {H_MAX:g}] s, "
                                   "the largest step a rig executes (H_MAX); nothing was sent")
        self._seq = (self._seq + 1) % _SEQ_MOD
        self._send(Request(self._seq, 0, t, h, omega_d, phi_L_in, tau_h, self.session))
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
        self._check_step_reply(rep, t, h)
        return rep

    def _stopped(self, rep: Reply, t: float) -> None:
        self.stop(t)
        raise RigStoppedError(f"the rig at {self.host}:{self.port} reports it stopped "
                              f"safely (status {rep.status}: {status_text(rep.status)}) at "
                              f"t = {t!r} s; sent omega_d = 0")

    def _check_step_reply(self, rep: Reply, t: float, h: float) -> None:
        if rep.status & STATUS_STOPPED:
            self._stopped(rep, t)
        if rep.status & STATUS_FAILS_STEP:
            self.stop(t)
            raise RigStatusError(
                f"the rig at {self.host}:{self.port} answered the step at t = {t!r} s "
                f"(h = {h!r} s) with status {rep.status} ({status_text(rep.status)}); "
                "sent omega_d = 0")
        end = t + h
        if not reply_time_ok(rep.t, end, h):
            self.stop(t)
            raise RigStatusError(
                f"the rig at {self.host}:{self.port} answered the step at t = {t!r} s with "
                f"a measurement at t = {rep.t!r} s instead of t + h = {end!r} s; the clocks "
                "disagree; sent omega_d = 0")

    def stop(self, t: float = 0.0) -> None:
        """Send a STOP datagram: omega_d = 0, end of the session (no reply awaited)."""
        if self.session is None:
            return  # no session: nothing the rig would accept
        self._seq = (self._seq + 1) % _SEQ_MOD
        self._send(Request(self._seq, FLAG_STOP, t, 0.0, 0.0, session=self.session))

    def close(self) -> None:
        """Close the socket."""
        self._sock.close()

    def __enter__(self) -> BridgeClient:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
