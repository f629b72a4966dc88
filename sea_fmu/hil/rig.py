"""A virtual rig: :class:`~sea_fmu.core.plant.SeaPlantModel` served on a UDP port.

The protocol is :mod:`.protocol`.
"""

from __future__ import annotations

import socket
import threading
import time
from dataclasses import dataclass, field

from ..core.errors import SeaFmuError
from ..core.plant import SeaPlantModel
from .protocol import (
    _SEQ_MOD,
    FLAG_HELLO,
    FLAG_STOP,
    REPLY_VALUES,
    STATUS_BAD_INPUT,
    STATUS_OK,
    STATUS_STOPPED,
    STATUS_TIME_GAP,
    HilError,
    ProtocolError,
    Reply,
    Request,
    _check_port,
    _check_positive,
    decode_request,
    encode_reply,
    is_loopback,
)

__all__ = ["RigReport", "VirtualRig"]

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
    """A :class:`~sea_fmu.core.plant.SeaPlantModel` served as a rig on a loopback UDP port.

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
