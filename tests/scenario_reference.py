"""Stored reference results of the scenarios, compared with stated tolerances.

``tests/cosim/test_streaming.py`` checks that every scenario still gives the results it
gave before recording was streamed. Those results are kept here as a
compact summary of each results folder (``tests/data/scenario_reference.json``,
written by this module run as a script), not as byte digests: the same code on
another machine of the same kind differs in the last digits (libm, BLAS and
compiler paths; an impulse first amplitude of 0.3274554770027144 against
0.32745547700272026), and a digest cannot tell that from a change of
behaviour. The summary is read back as numbers, so it is also indifferent to how
many digits the CSV prints.

The reference was written by the code of commit b83e879, which gave the
pre-streaming files byte for byte on the development machine (the digests this
replaces passed there); on the machine that wrote it, 4 of the 12 digests still
matched and the other 8 differed in the last digits only, which is why it exists.

What is stored, per results folder:

* ``units.json`` and each CSV's header and row count, compared exactly;
* per CSV column: ``min``, ``max``, ``mean``, ``std`` and the values at
  :data:`SAMPLES` evenly spaced rows (first and last included);
* the ``variants`` section of ``metrics.json`` (every override and figure).

Tolerances (see :func:`compare`):

* a column's statistics and samples agree to :data:`REL_RANGE` of the column's
  scale (its range; its largest magnitude if it is constant). Every statistic
  stored is 1-Lipschitz in the largest pointwise change of the column (the mean,
  min and max move by at most that, the standard deviation too), so one bound on
  the signal bounds them all;
* a figure of ``metrics.json`` agrees to :data:`REL_FIGURE` relative (or
  :data:`ABS_FIGURE` absolute, for figures that are zero up to rounding);
  integers, strings, booleans and ``null`` exactly.

Both were measured rather than guessed (``python tests/scenario_reference.py
--spread``, :data:`PERTURBATIONS`): the reference runs were repeated with the plant's
and the controller's ``J_A`` or ``K_s`` changed by one unit in the last place, which
moves every result the way a last-digit difference of a library does. The largest
deviations seen were 1.1e-12 of a column's scale (impulse, pythonfmu, ``omega_cmd``)
and 1.4e-9 relative for a figure (impedance, ``stiffness.intercept``, a value near
zero); the tolerances are about 100 times those. The same command shows that a change
of ``J_A`` by 1e-6, far below what any physical change or any streaming bug (a row
lost, a chunk misplaced, a figure from the wrong samples) does, is outside them in
every case, so the check still guards the refactor.

Regenerate only for a change meant to change the results (a scenario file, a
model), after checking that it is the only change::

    .venv/bin/python tests/scenario_reference.py --write
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "scenarios"
REFERENCE = Path(__file__).resolve().parent / "data" / "scenario_reference.json"

#: (scenario, native): every scenario on the native FMUs, two on the pythonfmu ones.
CASES = [(n, True) for n in ("chirp", "chirp_wide", "custom_plant", "identify_chirp",
                             "identify_multisine", "impedance", "impulse", "load_fixed_sine",
                             "robustness", "robustness_impedance")] \
    + [("load_fixed_sine", False), ("impulse", False)]

#: Rows sampled per CSV column (evenly spaced, first and last included).
SAMPLES = 33
#: Tolerance of a column's statistics and samples, relative to the column's scale.
REL_RANGE = 1e-10
#: Relative tolerance of a metrics.json figure.
REL_FIGURE = 1e-7
#: Absolute tolerance of a metrics.json figure (figures that are zero up to rounding).
ABS_FIGURE = 1e-15


def key(name: str, native: bool) -> str:
    """The reference's key of a case (``<scenario>_native`` or ``<scenario>``)."""
    return name + ("_native" if native else "")


def read_csv(path: Path) -> tuple[list[str], np.ndarray]:
    """Header and values of a results CSV, parsed as numbers (any number of digits)."""
    with open(path) as f:
        header = f.readline().rstrip("\n").split(",")
    data = np.loadtxt(path, delimiter=",", skiprows=1, dtype=float, ndmin=2)
    if data.shape[1] != len(header):
        raise ValueError(f"{path}: {data.shape[1]} columns of values, {len(header)} names")
    return header, data


def sampled_rows(n_rows: int) -> list[int]:
    """The rows whose values are stored: :data:`SAMPLES` evenly spaced, first and last."""
    return np.unique(np.linspace(0, n_rows - 1, SAMPLES).round().astype(int)).tolist()


def _column(x: np.ndarray) -> dict:
    rows = sampled_rows(x.size)
    return {"min": float(x.min()), "max": float(x.max()), "mean": float(x.mean()),
            "std": float(x.std()), "values": x[rows].tolist()}


def summarise(folder: Path) -> dict:
    """The compact summary of a results folder that the reference stores."""
    folder = Path(folder)
    out: dict = {"files": sorted(p.name for p in folder.iterdir()
                                 if p.suffix in (".csv", ".json"))}
    out["units"] = json.loads((folder / "units.json").read_text())
    out["variants"] = json.loads((folder / "metrics.json").read_text())["variants"]
    csvs = {}
    for p in sorted(folder.glob("*.csv")):
        header, data = read_csv(p)
        csvs[p.name] = {"header": header, "n_rows": int(data.shape[0]),
                        "columns": {h: _column(data[:, j]) for j, h in enumerate(header)}}
    out["csv"] = csvs
    return out


def _scale(col: dict) -> float:
    span = col["max"] - col["min"]
    return span if span > 0 else max(abs(col["max"]), abs(col["min"]))


def _figures(got, want, where: str, problems: list[str]) -> None:
    if isinstance(want, dict) and isinstance(got, dict):
        if set(got) != set(want):
            problems.append(f"{where}: keys {sorted(got)} != {sorted(want)}")
        for k in sorted(set(got) & set(want)):
            _figures(got[k], want[k], f"{where}.{k}", problems)
    elif isinstance(want, list) and isinstance(got, list):
        if len(got) != len(want):
            problems.append(f"{where}: {len(got)} items != {len(want)}")
        for i, (a, b) in enumerate(zip(got, want)):
            _figures(a, b, f"{where}[{i}]", problems)
    elif isinstance(want, float) and isinstance(got, (int, float)) \
            and not isinstance(got, bool):
        if math.isnan(want) or math.isnan(got):
            if not (math.isnan(want) and math.isnan(got)):
                problems.append(f"{where}: {got!r} != {want!r}")
        elif not math.isclose(got, want, rel_tol=REL_FIGURE, abs_tol=ABS_FIGURE):
            problems.append(f"{where}: {got!r} != {want!r} (relative tolerance "
                            f"{REL_FIGURE:g}, absolute {ABS_FIGURE:g})")
    elif type(got) is not type(want) or got != want:
        problems.append(f"{where}: {got!r} != {want!r}")


def deviations(got: dict, want: dict) -> dict[str, float]:
    """Largest deviation of each column, in units of its scale (for ``--spread``)."""
    out = {}
    for name, w in want["csv"].items():
        g = got["csv"].get(name)
        if g is None or g["n_rows"] != w["n_rows"]:
            continue
        for h, wc in w["columns"].items():
            gc = g["columns"].get(h)
            if gc is None:
                continue
            scale = _scale(wc) or 1.0
            d = max(abs(gc[s] - wc[s]) for s in ("min", "max", "mean", "std"))
            d = max(d, max((abs(a - b) for a, b in zip(gc["values"], wc["values"])),
                           default=0.0))
            out[f"{name}:{h}"] = d / scale
    return out


def compare(got: dict, want: dict) -> list[str]:
    """Every difference of ``got`` from ``want`` beyond the tolerances, as messages."""
    problems: list[str] = []
    for k in ("files", "units"):
        if got[k] != want[k]:
            problems.append(f"{k}: {got[k]!r} != {want[k]!r}")
    _figures(got["variants"], want["variants"], "metrics.json variants", problems)
    if sorted(got["csv"]) != sorted(want["csv"]):
        problems.append(f"CSV files {sorted(got['csv'])} != {sorted(want['csv'])}")
    for name in sorted(set(got["csv"]) & set(want["csv"])):
        g, w = got["csv"][name], want["csv"][name]
        if (g["header"], g["n_rows"]) != (w["header"], w["n_rows"]):
            problems.append(f"{name}: header/rows {g['header']}/{g['n_rows']} != "
                            f"{w['header']}/{w['n_rows']}")
            continue
        for h in w["header"]:
            gc, wc = g["columns"][h], w["columns"][h]
            tol = REL_RANGE * _scale(wc)
            for s in ("min", "max", "mean", "std"):
                if not abs(gc[s] - wc[s]) <= tol:
                    problems.append(f"{name}: {h} {s} {gc[s]!r} != {wc[s]!r} "
                                    f"(tolerance {tol:.3g})")
            for r, a, b in zip(sampled_rows(w["n_rows"]), gc["values"], wc["values"]):
                if not abs(a - b) <= tol:
                    problems.append(f"{name}: {h} row {r} {a!r} != {b!r} (tolerance {tol:.3g})")
    return problems


def dumps(obj) -> str:
    """JSON of the reference: one line per column (a readable diff, a small file)."""
    def walk(o, depth: int) -> str:
        if isinstance(o, dict) and depth < 6:
            pad = " " * (depth + 1)
            items = [f"{pad}{json.dumps(k)}: {walk(v, depth + 1)}" for k, v in o.items()]
            return "{\n" + ",\n".join(items) + "\n" + " " * depth + "}" if items else "{}"
        return json.dumps(o)
    return walk(obj, 0) + "\n"


def load() -> dict:
    """The stored reference: ``{case key: summary}``."""
    return json.loads(REFERENCE.read_text())["cases"]


def run_case(name: str, native: bool, out: Path, scenario=None) -> dict:
    """Run a case into ``out`` and return its summary."""
    from sea_fmu.cosim import runner

    runner.run(scenario if scenario is not None else SCENARIOS / f"{name}.yaml", out_dir=out,
               plots=False, progress=False, native=native)
    return summarise(out)


#: The perturbations of ``--spread``: (parameter, factor); the first four are
#: last-digit changes (one unit in the last place), the last a change of behaviour.
PERTURBATIONS = [("J_A", 1 + 2.0 ** -52), ("J_A", 1 - 2.0 ** -53), ("K_s", 1 + 2.0 ** -52),
                 ("K_s", 1 - 2.0 ** -53), ("J_A", 1 + 1e-6)]


def _perturbed(name: str, param: str, factor: float):
    """The scenario with ``param`` of the plant and the controller scaled by ``factor``."""
    from sea_fmu.core.params import SeaParams
    from sea_fmu.cosim.scenario.load import load_scenario

    sc = load_scenario(SCENARIOS / f"{name}.yaml")
    for inst in sc.instances.values():
        if inst.fmu in ("SeaPlant", "SeaController") or inst.fmu.endswith("SeaPlant.fmu"):
            value = inst.parameters.get(param, getattr(SeaParams(), param))
            inst.parameters[param] = value * factor
    return sc


def main(argv: list[str] | None = None) -> int:
    import tempfile

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--write", action="store_true", help="run every case, write the reference")
    ap.add_argument("--spread", action="store_true",
                    help="largest deviations from the reference of runs with J_A perturbed")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        if args.write:
            cases = {}
            for name, native in CASES:
                cases[key(name, native)] = run_case(name, native, Path(tmp) / key(name, native))
                print("ran", key(name, native), flush=True)
            REFERENCE.parent.mkdir(exist_ok=True)
            REFERENCE.write_text(dumps(
                {"about": "written by tests/scenario_reference.py --write; see its docstring",
                 "samples": SAMPLES, "cases": cases}))
            print(f"wrote {REFERENCE} ({REFERENCE.stat().st_size} bytes)")
        if args.spread:
            ref = load()
            for param, factor in PERTURBATIONS:
                worst_col, worst_fig = (0.0, ""), (0.0, "")
                for name, native in CASES:
                    k = key(name, native)
                    got = run_case(name, native, Path(tmp) / f"{k}-{param}-{factor!r}",
                                   _perturbed(name, param, factor))
                    cols = deviations(got, ref[k])
                    col = max(((v, f"{k}/{c}") for c, v in cols.items()), default=(0.0, ""))
                    fig = _figure_spread(got["variants"], ref[k]["variants"], k)
                    worst_col, worst_fig = max(worst_col, col), max(worst_fig, fig)
                    print(f"{param} x {factor!r}: {k}: columns {col[0]:.3g} of scale, "
                          f"figures {fig[0]:.3g} relative, {len(compare(got, ref[k]))} "
                          "differences beyond the tolerances", flush=True)
                print(f"{param} x {factor!r}: WORST column {worst_col[0]:.3g} of scale "
                      f"({worst_col[1]}), figure {worst_fig[0]:.3g} relative ({worst_fig[1]})")
    return 0


def _figure_spread(got, want, where: str) -> tuple[float, str]:
    """Largest relative difference of the float figures beyond ABS_FIGURE, and where."""
    if isinstance(want, dict) and isinstance(got, dict):
        return max((_figure_spread(got[k], want[k], f"{where}.{k}") for k in want if k in got),
                   default=(0.0, ""))
    if isinstance(want, list) and isinstance(got, list):
        return max((_figure_spread(a, b, f"{where}[{i}]")
                    for i, (a, b) in enumerate(zip(got, want))), default=(0.0, ""))
    if isinstance(want, float) and isinstance(got, float) and math.isfinite(want) \
            and math.isfinite(got) and abs(got - want) > ABS_FIGURE:
        return abs(got - want) / max(abs(want), abs(got)), where
    return 0.0, ""

if __name__ == "__main__":
    sys.exit(main())
