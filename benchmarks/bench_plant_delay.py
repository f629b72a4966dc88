"""Steps/s of the Python plant with an input delay, before and after the ring-buffer delay line.

A queue-copying delay line copies its whole queue at every step
(``tuple(self._pending)``, kept to undo a refused step), O(T_d / h) per step. Now
it is a ring buffer (:class:`sea_fmu.core.plant.DelayLine`) undone by two indices.

:class:`QueueCopyingPlant` is the plant as it was (commit b83e879): its ``step``,
``_advance_delayed`` and ``reset`` verbatim over today's plant, the deque of
``(instant, command)`` tuples and the copy. The workload is the fixed-load plant
fed a 2 Hz sine command, ``--steps`` steps of ``h`` (default 1e-5 s, so 50 ms of
delay is 5 000 pending commands), for T_d = 0, 1 ms and 50 ms; best of
``--repeat`` runs. Both plants give the same outputs bit for bit (checked here on
the last step, and by tests/cosim/test_adversarial_limits.py). Run: ``python
benchmarks/bench_plant_delay.py [--steps 20000] [--h 1e-5] [--repeat 3]``. Not a test.
"""

from __future__ import annotations

import argparse
import math
import time
from collections import deque

from sea_fmu.core.params import SeaParams
from sea_fmu.core.plant import NonFiniteError, SeaPlantModel


class QueueCopyingPlant(SeaPlantModel):
    """The plant before the ring buffer: a deque of tuples copied at every delayed step."""

    __slots__ = ()

    def reset(self, phi_A0: float = 0.0, phi_L0: float = 0.0) -> None:
        super().reset(phi_A0, phi_L0)
        self._pending = deque()

    def step(self, t: float, h: float, omega_d: float, phi_L_in: float = 0.0,
             tau_h: float = 0.0) -> None:
        omega_d = float(omega_d)
        phi_L_in = float(phi_L_in)
        tau_h = float(tau_h)
        s = omega_d + phi_L_in + tau_h + h + t
        if s - s != 0.0 or not h > 0.0:
            self._check_inputs(t, h, omega_d, phi_L_in, tau_h)
        if h != self._h:
            self._set_step_size(h)
        wmax = self._wmax
        u = wmax if omega_d > wmax else (-wmax if omega_d < -wmax else omega_d)
        saved = self._pa, self._w, self._z, self._pl, self._wl
        if self._prescribed:
            omega_L = (phi_L_in - self._prev_in) / h if self._has_prev else 0.0
            self._pl = phi_L_in
        if self._delay > 0.0:
            delayed = self._ud, tuple(self._pending)
            self._advance_delayed(t, h, u, tau_h)
        elif self._free:
            self._advance_free(u, tau_h)
        else:
            self._advance_clamped(u)
        if self._free:
            omega_L = self._wl
        elif not self._prescribed:
            omega_L = 0.0
        bad = self._update_outputs(omega_L)
        if bad is not None:
            self._pa, self._w, self._z, self._pl, self._wl = saved
            if self._delay > 0.0:
                self._ud, self._pending = delayed[0], deque(delayed[1])
            name, value = bad
            raise NonFiniteError(name, t + h, f"would be {value!r} after the step from "
                                 f"t = {t!r} s to {t + h!r} s (inputs omega_d = {omega_d!r}, "
                                 f"phi_L_in = {phi_L_in!r}, tau_h = {tau_h!r}); the step is "
                                 "refused and the plant keeps its state")
        if self._prescribed:
            self._prev_in = phi_L_in
            self._has_prev = True
        self._u = u
        self._th = tau_h
        self.omega_cmd = u
        self.time = t + h

    def _advance_delayed(self, t: float, h: float, u: float, tau_h: float) -> None:
        pending = self._pending
        pending.append((t + self._delay, u))
        end = t + h
        snap = 1e-9 * h
        now = t
        while True:
            if pending and pending[0][0] <= now + snap:
                self._ud = pending.popleft()[1]
                continue
            stop = pending[0][0] if pending and pending[0][0] < end - snap else end
            self._advance_segment(stop - now, tau_h)
            if stop == end:
                return
            now = stop


def command(n: int, h: float) -> float:
    """The workload's command at step ``n`` [rad/s]: 5 rad/s at 2 Hz."""
    return 5.0 * math.sin(2.0 * math.pi * 2.0 * n * h)


def drive(plant: SeaPlantModel, steps: int, h: float) -> tuple[float, ...]:
    """Step ``plant`` ``steps`` times from t = 0; its outputs after the last step."""
    for n in range(steps):
        plant.step(n * h, h, command(n, h))
    return plant.outputs()


def rate(cls, T_d: float, steps: int, h: float, repeat: int) -> tuple[float, tuple]:
    """Best steps/s of ``repeat`` runs, and the outputs of the last one."""
    best, out = 0.0, ()
    for _ in range(repeat):
        plant = cls(sea=SeaParams(T_d=T_d))
        t0 = time.perf_counter()
        out = drive(plant, steps, h)
        best = max(best, steps / (time.perf_counter() - t0))
    return best, out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=20000)
    ap.add_argument("--h", type=float, default=1e-5)
    ap.add_argument("--repeat", type=int, default=3)
    a = ap.parse_args()
    print(f"{a.steps} steps of h = {a.h:g} s, best of {a.repeat}")
    print(f"{'T_d':>8} {'pending':>8} {'before steps/s':>15} {'after steps/s':>14} "
          f"{'after/before':>13}  identical")
    for T_d in (0.0, 1e-3, 50e-3):
        before, out_b = rate(QueueCopyingPlant, T_d, a.steps, a.h, a.repeat)
        after, out_a = rate(SeaPlantModel, T_d, a.steps, a.h, a.repeat)
        print(f"{T_d * 1e3:>6g} ms {round(T_d / a.h):>8d} {before:>15,.0f} {after:>14,.0f} "
              f"{after / before:>13.2f}  {out_a == out_b}")


if __name__ == "__main__":
    main()
