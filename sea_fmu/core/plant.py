"""Physical model of the cable-driven SEA, integrated in the time domain.

This is the nonlinear plant that the FMU ``SeaPlant`` wraps; the linear transfer
functions of :mod:`sea_fmu.core.model` are its small-signal approximation. Everything is
expressed as rotation about the cable winch (radius ``r``, ``x = r * phi``).

Equations
---------
Velocity servo (ESCON PI loop) with command saturation and a pure input delay
``T_d`` (``SeaParams.T_d``, servo and bus latency; 0 by default)::

    omega_cmd = clip(omega_d, -omega_max, +omega_max)
    u(t)      = omega_cmd(t - T_d)                       (0 before the first command)
    dz/dt     = u - omega_A                              (servo integrator [rad])
    tau_A     = K_pv (u - omega_A) + K_iv z

The delay is exact for the piecewise-constant command of a co-simulation: the
command of the step from ``t_k`` acts from ``t_k + T_d``, and a step in which such
an instant falls is integrated in two (or more) segments split at that instant, not
at a rounded one (instants within ``1e-9 h`` of a step's end are taken at the end).
The output ``omega_cmd`` is the saturated command as received, before the delay.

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

Integration: ``step`` advances by ``h`` (each segment of it, with a delay) with ``n
= ceil(h / max_substep)`` fixed classical Runge-Kutta (RK4) substeps of ``dt = h /
n``; inputs are held over the step. While both cables are taut and inside their
travel the plant is linear, and RK4 on a linear system is an affine map per substep;
the model then applies the precomputed composition of those maps over chunks of at
most 1 ms (the same RK4, up to rounding), and falls back to substep-by-substep RK4
with the nonlinear springs for any chunk that may touch a kink (slack or end stop).
All arithmetic on the hot path uses plain Python floats, which for three to five
states is several times faster than small numpy arrays.

Limits (refused, never a wrong result)
--------------------------------------
* **Stability of the substep.** The plant is refused at construction if
  ``max_substep`` exceeds :func:`substep_limit`: RK4 must resolve the fastest mode
  of the linearised plant in every state the two springs can be in (both taut, one
  cable slack, one spring at its end stop; the end stop's stiffness
  ``stop_stiffness_ratio * k`` is usually the fastest). RK4 is stable for every
  ``lambda dt`` in the left half-plane with ``|lambda dt| <= RK4_RADIUS`` (2.6155: the
  smallest radius of its stability region's boundary there; 2.785 on the negative real
  axis, 2.828 on the imaginary axis) and the limit keeps a factor ``RK4_MARGIN = 2``::

      max_substep <= RK4_RADIUS / (RK4_MARGIN * max |lambda|)

  The eigenvalues are the roots of the characteristic polynomial of each spring
  state (:func:`mode_polynomials`).
* **Bounded work.** One step takes at most :data:`MAX_SUBSTEPS` RK4 substeps; a
  longer step (or a tinier ``max_substep``) is refused naming ``h``.
* **Finite results.** After every step the states and the outputs are checked; if
  any is not finite (an input of 1e308, say) the step raises
  :class:`NonFiniteError` naming the variable and the time, and the plant keeps the
  state and outputs it had before the step.
* **Delay line of constant cost.** The commands waiting out ``T_d`` are a ring
  buffer of doubles (:class:`DelayLine`, 16 to 20 bytes a command): a step appends one,
  takes those that start to act, and is undone (a refused step) by moving two
  indices back, so a step costs the same whatever ``T_d / h`` (it copied the
  whole queue before: 53 s against 5 s for a long delay).
"""

from __future__ import annotations

import json
import math
import numbers
from array import array
from dataclasses import dataclass
from enum import IntEnum
from typing import Any

import numpy as np

from .errors import ParameterError, SeaFmuError
from .params import MechanismParams, SeaParams, check_value

__all__ = ["LoadMode", "SeaPlantModel", "OUTPUT_NAMES", "NonFiniteError", "SubstepLimit",
           "substep_limit", "substep_count", "mode_polynomials", "MAX_SUBSTEPS",
           "RK4_RADIUS", "RK4_MARGIN", "DelayLine"]

#: Names of the plant outputs, in the order of :meth:`SeaPlantModel.outputs`.
OUTPUT_NAMES = ("tau_L", "tau_L_meas", "phi_A", "omega_A", "phi_L", "omega_L", "omega_cmd")

_STATE_VERSION = 1

#: Most RK4 substeps one :meth:`SeaPlantModel.step` may take (bounds the work of a step:
#: 10 s at the default 0.1 ms substep; about 0.3 s of Python in the nonlinear worst case).
MAX_SUBSTEPS = 100_000
#: RK4 is stable for every ``z = lambda dt`` with ``Re z <= 0`` and ``|z| <= RK4_RADIUS``:
#: the smallest distance from 0 of the boundary ``|1 + z + z^2/2 + z^3/6 + z^4/24| = 1`` in
#: the left half-plane (2.61558..., at arg z = 2.142 rad; rounded down).
RK4_RADIUS = 2.6155
#: Safety factor of :func:`substep_limit` on the stable substep.
RK4_MARGIN = 2.0


class DelayLine:
    """The commands waiting out the input delay: a FIFO of ``(instant, command)``.

    Two ring buffers of doubles, so :meth:`append`, :meth:`first` and
    :meth:`popleft` are O(1) and a step is undone in O(1): :meth:`mark` just
    after the step's :meth:`append`, then :meth:`undo` removes that command and
    puts back every command taken since (their slots are not written until the
    next append). Memory: 16 bytes a slot, the slots grown by doubling up to
    2**20 and by a quarter beyond, so at most 20 bytes a waiting command for a
    long line (the plant holds at most ``T_d / h + 2`` commands and no more than
    the run's steps: 1e8 of them, ``MAX_STEPS``, would take 1.9 GiB; a delay of
    50 ms at 1 us steps, 1 MiB).

    Parameters
    ----------
    entries : iterable of (float, float), optional
        Initial ``(instant [s], command [rad/s])`` pairs, oldest first.

    Examples
    --------
    >>> line = DelayLine()
    >>> line.append(0.001, 2.0); m = line.mark(); line.popleft()
    2.0
    >>> line.undo(m); len(line)
    0
    """

    __slots__ = ("_t", "_u", "_head", "_n", "_cap")

    def __init__(self, entries=()):
        self._cap = 8
        self._t = array("d", bytes(8 * self._cap))
        self._u = array("d", bytes(8 * self._cap))
        self._head = 0
        self._n = 0
        for instant, command in entries:
            self.append(instant, command)

    def __len__(self) -> int:
        return self._n

    def append(self, instant: float, command: float) -> None:
        """Add a command acting from ``instant`` (the latest instant so far)."""
        if self._n == self._cap:
            self._grow()
        i = (self._head + self._n) % self._cap
        self._t[i] = instant
        self._u[i] = command
        self._n += 1

    def first(self) -> float:
        """The instant of the oldest command; ``inf`` if none is waiting."""
        return self._t[self._head] if self._n else math.inf

    def popleft(self) -> float:
        """Remove the oldest command and return it [rad/s]."""
        i = self._head
        self._head = (i + 1) % self._cap
        self._n -= 1
        return self._u[i]

    def mark(self) -> tuple[int, int]:
        """A point to :meth:`undo` to, taken just after an :meth:`append`."""
        return self._head, self._n

    def undo(self, mark: tuple[int, int]) -> None:
        """Back to just before the :meth:`append` that ``mark`` followed."""
        self._head, self._n = mark[0], mark[1] - 1

    def entries(self) -> list[list[float]]:
        """``[[instant, command], ...]``, oldest first (for a saved state)."""
        c, h, t, u = self._cap, self._head, self._t, self._u
        return [[t[(h + k) % c], u[(h + k) % c]] for k in range(self._n)]

    def _grow(self) -> None:
        """More slots, the commands moved to the front in order (8 bytes a copy each)."""
        cap, h = self._cap, self._head
        new = 2 * cap if cap < 1 << 20 else cap + (cap >> 2)
        for name in ("_t", "_u"):
            old = getattr(self, name)
            grown = old[h:]
            grown.extend(old[:h])
            grown.frombytes(bytes(8 * (new - cap)))
            setattr(self, name, grown)
        self._head, self._cap = 0, new


class NonFiniteError(SeaFmuError, FloatingPointError):
    """A step made a state or output of the plant non-finite; the step was refused.

    Attributes
    ----------
    variable : str
        Name of the state or output (``tau_L``, ``omega_A``, ...); also as ``field``,
        like :class:`~sea_fmu.core.errors.ParameterError`.
    time : float
        End time of the refused step [s].
    """

    def __init__(self, variable: str, time: float, message: str):
        self.variable = self.field = variable
        self.time = time
        super().__init__(f"{variable}: {message}")


@dataclass(frozen=True)
class SubstepLimit:
    """The largest RK4 substep that resolves the plant's fastest mode (:func:`substep_limit`).

    Attributes
    ----------
    max_substep : float
        Largest admissible ``max_substep`` [s], margin included (0 if a rate overflows).
    eigenvalue : complex
        The fastest eigenvalue of the linearised plant [1/s].
    springs : str
        The spring state in which that mode occurs.
    stiffness : float
        Tangent stiffness of the springs at the winch in that state [N.m/rad].
    """

    max_substep: float
    eigenvalue: complex
    springs: str
    stiffness: float

    def describe(self) -> str:
        """One line naming the limit, the mode and the margin (used in error messages)."""
        lam = self.eigenvalue
        mode = f"{lam.real:.4g} +/- {abs(lam.imag):.4g}j" if lam.imag else f"{lam.real:.4g}"
        return (f"the RK4 substep limit is {self.max_substep:.4g} s: the fastest mode, "
                f"lambda = {mode} 1/s with {self.springs} "
                f"(tangent stiffness {self.stiffness:.4g} N.m/rad), needs "
                f"|lambda dt| <= {RK4_RADIUS:g} / {RK4_MARGIN:g} (RK4 stability, margin "
                f"{RK4_MARGIN:g})")


#: Spring states of the pair: (description, number of taut springs, number at the stop).
#: Both springs at their end stops at once needs a pretension beyond the travel (refused by
#: MechanismParams); both cables slack needs no pretension. Every other pair is listed,
#: whether or not the geometry reaches it (conservative). Of modes within 1e-9 of each
#: other the first listed is reported.
_SPRING_STATES = (
    ("both springs taut", (2, 0)),
    ("one cable slack", (1, 0)),
    ("one spring at its end stop, the other cable slack", (1, 1)),
    ("one spring at its end stop, the other taut", (2, 1)),
    ("both cables slack", (0, 0)),
)


def mode_polynomials(sea: SeaParams, mech: MechanismParams, load_mode: LoadMode | int
                     ) -> list[tuple[str, float, np.ndarray]]:
    """Characteristic polynomials of the linearised plant, one per spring state.

    With ``cs = K/J_A``, ``cw = (K_pv + b_f)/J_A``, ``cz = K_iv/J_A`` (``K`` the tangent
    stiffness at the winch of the spring state) the clamped plant (load modes 0 and 1)
    has ``s (s^2 + cw s + cs + cz)``; the free handle, with ``sl = K/J_L`` and
    ``bl = b_L/J_L``, ``s (s^4 + (cw + bl) s^3 + (cz + bl cw + cs + sl) s^2
    + (bl cz + bl cs + sl cw) s + sl cz)``. The root at 0 (the servo integrator, or
    the rigid motion of actuator and handle) is left out.

    Parameters
    ----------
    sea : SeaParams
        Drive, servo and spring parameters.
    mech : MechanismParams
        End stop, handle and spring geometry.
    load_mode : LoadMode or int
        0 fixed, 1 prescribed, 2 free handle.

    Returns
    -------
    list of (str, float, numpy.ndarray)
        ``(spring state, tangent stiffness [N.m/rad], coefficients highest power first)``.
    """
    mode = _load_mode(load_mode)
    r2k = sea.K_s / 2.0                      # r^2 k: one taut spring at the winch [N.m/rad]
    cw, cz = (sea.K_pv + sea.b_f) / sea.J_A, sea.K_iv / sea.J_A
    out = []
    for name, (n_k, n_stop) in _SPRING_STATES:
        K = r2k * (n_k + n_stop * mech.stop_stiffness_ratio)
        cs = K / sea.J_A
        if mode is LoadMode.FREE:
            sl, bl = K / mech.J_L, mech.b_L / mech.J_L
            poly = np.array([1.0, cw + bl, cz + bl * cw + cs + sl, bl * cz + bl * cs + sl * cw,
                             sl * cz])
        else:
            poly = np.array([1.0, cw, cs + cz])
        out.append((name, K, poly))
    return out


def substep_limit(sea: SeaParams, mech: MechanismParams, load_mode: LoadMode | int
                  ) -> SubstepLimit:
    """The largest RK4 substep that resolves the plant's fastest mode, with a margin.

    ``max_substep = RK4_RADIUS / (RK4_MARGIN * max |lambda|)`` over the roots of
    :func:`mode_polynomials` (every spring state). :class:`SeaPlantModel` refuses a
    larger ``max_substep``; the native SeaPlant computes the same limit in C.

    Parameters
    ----------
    sea : SeaParams
        Drive, servo and spring parameters.
    mech : MechanismParams
        End stop, handle and spring geometry.
    load_mode : LoadMode or int
        0 fixed, 1 prescribed, 2 free handle.

    Returns
    -------
    SubstepLimit
        The limit [s] and the mode that sets it; ``max_substep = 0`` if a rate of the
        model overflows a double.

    Examples
    --------
    >>> lim = substep_limit(SeaParams(), MechanismParams(), LoadMode.FREE)
    >>> lim.max_substep > 1e-4          # the default substep is well inside
    True
    >>> substep_limit(SeaParams(K_s=1e6), MechanismParams(), 0).max_substep < 1e-5
    True
    """
    worst = SubstepLimit(math.inf, 0j, "", 0.0)
    top = 0.0
    for name, K, poly in mode_polynomials(sea, mech, load_mode):
        if not np.all(np.isfinite(poly)):
            return SubstepLimit(0.0, complex(math.inf), name, K)
        with np.errstate(all="ignore"):
            roots = np.roots(poly)
        if roots.size == 0 or not np.all(np.isfinite(roots)):
            return SubstepLimit(0.0, complex(math.inf), name, K)
        i = int(np.argmax(np.abs(roots)))
        mag = float(abs(roots[i]))
        if mag > top * (1.0 + 1e-9):
            top = mag
            lam = complex(roots[i])
            if abs(lam.imag) <= 1e-12 * mag:  # a real root, up to rounding
                lam = complex(lam.real, 0.0)
            worst = SubstepLimit(RK4_RADIUS / (RK4_MARGIN * mag), lam, name, K)
    return worst


def substep_count(h: float, max_substep: float) -> int:
    """RK4 substeps of one step: ``ceil(h / max_substep)``, at most :data:`MAX_SUBSTEPS`.

    Parameters
    ----------
    h : float
        Communication step size [s], > 0.
    max_substep : float
        Largest RK4 substep [s], > 0.

    Returns
    -------
    int
        The number of substeps (>= 1).

    Raises
    ------
    ParameterError
        Naming ``h`` if the step needs more than :data:`MAX_SUBSTEPS` substeps.
    """
    q = h / max_substep
    if not q - 1e-9 <= MAX_SUBSTEPS:
        raise ParameterError("h", f"a step of {h:g} s needs {q:.4g} RK4 substeps of at most "
                             f"max_substep = {max_substep:g} s; at most {MAX_SUBSTEPS} are "
                             f"allowed per step (h <= {MAX_SUBSTEPS * max_substep:g} s)")
    return max(1, math.ceil(q - 1e-9))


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
        If a parameter is invalid; the message starts with the field name. A
        ``max_substep`` above :func:`substep_limit` is refused naming ``max_substep``
        and the limit.

    Examples
    --------
    >>> plant = SeaPlantModel()
    >>> for n in range(100):
    ...     plant.step(n * 1e-3, 1e-3, omega_d=1.0)
    >>> round(plant.tau_L, 4)
    0.0045
    """

    # Slots: attribute access on the hot path is a fixed-offset load (faster, and not
    # dependent on the hash seed as a 40-key instance dict is).
    __slots__ = ("sea", "mech", "load_mode", "noise_variance", "seed", "max_substep", "limit",
                 "_r", "_k", "_e0", "_travel", "_k_stop", "_res", "_noise_sd", "_d_lin",
                 "_map_cache", "_h", "_n", "_dt", "_maps", "_wmax", "_prescribed", "_free",
                 "_coef", "_coef_l", "_K_s", "_rk", "_pa", "_w", "_z", "_pl", "_wl", "_u",
                 "_th", "_prev_in", "_has_prev", "_rng", "time", "tau_L", "tau_L_meas",
                 "phi_A", "omega_A", "phi_L", "omega_L", "omega_cmd", "slack", "at_stop",
                 "_use_linear_map", "_delay", "_pending", "_ud")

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
        self.limit = limit = substep_limit(sea, mech, self.load_mode)
        if not self.max_substep <= limit.max_substep:
            raise ParameterError("max_substep", f"{self.max_substep:g} s is too large for "
                                 f"these parameters: {limit.describe()}; lower "
                                 "max_substep or check J_A, K_s, J_L, stop_stiffness_ratio")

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
        self._use_linear_map = True   # False: substep RK4 only (tests compare both paths)
        self._delay = sea.T_d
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
        z0 = self._spring(phi_A0 - phi_L0) / self.sea.K_iv
        if not math.isfinite(z0):
            raise ParameterError("phi_A0", f"phi_A0 - phi_L0 = {phi_A0 - phi_L0:g} rad gives a "
                                 "non-finite spring torque")
        self._pa = phi_A0
        self._w = 0.0
        self._z = z0
        self._pl = phi_L0
        self._wl = 0.0
        self._u = 0.0          # held omega_cmd
        self._th = 0.0         # held tau_h
        self._prev_in = phi_L0  # previous phi_L_in (PRESCRIBED)
        self._has_prev = False
        self._pending = DelayLine()  # (instant [s], command [rad/s]) not yet applied
        self._ud = 0.0                  # the delayed command acting now [rad/s]
        self.time = 0.0
        self._rng = np.random.Generator(np.random.PCG64(self.seed))
        self.omega_cmd = 0.0
        bad = self._update_outputs(0.0)
        if bad is not None:
            raise ParameterError("phi_A0", f"the initial state gives a non-finite {bad[0]}")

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
            If an input is not finite, ``h <= 0`` or the step needs more than
            :data:`MAX_SUBSTEPS` substeps; the message names the input.
        NonFiniteError
            If a state or output would not be finite after the step (names it and the
            time). The plant is left as it was before the step.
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
        saved = self._pa, self._w, self._z, self._pl, self._wl
        if self._prescribed:
            omega_L = (phi_L_in - self._prev_in) / h if self._has_prev else 0.0
            self._pl = phi_L_in
        if self._delay > 0.0:
            self._pending.append(t + self._delay, u)
            delayed = self._ud, self._pending.mark()
            self._advance_delayed(t, h, tau_h)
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
                self._ud = delayed[0]
                self._pending.undo(delayed[1])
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

    def _advance_delayed(self, t: float, h: float, tau_h: float) -> None:
        """Advance over ``[t, t + h]``; the step's command was appended to the line.

        The step is cut at every instant in it at which a delayed command starts to
        act; each segment is integrated with the command acting in it.
        """
        pending = self._pending
        end = t + h
        snap = 1e-9 * h
        now = t
        while True:
            first = pending.first()  # inf when empty
            if first <= now + snap:
                self._ud = pending.popleft()
                continue
            stop = first if first < end - snap else end
            self._advance_segment(stop - now, tau_h)
            if stop == end:
                return
            now = stop

    def _advance_segment(self, length: float, tau_h: float) -> None:
        """Advance by ``length`` [s] with the delayed command held."""
        # segment lengths differ from step to step by rounding only: one key per length
        length = float(f"{length:.12g}")
        if length != self._h:
            self._set_step_size(length)
        if self._free:
            self._advance_free(self._ud, tau_h)
        else:
            self._advance_clamped(self._ud)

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

    def _set_step_size(self, h: float) -> None:
        """Substep count, substep and chunk maps for the communication step ``h``."""
        cached = self._map_cache.get(h)
        if cached is None:
            n = substep_count(h, self.max_substep)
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

    def _update_outputs(self, omega_L: float) -> tuple[str, float] | None:
        """Check the state, then publish spring torque, flags and sensor reading.

        Returns ``None``, or ``(name, value)`` of a non-finite state or output, in which
        case nothing is published and no noise is drawn.
        """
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
            tau_L = self._K_s * d   # finite, and so are phi_A and phi_L
            slack = at_stop = 0
        else:
            tau_L = r * (tension(e1) - tension(e2))
            if tau_L - tau_L != 0.0:  # NaN or inf (from phi_A or phi_L): before the quantiser
                return self._non_finite(tau_L, 0.0, omega_L)
            slack = 1 if e1 < 0.0 else (2 if e2 < 0.0 else 0)
            at_stop = 1 if e1 > travel else (2 if e2 > travel else 0)
        res = self._res
        if res > 0.0:
            try:
                e1 = round(e1 / res) * res if e1 > 0.0 else 0.0
                e2 = round(e2 / res) * res if e2 > 0.0 else 0.0
            except OverflowError:   # the encoder count overflows a double
                return ("tau_L_meas", math.inf)
        if 0.0 < e1 <= travel and 0.0 < e2 <= travel:
            meas = self._rk * (e1 - e2)
        else:
            meas = r * (tension(e1) - tension(e2))
        w = self._w
        check = w + self._z + self._wl + meas + omega_L   # tau_L, phi_A, phi_L: checked above
        if check - check != 0.0:
            bad = self._non_finite(tau_L, meas, omega_L)
            if bad is not None:
                return bad
        if self._noise_sd > 0.0:
            meas += self._noise_sd * self._rng.standard_normal()
        self.tau_L = tau_L
        self.slack = slack
        self.at_stop = at_stop
        self.tau_L_meas = meas
        self.phi_A = pa
        self.omega_A = w
        self.phi_L = pl
        self.omega_L = omega_L
        return None

    def _non_finite(self, tau_L: float, meas: float, omega_L: float) -> tuple[str, float] | None:
        """The first non-finite state or output, or None (a sum overflowed, nothing else)."""
        for name, value in (("phi_A", self._pa), ("omega_A", self._w), ("z", self._z),
                            ("phi_L", self._pl), ("omega_L", self._wl if self._free else omega_L),
                            ("tau_L", tau_L), ("tau_L_meas", meas)):
            if not math.isfinite(value):
                return name, value
        return None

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
            "delay": {"acting": self._ud, "pending": self._pending.entries()},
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
            If the state is malformed (a missing or non-finite value, a bad flag) or was
            saved in another load mode; the plant is left unchanged.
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
            ud, pending = self._delay_state(state, u)
            values = {"delay.acting": ud,
                      **{f"delay.pending[{i}]": v for i, p in enumerate(pending) for v in p},
                      "phi_A": pa, "omega_A": w, "z": z, "phi_L": pl, "omega_L": wl,
                      "omega_cmd": u, "tau_h": th, "prev_phi_L_in": prev_in, "time": time,
                      **{f"outputs.{k}": v for k, v in outs.items()}}
            for name, value in values.items():
                if not math.isfinite(value):
                    raise ParameterError("state", f"{name} is {value!r}: not a state of a plant")
            if slack not in (0, 1, 2) or at_stop not in (0, 1, 2):
                raise ParameterError("state", f"flags slack {slack}, at_stop {at_stop}: "
                                     "each must be 0, 1 or 2")
        except ParameterError:
            raise
        except (KeyError, TypeError, ValueError) as exc:
            raise ParameterError("state", f"malformed plant state ({exc!r})") from None
        self._pa, self._w, self._z, self._pl, self._wl = pa, w, z, pl, wl
        self._u, self._th = u, th
        self._ud, self._pending = ud, DelayLine(pending)
        self._prev_in, self._has_prev = prev_in, has_prev
        self.time = time
        self._rng = rng
        for name, value in outs.items():
            setattr(self, name, value)
        self.slack, self.at_stop = slack, at_stop

    def _delay_state(self, state: dict[str, Any], held: float
                     ) -> tuple[float, list[tuple[float, float]]]:
        """The delay line of a saved state (a state without one: no delay, nothing pending)."""
        if "delay" not in state:
            if self._delay > 0.0:
                raise ParameterError("state", "saved without the delay line; this plant has "
                                     f"T_d = {self._delay:g} s")
            return held, []
        line = state["delay"]
        pending = [(float(ts), float(v)) for ts, v in line["pending"]]
        if pending and self._delay == 0.0:
            raise ParameterError("state", "has pending delayed commands; this plant has T_d = 0")
        return float(line["acting"]), pending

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
