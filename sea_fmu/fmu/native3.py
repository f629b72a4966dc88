"""FMI 3.0 co-simulation FMUs and the SeaPlant as Model Exchange (FMI 2.0 and 3.0).

Beside the FMI 2.0 co-simulation FMUs of :mod:`sea_fmu.fmu.native`, this module
builds, with the same builder (:mod:`sea_fmu.fmu.builder`), from the same rows of
:mod:`sea_fmu.core.interface` and the same C model files (``sea_fmu/fmu/c/model``):

* **FMI 3.0 co-simulation** ``SeaPlant``, ``SeaController`` and ``HumanArm``
  (:func:`build_fmi3_fmus`): the models' hooks and the version-neutral core
  (``c/core``) under the FMI 3.0 adapter (``c/fmi3/fmi3Functions.c``) instead of
  the FMI 2.0 one. Same names and value references;
  ``Real`` becomes ``Float64``, ``Integer`` ``Int32``, ``Boolean`` ``Boolean``;
  ``variableNamingConvention="structured"``. The controller's sample period is
  ``fixedInternalStepSize`` (the default ``Ts``), not a periodic clock: a clock
  needs event mode or scheduled execution and changes what a host must call,
  while ``fixedInternalStepSize`` with ``doStep(t, m Ts)`` keeps the FMI 2.0
  semantics identical, so the two versions give the same trajectories bit for
  bit. No event mode, no early return (``mightReturnEarlyFromDoStep`` and
  ``canReturnEarlyAfterIntermediateUpdate`` false), no intermediate update.
* **SeaPlantME**, the plant as **Model Exchange**, FMI 2.0 and FMI 3.0
  (:func:`build_me_fmus`): SeaPlant's variables (same value references) and,
  appended, the sensor's sample period, the five continuous states
  ``x.phi_A, x.omega_A, x.z, x.phi_L, x.omega_L`` with their derivatives
  ``der(x.*)``, and the four event indicators ``spring1.extension``,
  ``spring1.over_travel``, ``spring2.extension``, ``spring2.over_travel``
  (:data:`sea_fmu.core.interface.SEA_PLANT_ME_EXTRA`; its row is
  ``interface.NATIVE_ONLY["SeaPlantME"]``). The equations are in
  ``c/model/sea_plant_me.c``.

Output folders: ``<native cache>/fmi3`` and ``<native cache>/me`` (see
:func:`sea_fmu.fmu.native.native_cache_dir`), FMI 2.0 ME FMUs as
``SeaPlantME.fmu`` in ``me/fmi2``, FMI 3.0 in ``me/fmi3``. An FMU is rebuilt only
when the digest of its inputs changes.
"""

from __future__ import annotations

import functools
from collections.abc import Iterable, Mapping
from pathlib import Path

from sea_fmu.core import interface
from sea_fmu.core.waiting import call_in_threads
from sea_fmu.fmu import native
from sea_fmu.fmu.builder import (
    FMI3_PLATFORM,
    NativeBuildError,
    build_fmu,
    chosen_models,
    fmi3_platform_folder,
    make_folder,
    native_cache_dir,
    resolve_settings,
)

__all__ = ["FMI3_MODELS", "ME_MODEL", "ME_EXTRA", "FMI3_PLATFORM", "build_fmi3_fmus",
           "build_me_fmus", "me_variables", "fmi3_platform_folder"]

#: The co-simulation models built as FMI 3.0 (those of :data:`native.NATIVE_MODELS`).
FMI3_MODELS = tuple(native.NATIVE_MODELS)
#: modelIdentifier of the plant as Model Exchange.
ME_MODEL = "SeaPlantME"
#: Rows appended to SeaPlant's table in the ME plant (value references follow SeaPlant's).
ME_EXTRA = interface.SEA_PLANT_ME_EXTRA


def me_variables() -> list:
    """The ME plant's variables: SeaPlant's table, then :data:`ME_EXTRA` (value ref = row)."""
    return list(interface.NATIVE_ONLY[ME_MODEL].table)


def build_fmi3_fmus(out_dir: Path | str | None = None,
                    names: Iterable[str] | None = FMI3_MODELS,
                    settings: Mapping[str, object] | None = None) -> dict[str, Path]:
    """Build the FMI 3.0 co-simulation FMUs, reusing those that are up to date.

    Parameters
    ----------
    out_dir : path, optional
        Folder of the FMUs; default ``native_cache_dir(settings) / "fmi3"``.
    names : iterable of str, optional
        Models to build (default, or None: all of :data:`FMI3_MODELS`).
    settings : mapping, optional
        Default SeaController design parameters, as for
        :func:`sea_fmu.fmu.native.build_native_fmus`.

    Returns
    -------
    dict of str to pathlib.Path
        Model name -> ``.fmu`` path.

    Raises
    ------
    NativeSettingsError
        If ``settings`` are invalid.
    NativeBuildError
        If a name is unknown, there is no C compiler or compilation fails.
    """
    wanted = chosen_models(names, FMI3_MODELS)
    fixed = resolve_settings(settings)
    out = make_folder(Path(out_dir).expanduser() if out_dir is not None
                      else native_cache_dir(settings) / "fmi3")
    jobs = call_in_threads([functools.partial(build_fmu, name, "3.0", out / f"{name}.fmu",
                                              fixed) for name in wanted])
    return {name: job.result() for name, job in zip(wanted, jobs, strict=True)}


def build_me_fmus(out_dir: Path | str | None = None,
                  versions: Iterable[str] = ("2.0", "3.0")) -> dict[str, Path]:
    """Build the plant as Model Exchange (``SeaPlantME``) for the FMI ``versions``.

    Parameters
    ----------
    out_dir : path, optional
        Folder; the FMUs go to ``<out_dir>/fmi2/SeaPlantME.fmu`` and
        ``<out_dir>/fmi3/SeaPlantME.fmu``; default ``native_cache_dir() / "me"``.
    versions : iterable of str
        ``"2.0"`` and/or ``"3.0"``.

    Returns
    -------
    dict of str to pathlib.Path
        FMI version -> ``.fmu`` path.

    Raises
    ------
    NativeBuildError
        If a version is unknown, there is no C compiler or compilation fails.
    """
    wanted = list(dict.fromkeys(versions))
    bad = [v for v in wanted if v not in ("2.0", "3.0")]
    if bad:
        raise NativeBuildError(f"unknown FMI version {', '.join(map(repr, bad))}; "
                               "known: '2.0', '3.0'")
    out = Path(out_dir).expanduser() if out_dir is not None else native_cache_dir(None) / "me"
    folders = {v: make_folder(out / ("fmi2" if v == "2.0" else "fmi3")) for v in wanted}
    fixed = resolve_settings(None)
    jobs = call_in_threads([functools.partial(build_fmu, ME_MODEL, v,
                                              folders[v] / f"{ME_MODEL}.fmu", fixed)
                            for v in wanted])
    return {v: job.result() for v, job in zip(wanted, jobs, strict=True)}
