"""Linear model of the velocity-sourced SEA (paper Section II-B).

``tau_L(s) = P(s) omega_d(s) + G(s) phi_L(s)`` with

    P(s) = K_s (K_pv s + K_iv) / (J_A s^3 + (b_f+K_pv) s^2 + (K_s+K_iv) s)
    G(s) = -K_s (J_A s^2 + (b_f+K_pv) s + K_iv) / (J_A s^2 + (b_f+K_pv) s + K_s+K_iv)

Polynomials are numpy coefficient arrays, highest power first, unnormalised.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .params import SeaParams


@dataclass(frozen=True)
class Rational:
    """A rational function ``num(s)/den(s)``, coefficients highest power first."""

    num: np.ndarray
    den: np.ndarray

    def tf(self):
        """The python-control ``TransferFunction`` (imported lazily: FMUs do not need it)."""
        import control

        return control.tf(self.num, self.den)

    def __call__(self, s: complex | np.ndarray) -> complex | np.ndarray:
        return np.polyval(self.num, s) / np.polyval(self.den, s)

    def as_dict(self) -> dict[str, list[float]]:
        return {"num": [float(c) for c in self.num], "den": [float(c) for c in self.den]}


def plant_polynomials(p: SeaParams) -> Rational:
    """``P(s) = b(s)/a(s)``, from the command ``omega_d`` [rad/s] to ``tau_L`` [N.m]."""
    b = np.array([p.K_s * p.K_pv, p.K_s * p.K_iv])
    a = np.array([p.J_A, p.b_f + p.K_pv, p.K_s + p.K_iv, 0.0])
    return Rational(b, a)


def load_polynomials(p: SeaParams) -> Rational:
    """``G(s)``, from the load angle ``phi_L`` [rad] to ``tau_L`` [N.m]."""
    num = -p.K_s * np.array([p.J_A, p.b_f + p.K_pv, p.K_iv])
    den = np.array([p.J_A, p.b_f + p.K_pv, p.K_s + p.K_iv])
    return Rational(num, den)


def plant_tf(p: SeaParams):
    """``P(s)`` as a python-control transfer function."""
    return plant_polynomials(p).tf()


def load_tf(p: SeaParams):
    """``G(s)`` as a python-control transfer function."""
    return load_polynomials(p).tf()
