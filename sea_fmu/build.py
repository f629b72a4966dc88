"""Build the SeaPlant, SeaController and HumanArm FMUs with pythonfmu.

Each FMU is built from its slave script in ``fmu_src/`` (installed: the package
``sea_fmu._fmu_src``) with pythonfmu's builder API. Its resources carry the
shared helper ``seafmu_slave_base.py``, the core modules of :mod:`sea_fmu` it
needs (:data:`CORE_MODULES`, importable as the package ``sea_fmu``, so the FMU
runs in a host Python without sea-fmu installed) and a ``requirements.txt``
naming what the host Python must provide (:data:`REQUIREMENTS`).

The default output folder is a per-version user cache,
``<cache root>/<version>/fmus``; the cache root is ``$SEA_FMU_CACHE`` if set,
else ``$XDG_CACHE_HOME/sea-fmu`` (``~/.cache/sea-fmu``; ``%LOCALAPPDATA%\\sea-fmu``
on Windows). An FMU is rebuilt only when the SHA-256 of everything that goes
into it (sources, requirements, pythonfmu version, build options) differs from
the one in its stamp file ``<name>.stamp`` beside it.

The archives are normalised (members sorted, fixed timestamps, deflated), so
two builds differ only in the ``guid`` and ``generationDateAndTime`` of
``modelDescription.xml``.
"""

from __future__ import annotations

import ast
import hashlib
import importlib
import os
import sys
import tempfile
import zipfile
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import sea_fmu
from sea_fmu.errors import SeaFmuError

__all__ = ["BuildError", "RECIPES", "MODEL_FMUS", "FMU_SCRIPTS", "CORE_MODULES",
           "REQUIREMENTS", "build_fmus",
           "fmu_path", "default_cache_dir", "fingerprint", "fmu_source_dir"]

#: Helper modules of fmu_src/ shipped in every FMU.
HELPER_MODULES = ("seafmu_slave_base.py",)
#: Modules of sea_fmu bundled in every FMU (as the package ``sea_fmu``).
CORE_MODULES = ("__init__", "errors", "params", "model", "synthesis", "discrete",
                "impedance", "controller", "plant", "human", "interface")
#: What the host Python needs to run the FMUs (resources/requirements.txt).
REQUIREMENTS = ("numpy>=1.26", "scipy>=1.11")
#: Environment variable overriding the cache root.
CACHE_ENV = "SEA_FMU_CACHE"

_COMMON_OPTIONS = {"canGetAndSetFMUstate": True, "canSerializeFMUstate": True,
                   "canBeInstantiatedOnlyOncePerProcess": False}


@dataclass(frozen=True)
class Recipe:
    """How one FMU is built: its slave script, the core it bundles, its capabilities."""

    script: str
    core: tuple[str, ...] = CORE_MODULES
    options: tuple[tuple[str, bool], ...] = ()

    def all_options(self) -> dict[str, bool]:
        return {**_COMMON_OPTIONS, **dict(self.options)}


#: FMU name (modelIdentifier) -> recipe; scripts in fmu_src/ have unique module names.
RECIPES = {
    "SeaPlant": Recipe("seafmu_plant.py",
                       options=(("canHandleVariableCommunicationStepSize", True),)),
    "SeaController": Recipe("seafmu_controller.py",
                            options=(("canHandleVariableCommunicationStepSize", False),)),
    "HumanArm": Recipe("seafmu_human.py",
                       options=(("canHandleVariableCommunicationStepSize", True),)),
    # the HIL stand-in for SeaPlant (sea_fmu.hil): no state rollback of a real rig
    "SeaPlantBridge": Recipe("seafmu_bridge.py", (*CORE_MODULES, "hil", "hil_interface"),
                             (("canHandleVariableCommunicationStepSize", True),
                              ("canGetAndSetFMUstate", False), ("canSerializeFMUstate", False))),
    # one FMU for every signal source of an SSP export (sea_fmu.ssp)
    "SignalSource": Recipe("seafmu_source.py", (*CORE_MODULES, "sources"),
                           (("canHandleVariableCommunicationStepSize", True),)),
}
#: The models a plain ``sea-fmu build`` builds.
MODEL_FMUS = ("SeaPlant", "SeaController", "HumanArm")
#: FMU name -> slave script (kept for callers of the first release).
FMU_SCRIPTS = {name: r.script for name, r in RECIPES.items()}
_ALLOWED_IMPORTS = {"numpy", "scipy", "sea_fmu"}
_ZIP_DATE = (1980, 1, 1, 0, 0, 0)
_STAMP_FORMAT = b"sea-fmu-build/1"


class BuildError(SeaFmuError, RuntimeError):
    """An FMU cannot be built (unknown name, missing sources, pythonfmu failure)."""


def default_cache_dir() -> Path:
    """Folder of the FMUs of this sea_fmu version in the user cache.

    Returns
    -------
    pathlib.Path
        ``<root>/<version>/fmus`` with ``root = $SEA_FMU_CACHE`` if set, else the
        platform's user cache folder plus ``sea-fmu``.
    """
    root = os.environ.get(CACHE_ENV)
    if root:
        base = Path(root).expanduser()
    elif sys.platform == "win32":
        base = Path(os.environ.get("LOCALAPPDATA", Path.home() / "AppData" / "Local")) / "sea-fmu"
    else:
        base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "sea-fmu"
    return base / sea_fmu.__version__ / "fmus"


def fmu_source_dir() -> Path:
    """The folder holding the slave scripts (installed package or source checkout).

    Raises
    ------
    BuildError
        If neither ``sea_fmu/_fmu_src`` nor ``../fmu_src`` holds them.
    """
    pkg = Path(sea_fmu.__file__).resolve().parent
    candidates = (pkg / "_fmu_src", pkg.parent / "fmu_src")
    for folder in candidates:
        if all((folder / f).is_file() for f in (*FMU_SCRIPTS.values(), *HELPER_MODULES)):
            return folder
    raise BuildError("the FMU slave scripts were not found in "
                     + " or ".join(str(c) for c in candidates)
                     + "; reinstall sea-fmu")


def _core_dir() -> Path:
    return Path(sea_fmu.__file__).resolve().parent


def _sources(name: str) -> dict[str, bytes]:
    """Archive-relative path (inside resources/) -> content of everything bundled."""
    src, core = fmu_source_dir(), _core_dir()
    recipe = RECIPES[name]
    files = {recipe.script: (src / recipe.script).read_bytes()}
    for helper in HELPER_MODULES:
        files[helper] = (src / helper).read_bytes()
    for mod in recipe.core:
        path = core / f"{mod}.py"
        if not path.is_file():
            raise BuildError(f"core module {path} is missing")
        files[f"sea_fmu/{mod}.py"] = path.read_bytes()
    files["requirements.txt"] = ("\n".join(REQUIREMENTS) + "\n").encode()
    return files


def _pythonfmu_version() -> str:
    from pythonfmu import __version__

    return __version__


def fingerprint(name: str) -> str:
    """SHA-256 of everything that determines the FMU ``name`` (its stamp)."""
    h = hashlib.sha256(_STAMP_FORMAT)
    options = RECIPES[name].all_options()
    for part in (name, sea_fmu.__version__, _pythonfmu_version(), repr(sorted(options.items()))):
        h.update(b"\0" + part.encode())
    for rel, data in sorted(_sources(name).items()):
        h.update(b"\0" + rel.encode() + b"\0" + hashlib.sha256(data).digest())
    return h.hexdigest()


def _module_level_imports(tree: ast.Module) -> Iterable[tuple[str, int]]:
    """Top-level modules imported when the module is imported (not in functions)."""
    stack = list(tree.body)
    while stack:
        node = stack.pop()
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)):
            continue
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield alias.name, node.lineno
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            if node.module == "sea_fmu":
                for alias in node.names:
                    yield f"sea_fmu.{alias.name}", node.lineno
            else:
                yield node.module, node.lineno
        stack.extend(ast.iter_child_nodes(node))


def _check_bundle(files: dict[str, bytes], bundled: tuple[str, ...] = CORE_MODULES) -> None:
    """Every module-level import of the bundled code must be bundled or allowed."""
    problems = []
    core = _core_dir()
    for rel, data in sorted(files.items()):
        if not rel.endswith(".py"):
            continue
        tree = ast.parse(data, filename=rel)
        for module, line in _module_level_imports(tree):
            top, _, rest = module.partition(".")
            if top == "sea_fmu" and rest:
                sub = rest.split(".")[0]
                if (core / f"{sub}.py").is_file() and sub not in bundled:
                    problems.append(f"{rel}:{line}: imports sea_fmu.{sub}, which the FMU "
                                    "does not bundle (sea_fmu.build.RECIPES)")
            elif (top not in sys.stdlib_module_names and top not in _ALLOWED_IMPORTS
                  and top not in ("pythonfmu", "__future__")
                  and not top.startswith("seafmu_")):
                problems.append(f"{rel}:{line}: imports {top} at module level, which the "
                                "FMU's requirements.txt does not name")
    if problems:
        raise BuildError("the FMU sources import modules they do not bundle:\n  "
                         + "\n  ".join(problems))


def _normalise_zip(src: Path, dest: Path) -> None:
    """Rewrite ``src`` as ``dest``: sorted members, fixed timestamps, deflated."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dest, "w") as zout:
        for member in sorted(zin.namelist()):
            info = zipfile.ZipInfo(member, date_time=_ZIP_DATE)
            info.compress_type = zipfile.ZIP_DEFLATED
            mode = 0o755 if member.startswith("binaries/") else 0o644
            info.external_attr = (0o100000 | mode) << 16
            info.create_system = 3
            zout.writestr(info, zin.read(member))


def _write_atomic(path: Path, data: bytes) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_bytes(data)
    os.replace(tmp, path)


def _build_one(name: str, out: Path, stamp: str) -> Path:
    from pythonfmu.builder import FmuBuilder

    recipe = RECIPES[name]
    files = _sources(name)
    _check_bundle(files, recipe.core)
    with tempfile.TemporaryDirectory(prefix="sea-fmu-build-") as tmp:
        stage = Path(tmp) / "stage"
        for rel, data in files.items():
            path = stage / rel
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_bytes(data)
        project = [stage / h for h in HELPER_MODULES] + [stage / "sea_fmu",
                                                         stage / "requirements.txt"]
        # The builder imports the script and prepends its folder to sys.path. Hide
        # slave modules already loaded here (e.g. by an FMU instance) so that the
        # staged sources are the ones built; undo it all after.
        saved_path = list(sys.path)
        hidden = {m: sys.modules.pop(m) for m in list(sys.modules) if m.startswith("seafmu_")}
        importlib.invalidate_caches()
        try:
            raw = FmuBuilder.build_FMU(stage / recipe.script, dest=Path(tmp) / "out",
                                       project_files=project, **recipe.all_options())
        except Exception as exc:
            raise BuildError(f"pythonfmu failed to build {name}: "
                             f"{type(exc).__name__}: {exc}") from exc
        finally:
            sys.path[:] = saved_path
            for module in [m for m in sys.modules if m.startswith("seafmu_")]:
                del sys.modules[module]
            sys.modules.update(hidden)
        target = out / f"{name}.fmu"
        tmp_fmu = out / f".{name}.fmu.{os.getpid()}.tmp"
        _normalise_zip(Path(raw), tmp_fmu)
        os.replace(tmp_fmu, target)
    _write_atomic(out / f"{name}.stamp", stamp.encode())
    return target


def build_fmus(out_dir: Path | str | None = None, names: Iterable[str] | None = None,
               force: bool = False) -> dict[str, Path]:
    """Build the FMUs, reusing those that are up to date.

    Parameters
    ----------
    out_dir : path, optional
        Folder for the FMUs; default :func:`default_cache_dir`.
    names : iterable of str, optional
        FMUs to build (default :data:`MODEL_FMUS`: ``SeaPlant``, ``SeaController``,
        ``HumanArm``; also ``SeaPlantBridge`` and ``SignalSource``).
    force : bool
        Rebuild even if the stamp says the FMU is up to date.

    Returns
    -------
    dict of str to pathlib.Path
        FMU name -> path of the ``.fmu`` file.

    Raises
    ------
    BuildError
        If a name is unknown, the output folder cannot be created, the sources
        are incomplete or pythonfmu fails.

    Examples
    --------
    >>> paths = build_fmus()                      # doctest: +SKIP
    >>> paths["SeaPlant"].name                    # doctest: +SKIP
    'SeaPlant.fmu'
    """
    wanted = list(MODEL_FMUS) if names is None else list(names)
    unknown = [n for n in wanted if n not in RECIPES]
    if unknown:
        raise BuildError(f"unknown FMU {', '.join(map(repr, unknown))}; "
                         f"known: {', '.join(RECIPES)}")
    out = Path(out_dir).expanduser() if out_dir is not None else default_cache_dir()
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise BuildError(f"cannot create the FMU folder {out}: {exc.strerror or exc}") from None
    if not os.access(out, os.W_OK):
        raise BuildError(f"the FMU folder {out} is not writable")
    paths = {}
    for name in wanted:
        stamp = fingerprint(name)
        target = out / f"{name}.fmu"
        stamp_file = out / f"{name}.stamp"
        try:
            up_to_date = (not force and target.is_file()
                          and stamp_file.read_text(encoding="utf-8").strip() == stamp)
        except OSError:
            up_to_date = False
        try:
            paths[name] = target if up_to_date else _build_one(name, out, stamp)
        except OSError as exc:
            raise BuildError(f"cannot write {target}: {exc.strerror or exc}") from None
    return paths


def fmu_path(name: str, out_dir: Path | str | None = None) -> Path:
    """Path of the built FMU ``name``, building it first if needed.

    Parameters
    ----------
    name : str
        A name of :data:`RECIPES` (``SeaPlant``, ``SeaController``, ``HumanArm``,
        ``SeaPlantBridge``, ``SignalSource``).
    out_dir : path, optional
        Folder of the FMUs; default :func:`default_cache_dir`.

    Raises
    ------
    BuildError
        As :func:`build_fmus`.
    """
    return build_fmus(out_dir, names=[name])[name]
