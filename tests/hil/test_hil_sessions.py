"""Sessions that outlive one run: one rig serves session after session.

Each session starts from rest (the plant reset and its noise re-seeded), so the same
requests give the same replies *bit for bit* in every session: the rig runs the same
SeaPlantModel code on the same float64 inputs, and nothing of an earlier session may
survive into the next (a difference would be state leaking across sessions).

Session rules checked: while a session is open a HELLO from another peer is dropped and
counted (the security model: the rig obeys only the controller that opened it); once
the session ends (STOP, or the watchdog when the controller went silent), the next HELLO
from anyone opens the next session.

Waits: :mod:`waits` (generous where the wait is not what is tested; the watchdog test
makes the silence certain and waits :data:`waits.WATCHDOG_FIRES` for it).
"""

from __future__ import annotations

import math
import re
import subprocess
import sys
from pathlib import Path

import pytest
import waits

from sea_fmu.core.plant import SeaPlantModel
from sea_fmu.hil.bridge import BridgeClient
from sea_fmu.hil.protocol import BridgeTimeoutError
from sea_fmu.hil.rig import VirtualRig

pytestmark = pytest.mark.hil
pytestmark = [pytestmark, pytest.mark.slow]

ROOT = Path(__file__).resolve().parents[2]
LOOPBACK = "127.0.0.1"
H = 1e-3
N = 200   # steps per session


def session(port: int, n: int = N, stop: bool = True) -> list[tuple]:
    """One controller's session: HELLO, ``n`` steps of a fixed command sequence, STOP."""
    with BridgeClient(LOOPBACK, port, timeout=waits.REPLY_TIMEOUT) as client:
        first = client.hello()
        out = [(first.t, tuple(first.values.values()))]
        for k in range(n):
            rep = client.exchange(k * H, H, 20.0 * math.sin(7.0 * k * H))
            out.append((rep.t, tuple(rep.values.values())))
        if stop:
            client.stop()
    return out


def noisy_rig(**kwargs) -> VirtualRig:
    kwargs.setdefault("timeout", waits.RIG_WATCHDOG)
    kwargs.setdefault("wait", waits.RIG_FIRST_HELLO)
    return VirtualRig(SeaPlantModel(noise_variance=0.01, seed=3), **kwargs).start()


def test_every_session_starts_from_rest_bit_for_bit():
    rig = noisy_rig(sessions=3)
    records = [session(rig.port) for _ in range(3)]
    rig.join(waits.JOIN)
    assert records[1] == records[0] and records[2] == records[0]
    assert records[0][-1][1] != records[0][0][1]   # the plant moved (and the noise is on)
    assert [r.steps for r in rig.finished] == [N, N, N]
    assert all("controller sent STOP" in r.reason for r in rig.finished)
    assert len({r.peer for r in rig.finished}) == 3   # three controllers, one rig
    assert rig.command == 0.0
    rig.close()


def test_a_hello_from_another_peer_waits_for_the_session_to_end():
    """Another controller's HELLO during a session is dropped and counted (it fails to
    start, with the message); after the first controller's STOP it opens session 2."""
    rig = noisy_rig(sessions=2)
    with BridgeClient(LOOPBACK, rig.port, timeout=waits.REPLY_TIMEOUT) as first:
        first.hello()
        first.exchange(0.0, H, 1.0)
        with BridgeClient(LOOPBACK, rig.port, timeout=waits.MISS_TIMEOUT,
                          max_missed=1) as second:
            with pytest.raises(BridgeTimeoutError, match="not serving another controller"):
                second.hello()
        assert first.exchange(H, H, 1.0).t == 2 * H   # the session went on unchanged
        first.stop()
    assert session(rig.port, 5) == session_ref(5)
    rig.join(waits.JOIN)
    one, two = rig.finished
    assert one.refused_hellos == 1 and one.foreign == 1 and one.steps == 2
    assert two.rejected == 0 and two.steps == 5


def session_ref(n: int) -> list[tuple]:
    rig = noisy_rig()
    out = session(rig.port, n)
    rig.close()
    return out


def test_a_session_ended_by_the_watchdog_frees_the_rig_for_the_next():
    rig = noisy_rig(sessions=2, timeout=waits.WATCHDOG_FIRES)
    session(rig.port, 10, stop=False)     # the controller goes silent without STOP
    assert waits.until(lambda: len(rig.finished) == 1)
    assert "silent" in rig.finished[0].reason and rig.command == 0.0
    assert session(rig.port, 10) == session_ref(10)
    rig.join(waits.JOIN)
    assert len(rig.finished) == 2 and "STOP" in rig.finished[1].reason
    rig.close()


def test_rig_command_serves_sessions_until_n(tmp_path):
    """``sea-fmu rig --sessions 2``: two controllers one after the other, a line per
    session, exit 0 after the second."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "sea_fmu.cli", "rig", "--port", "0", "--fast", "--sessions",
         "2", "--timeout", str(waits.RIG_WATCHDOG), "--wait", str(waits.RIG_FIRST_HELLO)],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        lines = []
        while True:
            line = proc.stdout.readline()
            assert line, "".join(lines)
            lines.append(line)
            m = re.search(r"listening on udp://127\.0\.0\.1:(\d+)", line)
            if m:
                port = int(m.group(1))
                break
        first, second = session(port, 20), session(port, 20)
        out, _ = proc.communicate(timeout=waits.SUBPROCESS)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, out
    assert first == second
    assert re.search(r"^session 1 \(controller 127\.0\.0\.1:\d+\) ended: controller sent "
                     r"STOP .*; 20 steps", out, re.M), out
    assert re.search(r"^session 2 .* ended: .*; 20 steps", out, re.M), out
    assert "rig stopped: --sessions 2 served; 2 sessions, 40 steps" in out, out


def test_a_sweep_with_one_worker_runs_through_one_rig(tmp_path):
    """``sea-fmu sweep --workers 1`` of scenarios/hil_bridge.yaml (controller.rho +-20 %,
    2 samples x 2 variants = 4 runs, 4 sessions of one ``sea-fmu rig``) gives the rows of
    the same sweep on the SeaPlant FMU, every figure equal (bit for bit: each session
    starts from rest, so run k through the rig is run k on the FMU)."""
    import csv

    import yaml
    from rig_process import RIG_COMMANDS, RigProcess

    doc = yaml.safe_load((ROOT / "scenarios" / "hil_bridge.yaml").read_text())
    doc["sweep"] = {"method": "lhs", "samples": 2, "seed": 1,
                    "parameters": {"controller.rho": {"kind": "uniform", "relative": 0.2}}}

    def sweep(doc, name) -> list[dict]:
        path = tmp_path / f"{name}.yaml"
        path.write_text(yaml.safe_dump(doc, sort_keys=False))
        r = subprocess.run([sys.executable, "-m", "sea_fmu.cli", "sweep", str(path),
                            "--workers", "1", "--stop-time", "1.5", "--no-plots", "--out",
                            str(tmp_path / name)], capture_output=True, text=True,
                           timeout=waits.SUBPROCESS)
        assert r.returncode == 0, r.stdout + r.stderr
        with open(tmp_path / name / "sweep.csv", newline="") as fh:
            return list(csv.DictReader(fh))

    with RigProcess(RIG_COMMANDS["python"], "--fig9-noise", "--seed", "1", "--sessions",
                    "4") as rig:
        doc["instances"]["plant"]["parameters"].update(port=rig.port,
                                                        timeout=waits.REPLY_TIMEOUT)
        bridged = sweep(doc, "bridged")
        code, out = rig.finish()
    assert code == 0 and out.count("controller sent STOP") == 4, out
    doc["instances"]["plant"] = {"fmu": "SeaPlant", "parameters": {
        "load_mode": 0, "noise_variance": 0.01, "seed": 1}}
    plain = sweep(doc, "plain")
    assert len(bridged) == len(plain) == 4
    assert all(row["status"] == "ok" for row in bridged + plain)
    figures = [k for k in plain[0] if "." in k]
    assert "tracking.rms_error" in figures
    for a, b in zip(bridged, plain, strict=True):
        assert (a["sample"], a["variant"]) == (b["sample"], b["variant"])
        for k in figures:
            assert float(a[k]) == float(b[k]), (a["sample"], a["variant"], k)
