"""Physical model of the cable-driven SEA, integrated in the time domain.

This is the nonlinear plant that the FMU ``SeaPlant`` wraps; the linear transfer
functions of :mod:`sea_fmu.core.model` are its small-signal approximation. Everything is
expressed as rotation about the cable winch (radius ``r``, ``x = r * phi``).

Equations
---------
Velocity servo (ESCON PI loop) with command saturation::

    omega_cmd = clip(omega_d, -omega_max, +omega_max)
    dz/dt     = omega_cmd - omega_A                      (servo integrator [rad])
    tau_A     = K_pv (omega_cmd - omega_A) + K_iv z

Motor and gear, reflected to the winch (paper eq. 1)::

    dphi_A/dt = omega_A
    J_A domega_A/dt = tau_A - b_f omega_A - tau_L

Two cable-spring branches, each a linear spring of stiffness
``k = K_s / (2 r^2)`` [N/m] pre-extended by ``e0`` (``spring_pretension``)::

    delta = r (phi_A - phi_L)                            (deflection [m])
    e1 = e0 + delta,  e2 = e0 - delta                    (extensions [m])
    T_i = k max(e_i, 0) + k_stop max(e_i - travel, 0)    (a cable only pulls)
    tau_L = r (T1 - T2)

with ``travel = spring_max_length - spring_free_length`` and
``k_stop = stop_stiffness_ratio * k``. While both cables are taut and inside the
travel, ``tau_L = K_s (phi_A - phi_L)`` (paper eq. 2). Side *i* is slack when
``e_i < 0``; it is at its end stop when ``e_i > travel``. With the paper's
pretension (half the travel) one side goes slack exactly when the other reaches
its stop.

Load (handle and slider), selected by :class:`LoadMode`:

* ``FIXED``: ``phi_L = phi_L0`` (set by :meth:`SeaPlantModel.reset`), ``omega_L = 0``.
* ``PRESCRIBED``: ``phi_L`` is the input ``phi_L_in``, held over the communication
  step (zero-order hold); the output ``omega_L`` is the backward difference
  ``(phi_L_in[n] - phi_L_in[n-1]) / h`` (0 on the first step after a reset).
* ``FREE``: ``J_L domega_L/dt = tau_L + tau_h - b_L omega_L``, ``dphi_L/dt = omega_L``,
  ``tau_h`` held over the step.

Sensor: three linear encoders (handle and both spring ends) give each spring's
extension, quantised to the encoder resolution ``res``::

    e_meas_i   = round(max(e_i, 0) / res) * res          (res = 0: no quantisation)
    tau_L_meas = r (T1(e_meas_1) - T2(e_meas_2)) + v,    v ~ N(0, noise_variance)

``v`` is drawn once per communication step (and once at reset, for the output at
the initial time) from ``numpy.random.Generator(PCG64(seed))``. Inside the travel
``|tau_L_meas - v - tau_L| <= r k res``.

Integration: ``step`` advances by ``h`` with ``n = ceil(h / max_substep)`` fixed
classical Runge-Kutta (RK4) substeps of ``dt = h / n``; inputs are held over the
step. While both cables are taut and inside their travel the plant is linear, and
RK4 on a linear system is an affine map per substep; the model then applies the
precomputed composition of those maps over chunks of at most 1 ms (the same RK4,
up to rounding), and falls back to substep-by-substep RK4 with the nonlinear
springs for any chunk that may touch a kink (slack or end stop). All arithmetic on
the hot path uses plain Python floats, which for three to five states is several
times faster than small numpy arrays.
"""

from __future__ import annotations

import json
import math
import numbers
from enum import IntEnum
from typing import Any

import numpy as np

from .errors import ParameterError
from .params import MechanismParams, SeaParams, check_value

__all__ = ["LoadMode", "SeaPlantModel", "OUTPUT_NAMES"]

#: Names of the plant outputs, in the order of :meth:`SeaPlantModel.outputs`.
OUTPUT_NAMES = ("tau_L", "tau_L_meas", "phi_A", "omega_A", "phi_L", "omega_L", "omega_cmd")

_STATE_VERSION = 1


class LoadMode(IntEnum):
    """How the handle (load) side moves; the integer code is the FMU parameter."""

    FIXED = 0
    """Handle clamped at ``phi_L0``."""
    PRESCRIBED = 1
    """Handle angle imposed by the input ``phi_L_in`` (zero-order hold)."""
    FREE = 2
    """Handle free, driven by the spring and the human torque ``tau_h``."""


def _load_mode(value: Any) -> LoadMode:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise ParameterError("load_mode", f"expected an integer code 0, 1 or 2, got {value!r}")
    try:
        return LoadMode(int(value))
    except ValueError:
        raise ParameterError("load_mode", f"must be 0 (fixed), 1 (prescribed) or 2 (free), "
                             f"got {value!r}") from None


def _seed(value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise ParameterError("seed", f"expected a non-negative integer, got {value!r}")
    if value < 0:
        raise ParameterError("seed", f"must be >= 0, got {value!r}")
    return int(value)


class SeaPlantModel:
    """Nonlinear cable-driven SEA with velocity servo, springs, load and sensor.

    Parameters
    ----------
    sea : SeaParams
        Drive, servo and equivalent spring parameters (paper Table 1).
    mech : MechanismParams
        Spring geometry, end stop, handle inertia/friction and encoder resolution.
    load_mode : LoadMode or int
        0 fixed load, 1 prescribed load angle, 2 free handle.
    noise_variance : float
        Variance of the Gaussian noise added to ``tau_L_meas`` [N.m^2]; 0 disables.
    seed : int
        Seed of the noise generator ``Generator(PCG64(seed))`` [1].
    max_substep : float
        Largest RK4 substep [s].

    Attributes
    ----------
    tau_L : float
        True spring (interaction) torque [N.m].
    tau_L_meas : float
        Sensor reading of the spring torque (quantised, noisy) [N.m].
    phi_A, omega_A : float
        Winch angle [rad] and speed [rad/s].
    phi_L, omega_L : float
        Load angle [rad] and speed [rad/s].
    omega_cmd : float
        Velocity command after saturation [rad/s].
    slack : int
        0 both cables taut, 1 or 2 the side whose cable is slack.
    at_stop : int
        0 both springs inside their travel, 1 or 2 the side at its end stop.
    time : float
        End time of the last step (the reset time is 0) [s].

    Raises
    ------
    ParameterError
        If a parameter is invalid; the message starts with the field name.

    Examples
    --------
    >>> plant = SeaPlantModel()
    >>> for n in range(100):
    ...     plant.step(n * 1e-3, 1e-3, omega_d=1.0)
    >>> round(plant.tau_L, 4)
    0.0045
    """

    def __init__(self, sea: SeaParams = SeaParams(), mech: MechanismParams = MechanismParams(),
                 load_mode: LoadMode = LoadMode.FIXED, noise_variance: float = 0.0,
                 seed: int = 0, max_substep: float = 1e-4):
        if not isinstance(sea, SeaParams):
            raise ParameterError("sea", f"expected SeaParams, got {type(sea).__name__}")
        if not isinstance(mech, MechanismParams):
            raise ParameterError("mech", f"expected MechanismParams, got {type(mech).__name__}")
        self.sea = sea
        self.mech = mech
        self.load_mode = _load_mode(load_mode)
        self.noise_variance = check_value("noise_variance", noise_variance, strict=False)
        self.seed = _seed(seed)
        self.max_substep = check_value("max_substep", max_substep)

        r = sea.r_winch
        self._r = r
        self._k = sea.K_s / (2.0 * r * r)
        self._e0 = mech.spring_pretension
        self._travel = mech.spring_travel
        self._k_stop = mech.stop_stiffness_ratio * self._k
        self._res = mech.encoder_resolution
        self._noise_sd = math.sqrt(self.noise_variance)
        # |phi_A - phi_L| below this: both cables taut and inside the travel [rad].
        self._d_lin = min(self._e0, self._travel - self._e0) / r
        self._map_cache: dict[float, tuple] = {}
        self._h = 0.0  # step size the substep maps were made for (0: none yet)
        self._wmax = sea.omega_max
        self._prescribed = self.load_mode is LoadMode.PRESCRIBED
        ja = sea.J_A
        # coefficients of domega_A/dt = cp u + cz z - cw omega_A - cs (phi_A - phi_L)
        self._coef = (sea.K_s / ja, (sea.K_pv + sea.b_f) / ja, sea.K_iv / ja, sea.K_pv / ja)
        # coefficients of domega_L/dt = sl (phi_A - phi_L) - bl omega_L + ijl tau_h
        self._coef_l = (sea.K_s / mech.J_L, mech.b_L / mech.J_L, 1.0 / mech.J_L)
        self._K_s = sea.K_s
        self._rk = r * self._k
        self._free = self.load_mode is LoadMode.FREE
        self.reset()

    # ------------------------------------------------------------------ physics
    def _spring(self, d: float) -> float:
        """Spring torque ``tau_L`` [N.m] for the angle difference ``d = phi_A - phi_L`` [rad]."""
        delta = self._r * d
        e1 = self._e0 + delta
        e2 = self._e0 - delta
        return self._r * (self._tension(e1) - self._tension(e2))

    def _tension(self, e: float) -> float:
        """Cable tension [N] for spring extension ``e`` [m] (slack below 0, stop past travel)."""
        if e <= 0.0:
            return 0.0
        t = self._k * e
        if e > self._travel:
            t += self._k_stop * (e - self._travel)
        return t

    def reset(self, phi_A0: float = 0.0, phi_L0: float = 0.0) -> None:
        """Put the plant at rest in equilibrium and re-seed the noise.

        The servo integrator starts at ``z0 = tau_L0 / K_iv`` so that the motor
        torque balances the initial spring torque and the motor stays at rest with
        ``omega_d = 0``.

        Parameters
        ----------
        phi_A0 : float
            Initial winch angle [rad].
        phi_L0 : float
            Initial load angle [rad] (the clamped angle in ``FIXED`` mode).

        Raises
        ------
        ParameterError
            If an initial value is not finite.
        """
        phi_A0 = check_value("phi_A0", phi_A0, minimum=None)
        phi_L0 = check_value("phi_L0", phi_L0, minimum=None)
        self._pa = phi_A0
        self._w = 0.0
        self._z = self._spring(phi_A0 - phi_L0) / self.sea.K_iv
        self._pl = phi_L0
        self._wl = 0.0
        self._u = 0.0          # held omega_cmd
        self._th = 0.0         # held tau_h
        self._prev_in = phi_L0  # previous phi_L_in (PRESCRIBED)
        self._has_prev = False
        self.time = 0.0
        self._rng = np.random.Generator(np.random.PCG64(self.seed))
        self.omega_cmd = 0.0
        self.omega_L = 0.0
        self._update_outputs()

    def step(self, t: float, h: float, omega_d: float, phi_L_in: float = 0.0,
             tau_h: float = 0.0) -> None:
        """Advance the plant from ``t`` to ``t + h`` with the inputs held.

        Parameters
        ----------
        t : float
            Current communication point [s] (recorded; the model is time-invariant).
        h : float
            Communication step size [s], > 0.
        omega_d : float
            Velocity command to the servo [rad/s] (saturated at ``omega_max``).
        phi_L_in : float
            Load angle [rad], used in ``PRESCRIBED`` mode.
        tau_h : float
            Human torque on the handle [N.m], used in ``FREE`` mode.

        Raises
        ------
        ParameterError
            If an input is not finite or ``h <= 0``; the message names the input.
        """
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
        if self._free:
            self._advance_free(u, tau_h)
        else:
            if self._prescribed:
                self.omega_L = (phi_L_in - self._prev_in) / h if self._has_prev else 0.0
                self._prev_in = phi_L_in
                self._has_prev = True
                self._pl = phi_L_in
            self._advance_clamped(u)
        self._u = u
        self._th = tau_h
        self.omega_cmd = u
        self.time = t + h
        self._update_outputs()

    def _check_inputs(self, t, h, omega_d, phi_L_in, tau_h) -> None:
        check_value("t", t, minimum=None)
        check_value("h", h)
        check_value("omega_d", omega_d, minimum=None)
        check_value("phi_L_in", phi_L_in, minimum=None)
        check_value("tau_h", tau_h, minimum=None)

    # Linear-region fast path. While both cables are taut and inside their travel
    # the plant is linear, x' = A x + B v, and one RK4 substep is exactly the affine
    # map x -> Md x + Nd B v with Md = I + dtA + (dtA)^2/2 + (dtA)^3/6 + (dtA)^4/24
    # and Nd = dt (I + dtA/2 + (dtA)^2/6 + (dtA)^3/24). K substeps compose to
    # x -> Md^K x + (sum_j Md^j) Nd B v, applied in chunks of at most _CHUNK seconds.
    # A chunk is accepted only if the deflection stays inside the linear region with
    # a margin 0.5 T^2 (|d''(t0)| + |d''(t1)|), four times the bound on the deviation
    # from linear interpolation; otherwise the chunk is redone by substep RK4 with the
    # nonlinear springs. Both paths are the same RK4 up to rounding.
    _CHUNK = 1e-3
    _use_linear_map = True

    def _set_step_size(self, h: float) -> None:
        """Substep count, substep and chunk maps for the communication step ``h``."""
        cached = self._map_cache.get(h)
        if cached is None:
            n = max(1, math.ceil(h / self.max_substep - 1e-9))
            dt = h / n
            cached = (n, dt, self._linear_maps(n, dt))
            if len(self._map_cache) >= 16:
                self._map_cache.clear()
            self._map_cache[h] = cached
        self._n, self._dt, self._maps = cached
        self._h = h

    def _linear_maps(self, n: int, dt: float) -> tuple:
        """Chunk maps ``(size, 0.5 T^2, M, N)`` covering ``n`` substeps of ``dt``."""
        sea, mech = self.sea, self.mech
        cs, cw, cz = sea.K_s / sea.J_A, (sea.K_pv + sea.b_f) / sea.J_A, sea.K_iv / sea.J_A
        if self.load_mode is LoadMode.FREE:
            sl, bl = sea.K_s / mech.J_L, mech.b_L / mech.J_L
            A = np.array([[0.0, 1.0, 0.0, 0.0, 0.0],
                          [-cs, -cw, cz, cs, 0.0],
                          [0.0, -1.0, 0.0, 0.0, 0.0],
                          [0.0, 0.0, 0.0, 0.0, 1.0],
                          [sl, 0.0, 0.0, -sl, -bl]])
            # inputs v = (K_pv u / J_A, u, tau_h / J_L)
            B = np.zeros((5, 3))
            B[1, 0] = B[2, 1] = B[4, 2] = 1.0
        else:
            A = np.array([[0.0, 1.0, 0.0], [-cs, -cw, cz], [0.0, -1.0, 0.0]])
            # inputs v = ((K_pv u + K_s phi_L) / J_A, u)
            B = np.zeros((3, 2))
            B[1, 0] = B[2, 1] = 1.0
        eye = np.eye(A.shape[0])
        X = dt * A
        X2 = X @ X
        X3 = X2 @ X
        Md = eye + X + X2 / 2.0 + X3 / 6.0 + X3 @ X / 24.0
        Nd = dt * (eye + X / 2.0 + X2 / 6.0 + X3 / 24.0) @ B
        k_max = max(1, min(n, int(self._CHUNK / dt + 1e-9)))
        q, rem = divmod(n, k_max)
        chunks = []
        for size in [k_max] * q + ([rem] if rem else []):
            if chunks and size == chunks[-1][0]:
                chunks.append(chunks[-1])
                continue
            M, N = eye.copy(), np.zeros_like(Nd)
            for _ in range(size):
                N = Md @ N + Nd
                M = Md @ M
            chunks.append((size, 0.5 * (size * dt) ** 2,
                           tuple(float(v) for v in M.ravel()),
                           tuple(float(v) for v in N.ravel())))
        return tuple(chunks)

    def _advance_clamped(self, u: float) -> None:
        """Advance (phi_A, omega_A, z) over the step, phi_L constant."""
        d_lin = self._d_lin
        pl = self._pl
        dt = self._dt
        if not self._use_linear_map or not -d_lin < self._pa - pl < d_lin:
            self._integrate_clamped(self._n, dt, u)
            return
        cs, cw, cz, cp = self._coef
        v0 = cp * u + cs * pl
        pa, w, z = self._pa, self._w, self._z
        for size, c2, M, N in self._maps:
            d0 = pa - pl
            if -d_lin < d0 < d_lin:
                m00, m01, m02, m10, m11, m12, m20, m21, m22 = M
                n00, n01, n10, n11, n20, n21 = N
                pa1 = m00 * pa + m01 * w + m02 * z + n00 * v0 + n01 * u
                w1 = m10 * pa + m11 * w + m12 * z + n10 * v0 + n11 * u
                z1 = m20 * pa + m21 * w + m22 * z + n20 * v0 + n21 * u
                d1 = pa1 - pl
                a0 = v0 - cs * pa - cw * w + cz * z
                a1 = v0 - cs * pa1 - cw * w1 + cz * z1
                margin = c2 * (abs(a0) + abs(a1))
                if abs(d0) + margin < d_lin and abs(d1) + margin < d_lin:
                    pa, w, z = pa1, w1, z1
                    continue
            self._pa, self._w, self._z = pa, w, z
            self._integrate_clamped(size, dt, u)
            pa, w, z = self._pa, self._w, self._z
        self._pa, self._w, self._z = pa, w, z

    def _advance_free(self, u: float, th: float) -> None:
        """Advance (phi_A, omega_A, z, phi_L, omega_L) over the step."""
        d_lin = self._d_lin
        dt = self._dt
        if not self._use_linear_map or not -d_lin < self._pa - self._pl < d_lin:
            self._integrate_free(self._n, dt, u, th)
            return
        cs, cw, cz, cp = self._coef
        sl, bl, ijl = self._coef_l
        v0 = cp * u
        v2 = th * ijl
        pa, w, z, pl, wl = self._pa, self._w, self._z, self._pl, self._wl
        for size, c2, M, N in self._maps:
            d0 = pa - pl
            if -d_lin < d0 < d_lin:
                (m00, m01, m02, m03, m04, m10, m11, m12, m13, m14, m20, m21, m22, m23, m24,
                 m30, m31, m32, m33, m34, m40, m41, m42, m43, m44) = M
                (n00, n01, n02, n10, n11, n12, n20, n21, n22, n30, n31, n32,
                 n40, n41, n42) = N
                pa1 = (m00 * pa + m01 * w + m02 * z + m03 * pl + m04 * wl
                       + n00 * v0 + n01 * u + n02 * v2)
                w1 = (m10 * pa + m11 * w + m12 * z + m13 * pl + m14 * wl
                      + n10 * v0 + n11 * u + n12 * v2)
                z1 = (m20 * pa + m21 * w + m22 * z + m23 * pl + m24 * wl
                      + n20 * v0 + n21 * u + n22 * v2)
                pl1 = (m30 * pa + m31 * w + m32 * z + m33 * pl + m34 * wl
                       + n30 * v0 + n31 * u + n32 * v2)
                wl1 = (m40 * pa + m41 * w + m42 * z + m43 * pl + m44 * wl
                       + n40 * v0 + n41 * u + n42 * v2)
                d1 = pa1 - pl1
                # d'' = domega_A/dt - domega_L/dt
                dd0 = v0 - cs * d0 - cw * w + cz * z - (sl * d0 - bl * wl + v2)
                dd1 = v0 - cs * d1 - cw * w1 + cz * z1 - (sl * d1 - bl * wl1 + v2)
                margin = c2 * (abs(dd0) + abs(dd1))
                if abs(d0) + margin < d_lin and abs(d1) + margin < d_lin:
                    pa, w, z, pl, wl = pa1, w1, z1, pl1, wl1
                    continue
            self._pa, self._w, self._z, self._pl, self._wl = pa, w, z, pl, wl
            self._integrate_free(size, dt, u, th)
            pa, w, z, pl, wl = self._pa, self._w, self._z, self._pl, self._wl
        self._pa, self._w, self._z, self._pl, self._wl = pa, w, z, pl, wl

    def _integrate_clamped(self, n: int, dt: float, u: float) -> None:
        """RK4 on (phi_A, omega_A, z) with phi_L constant over the step."""
        sea = self.sea
        inv_j = 1.0 / sea.J_A
        cu = sea.K_pv * u * inv_j            # servo feed-forward of the command
        cw = (sea.K_pv + sea.b_f) * inv_j
        cz = sea.K_iv * inv_j
        ks = sea.K_s
        d_lin = self._d_lin
        spring = self._spring
        pl = self._pl
        pa, w, z = self._pa, self._w, self._z
        hdt = 0.5 * dt
        dt6 = dt / 6.0
        dtu = dt * u
        for _ in range(n):
            d = pa - pl
            tl = ks * d if -d_lin < d < d_lin else spring(d)
            a1 = cu - cw * w + cz * z - tl * inv_j
            w2 = w + hdt * a1
            pa2 = pa + hdt * w
            z2 = z + hdt * (u - w)
            d = pa2 - pl
            tl = ks * d if -d_lin < d < d_lin else spring(d)
            a2 = cu - cw * w2 + cz * z2 - tl * inv_j
            w3 = w + hdt * a2
            pa3 = pa + hdt * w2
            z3 = z + hdt * (u - w2)
            d = pa3 - pl
            tl = ks * d if -d_lin < d < d_lin else spring(d)
            a3 = cu - cw * w3 + cz * z3 - tl * inv_j
            w4 = w + dt * a3
            pa4 = pa + dt * w3
            z4 = z + dt * (u - w3)
            d = pa4 - pl
            tl = ks * d if -d_lin < d < d_lin else spring(d)
            a4 = cu - cw * w4 + cz * z4 - tl * inv_j
            sw = w + 2.0 * (w2 + w3) + w4
            pa += dt6 * sw
            z += dtu - dt6 * sw
            w += dt6 * (a1 + 2.0 * (a2 + a3) + a4)
        self._pa, self._w, self._z = pa, w, z

    def _integrate_free(self, n: int, dt: float, u: float, th: float) -> None:
        """RK4 on (phi_A, omega_A, z, phi_L, omega_L) with a free handle."""
        sea = self.sea
        mech = self.mech
        inv_j = 1.0 / sea.J_A
        cu = sea.K_pv * u * inv_j
        cw = (sea.K_pv + sea.b_f) * inv_j
        cz = sea.K_iv * inv_j
        inv_jl = 1.0 / mech.J_L
        cth = th * inv_jl
        cbl = mech.b_L * inv_jl
        ks = sea.K_s
        d_lin = self._d_lin
        spring = self._spring
        pa, w, z, pl, wl = self._pa, self._w, self._z, self._pl, self._wl
        hdt = 0.5 * dt
        dt6 = dt / 6.0
        dtu = dt * u
        for _ in range(n):
            d = pa - pl
            tl = ks * d if -d_lin < d < d_lin else spring(d)
            a1 = cu - cw * w + cz * z - tl * inv_j
            b1 = tl * inv_jl + cth - cbl * wl
            w2 = w + hdt * a1
            wl2 = wl + hdt * b1
            pa2 = pa + hdt * w
            pl2 = pl + hdt * wl
            z2 = z + hdt * (u - w)
            d = pa2 - pl2
            tl = ks * d if -d_lin < d < d_lin else spring(d)
            a2 = cu - cw * w2 + cz * z2 - tl * inv_j
            b2 = tl * inv_jl + cth - cbl * wl2
            w3 = w + hdt * a2
            wl3 = wl + hdt * b2
            pa3 = pa + hdt * w2
            pl3 = pl + hdt * wl2
            z3 = z + hdt * (u - w2)
            d = pa3 - pl3
            tl = ks * d if -d_lin < d < d_lin else spring(d)
            a3 = cu - cw * w3 + cz * z3 - tl * inv_j
            b3 = tl * inv_jl + cth - cbl * wl3
            w4 = w + dt * a3
            wl4 = wl + dt * b3
            pa4 = pa + dt * w3
            pl4 = pl + dt * wl3
            z4 = z + dt * (u - w3)
            d = pa4 - pl4
            tl = ks * d if -d_lin < d < d_lin else spring(d)
            a4 = cu - cw * w4 + cz * z4 - tl * inv_j
            b4 = tl * inv_jl + cth - cbl * wl4
            sw = w + 2.0 * (w2 + w3) + w4
            pa += dt6 * sw
            z += dtu - dt6 * sw
            w += dt6 * (a1 + 2.0 * (a2 + a3) + a4)
            pl += dt6 * (wl + 2.0 * (wl2 + wl3) + wl4)
            wl += dt6 * (b1 + 2.0 * (b2 + b3) + b4)
        self._pa, self._w, self._z, self._pl, self._wl = pa, w, z, pl, wl

    def _update_outputs(self) -> None:
        """Spring torque, flags and sensor reading at the current state."""
        r = self._r
        e0 = self._e0
        travel = self._travel
        pa = self._pa
        pl = self._pl
        d = pa - pl
        delta = r * d
        e1 = e0 + delta
        e2 = e0 - delta
        tension = self._tension
        if -self._d_lin < d < self._d_lin:
            self.tau_L = self._K_s * d
            self.slack = self.at_stop = 0
        else:
            self.tau_L = r * (tension(e1) - tension(e2))
            self.slack = 1 if e1 < 0.0 else (2 if e2 < 0.0 else 0)
            self.at_stop = 1 if e1 > travel else (2 if e2 > travel else 0)
        res = self._res
        if res > 0.0:
            e1 = round(e1 / res) * res if e1 > 0.0 else 0.0
            e2 = round(e2 / res) * res if e2 > 0.0 else 0.0
        if 0.0 < e1 <= travel and 0.0 < e2 <= travel:
            meas = self._rk * (e1 - e2)
        else:
            meas = r * (tension(e1) - tension(e2))
        if self._noise_sd > 0.0:
            meas += self._noise_sd * self._rng.standard_normal()
        self.tau_L_meas = meas
        self.phi_A = pa
        self.omega_A = self._w
        self.phi_L = pl
        if self._free:
            self.omega_L = self._wl

    # ------------------------------------------------------------------ outputs
    def outputs(self) -> dict[str, float]:
        """The seven outputs after the last step (or reset), by name.

        Returns
        -------
        dict of str to float
            ``tau_L`` [N.m], ``tau_L_meas`` [N.m], ``phi_A`` [rad], ``omega_A`` [rad/s],
            ``phi_L`` [rad], ``omega_L`` [rad/s], ``omega_cmd`` [rad/s].
        """
        return {name: getattr(self, name) for name in OUTPUT_NAMES}

    # ------------------------------------------------------------------ state
    def _params_dict(self) -> dict[str, Any]:
        return {"sea": self.sea.as_dict(), "mech": self.mech.as_dict(),
                "load_mode": int(self.load_mode), "noise_variance": self.noise_variance,
                "seed": self.seed, "max_substep": self.max_substep}

    def get_state(self) -> dict[str, Any]:
        """Complete state for rollback (FMI get/set FMU state).

        Returns
        -------
        dict
            Integrator states, held inputs, the previous ``phi_L_in``, the noise
            generator's ``bit_generator.state``, the last outputs and the time. Plain
            Python values only (JSON-serialisable); restoring it with
            :meth:`set_state` and replaying gives bit-identical outputs.
        """
        return {
            "version": _STATE_VERSION,
            "load_mode": int(self.load_mode),
            "x": {"phi_A": self._pa, "omega_A": self._w, "z": self._z,
                  "phi_L": self._pl, "omega_L": self._wl},
            "held": {"omega_cmd": self._u, "tau_h": self._th},
            "prev_phi_L_in": self._prev_in,
            "has_prev": self._has_prev,
            "time": self.time,
            "rng": self._rng.bit_generator.state,
            "outputs": self.outputs(),
            "flags": {"slack": self.slack, "at_stop": self.at_stop},
        }

    def set_state(self, state: dict[str, Any]) -> None:
        """Restore a state returned by :meth:`get_state` of a plant with the same parameters.

        Parameters
        ----------
        state : dict
            As returned by :meth:`get_state` (or read back from JSON).

        Raises
        ------
        ParameterError
            If the state is malformed or was saved in another load mode.
        """
        try:
            if state["version"] != _STATE_VERSION:
                raise ParameterError("state", f"unsupported version {state['version']!r}")
            if state["load_mode"] != int(self.load_mode):
                raise ParameterError("state", f"saved with load_mode {state['load_mode']}, "
                                     f"this plant has {int(self.load_mode)}")
            x = state["x"]
            pa, w, z = float(x["phi_A"]), float(x["omega_A"]), float(x["z"])
            pl, wl = float(x["phi_L"]), float(x["omega_L"])
            u, th = float(state["held"]["omega_cmd"]), float(state["held"]["tau_h"])
            prev_in, has_prev = float(state["prev_phi_L_in"]), bool(state["has_prev"])
            time = float(state["time"])
            outs = {name: float(state["outputs"][name]) for name in OUTPUT_NAMES}
            slack, at_stop = int(state["flags"]["slack"]), int(state["flags"]["at_stop"])
            rng = np.random.Generator(np.random.PCG64())
            rng.bit_generator.state = state["rng"]
        except ParameterError:
            raise
        except (KeyError, TypeError, ValueError) as exc:
            raise ParameterError("state", f"malformed plant state ({exc!r})") from None
        self._pa, self._w, self._z, self._pl, self._wl = pa, w, z, pl, wl
        self._u, self._th = u, th
        self._prev_in, self._has_prev = prev_in, has_prev
        self.time = time
        self._rng = rng
        for name, value in outs.items():
            setattr(self, name, value)
        self.slack, self.at_stop = slack, at_stop

    def to_bytes(self) -> bytes:
        """Serialise parameters and state as UTF-8 JSON (floats round-trip exactly).

        Returns
        -------
        bytes
            Input of :meth:`from_bytes`.
        """
        return json.dumps({"params": self._params_dict(), "state": self.get_state()},
                          sort_keys=True).encode("utf-8")

    @classmethod
    def from_bytes(cls, data: bytes) -> SeaPlantModel:
        """Rebuild a plant, parameters and state, from :meth:`to_bytes` output.

        Parameters
        ----------
        data : bytes
            Serialised plant.

        Returns
        -------
        SeaPlantModel
            A plant whose next steps replay those of the serialised one bit for bit.

        Raises
        ------
        ParameterError
            If ``data`` is not a serialised plant.
        """
        try:
            blob = json.loads(data.decode("utf-8"))
            p = blob["params"]
            plant = cls(sea=SeaParams(**p["sea"]), mech=MechanismParams(**p["mech"]),
                        load_mode=p["load_mode"], noise_variance=p["noise_variance"],
                        seed=p["seed"], max_substep=p["max_substep"])
            state = blob["state"]
        except ParameterError:
            raise
        except (AttributeError, KeyError, TypeError, ValueError) as exc:
            raise ParameterError("state", f"not a serialised plant ({exc!r})") from None
        plant.set_state(state)
        return plant
