"""Faults on the HIL link survived and counted, through tests/udp_fault_proxy.py.

Every test runs a bridge (a :class:`~sea_fmu.hil.bridge.BridgeClient`, or the
SeaPlantBridge FMU in the Fig. 9 loop) against a rig *command* (tests/rig_process.py:
``sea-fmu rig`` today; the C rig is one more entry of ``RIG_COMMANDS``), one process
per module serving one session per test, through a :class:`FaultProxy` whose faults
are seeded and bounded. What is proved:

* no fault: the replies are those of the direct link, bit for bit (the proxy copies
  bytes; any difference would be a proxy or session bug);
* lost, duplicated, delayed and corrupted *replies* within ``max_missed``: the run
  completes; every missed step is a fault the proxy applied, the bridge's counters
  (missed, lost, late, duplicates, rejected) equal the proxy's counts, every reply
  accepted is bit-identical to the direct link's reply of the same step, and the
  FMU holds its outputs over a missed step;
* beyond ``max_missed``: a clean failure naming the time and the counts, and the rig
  sees the STOP (its session ends "controller sent STOP");
* a corrupted datagram is never applied. With a key: refused by its tag (bridge:
  rejected, bad tag; rig: "unauthenticated"); a corrupted request is then a lost
  request, which the rig reports as a time gap at the next step, failing the run
  cleanly. Without a key only the protocol's own fields protect (size, version,
  flags, session id, seq, the reply's time and status): corrupted there it is
  dropped; corrupted in a measurement it is *not* detected (a test shows it) — an
  unkeyed link is loopback only, where nothing alters datagrams in transit, and any
  link that can alter them needs the key (sea_fmu/hil/protocol.py, "Security model").

A lost *request* is not survivable by design (the rig would miss a plant step):
the next reply has the time-gap bit and the bridge stops the run (tested).

Waits: a missed reply costs the bridge's timeout, here :data:`waits.MISS_TIMEOUT`
(10^4 times an idle loopback exchange, so a reply the proxy forwarded is never
counted missed), and the faults are few (bounded by ``max_faults``); delays that
must be late are 1.5 x that timeout, and the proxy releases them long before the
test ends. Rig and proxy waits are safety nets (:mod:`waits`).
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np
import pytest
import waits
import yaml
from rig_process import RIG_COMMANDS, RigProcess
from udp_fault_proxy import TO_BRIDGE, TO_RIG, FaultProxy, Faults

from sea_fmu.hil.bridge import BridgeClient
from sea_fmu.hil.protocol import BridgeTimeoutError, RigStatusError

pytestmark = pytest.mark.hil
pytestmark = [pytestmark, pytest.mark.slow]

ROOT = Path(__file__).resolve().parents[2]
LOOPBACK = "127.0.0.1"
H = 1e-3
N = 120           # steps of a session
MAX_MISSED = 3
SESSION = (8, 16)  # reply bytes of the session id (protocol.REPLY)
VALUES = (32, 88)  # reply bytes of tau_L_meas .. omega_cmd


def command(k: int) -> float:
    return 20.0 * math.sin(7.0 * k * H)


@pytest.fixture(scope="module", params=list(RIG_COMMANDS), ids=list(RIG_COMMANDS))
def rig_command(request):
    return RIG_COMMANDS[request.param]


@pytest.fixture(scope="module")
def key_file(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("key") / "rig.key"
    path.write_text("f3" * 32 + "\n")
    path.chmod(0o600)
    return path


@pytest.fixture(scope="module")
def rigs(rig_command, key_file):
    """One rig process without a key and one with, each serving session after session."""
    with RigProcess(rig_command, "--fig9-noise", "--seed", "1") as plain, \
            RigProcess(rig_command, "--fig9-noise", "--seed", "1", "--key-file",
                       str(key_file)) as keyed:
        yield {None: plain, "key": keyed}


def key_bytes(key_file: Path) -> bytes:
    from sea_fmu.hil.protocol import load_key

    return load_key(key_file)


def session(port: int, key: bytes | None = None, n: int = N, timeout: float | None = None,
            max_missed: int = MAX_MISSED, proxy: FaultProxy | None = None):
    """HELLO, ``n`` steps of :func:`command`, STOP; the replies (None: missed) and stats.

    With ``proxy``: before the last step, wait until it holds nothing back, so that
    every late or duplicated reply is in the bridge's socket when the last step reads."""
    with BridgeClient(LOOPBACK, port, timeout=timeout or waits.REPLY_TIMEOUT,
                      max_missed=max_missed, key=key) as client:
        client.hello()
        try:
            replies = [client.exchange(k * H, H, command(k)) for k in range(n - 1)]
            if proxy is not None:
                assert waits.until(lambda: proxy.pending() == 0, waits.SUBPROCESS)
                time.sleep(0.1)  # the last datagram released reaches the socket (loopback)
            replies.append(client.exchange((n - 1) * H, H, command(n - 1)))
        finally:
            client.stop()  # the rig's session ends even if this test fails
    return replies, client.stats


@pytest.fixture(scope="module")
def direct(rigs, key_file):
    """The direct link's replies (no proxy), keyed and not: what every test compares to."""
    return {which: session(rig.port, key_bytes(key_file) if which else None)[0]
            for which, rig in rigs.items()}


def values(replies) -> list:
    return [None if r is None else (r.t, tuple(r.values.values())) for r in replies]


def rig_line(rig: RigProcess, proxy: FaultProxy) -> str:
    """The rig's line for the proxy's session (printed when it ends)."""
    assert waits.until(lambda: rig.session_line(proxy.rig_facing_port) is not None), \
        rig.output
    return rig.session_line(proxy.rig_facing_port)


def through(rigs, key_file, which=None, to_rig=Faults(), to_bridge=Faults(), seed=1,
            **kwargs):
    rig = rigs[which]
    proxy = FaultProxy((LOOPBACK, rig.port), to_rig, to_bridge, seed=seed,
                       lifetime=waits.SUBPROCESS)
    return rig, proxy, key_bytes(key_file) if which else None


@pytest.mark.parametrize("which", [None, "key"], ids=["no-key", "key"])
def test_no_fault_is_bit_identical_to_the_direct_link(rigs, key_file, direct, which):
    rig, proxy, key = through(rigs, key_file, which)
    with proxy:
        replies, stats = session(proxy.port, key)
        line = rig_line(rig, proxy)
    assert values(replies) == values(direct[which])
    assert stats.missed == stats.rejected == stats.duplicates == 0
    assert proxy.log == [] and proxy.forwarded[TO_RIG] == N + 2   # HELLO, N steps, STOP
    assert f"; {N} steps" in line and "controller sent STOP" in line


# name: (to_rig faults, to_bridge faults, key, bridge timeout) -> checked against the proxy
LAST = N - 10   # faults only before this datagram: their late copies are read in time
SURVIVED = {
    "lost replies": (Faults(), Faults(loss=0.1, skip=1, last=LAST, max_faults=6,
                                      burst=MAX_MISSED - 1), None),
    "duplicated replies": (Faults(), Faults(duplicate=0.2, skip=1, last=LAST, max_faults=10),
                           None),
    "duplicated requests": (Faults(duplicate=0.2, skip=1, last=LAST, max_faults=10), Faults(),
                            None),
    "late replies": (Faults(), Faults(delay=0.05, delay_s=1.5 * waits.MISS_TIMEOUT, skip=1,
                                      last=LAST, max_faults=3, burst=1), None),
    "reordered replies": (Faults(), Faults(reorder=0.05, hold=1.5 * waits.MISS_TIMEOUT,
                                           skip=1, last=LAST, max_faults=3, burst=1), None),
    "corrupted replies, key": (Faults(), Faults(corrupt=0.1, skip=1, last=LAST, max_faults=6,
                                                burst=MAX_MISSED - 1), "key"),
    "corrupted session ids, no key": (
        Faults(), Faults(corrupt=0.1, corrupt_bytes=SESSION, skip=1, last=LAST, max_faults=6,
                         burst=MAX_MISSED - 1), None),
}


@pytest.mark.parametrize("name", list(SURVIVED))
def test_faults_within_max_missed_are_survived_and_counted(rigs, key_file, direct, name):
    to_rig, to_bridge, which = SURVIVED[name]
    rig, proxy, key = through(rigs, key_file, which, to_rig, to_bridge)
    with proxy:
        replies, stats = session(proxy.port, key, timeout=waits.MISS_TIMEOUT, proxy=proxy)
        line = rig_line(rig, proxy)
    ref = values(direct[which])
    got = values(replies)
    faults = len(proxy.log)
    assert faults >= 1, "the seed must produce faults"
    # every reply accepted is the direct link's, bit for bit; the others were missed
    assert all(g is None or g == r for g, r in zip(got, ref, strict=True)), name
    missed = [k for k, g in enumerate(got) if g is None]
    assert stats.missed == len(missed) and stats.max_in_a_row < MAX_MISSED
    assert stats.sent == N
    dup = proxy.count(TO_BRIDGE, "duplicate") + proxy.count(TO_RIG, "duplicate")
    late = proxy.count(TO_BRIDGE, "delay") + proxy.count(TO_BRIDGE, "reorder")
    lost = proxy.count(TO_BRIDGE, "loss") + proxy.count(TO_BRIDGE, "corrupt")
    assert stats.duplicates == dup, (stats, proxy.log)
    assert stats.missed == late + lost and stats.late == late and stats.lost == lost
    if "corrupted" in name:
        assert stats.rejected == proxy.count(TO_BRIDGE, "corrupt")
        # keyed: refused by the tag (or, a version byte hit, by the version check)
        assert (stats.bad_tag >= 1) if which else (stats.bad_tag == 0)
    assert f"; {N} steps" in line and "controller sent STOP" in line, line
    if "requests" in name:
        assert f"{dup} replays" in line, line


def until_failure(error, rigs, key_file, which, **faults):
    """Steps through a proxy until the bridge raises ``error``: (rig, message, rig's line)."""
    rig, proxy, key = through(rigs, key_file, which, **faults)
    with proxy, BridgeClient(LOOPBACK, proxy.port, timeout=waits.MISS_TIMEOUT,
                             max_missed=MAX_MISSED, key=key) as client:
        client.hello()
        with pytest.raises(error) as err:
            for k in range(N):
                client.exchange(k * H, H, command(k))
        return rig, str(err.value), rig_line(rig, proxy)


def test_beyond_max_missed_the_run_fails_cleanly_and_the_rig_sees_stop(rigs, key_file):
    """Every reply from step 20 on lost: the 3rd missed step in a row fails, naming its
    time and the counts; the STOP reaches the rig (requests are not faulted)."""
    rig, msg, line = until_failure(BridgeTimeoutError, rigs, key_file, None,
                                   to_bridge=Faults(loss=1.0, skip=21, max_faults=MAX_MISSED))
    t_fail = 22 * H
    assert f"at t = {t_fail!r} s" in msg and "sent omega_d = 0" in msg, msg
    assert f"for {MAX_MISSED} steps in a row" in msg
    assert f"{MAX_MISSED} missed ({MAX_MISSED} lost, 0 late) of 23 steps" in msg, msg
    assert "controller sent STOP" in line and "; 23 steps" in line, line


@pytest.mark.parametrize("which, to_rig, words", [
    ("key", Faults(corrupt=1.0, skip=11, max_faults=1), "1 unauthenticated"),
    (None, Faults(loss=1.0, skip=11, max_faults=1), None),
], ids=["corrupted-request-key", "lost-request"])
def test_a_lost_or_refused_request_stops_the_run_at_the_time_gap(rigs, key_file, which,
                                                                  to_rig, words):
    """Request 10 (the 11th datagram after the HELLO) corrupted (keyed: refused by its
    tag, never applied) or lost: the rig did not step, the bridge misses that step, and
    the next reply carries the time-gap bit: the bridge sends STOP and fails naming the
    time and the counts; the rig's session ends on that STOP."""
    rig, msg, line = until_failure(RigStatusError, rigs, key_file, which, to_rig=to_rig)
    assert f"step at t = {11 * H!r} s" in msg and "time gap" in msg, msg
    assert "1 missed (1 lost, 0 late) of 12 steps" in msg, msg
    assert "controller sent STOP" in line and "1 time gaps" in line, line
    assert "; 11 steps" in line, line     # step 10 was never applied
    if words:
        assert words in rig.output.split(line, 1)[1].splitlines()[0], rig.output


def test_without_a_key_a_corrupted_measurement_is_not_detected(rigs, key_file, direct):
    """The documented limit of an unkeyed link: a byte altered inside a reply's
    measurements passes every check the protocol has without a key, and is applied.
    Hence: unkeyed links on loopback only (nothing alters datagrams there), the key on
    any link that can alter them; with the key the same fault is refused (above)."""
    rig, proxy, key = through(rigs, key_file, None,
                              to_bridge=Faults(corrupt=1.0, corrupt_bytes=VALUES, skip=5,
                                               max_faults=1))
    with proxy:
        replies, stats = session(proxy.port, None, timeout=waits.MISS_TIMEOUT)
        rig_line(rig, proxy)
    got, ref = values(replies), values(direct[None])
    assert stats.missed == stats.rejected == 0
    differ = [k for k in range(N) if got[k] != ref[k]]
    assert differ == [4], differ   # reply 5: the HELLO's, then steps 0..3, then step 4


# ----------------------------------------------------------------------------- the FMU
@pytest.mark.parametrize("native", [False, True], ids=["pythonfmu", "native"])
def test_the_bridge_fmu_holds_its_outputs_and_reports_the_link_statistics(rigs, key_file,
                                                                          tmp_path, native):
    """scenarios/hil_bridge.yaml (two_dof) through the proxy, replies lost at a rate of
    0.1 (at most 5, 2 in a row): the run completes; at a missed step the plant's outputs
    hold the previous step's values; the recorded link statistics equal the proxy's
    counts; up to the first loss the record equals the direct run's bit for bit. For the
    pythonfmu bridge and the native one (tests/hil/test_native_bridge.py)."""
    from sea_fmu.cosim.runner import run

    stop = 0.3
    n = int(round(stop / H))
    doc = yaml.safe_load((ROOT / "scenarios" / "hil_bridge.yaml").read_text())
    stats = ["link_requests", "replies_missed", "replies_lost", "replies_late",
             "replies_duplicate", "replies_rejected", "rtt_last"]
    doc["record"] += [f"plant.{s}" for s in stats]
    for inst in doc["instances"].values():   # native: both, so the compiled loop runs it
        inst["native"] = native

    def bridged(port, timeout):
        doc["instances"]["plant"]["parameters"].update(port=port, timeout=timeout)
        path = tmp_path / f"hil_{port}.yaml"
        path.write_text(yaml.safe_dump(doc, sort_keys=False))
        return run(path, stop_time=stop, write=False, progress=False,
                   variants=["two_dof"])["two_dof"].data

    rig = rigs[None]
    ref = bridged(rig.port, waits.REPLY_TIMEOUT)
    proxy = FaultProxy((LOOPBACK, rig.port),
                       to_bridge=Faults(loss=0.1, skip=1, max_faults=5, burst=2), seed=3,
                       lifetime=waits.SUBPROCESS)
    with proxy:
        got = bridged(proxy.port, waits.MISS_TIMEOUT)
        rig_line(rig, proxy)
    lost = proxy.count(TO_BRIDGE, "loss")
    assert lost >= 1
    assert got["plant.link_requests"][-1] == n
    assert got["plant.replies_missed"][-1] == got["plant.replies_lost"][-1] == lost
    assert got["plant.replies_late"][-1] == got["plant.replies_duplicate"][-1] == 0
    assert got["plant.replies_rejected"][-1] == 0
    missed_rows = np.flatnonzero(np.diff(got["plant.replies_missed"]) > 0) + 1
    assert len(missed_rows) == lost
    outputs = [c for c in ref.dtype.names if c.startswith("plant.") and
               c.split(".")[1] not in stats]
    for row in missed_rows:   # held: the row of a missed step repeats the previous one
        for col in outputs:
            assert got[col][row] == got[col][row - 1], (row, col)
        assert got["plant.rtt_last"][row] == 0.0
    first = missed_rows[0]
    for col in [c for c in ref.dtype.names if c.split(".")[-1] not in stats]:
        assert np.array_equal(got[col][:first], ref[col][:first]), col
    rtt = got["plant.rtt_last"][1:]
    assert np.all(rtt >= 0.0) and np.count_nonzero(rtt) == n - lost
