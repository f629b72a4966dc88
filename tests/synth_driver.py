"""The C synthesis of the native SeaController behind a pipe (tests/c_synth/synth_driver.c):
compiled from the package's own sources, one request a line, the design or the refusal
back. Used by tests/fmu/test_native_synthesis.py and tests/cosim/test_adversarial_validate.py."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import numpy as np
import waits

from sea_fmu.core import interface
from sea_fmu.fmu.native import native_source_dir

CC = os.environ.get("CC", "cc").split()
TESTS = Path(__file__).resolve().parent
DRIVER = TESTS / "c_synth" / "synth_driver.c"
SYNTH_SOURCES = ("sea_synthesis.c", "poly.c", "sea_linalg.c")
WARNINGS = ("-Wall", "-Wextra", "-std=c99", "-pedantic", "-Werror")
#: The driver's argument order (synth_driver.c).
ORDER = ("J_A", "b_f", "K_s", "K_pv", "K_iv", "omega_max", "rho", "lam", "k", "Kp", "Ki", "Ts",
         "T_f", "compensator_cutoff_hz", "I_d", "T_d")
CODES = ("structure", "compensator_kind", "method", "pade_order")
DEFAULTS = {v.name: v.start for v in interface.variables("SeaController")
            if v.causality == "parameter"}


def compile_driver(out: Path, flags: tuple[str, ...] = ()) -> Path:
    """The driver built at ``out`` (warning-free, or the assertion says why)."""
    src = native_source_dir()
    cmd = [*CC, *WARNINGS, "-O2", *flags, "-I", str(src), str(DRIVER),
           *(str(src / f) for f in SYNTH_SOURCES), "-o", str(out), "-lm"]
    run = subprocess.run(cmd, capture_output=True, text=True)
    assert run.returncode == 0 and not run.stderr.strip(), run.stderr
    return out


class Driver:
    """The C synthesis behind a pipe: one request a line, the answer up to "end"."""

    def __init__(self, exe: Path, env=None):
        self.proc = subprocess.Popen([str(exe)], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     stderr=subprocess.PIPE, text=True, env=env)

    def ask(self, request: str) -> list[str]:
        assert self.proc.stdin is not None and self.proc.stdout is not None
        self.proc.stdin.write(request + "\n")
        self.proc.stdin.flush()
        lines = []
        while (line := self.proc.stdout.readline().rstrip("\n")) != "end":
            assert line or self.proc.poll() is None, "the driver died"
            lines.append(line)
        return lines

    def close(self) -> tuple[int, str]:
        assert self.proc.stdin is not None and self.proc.stderr is not None
        self.proc.stdin.close()
        code = self.proc.wait(timeout=waits.SUBPROCESS)
        return code, self.proc.stderr.read()


def request(values: dict) -> str:
    return "synth " + " ".join([*(repr(float(values[n])) for n in ORDER),
                                *(str(int(values[n])) for n in CODES)])


def parse(lines: list[str]) -> dict | str:
    if lines[0].startswith("error "):
        return lines[0][len("error "):]
    out: dict = {}
    it = iter(lines)
    for line in it:
        head, *rest = line.split()
        if head in ("torque", "compensator", "velocity"):
            n, k = int(rest[0]), int(rest[1])
            rows = {}
            for key in "ABCD":
                key_line = next(it).split()
                assert key_line[0] == key
                rows[key] = np.array([float(x) for x in key_line[1:]])
            out[head] = (rows["A"].reshape(n, n), rows["B"].reshape(n, k), rows["C"], rows["D"])
        else:
            out[head] = np.array([float(x) for x in rest[1:]])
    return out


def c_design(driver: Driver, values: dict) -> dict | str:
    """The C design of ``values`` (FMU parameter names), or its refusal."""
    return parse(driver.ask(request(values)))
