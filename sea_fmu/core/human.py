"""Human arm holding the handle: an impedance around an intended motion.

The arm is modelled as a spring-damper between the handle and an intended
(voluntary) trajectory, plus an optional rectangular torque pulse, all expressed
as rotation about the cable winch (``x = r * phi``)::

    phi_int(t)   = offset + amplitude sin(2 pi f t)
    omega_int(t) = 2 pi f amplitude cos(2 pi f t)
    tau_h        = K_h (phi_int - phi_L) + B_h (omega_int - omega_L)
                   + pulse_amplitude   if pulse_time <= t < pulse_time + pulse_duration

The model is stateless. Default impedance: a relaxed arm holding a handle,
about 200 N/m and 5 N.s/m translational (the low end of the values reported for
relaxed upper limbs), converted to the winch with ``K = k r^2`` and ``B = b r^2``,
r = 7.25 mm (paper Table 1): K_h = 0.0105 N.m/rad, B_h = 2.63e-4 N.m.s/rad.
The default intended motion is the paper's 2 Hz handle motion (Fig. 8) with an
amplitude of 1 rad (7.25 mm at the handle), well inside the spring travel.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

from .params import _Validated, check_value

__all__ = ["HumanArmModel", "R_WINCH_DEFAULT"]

#: Winch radius used to convert the default translational impedance [m] (Table 1).
R_WINCH_DEFAULT = 7.25e-3

_NONNEGATIVE = ("K_h", "B_h", "frequency", "pulse_duration")


@dataclass(frozen=True)
class HumanArmModel(_Validated):
    """Impedance of the human arm at the handle, around an intended sinusoid.

    Parameters
    ----------
    K_h : float
        Arm stiffness at the winch [N.m/rad], >= 0 (default 200 N/m * r^2).
    B_h : float
        Arm damping at the winch [N.m.s/rad], >= 0 (default 5 N.s/m * r^2).
    amplitude : float
        Amplitude of the intended motion [rad].
    frequency : float
        Frequency of the intended motion [Hz], >= 0.
    offset : float
        Offset of the intended motion [rad].
    pulse_time : float
        Start of the torque pulse [s].
    pulse_amplitude : float
        Torque of the pulse [N.m] (0: no pulse).
    pulse_duration : float
        Duration of the pulse [s], >= 0.

    Raises
    ------
    ParameterError
        If a field is not finite or out of range; the message starts with its name.

    Examples
    --------
    >>> arm = HumanArmModel(amplitude=0.0, pulse_time=1.0, pulse_amplitude=0.1,
    ...                     pulse_duration=0.05)
    >>> arm.tau_h(1.02, phi_L=0.0, omega_L=0.0)
    0.1
    """

    K_h: float = 200.0 * R_WINCH_DEFAULT ** 2
    B_h: float = 5.0 * R_WINCH_DEFAULT ** 2
    amplitude: float = 1.0
    frequency: float = 2.0
    offset: float = 0.0
    pulse_time: float = 0.0
    pulse_amplitude: float = 0.0
    pulse_duration: float = 0.0

    def __post_init__(self):
        for f in fields(self):
            minimum = 0.0 if f.name in _NONNEGATIVE else None
            object.__setattr__(self, f.name, check_value(f.name, getattr(self, f.name),
                                                         minimum=minimum, strict=False))

    def intended(self, t: float) -> tuple[float, float]:
        """Intended handle angle and speed at time ``t``.

        Parameters
        ----------
        t : float
            Time [s].

        Returns
        -------
        phi : float
            Intended angle ``offset + amplitude sin(2 pi f t)`` [rad].
        omega : float
            Its derivative [rad/s].

        Raises
        ------
        ParameterError
            If ``t`` is not finite.
        """
        t = check_value("t", t, minimum=None)
        w = 2.0 * math.pi * self.frequency
        return (self.offset + self.amplitude * math.sin(w * t),
                w * self.amplitude * math.cos(w * t))

    def pulse(self, t: float) -> float:
        """Pulse torque at time ``t`` [N.m] (``pulse_time <= t < pulse_time + pulse_duration``)."""
        t = check_value("t", t, minimum=None)
        if self.pulse_time <= t < self.pulse_time + self.pulse_duration:
            return self.pulse_amplitude
        return 0.0

    def tau_h(self, t: float, phi_L: float, omega_L: float) -> float:
        """Torque of the arm on the handle [N.m].

        Parameters
        ----------
        t : float
            Time [s].
        phi_L : float
            Handle angle at the winch [rad].
        omega_L : float
            Handle speed at the winch [rad/s].

        Returns
        -------
        float
            ``K_h (phi_int - phi_L) + B_h (omega_int - omega_L) + pulse(t)`` [N.m].

        Raises
        ------
        ParameterError
            If an input is not finite; the message names it.
        """
        phi_L = check_value("phi_L", phi_L, minimum=None)
        omega_L = check_value("omega_L", omega_L, minimum=None)
        phi_int, omega_int = self.intended(t)
        return (self.K_h * (phi_int - phi_L) + self.B_h * (omega_int - omega_L)
                + self.pulse(t))
