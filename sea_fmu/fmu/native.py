"""Native FMUs: SeaPlant, SeaController and HumanArm as FMI 2.0 co-simulation C code.

The pythonfmu FMUs of :mod:`sea_fmu.fmu.build` run only inside a Python process that
has numpy and scipy. The FMUs built here (by :mod:`sea_fmu.fmu.builder`, which makes every
native FMU) are plain shared libraries compiled from the C sources in ``sea_fmu/fmu/c/``
(``model/`` the equations and their hooks, ``core/`` the version-neutral FMU core,
``fmi2/`` the FMI 2.0 adapter, ``headers/fmi2``) with the system C compiler
(``cc -shared -fPIC -O2 -std=c99``, ``-lm`` only), so Simulink, Modelica tools,
real-time targets or a C program load them with no Python in the process. Each
archive carries ``sources/`` (any importer, or ``fmpy compile``, can rebuild it
for its platform), ``binaries/<platform>/<model>.so`` and, where a mingw-w64 cross
compiler is installed, ``binaries/win64/<model>.dll`` built from the same
``sources/`` (:mod:`sea_fmu.fmu.crossbuild`; the returned paths' ``notes`` say when
it is not).

Same interface
--------------
``modelDescription.xml`` and the C table of variables (``model_config.h``,
``model_variables.c``) are generated from the model's row in
:mod:`sea_fmu.core.interface`, so names,
value references, causality, variability, types, start values, units and
descriptions are those of the pythonfmu FMUs: every parameter can be set by the
host before initialisation, as in the pythonfmu FMUs.

What is computed when
---------------------
*When the SeaController leaves initialisation mode, in C* (``sea_synthesis.c``,
``poly.c``, ``sea_linalg.c``, C99 and libm only): the parameter checks, then the
design the Python core makes (:class:`sea_fmu.core.controller.SeaControllerModel`):
the H2 2-DOF synthesis (spectral factorisations in ``sigma = s^2``, the
Diophantine equation, C1, C2) or the PI design, for the plant with the Pade
approximant of its input delay ``T_d`` (order ``pade_order``; the approximant's phase
checked at the loop's bandwidth as the core does), the anti-windup observer form of
the torque loop, the compensator ``C_L`` of the chosen kind (the paper's ``G2`` or
the inverse one with its low-pass), the velocity filter ``s/(T_f s + 1)``, and
their discretisation by Tustin or ZOH (as :func:`scipy.signal.cont2discrete`; the
matrix exponential picks the Pade degree and scaling of :func:`scipy.linalg.expm`).
A design the core refuses (roots on the imaginary axis, ``a`` and ``b`` not
coprime, ``P(0) = 0``, an unstable loop, an anti-windup feedthrough >= 1) makes
``fmi2ExitInitializationMode`` return ``fmi2Error`` with the core's reason in the
log. ``fmi2Reset`` and new parameter values give a new design (retuning between
runs); a parameter the interface marked ``tunable`` would be picked up by the next
``doStep`` (the interface marks none: they are ``fixed``, as in the pythonfmu FMU).
Roots: eigenvalues of the balanced companion matrix by the Francis double-shift QR
iteration, polished by Newton steps (``poly.h`` states the accuracy). The design
agrees with the Python core's to about 1e-12 relative on Table 1
(``tests/fmu/test_native_synthesis.py``); one design takes tens of microseconds
(``benchmarks/bench_native_synthesis.py``).

*At build time, in Python*: only the start values. ``settings`` (``sea-fmu build
--native --set X=V``, names in :data:`DESIGN_PARAMETERS`) change the default of a
design parameter in the model description and the C table; a host may still set
any other value. :data:`BUILD_FIXED` is empty: no parameter is fixed at build time.

Differences from the pythonfmu FMUs
-----------------------------------
* Sensor noise: the C plant draws it from its own seeded generator
  (xoshiro256** with Box-Muller), not numpy's PCG64; same variance, different
  sequence. Trajectories are compared with the noise off.
* The plant delays the command by ``T_d`` exactly as the Python plant (the step split
  at the delayed switching instants); its delay line holds 1024 commands, so a step
  ``h`` with ``T_d / h > 1022`` is refused naming ``h`` (the Python plant's is unbounded).
* The plant integrates with the same RK4 substeps as the Python plant, through
  the same precomputed affine maps while the springs are linear; the two agree
  to about 1e-13 (summation order).
* Rejections follow FMI 2.0: a bad parameter or a design the core refuses, a
  non-finite input (named), a ``doStep`` at the wrong communication point or
  (controller) of a size that is not a whole number of samples ``Ts`` (both
  values named), a step that would make a state or output non-finite, a call
  not allowed in the current state of the FMI 2.0 state machine, a NULL
  argument, an unknown value reference, a fixed parameter set after
  initialisation, an FMU state that is not one of the instance's own live states
  or a serialised state that is not this binary's: each returns ``fmi2Error``
  with a logged reason, and the instance enters the error state (then
  ``fmi2Reset``, ``fmi2SetFMUstate`` of a state saved earlier, the getters and
  ``fmi2FreeInstance`` are allowed). (The pythonfmu FMUs return ``fmi2Discard``
  or ignore, a limitation of the pythonfmu wrapper.)
* An FMU state belongs to the instance that made it (``fmi2GetFMUstate`` or
  ``fmi2DeSerializeFMUstate``) until freed; another instance refuses it without
  reading it. To move a state between instances or processes, serialise it: the
  bytes carry magic, format, the GUID, the size and a checksum, and a restored
  state is validated (phase, clock, integer values, parameters against the
  substep limit; sizes and matrices are rebuilt from the parameters).
* Limits (see :mod:`sea_fmu.core.plant` and :mod:`sea_fmu.core.controller`, which
  the C code mirrors): the plant refuses a ``max_substep`` above the RK4 substep
  limit of its parameters, more than 100000 substeps per step and a step that
  would make a state or output non-finite; the controller refuses a sample whose
  command exceeds ``1e6 omega_max``. A refused step leaves the model as it was.

Multi-rate controller
---------------------
The native SeaController accepts a communication step ``h = m Ts`` for any whole
``m >= 1`` (``|h/Ts - m| <= 1e-9 m``, ``m <= 100000``), and ``h`` may change from
step to step (``canHandleVariableCommunicationStepSize="true"``): ``doStep(t, m Ts)``
runs the ``m`` samples at ``t + k Ts`` (``k = 0 .. m-1``) with the inputs held over
the step and publishes the last sample's outputs. Any other ``h`` is refused with
a message naming ``h`` and ``Ts``. The pythonfmu SeaController follows the same rule.

The default output folder is ``<cache root>/<version>/native`` beside the
pythonfmu FMUs' ``fmus`` folder (:func:`sea_fmu.fmu.build.default_cache_dir`), with a
subfolder ``custom-<hash>`` per set of non-default ``settings``. An FMU is rebuilt
only when the SHA-256 of everything that goes into it (static and generated
sources, compiler identity and flags) differs from its stamp file.
"""

from __future__ import annotations

import functools
import hashlib
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path

from sea_fmu import progress
from sea_fmu.core import interface
from sea_fmu.core.waiting import call_in_threads
from sea_fmu.fmu import crossbuild
from sea_fmu.fmu.build import BuiltFmus
from sea_fmu.fmu.builder import (
    BUILD_FIXED,
    CFLAGS,
    DESIGN_PARAMETERS,
    LIBS,
    NativeBuildError,
    NativeSettingsError,
    build_fmu,
    c_include_flags,
    c_source_root,
    chosen_models,
    compile_command,
    header_dir,
    make_folder,
    native_cache_dir,
    native_source_dir,
    platform_folder,
    resolve_settings,
    source_file,
)

__all__ = ["NativeBuildError", "NativeSettingsError", "NATIVE_MODELS", "BUILD_FIXED",
           "DESIGN_PARAMETERS", "CFLAGS", "LIBS", "build_native_fmus", "native_fmu_path",
           "native_cache_dir", "resolve_settings", "native_source_dir", "header_dir",
           "source_file", "c_source_root", "c_include_flags", "platform_folder",
           "compile_command"]

#: The co-simulation models with a native FMI 2.0 build (those of
#: :data:`sea_fmu.core.interface.NATIVE`, each with its C row).
NATIVE_MODELS: tuple[str, ...] = tuple(name for name, m in interface.MODELS.items()
                                       if m.native and m.c is not None)


def build_native_fmus(out_dir: Path | str | None = None,
                      names: Iterable[str] | None = ("SeaPlant", "SeaController", "HumanArm"),
                      force: bool = False,
                      settings: Mapping[str, object] | None = None,
                      extra_cflags: Sequence[str] = ()) -> dict[str, Path]:
    """Build the native FMI 2.0 co-simulation FMUs, reusing those that are up to date.

    Parameters
    ----------
    out_dir : path, optional
        Folder for the FMUs; default :func:`native_cache_dir` of ``settings``.
    names : iterable of str, optional
        FMUs to build (default, or None: all of :data:`NATIVE_MODELS`).
    force : bool
        Rebuild even if the stamp says the FMU is up to date.
    settings : mapping, optional
        Default values of SeaController design parameters, ``name -> value`` for names
        in :data:`DESIGN_PARAMETERS` (default: the interface defaults, paper Table 1);
        a host can still set any value.
    extra_cflags : sequence of str
        Compiler flags added after :data:`CFLAGS`, for instance
        ``("-fsanitize=address,undefined", "-fno-omit-frame-pointer")`` (part of the
        stamp; the default folder gets a ``cflags-<hash>`` subfolder).

    Returns
    -------
    dict of str to pathlib.Path
        FMU name -> path of the ``.fmu`` file (a :class:`~sea_fmu.fmu.build.BuiltFmus`
        whose ``notes`` say when no win64 binaries were made, and why).

    Raises
    ------
    NativeSettingsError
        If ``settings`` are invalid (every problem listed).
    NativeBuildError
        If a name is unknown, there is no C compiler, compilation fails or the
        output folder cannot be written.

    Examples
    --------
    >>> paths = build_native_fmus(settings={"Ts": 5e-4})   # doctest: +SKIP
    >>> paths["SeaController"].name                         # doctest: +SKIP
    'SeaController.fmu'
    """
    wanted = chosen_models(names, NATIVE_MODELS)
    fixed = resolve_settings(settings)
    extra_cflags = tuple(str(f) for f in extra_cflags)
    if out_dir is not None:
        out = Path(out_dir).expanduser()
    else:
        out = native_cache_dir(settings)
        if extra_cflags:
            key = hashlib.sha256("\0".join(extra_cflags).encode()).hexdigest()[:12]
            out = out / f"cflags-{key}"
    make_folder(out)
    # one compiler process per FMU, run side by side (waited for in slices: a signal ends it)
    with progress.phase(f"native FMUs {', '.join(wanted)}: building those out of date"):
        jobs = dict(zip(wanted, call_in_threads(
            [functools.partial(build_fmu, name, "2.0", out / f"{name}.fmu", fixed,
                               force=force, extra_cflags=extra_cflags) for name in wanted]),
            strict=True))
    paths = BuiltFmus()
    for name, job in jobs.items():
        try:
            paths[name] = job.result()
        except OSError as exc:
            raise NativeBuildError(f"cannot write {out / (name + '.fmu')}: "
                                   f"{exc.strerror or exc}") from None
    paths.notes = crossbuild.notes()  # e.g. no win64 binaries: no cross compiler here
    return paths


def native_fmu_path(name: str, out_dir: Path | str | None = None,
                    settings: Mapping[str, object] | None = None) -> Path:
    """Path of the native FMU ``name``, building it first if needed.

    Parameters
    ----------
    name : str
        ``SeaPlant``, ``SeaController`` or ``HumanArm``.
    out_dir : path, optional
        Folder of the FMUs; default :func:`native_cache_dir` of ``settings``.
    settings : mapping, optional
        Default SeaController design parameters (see :func:`build_native_fmus`).

    Raises
    ------
    NativeBuildError, NativeSettingsError
        As :func:`build_native_fmus`.
    """
    return build_native_fmus(out_dir, names=[name], settings=settings)[name]
