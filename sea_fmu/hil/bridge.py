"""The controller side of the HIL link: :class:`BridgeClient`, one datagram exchange per step.

It runs inside the ``SeaPlantBridge`` FMU; the protocol (version 2: session id,
sequence window, optional HMAC key) is :mod:`.protocol`.

Bounded waits
-------------
=================  ========  =====================================================
setting            limit     reason
=================  ========  =====================================================
``timeout``        30 s      :data:`MAX_TIMEOUT`: one step waits at most this for
                             its reply, so no step of a run is held longer than
                             the 30 s a step may take; a rig answers within one
                             step (at most ``H_MAX`` = 1 s) plus the link
``max_missed``     1000      :data:`MAX_MISSED`: steps in a row with held outputs
                             before the bridge stops (1 s at 1 kHz; more is a
                             lost rig, not a lossy link)
HELLO handshake    30 s      :data:`MAX_HELLO_WAIT`: the HELLO is sent up to
                             ``max_missed`` times, but no more often than fits in
                             this, so initialisation is held at most 30 s too
=================  ========  =====================================================

:func:`check_settings` is the one check of the two settings (the client's, so
the FMU's when it leaves initialisation, and a scenario's for a SeaPlantBridge
instance). The wait for a reply is made of slices of at most
:data:`sea_fmu.core.waiting.WAIT_SLICE` (0.1 s); between slices it asks whether
the host's run has a deferred SIGINT or SIGTERM pending
(:func:`sea_fmu.core.waiting.pending_signal`) and, if so, sends a STOP and raises
:class:`WaitInterrupted` at once instead of waiting out the timeout.
"""

from __future__ import annotations

import math
import secrets
import socket
import time
from collections import deque
from dataclasses import dataclass

from ..core.errors import ParameterError
from ..core.waiting import WAIT_SLICE, pending_signal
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
    check_key,
    decode_reply,
    encode_request,
    is_loopback,
    reply_time_ok,
    status_text,
)

__all__ = ["BridgeStats", "BridgeClient", "BridgeSettingError", "WaitInterrupted",
           "MAX_TIMEOUT", "MAX_MISSED", "MAX_HELLO_WAIT", "check_settings"]

#: Longest wait for one reply [s] (see the module's table).
MAX_TIMEOUT = 30.0
#: Most steps in a row without a reply that may be tolerated.
MAX_MISSED = 1000
#: Longest HELLO handshake [s]: at most ``MAX_HELLO_WAIT / timeout`` HELLOs (at least one).
MAX_HELLO_WAIT = 30.0


class BridgeSettingError(HilError, ParameterError):
    """``timeout`` or ``max_missed`` is not a number in its range (names the field)."""


class WaitInterrupted(HilError):
    """The wait for the rig's reply ended early: the host's run has a signal pending.

    Attributes
    ----------
    signum : int
        The pending signal.
    """

    def __init__(self, signum: int, message: str):
        self.signum = int(signum)
        super().__init__(message)


def check_settings(timeout, max_missed) -> tuple[float, int]:
    """The bridge's ``timeout`` [s] and ``max_missed`` [1], checked; the one rule.

    Returns
    -------
    (float, int)
        The checked values.

    Raises
    ------
    BridgeSettingError
        Naming the field: ``timeout`` must be a finite number in
        ``(0, MAX_TIMEOUT]``, ``max_missed`` an integer in ``1..MAX_MISSED`` (a
        boolean is neither).

    Examples
    --------
    >>> check_settings(0.1, 3)
    (0.1, 3)
    """
    if isinstance(timeout, bool) or not isinstance(timeout, int | float):
        raise BridgeSettingError("timeout", f"must be a number of seconds, got {timeout!r}")
    try:
        t = float(timeout)
    except OverflowError:  # an integer beyond the floats
        t = math.inf
    if not (math.isfinite(t) and 0.0 < t <= MAX_TIMEOUT):
        raise BridgeSettingError("timeout", f"must be finite, > 0 and at most MAX_TIMEOUT = "
                                 f"{MAX_TIMEOUT:g} s (the longest a step may wait for its "
                                 f"reply), got {timeout!r}")
    if isinstance(max_missed, bool) or not isinstance(max_missed, int) \
            or not 1 <= max_missed <= MAX_MISSED:
        raise BridgeSettingError("max_missed", f"must be an integer in 1..{MAX_MISSED} "
                                 f"(MAX_MISSED: steps in a row with held outputs), got "
                                 f"{max_missed!r}")
    return t, int(max_missed)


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
        Missed steps whose reply arrived after all, after the step timed out (its
        first copy; discarded); the lost ones are ``missed - late``.
    in_a_row : int
        Current run of consecutive missed steps.
    max_in_a_row : int
        Longest run of consecutive missed steps.
    rejected : int
        Datagrams dropped that were not a reply of this session: malformed, a
        wrong or missing tag, another session id or nonce, a ``seq`` never sent.
        Corrupted replies are counted here.
    bad_tag : int
        Of ``rejected``: those with a missing or wrong authentication tag.
    duplicates : int
        Replies of the session for a step already answered (a duplicated datagram,
        or the rig's replay of a repeated request), discarded.
    rtt_last : float
        Round-trip time of the last step [s]: from sending its request to accepting
        its reply (wall clock, ``time.perf_counter``); 0.0 if the step was missed.
    """

    sent: int = 0
    received: int = 0
    missed: int = 0
    late: int = 0
    in_a_row: int = 0
    max_in_a_row: int = 0
    rejected: int = 0
    bad_tag: int = 0
    duplicates: int = 0
    rtt_last: float = 0.0

    @property
    def lost(self) -> int:
        """Replies never seen (missed and not arrived late) [1]."""
        return self.missed - self.late

    def counts(self) -> str:
        """The counters as a phrase, for messages: ``"3 missed (2 lost, 1 late) of 100
        steps, 0 duplicate, 1 rejected (1 bad tag)"``."""
        return (f"{self.missed} missed ({self.lost} lost, {self.late} late) of {self.sent} "
                f"steps, {self.duplicates} duplicate, {self.rejected} rejected "
                f"({self.bad_tag} bad tag)")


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
    as late (the first copy of a missed step's reply) or duplicate (any other
    copy) and discarded; the rig never sees a retransmission, so a lost reply
    costs one step of stale measurements, not a repeated plant step. Any other
    datagram is dropped and counted (:attr:`BridgeStats.rejected`).

    A lost *request* is not survivable: the rig then misses a plant step, and
    the next request's ``t`` is not the rig's time; the rig answers with the
    *time gap* bit and the bridge fails the step (STOP sent), because the
    plant's record would no longer be that of the commands sent.
    """

    #: Missed steps remembered to tell a late reply from a duplicate (older ones that
    #: arrive after this many later misses are counted as duplicates).
    MISSED_KEPT = MAX_MISSED

    def __init__(self, host: str = "127.0.0.1", port: int = 50007, timeout: float = 0.1,
                 max_missed: int = 3, key: bytes | None = None):
        self.port = _check_port(port, allow_zero=False)
        self.timeout, self.max_missed = check_settings(timeout, max_missed)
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
        self._missed: deque[int] = deque(maxlen=self.MISSED_KEPT)  # seqs without a reply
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

        Waits in slices of at most ``WAIT_SLICE``. Counts late replies of the
        session and rejected datagrams; None if missed.

        Raises
        ------
        WaitInterrupted
            If the host's run has a signal pending (checked between slices).
        """
        deadline = time.monotonic() + self.timeout
        stats = self.stats
        while True:
            signum = pending_signal()
            if signum:
                raise WaitInterrupted(signum, f"the wait for the rig's reply was interrupted "
                                              f"(signal {signum} pending in the host)")
            left = deadline - time.monotonic()
            if left <= 0.0:
                return None
            self._sock.settimeout(min(left, WAIT_SLICE))
            try:
                data = self._sock.recv(2048)
            except TimeoutError:
                continue  # a slice ended: the deadline and the signals are checked again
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
                if rep.seq in self._missed:  # the first copy of a missed step's reply
                    self._missed.remove(rep.seq)
                    stats.late += 1
                else:
                    stats.duplicates += 1
            else:
                stats.rejected += 1

    def hello(self) -> Reply:
        """Start a session: the rig re-arms and returns its current outputs.

        Sends a HELLO with a fresh random nonce, up to ``max_missed`` times (but
        no more than fit in :data:`MAX_HELLO_WAIT`, and at least once); the reply
        gives the session id every later datagram carries.

        Raises
        ------
        BridgeTimeoutError
            If the rig does not answer.
        RigStoppedError
            If the rig answers that it is stopped.
        WaitInterrupted
            If the host's run has a signal pending.
        """
        self._seq = 0
        self._missed.clear()
        self.session = None
        nonce = secrets.randbits(64) or 1
        req = Request(0, FLAG_HELLO, 0.0, 0.0, 0.0, session=nonce)
        tries = self.hello_tries
        for _ in range(tries):
            self._send(req)
            rep = self._receive(0, nonce=nonce)
            if rep is not None:
                self.session = rep.session
                self.last_status = rep.status
                if rep.status & STATUS_STOPPED:
                    self._stopped(rep, 0.0)
                return rep
        raise BridgeTimeoutError(
            f"no answer from the rig at {self.host}:{self.port} to {tries} "
            f"HELLO request{'s' if tries > 1 else ''} (timeout {self.timeout:g} s each); "
            "is the rig running, "
            "free (not serving another controller), speaking protocol version 2 and "
            "using the same key?")

    @property
    def hello_tries(self) -> int:
        """HELLOs :meth:`hello` sends at most: ``max_missed``, as fit in ``MAX_HELLO_WAIT``."""
        # "/" then a tolerance, not "//": 30 // 0.05 is 599.0 (0.05 is a hair above 1/20)
        return max(1, min(self.max_missed, int(MAX_HELLO_WAIT / self.timeout + 1e-9)))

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
        WaitInterrupted
            If the host's run has a signal pending while waiting (after sending
            a STOP).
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
        sent_at = time.perf_counter()
        self._send(Request(self._seq, 0, t, h, omega_d, phi_L_in, tau_h, self.session))
        self.stats.sent += 1
        try:
            rep = self._receive(self._seq)
        except WaitInterrupted as exc:
            self.stop(t)
            raise WaitInterrupted(exc.signum, f"{exc} at t = {t!r} s; sent omega_d = "
                                              "0") from None
        if rep is None:
            s = self.stats
            s.rtt_last = 0.0
            self._missed.append(self._seq)
            s.missed += 1
            s.in_a_row += 1
            s.max_in_a_row = max(s.max_in_a_row, s.in_a_row)
            if s.in_a_row >= self.max_missed:
                self.stop(t)
                raise BridgeTimeoutError(
                    f"no reply from the rig at {self.host}:{self.port} for {s.in_a_row} "
                    f"steps in a row (max_missed = {self.max_missed}, timeout "
                    f"{self.timeout:g} s) at t = {t!r} s; sent omega_d = 0 "
                    f"({s.counts()})")
            return None
        self.stats.rtt_last = time.perf_counter() - sent_at
        self.stats.received += 1
        self.stats.in_a_row = 0
        self.last_status = rep.status
        self._check_step_reply(rep, t, h)
        return rep

    def _stopped(self, rep: Reply, t: float) -> None:
        self.stop(t)
        raise RigStoppedError(f"the rig at {self.host}:{self.port} reports it stopped "
                              f"safely (status {rep.status}: {status_text(rep.status)}) at "
                              f"t = {t!r} s; sent omega_d = 0 ({self.stats.counts()})")

    def _check_step_reply(self, rep: Reply, t: float, h: float) -> None:
        if rep.status & STATUS_STOPPED:
            self._stopped(rep, t)
        if rep.status & STATUS_FAILS_STEP:
            self.stop(t)
            raise RigStatusError(
                f"the rig at {self.host}:{self.port} answered the step at t = {t!r} s "
                f"(h = {h!r} s) with status {rep.status} ({status_text(rep.status)}); "
                f"sent omega_d = 0 ({self.stats.counts()})")
        end = t + h
        if not reply_time_ok(rep.t, end, h):
            self.stop(t)
            raise RigStatusError(
                f"the rig at {self.host}:{self.port} answered the step at t = {t!r} s with "
                f"a measurement at t = {rep.t!r} s instead of t + h = {end!r} s; the clocks "
                f"disagree; sent omega_d = 0 ({self.stats.counts()})")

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
