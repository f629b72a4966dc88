"""What every report page shares: its header (date, version, commit, machine), its table
of contents, and the one way a figure with a unit is written (:func:`quantity`)."""

from __future__ import annotations

import datetime as _dt
import math
import os
import platform
import re
import subprocess
from pathlib import Path

__all__ = ["quantity", "header_lines", "contents_lines", "anchor", "git_commit",
           "machine_text"]

#: SI prefixes by power of 1000 (a value is written with the one that puts its mantissa
#: in [1, 1000)).
_PREFIXES = {-5: "f", -4: "p", -3: "n", -2: "µ", -1: "m", 0: "", 1: "k", 2: "M", 3: "G"}
#: A relative figure below this is written in ppm (and below 1e-6 in ppb), not in %.
_PERCENT_FLOOR = 1e-3


def quantity(x: float, unit: str, digits: int = 2, signed: bool = False) -> str:
    """``x`` [SI ``unit``] written so a reader sees its size: an SI prefix that puts the
    mantissa in [1, 1000) (``-3.3e-12 s`` -> ``-3.3 ps``, ``0.0015 s`` -> ``1.5 ms``).

    ``unit="%"`` takes a *fraction* (``0.0046`` -> ``0.46 %``) and writes one below
    :data:`_PERCENT_FLOOR` in ppm or ppb (``-4.8e-8`` -> ``-48 ppb``), where a percentage
    would read ``-4.8e-06 %``. Below the smallest prefix (femto, or
    ppb) the figure is ``< 1 fs`` (``< 1 ppb``): zero to the precision any of these
    reports has. ``digits``: significant digits; ``signed``: a ``+`` on positive values.
    NaN and infinities are ``n/a``.
    """
    if not isinstance(x, (int, float)) or not math.isfinite(x):
        return "n/a"
    sign = "+" if signed else ""
    if x == 0:
        return f"0 {unit}"
    if unit == "%":
        a = abs(x)
        if a >= _PERCENT_FLOOR:
            return f"{100 * x:{sign}.{digits}g} %"
        if a >= 1e-6:
            return f"{1e6 * x:{sign}.{digits}g} ppm"
        if a >= 1e-9:
            return f"{1e9 * x:{sign}.{digits}g} ppb"
        return "< 1 ppb"
    k = math.floor(math.log10(abs(x)) / 3)
    if k < min(_PREFIXES):
        return f"< 1 {_PREFIXES[min(_PREFIXES)]}{unit}"
    k = min(k, max(_PREFIXES))
    m = float(f"{x / 1000.0 ** k:.{digits}g}")
    if abs(m) >= 1000 and k < max(_PREFIXES):  # rounding carried it to the next prefix
        k, m = k + 1, m / 1000
    return f"{m:{sign}.{digits}g} {_PREFIXES[k]}{unit}"


def anchor(title: str) -> str:
    """The anchor GitHub (and most Markdown renderers) give a ``## title`` heading."""
    text = re.sub(r"[^\w\- ]", "", title.strip().lower())
    return text.replace(" ", "-")


def contents_lines(titles: list[str]) -> list[str]:
    """A ``## Contents`` list linking each section title."""
    return ["## Contents", ""] + [f"- [{t}](#{anchor(t)})" for t in titles] + [""]


def git_commit(root: Path | None = None) -> str:
    """The commit of the sea-fmu checkout this code runs from (``<sha> (modified)`` when
    its tracked files differ), or ``not a checkout`` (an installed package, a checkout
    of something else, no git)."""
    root = Path(root) if root is not None else Path(__file__).resolve().parents[2]
    if not (root / ".git").exists() or not (root / "sea_fmu").is_dir():
        return "not a checkout"
    try:
        def git(*args: str) -> str:
            # git answers from its index in well under a second; the bound only keeps a
            # broken or locked repository from holding the report back
            return subprocess.run(["git", "-C", str(root), *args], capture_output=True,
                                  text=True, timeout=60, check=True).stdout.strip()

        if Path(git("rev-parse", "--show-toplevel")).resolve() != root.resolve():
            return "not a checkout"  # a folder inside another repository
        sha = git("rev-parse", "HEAD")
        dirty = git("status", "--porcelain", "--untracked-files=no")
    except (OSError, subprocess.SubprocessError):
        return "not a checkout"
    return f"{sha} (modified)" if dirty else sha


def machine_text() -> str:
    """``Linux-6.8-x86_64 (x86_64), 2 CPUs, Python 3.11.9``."""
    n = os.cpu_count() or 0
    return (f"{platform.platform(terse=True)} ({platform.machine()}), "
            f"{n} CPU{'s' if n != 1 else ''}, Python {platform.python_version()}")


def header_lines(title: str, now: _dt.datetime | None = None) -> list[str]:
    """A report's title and the lines that say when, by what and where it was made."""
    from sea_fmu import __version__

    now = now or _dt.datetime.now(_dt.UTC)
    return [f"# {title}", "",
            f"- Date: {now.strftime('%Y-%m-%d %H:%M:%S %Z').strip()}",
            f"- sea-fmu: {__version__}",
            f"- Commit: {git_commit()}",
            f"- Machine: {machine_text()}", ""]
