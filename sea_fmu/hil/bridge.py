"""The controller side of the HIL link: :class:`BridgeClient`, one datagram exchange per step.

It runs inside the ``SeaPlantBridge`` FMU; the protocol is :mod:`.protocol`.
"""

from __future__ import annotations

import socket
import time
from dataclasses import dataclass

from .protocol import (
    _SEQ_MOD,
    FLAG_HELLO,
    FLAG_STOP,
    STATUS_OK,
    STATUS_STOPPED,
    BridgeTimeoutError,
    HilError,
    ProtocolError,
    Reply,
    Request,
    RigStoppedError,
    _check_port,
    _check_positive,
    decode_reply,
    encode_request,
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


