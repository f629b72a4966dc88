"""A loopback UDP fault proxy for the HIL tests: it sits between a bridge and a rig.

The bridge is pointed at :attr:`FaultProxy.port` instead of the rig's; the proxy
forwards every request to the rig from a socket of its own (so the rig's session is
bound to the proxy) and every reply back to the bridge, and on the way applies, per
direction, the faults of a :class:`Faults`: loss, duplication, reordering (a datagram
held back and sent after the next one of its direction), delay and corrupted bytes,
each at a given rate. Nothing here knows the protocol, so a C rig or a native bridge
goes behind it unchanged.

Determinism and bounds:

* the faults are drawn from :class:`random.Random` seeded by ``seed`` and the
  direction, one draw sequence per datagram in the order the datagrams arrive, so the
  same run meets the same faults;
* ``skip`` datagrams of a direction pass untouched first (the HELLO exchange, say),
  and those from index ``last`` on,
  at most ``max_faults`` datagrams of a direction are faulted, and never more than
  ``burst`` in a row (so a test can stay within the bridge's ``max_missed``);
* a held (reordered) datagram is sent at the latest ``hold`` seconds after it came,
  a delayed one ``delay_s`` after it came: nothing is held for ever;
* the proxy's thread ends after ``lifetime`` seconds at most (a safety net) or at
  :meth:`FaultProxy.close`;
* loopback only: it binds 127.0.0.1 and refuses a rig that is not on loopback.

:attr:`FaultProxy.log` lists every fault applied as ``(direction, index, kind)``
(index: the datagram's number in its direction, from 0), and
:meth:`FaultProxy.count` counts them, so a test compares the bridge's and the rig's
counters with what was really done.
"""

from __future__ import annotations

import heapq
import ipaddress
import random
import selectors
import socket
import threading
import time
from dataclasses import dataclass

__all__ = ["Faults", "FaultProxy", "TO_RIG", "TO_BRIDGE"]

TO_RIG, TO_BRIDGE = "to_rig", "to_bridge"
KINDS = ("loss", "duplicate", "reorder", "delay", "corrupt")


@dataclass(frozen=True)
class Faults:
    """The faults of one direction: rates in [0, 1] per datagram, and their bounds.

    Attributes
    ----------
    loss, duplicate, reorder, delay, corrupt : float
        Probability that a datagram is dropped, sent twice, held and sent after the
        next one, sent ``delay_s`` late, or sent with one byte altered. One datagram
        gets at most one fault (drawn in this order).
    delay_s : float
        How late a delayed datagram is sent [s].
    hold : float
        Longest a reordered datagram waits for the next one [s].
    corrupt_bytes : (int, int) or None
        The byte range ``[lo, hi)`` a corruption alters (None: the whole datagram).
    skip : int
        Datagrams passed untouched before any fault.
    last : int or None
        Datagrams from this index on pass untouched (None: no limit).
    max_faults : int
        Datagrams faulted at most.
    burst : int or None
        Consecutive datagrams faulted at most (None: no limit).
    """

    loss: float = 0.0
    duplicate: float = 0.0
    reorder: float = 0.0
    delay: float = 0.0
    corrupt: float = 0.0
    delay_s: float = 0.0
    hold: float = 1.0
    corrupt_bytes: tuple[int, int] | None = None
    skip: int = 0
    last: int | None = None
    max_faults: int = 1000
    burst: int | None = None

    def __post_init__(self):
        for name in KINDS:
            rate = getattr(self, name)
            if not 0.0 <= rate <= 1.0:
                raise ValueError(f"Faults.{name} = {rate!r}: a rate must be in [0, 1]")
        if self.delay_s < 0 or self.hold < 0 or self.skip < 0 or self.max_faults < 0:
            raise ValueError("Faults: delay_s, hold, skip and max_faults must be >= 0")


class _Direction:
    def __init__(self, name: str, faults: Faults, seed: int):
        self.name, self.faults = name, faults
        self.rng = random.Random(f"{seed}:{name}")
        self.index = 0          # datagrams seen
        self.faulted = 0
        self.in_a_row = 0
        self.held: tuple[float, bytes] | None = None  # (release time, datagram)

    def draw(self) -> str | None:
        """The fault of the next datagram (None: passed as it is)."""
        f, i = self.faults, self.index
        self.index += 1
        draws = [self.rng.random() for _ in KINDS]  # always 5 draws: one sequence per run
        if i < f.skip or (f.last is not None and i >= f.last) or self.faulted >= f.max_faults or \
                (f.burst is not None and self.in_a_row >= f.burst):
            self.in_a_row = 0
            return None
        for kind, u in zip(KINDS, draws, strict=True):
            if u < getattr(f, kind):
                self.faulted += 1
                self.in_a_row += 1
                return kind
        self.in_a_row = 0
        return None


class FaultProxy:
    """Forward UDP datagrams between one bridge and a rig on loopback, with faults.

    Parameters
    ----------
    rig : (str, int)
        The rig's address (a loopback address).
    to_rig, to_bridge : Faults
        The faults of requests and of replies.
    seed : int
        Seed of the fault draws.
    lifetime : float
        The proxy stops after this many seconds at most [s] (a safety net).
    """

    POLL = 0.01  # longest sleep of the proxy's loop [s]

    def __init__(self, rig: tuple[str, int], to_rig: Faults = Faults(),
                 to_bridge: Faults = Faults(), seed: int = 0, lifetime: float = 300.0):
        if not ipaddress.ip_address(rig[0]).is_loopback:
            raise ValueError(f"the fault proxy works on loopback only, not {rig[0]!r}")
        self.rig = (rig[0], int(rig[1]))
        self._front = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)  # the bridge's side
        self._front.bind(("127.0.0.1", 0))
        self._back = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)   # the rig's side
        self._back.bind(("127.0.0.1", 0))
        self._back.connect(self.rig)
        self.port = self._front.getsockname()[1]
        #: The port the rig sees as its controller's.
        self.rig_facing_port = self._back.getsockname()[1]
        self._bridge: tuple[str, int] | None = None
        self._dirs = {TO_RIG: _Direction(TO_RIG, to_rig, seed),
                      TO_BRIDGE: _Direction(TO_BRIDGE, to_bridge, seed)}
        self._timers: list[tuple[float, int, str, bytes]] = []  # (due, n, direction, data)
        self._n = 0
        self.log: list[tuple[str, int, str]] = []
        self.forwarded = {TO_RIG: 0, TO_BRIDGE: 0}
        self._stop = threading.Event()
        self._deadline = time.monotonic() + lifetime
        self._thread = threading.Thread(target=self._loop, daemon=True, name="udp-fault-proxy")
        self._thread.start()

    # -- the loop
    def _send(self, direction: str, data: bytes) -> None:
        try:
            if direction == TO_RIG:
                self._back.send(data)
            elif self._bridge is not None:
                self._front.sendto(data, self._bridge)
            self.forwarded[direction] += 1
        except OSError:
            pass  # e.g. the rig is gone: as a lost datagram

    def _later(self, due: float, direction: str, data: bytes) -> None:
        self._n += 1
        heapq.heappush(self._timers, (due, self._n, direction, data))

    def _handle(self, direction: str, data: bytes) -> None:
        d = self._dirs[direction]
        index = d.index
        kind = d.draw()
        now = time.monotonic()
        if d.held is not None:   # a reordered datagram goes after this one
            held, d.held = d.held[1], None
            release = [held]
        else:
            release = []
        if kind is not None:
            self.log.append((direction, index, kind))
        if kind == "loss":
            pass
        elif kind == "duplicate":
            self._send(direction, data)
            self._send(direction, data)
        elif kind == "reorder":
            d.held = (now + d.faults.hold, data)
        elif kind == "delay":
            self._later(now + d.faults.delay_s, direction, data)
        elif kind == "corrupt":
            lo, hi = d.faults.corrupt_bytes or (0, len(data))
            hi = min(hi, len(data))
            buf = bytearray(data)
            if lo < hi:
                pos = d.rng.randrange(lo, hi)
                buf[pos] ^= d.rng.randrange(1, 256)
            self._send(direction, bytes(buf))
        else:
            self._send(direction, data)
        for held in release:
            self._send(direction, held)

    def _due(self) -> None:
        now = time.monotonic()
        while self._timers and self._timers[0][0] <= now:
            _, _, direction, data = heapq.heappop(self._timers)
            self._send(direction, data)
        for d in self._dirs.values():
            if d.held is not None and d.held[0] <= now:
                data, d.held = d.held[1], None
                self._send(d.name, data)

    def _loop(self) -> None:
        sel = selectors.DefaultSelector()
        sel.register(self._front, selectors.EVENT_READ, TO_RIG)
        sel.register(self._back, selectors.EVENT_READ, TO_BRIDGE)
        try:
            while not self._stop.is_set() and time.monotonic() < self._deadline:
                for key, _ in sel.select(self.POLL):
                    try:
                        if key.data == TO_RIG:
                            data, peer = self._front.recvfrom(4096)
                            if self._bridge is None:
                                self._bridge = peer
                            elif peer != self._bridge:
                                continue  # one bridge per proxy
                        else:
                            data = self._back.recv(4096)
                    except OSError:
                        continue
                    self._handle(key.data, data)
                self._due()
        finally:
            sel.close()

    # -- results
    def pending(self) -> int:
        """Datagrams the proxy holds or delays now (not yet sent)."""
        return len(self._timers) + sum(d.held is not None for d in self._dirs.values())

    def count(self, direction: str, kind: str | None = None) -> int:
        """Faults applied in ``direction`` (of ``kind``, or all)."""
        return sum(1 for d, _, k in self.log if d == direction and (kind is None or k == kind))

    def close(self) -> None:
        """Stop the thread (within :data:`POLL`) and close the sockets."""
        self._stop.set()
        self._thread.join(60.0)
        self._front.close()
        self._back.close()

    def __enter__(self) -> FaultProxy:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
