"""Build the ``SeaPlantBridge`` FMU (hardware-in-the-loop stand-in for SeaPlant).

Same recipe as :mod:`sea_fmu.build` (pythonfmu builder, shared helper, bundled
core, ``requirements.txt``, normalised archive, stamp-based cache in the same
folder), plus the two HIL modules :mod:`sea_fmu.hil` and
:mod:`sea_fmu.hil_interface` in the bundled core. Kept apart from
:func:`sea_fmu.build.build_fmus` until it is merged there.
"""

from __future__ import annotations

import hashlib
import importlib
import os
import sys
import tempfile
from pathlib import Path

import sea_fmu
from sea_fmu import build
from sea_fmu.build import BuildError

__all__ = ["BRIDGE_NAME", "BRIDGE_SCRIPT", "BRIDGE_CORE_MODULES", "build_bridge_fmu",
           "bridge_fingerprint"]

BRIDGE_NAME = "SeaPlantBridge"
BRIDGE_SCRIPT = "seafmu_bridge.py"
#: Core modules bundled in the bridge: the FMUs' core plus the HIL modules.
BRIDGE_CORE_MODULES = (*build.CORE_MODULES, "hil", "hil_interface")
_OPTIONS = {**build._COMMON_OPTIONS, "canHandleVariableCommunicationStepSize": True,
            "canGetAndSetFMUstate": False, "canSerializeFMUstate": False}


def _sources() -> dict[str, bytes]:
    src = build.fmu_source_dir()
    core = Path(sea_fmu.__file__).resolve().parent
    script = src / BRIDGE_SCRIPT
    if not script.is_file():
        raise BuildError(f"the bridge slave script {script} is missing; reinstall sea-fmu")
    files = {BRIDGE_SCRIPT: script.read_bytes()}
    for helper in build.HELPER_MODULES:
        files[helper] = (src / helper).read_bytes()
    for mod in BRIDGE_CORE_MODULES:
        path = core / f"{mod}.py"
        if not path.is_file():
            raise BuildError(f"core module {path} is missing")
        files[f"sea_fmu/{mod}.py"] = path.read_bytes()
    files["requirements.txt"] = ("\n".join(build.REQUIREMENTS) + "\n").encode()
    return files


def bridge_fingerprint() -> str:
    """SHA-256 of everything that determines the bridge FMU (its stamp)."""
    h = hashlib.sha256(build._STAMP_FORMAT + b"/bridge")
    for part in (BRIDGE_NAME, sea_fmu.__version__, build._pythonfmu_version(),
                 repr(sorted(_OPTIONS.items()))):
        h.update(b"\0" + part.encode())
    for rel, data in sorted(_sources().items()):
        h.update(b"\0" + rel.encode() + b"\0" + hashlib.sha256(data).digest())
    return h.hexdigest()


def _build(out: Path, stamp: str) -> Path:
    from pythonfmu.builder import FmuBuilder

    files = _sources()
    with tempfile.TemporaryDirectory(prefix="sea-fmu-build-") as tmp:
        stage = Path(tmp) / "stage"
        for rel, data in files.items():
            path = stage / rel
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_bytes(data)
        project = [stage / h for h in build.HELPER_MODULES] + [stage / "sea_fmu",
                                                               stage / "requirements.txt"]
        saved_path, saved_modules = list(sys.path), set(sys.modules)
        importlib.invalidate_caches()
        try:
            raw = FmuBuilder.build_FMU(stage / BRIDGE_SCRIPT, dest=Path(tmp) / "out",
                                       project_files=project, **_OPTIONS)
        except Exception as exc:
            raise BuildError(f"pythonfmu failed to build {BRIDGE_NAME}: "
                             f"{type(exc).__name__}: {exc}") from exc
        finally:
            sys.path[:] = saved_path
            for module in set(sys.modules) - saved_modules:
                if module.startswith("seafmu_"):
                    del sys.modules[module]
        target = out / f"{BRIDGE_NAME}.fmu"
        tmp_fmu = out / f".{BRIDGE_NAME}.fmu.{os.getpid()}.tmp"
        build._normalise_zip(Path(raw), tmp_fmu)
        os.replace(tmp_fmu, target)
    build._write_atomic(out / f"{BRIDGE_NAME}.stamp", stamp.encode())
    return target


def build_bridge_fmu(out_dir: Path | str | None = None, force: bool = False) -> Path:
    """Build ``SeaPlantBridge.fmu`` unless an up-to-date one is there.

    Parameters
    ----------
    out_dir : path, optional
        Folder of the FMU; default :func:`sea_fmu.build.default_cache_dir`.
    force : bool
        Rebuild even if the stamp says the FMU is up to date.

    Returns
    -------
    pathlib.Path
        Path of ``SeaPlantBridge.fmu``.

    Raises
    ------
    BuildError
        If the folder cannot be written, sources are missing or pythonfmu fails.
    """
    out = Path(out_dir).expanduser() if out_dir is not None else build.default_cache_dir()
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise BuildError(f"cannot create the FMU folder {out}: {exc.strerror or exc}") from None
    stamp = bridge_fingerprint()
    target = out / f"{BRIDGE_NAME}.fmu"
    try:
        if not force and target.is_file() and \
                (out / f"{BRIDGE_NAME}.stamp").read_text(encoding="utf-8").strip() == stamp:
            return target
    except OSError:
        pass
    try:
        return _build(out, stamp)
    except OSError as exc:
        raise BuildError(f"cannot write {target}: {exc.strerror or exc}") from None
