"""The signal a native SignalSource carries compiled in: tables and sums.

The SignalSource's scalar parameters describe one signal of kinds 0..5 (constant to
noise). A ``table`` is data and a ``sum`` a composition of signals, so the native
SignalSource takes them from ``signal_source_program.h`` instead
(``sea_fmu/fmu/c/model/signal_source_fmu.c``): a copy built with
:func:`program_header` of the signal (``builder.build_fmu(..., files=...)``, as
:func:`sea_fmu.cosim.ssp.native_copy` does) computes it in every host, with nothing
for the host to set or load. The FMU built without one (the file shipped in
``sea_fmu/fmu/c/model``, :func:`program_header` of ``None``) refuses kinds 6 and 7.

Layout: ``SIGNAL_NODES[0]`` is the signal; a sum's terms are the ``count`` nodes from
``first`` (each sum's terms side by side, breadth first), a table's points the
``count`` rows from ``first`` of ``SIGNAL_POINTS`` (``{time, value}``); noise term
``k`` draws from generator ``rng = k`` started at its own seed. The values are the
doubles of the :mod:`sea_fmu.core.sources` objects, written with ``repr`` (read back
exactly by any C99 compiler).
"""

from __future__ import annotations

from sea_fmu.core.sources import (
    SOURCE_KINDS,
    Chirp,
    Constant,
    Noise,
    Ramp,
    Sine,
    Source,
    SourceError,
    Step,
    Sum,
    Table,
)

__all__ = ["HEADER", "MAX_COMPILED_POINTS", "program_header", "compiled_kinds", "kind_of"]

#: The generated header's name (a header of the SignalSource's row in interface.py).
HEADER = "signal_source_program.h"

#: The most table points a SignalSource compiles in. The C compiler's time and memory grow
#: with the data (measured: 200,000 points 19 s; 1,000,000 points 99 s and 0.95 GB of
#: compiler memory on a loaded 2-core machine), so a longer table is refused before any
#: build: 100,000 points build in ~10 s.
MAX_COMPILED_POINTS = 100_000

#: The source classes by their ``kind`` name (the SignalSource's codes: SOURCE_KINDS).
_CLASSES = {Constant: "constant", Step: "step", Ramp: "ramp", Sine: "sine", Chirp: "chirp",
            Noise: "noise", Table: "table", Sum: "sum"}
#: The fields of each kind the C law reads (signal_source_model.h's SignalLaw).
_FIELDS = {
    "constant": ("value",),
    "step": ("height", "offset", "start"),
    "ramp": ("height", "duration", "offset", "start"),
    "sine": ("amplitude", "frequency", "phase", "offset", "start"),
    "chirp": ("amplitude", "f0", "f1", "duration", "phase", "offset", "start"),
    "noise": ("std", "offset"),
    "table": ("offset", "scale"),
    "sum": ("offset",),
}


def compiled_kinds() -> tuple[str, ...]:
    """The kinds whose signal is compiled in rather than given by the parameters."""
    return ("table", "sum")


def kind_of(source: Source) -> str:
    """The SignalSource kind of a :mod:`sea_fmu.core.sources` object.

    Raises
    ------
    SourceError
        If ``source`` is not one of the kinds the SignalSource has.
    """
    kind = _CLASSES.get(type(source))
    if kind is None:
        raise SourceError(f"source: {type(source).__name__} is not a SignalSource kind "
                          f"({', '.join(SOURCE_KINDS)})")
    return kind


def _c(x: float) -> str:
    text = repr(float(x))
    return text if any(c in text for c in ".en") else text + ".0"


def _flatten(source: Source) -> tuple[list[dict], list[tuple[float, float]]]:
    """The nodes (breadth first, each sum's terms side by side) and the table points."""
    nodes: list[dict] = [{"src": source}]
    points: list[tuple[float, float]] = []
    noise = 0
    i = 0
    while i < len(nodes):
        node = nodes[i]
        src = node["src"]
        kind = node["kind"] = kind_of(src)
        node.update((f, getattr(src, f)) for f in _FIELDS[kind])
        if kind == "chirp":
            node["method"] = ("linear", "logarithmic").index(src.method)
        elif kind == "noise":
            node.update(rng=noise, seed=src.seed)
            noise += 1
        elif kind == "table":
            node.update(first=len(points), count=len(src.time))
            points.extend(zip(src.time.tolist(), src.value.tolist(), strict=True))
        elif kind == "sum":
            node.update(first=len(nodes), count=len(src.terms))
            nodes.extend({"src": term} for term in src.terms)
        i += 1
    return nodes, points


def _node_c(node: dict) -> str:
    fields = [f".kind = {SOURCE_KINDS.index(node['kind'])}"]
    fields += [f".{f} = {_c(node[f])}" for f in _FIELDS[node["kind"]]]
    fields += [f".{f} = {int(node[f])}" for f in ("method", "rng", "first", "count", "seed")
               if f in node]
    return "{" + ", ".join(fields) + "}"


def program_header(source: Source | None) -> str:
    """``signal_source_program.h`` for ``source`` (``None``: no compiled signal).

    Parameters
    ----------
    source : Source or None
        A :class:`~sea_fmu.core.sources.Table` or :class:`~sea_fmu.core.sources.Sum`
        (any kind works; the FMU uses it when its ``kind`` parameter is the source's).

    Returns
    -------
    str
        The C header.
    """
    nodes, points = _flatten(source) if source is not None else ([], [])
    if len(points) > MAX_COMPILED_POINTS:
        raise SourceError(f"table: {len(points):,} points in all; a native SignalSource "
                          f"compiles at most MAX_COMPILED_POINTS = {MAX_COMPILED_POINTS:,} "
                          "(the build's time and memory grow with the data): resample the "
                          "table")
    n_rng = max(1, sum(1 for n in nodes if n["kind"] == "noise"))
    what = ("none: kinds 6 (table) and 7 (sum) are refused" if source is None else
            f"a {nodes[0]['kind']} of {len(nodes)} node(s) and {len(points)} point(s)")
    lines = ["/*", f" * {HEADER} - the signal compiled into this SignalSource (kinds 6 table "
             "and 7 sum):", f" * {what}.",
             " * GENERATED by sea_fmu.fmu.signal_program (layout in its docstring): do not "
             "edit.", " */", "#ifndef SIGNAL_SOURCE_PROGRAM_H", "#define SIGNAL_SOURCE_PROGRAM_H",
             "", f"#define SIGNAL_N_NODES {len(nodes)}", f"#define SIGNAL_N_POINTS {len(points)}",
             f"#define SIGNAL_N_RNG {n_rng}", "", "#endif /* SIGNAL_SOURCE_PROGRAM_H */", "",
             "/* The data, in signal_source_fmu.c only (after SignalLaw is declared). */",
             "#if defined(SIGNAL_SOURCE_DATA) && !defined(SIGNAL_SOURCE_PROGRAM_DATA)",
             "#define SIGNAL_SOURCE_PROGRAM_DATA"]
    body = [f"    {_node_c(n)}," for n in nodes] or ["    {.kind = 0},  /* unused */"]
    lines += [f"static const SignalLaw SIGNAL_NODES[{max(1, len(nodes))}] = {{", *body, "};"]
    rows = [f"    {{{_c(t)}, {_c(y)}}}," for t, y in points] or ["    {0.0, 0.0},  /* unused */"]
    lines += [f"static const double SIGNAL_POINTS[{max(1, len(points))}][2] = {{", *rows, "};",
              "#endif", ""]
    return "\n".join(lines)
