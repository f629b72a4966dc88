"""Binaries of the native FMUs for platforms other than this machine's.

:func:`cross_binaries` compiles an FMU's ``sources/`` folder with every cross
compiler found on this machine and returns the ``binaries/<platform>/`` members
to add to the FMU. With no cross compiler it returns nothing: the FMU then
carries this machine's binary only, and :func:`notes` says which platform is
missing and how to get its compiler.

Targets
-------
``win64`` (:data:`WIN64`): the mingw-w64 cross compiler
``x86_64-w64-mingw32-gcc`` (Debian/Ubuntu package ``gcc-mingw-w64-x86-64``), or
the command in ``$SEA_FMU_WIN64_CC``; ``SEA_FMU_WIN64_CC=none`` (or empty) builds
no win64 binary. The DLL is built from the same ``sources/`` as this machine's
binary, with:

* ``-std=c99 -O2``: the flags of the native build, minus ``-fPIC`` and
  ``-fvisibility=hidden`` (PE code is position-independent and exports nothing
  unless asked);
* ``-static-libgcc``: the few libgcc helpers go into the DLL, so there is no
  ``libgcc_s_seh-1.dll`` to ship;
* ``-Wl,--exclude-all-symbols``: only the functions declared
  ``__declspec(dllexport)`` by ``fmi2Functions.h`` (``FMI2_Export``) are exported,
  never ld's "export everything" fallback, so the export table is exactly the
  FMI 2.0 co-simulation API (:data:`FMI2_CS_FUNCTIONS`; the tests read it back with
  ``x86_64-w64-mingw32-objdump -p``);
* ``-Wl,--no-insert-timestamp -Wl,--disable-auto-image-base -s``: no link time in
  the PE header, the default image base instead of one hashed from the output path,
  and no symbol table, so the same sources give the same bytes wherever they are
  built (the FMUs are byte-identical from build to build). The DLL is relocatable
  (``DYNAMIC_BASE``, ASLR), so several FMU DLLs with the same preferred base load
  side by side.

A cross-compiled library is kept in ``<cache root>/<version>/cross/`` under the
SHA-256 of everything that goes into it (target, compiler identity and flags, model
name, the list of C files and the bytes of every file in ``sources/``), so building
the same FMU again (another output folder, ``--force``) reuses it instead of
compiling again; a cache that cannot be written is skipped.

The DLL imports only Windows system DLLs (:data:`SYSTEM_DLLS`): ``KERNEL32.dll``
(critical sections, TLS, ``VirtualQuery``/``VirtualProtect`` of the mingw-w64
start-up and pseudo-relocation code, ``Sleep``, the multibyte/wide conversions of
its stdio), present in every Windows since XP, and ``msvcrt.dll`` (malloc, calloc,
realloc, free, memcpy and string functions, ``vfprintf``/``fwrite`` for the stdio
layer, ``_errno``, ``_hypot``), which every Windows since 2000 ships in ``System32``
as part of the operating system (it is not the redistributable Visual C++ runtime,
so nothing has to be installed). A toolchain that targets the Universal CRT imports
``ucrtbase.dll`` / ``api-ms-win-crt-*.dll`` instead, part of Windows 10 and later;
those are allowed too. The other C99 math functions (``sin``, ``cos``, ``log``,
``pow``, ``atan2``, ``nearbyint``, ...) and the ``printf``-family formatting come from
mingw-w64's static ``libmingwex`` (``-std=c99`` selects its C99 stdio), so they are
the same code on every Windows and under Wine; ``_hypot`` is the one numerical
function taken from msvcrt.
"""

from __future__ import annotations

import hashlib
import os
import shlex
import shutil
import subprocess
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from sea_fmu.core.waiting import run_process
from sea_fmu.fmu.build import BuildError, compiler_identity, default_cache_dir, write_atomic

__all__ = ["CrossBuildError", "CrossTarget", "WIN64", "TARGETS", "FMI2_CS_FUNCTIONS",
           "SYSTEM_DLLS", "identity", "cross_binaries", "available", "notes",
           "cross_compile_command"]

#: The functions an FMI 2.0 co-simulation FMU exports (FMI 2.0.x standard, sections
#: 2.1 and 4.2: the common functions, then the co-simulation ones).
FMI2_CS_FUNCTIONS = (
    "fmi2GetTypesPlatform", "fmi2GetVersion", "fmi2SetDebugLogging", "fmi2Instantiate",
    "fmi2FreeInstance", "fmi2SetupExperiment", "fmi2EnterInitializationMode",
    "fmi2ExitInitializationMode", "fmi2Terminate", "fmi2Reset", "fmi2GetReal",
    "fmi2GetInteger", "fmi2GetBoolean", "fmi2GetString", "fmi2SetReal", "fmi2SetInteger",
    "fmi2SetBoolean", "fmi2SetString", "fmi2GetFMUstate", "fmi2SetFMUstate",
    "fmi2FreeFMUstate", "fmi2SerializedFMUstateSize", "fmi2SerializeFMUstate",
    "fmi2DeSerializeFMUstate", "fmi2GetDirectionalDerivative",
    "fmi2SetRealInputDerivatives", "fmi2GetRealOutputDerivatives", "fmi2DoStep",
    "fmi2CancelStep", "fmi2GetStatus", "fmi2GetRealStatus", "fmi2GetIntegerStatus",
    "fmi2GetBooleanStatus", "fmi2GetStringStatus",
)

#: DLLs a win64 binary may import (lower case): parts of Windows itself (see the module
#: notes). ``api-ms-win-crt-*`` are the API sets of the Universal CRT.
SYSTEM_DLLS = ("kernel32.dll", "msvcrt.dll", "ucrtbase.dll")
SYSTEM_DLL_PREFIXES = ("api-ms-win-crt-",)


class CrossBuildError(BuildError):
    """A cross compiler is present but cannot build an FMU's sources."""


@dataclass(frozen=True)
class CrossTarget:
    """A platform the native FMUs can be cross-compiled for.

    Attributes
    ----------
    platform : str
        FMI 2.0 ``binaries/`` folder (``win64``).
    suffix : str
        Shared-library suffix (``.dll``).
    env : str
        Environment variable naming the compiler command (``none`` or empty: skip).
    default : str
        Compiler command when ``env`` is not set.
    cflags, libs : tuple of str
        Flags before the sources and libraries after them.
    package : str
        What to install to get the compiler.
    """

    platform: str
    suffix: str
    env: str
    default: str
    cflags: tuple[str, ...]
    libs: tuple[str, ...]
    package: str

    def compiler(self) -> list[str] | None:
        """The compiler command, or ``None`` if it is switched off or not on the PATH."""
        value = os.environ.get(self.env)
        cmd = shlex.split(self.default if value is None else value)
        if not cmd or cmd[0].lower() == "none" or shutil.which(cmd[0]) is None:
            return None
        return cmd

    def missing(self) -> str:
        """Why there is no compiler for this target, and how to get one."""
        value = os.environ.get(self.env)
        if value is not None and (not value.strip() or value.strip().lower() == "none"):
            return f"no {self.platform} binaries: switched off by {self.env}={value!r}"
        name = shlex.split(value)[0] if value else self.default
        return (f"no {self.platform} binaries: the cross compiler {name!r} is not on the "
                f"PATH; install {self.package} or set {self.env} to its command")


WIN64 = CrossTarget(
    platform="win64", suffix=".dll", env="SEA_FMU_WIN64_CC",
    default="x86_64-w64-mingw32-gcc",
    cflags=("-shared", "-O2", "-std=c99", "-static-libgcc", "-Wl,--exclude-all-symbols",
            "-Wl,--no-insert-timestamp", "-Wl,--disable-auto-image-base", "-s"),
    libs=("-lm", "-lws2_32"),  # Winsock: the native SeaPlantBridge
    package="the mingw-w64 cross compiler (Debian/Ubuntu: apt-get install "
            "gcc-mingw-w64-x86-64; Fedora: dnf install mingw64-gcc; macOS: brew install "
            "mingw-w64)")

#: Every cross target, in the order their binaries are added.
TARGETS = (WIN64,)


def available() -> dict[str, list[str]]:
    """``platform -> compiler command`` of the cross targets that can be built here."""
    found = {}
    for target in TARGETS:
        cc = target.compiler()
        if cc is not None and compiler_identity(cc) is not None:
            found[target.platform] = cc
    return found


def notes() -> tuple[str, ...]:
    """One line per cross target that is not built here, saying why and how to get it."""
    found = available()
    return tuple(t.missing() for t in TARGETS if t.platform not in found)


def identity() -> str:
    """A string that changes when the set of cross compilers or their versions change."""
    parts = []
    for target in TARGETS:
        cc = target.compiler()
        ident = compiler_identity(cc) if cc is not None else None
        parts.append(f"{target.platform}:" + (f"{ident}|{' '.join(target.cflags + target.libs)}"
                                             if ident else "none"))
    return ";".join(parts)


def cross_compile_command(target: CrossTarget, cc: Sequence[str], source_dir: Path,
                          sources: Sequence[str], output: Path) -> list[str]:
    """The compiler call that builds ``output`` for ``target`` from ``sources``."""
    return [*cc, *target.cflags, "-I", str(source_dir),
            *(str(source_dir / s) for s in sources), "-o", str(output), *target.libs]


def _cache_file(target: CrossTarget, cc: Sequence[str], name: str, source_dir: Path,
                compiled: Sequence[str]) -> Path:
    """Where the library built from exactly these inputs is kept (see the module notes)."""
    h = hashlib.sha256(b"sea-fmu-cross/1\0")
    for part in (target.platform, compiler_identity(list(cc)) or "", " ".join(target.cflags),
                 " ".join(target.libs), name, "\0".join(compiled)):
        h.update(part.encode() + b"\0")
    for path in sorted(p for p in source_dir.rglob("*") if p.is_file()):
        h.update(path.relative_to(source_dir).as_posix().encode() + b"\0"
                 + hashlib.sha256(path.read_bytes()).digest())
    folder = default_cache_dir().parent / "cross"
    return folder / f"{target.platform}-{name}-{h.hexdigest()[:32]}{target.suffix}"


def _cached(path: Path) -> bytes | None:
    try:
        data = path.read_bytes()
    except OSError:
        return None
    return data if data[:2] == b"MZ" else None


def _keep(path: Path, data: bytes) -> None:
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        write_atomic(path, data)
    except OSError:
        pass  # no cache: the next build compiles again


def cross_binaries(name: str, source_dir: Path, compiled: Sequence[str],
                   cache: bool = True) -> dict[str, bytes]:
    """``{"binaries/<platform>/<name>.<suffix>": bytes}`` for every cross target available.

    Parameters
    ----------
    name : str
        Model identifier (the library's file name without suffix).
    source_dir : Path
        Folder holding the FMU's ``sources/`` files, ready to compile.
    compiled : sequence of str
        The C files in ``source_dir`` to compile.
    cache : bool
        Reuse (and keep) the library built from the same inputs (module notes);
        ``False`` always compiles.

    Returns
    -------
    dict of str to bytes
        Empty when no cross compiler is available (see :func:`notes`).

    Raises
    ------
    CrossBuildError
        If a cross compiler is present but fails; the message names the target, the
        command and its error output, and how to switch the target off.
    """
    members = {}
    source_dir = Path(source_dir)
    for platform, cc in available().items():
        target = next(t for t in TARGETS if t.platform == platform)
        member = f"binaries/{platform}/{name}{target.suffix}"
        kept = _cache_file(target, cc, name, source_dir, compiled) if cache else None
        data = _cached(kept) if kept is not None else None
        if data is not None:
            members[member] = data
            continue
        with tempfile.TemporaryDirectory(prefix=f"sea-fmu-{platform}-") as tmp:
            lib = Path(tmp) / f"{name}{target.suffix}"
            cmd = cross_compile_command(target, cc, source_dir, compiled, lib)
            try:
                proc = run_process(cmd, timeout=300)
            except (OSError, subprocess.SubprocessError) as exc:
                raise CrossBuildError(f"cannot run the {platform} cross compiler for {name} "
                                      f"({shlex.join(cmd)}): {exc}") from None
            if proc.returncode != 0 or not lib.is_file():
                raise CrossBuildError(
                    f"cross-compiling {name} for {platform} failed ({shlex.join(cmd)}):\n"
                    f"{proc.stderr.strip()}\n(set {target.env}=none to build without "
                    f"{platform} binaries)")
            members[member] = lib.read_bytes()
        if kept is not None:
            _keep(kept, members[member])
    return members
