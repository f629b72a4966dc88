"""The complexity rule for C, as for Python: no C function over cyclomatic complexity 15.

(Python's is ruff's mccabe check, ``max-complexity = 15`` in pyproject.toml.)

lizard (from the ``test`` extra) measures every C source and header
of the repository's ``sea_fmu/`` and ``tests/`` trees, except the FMI standard's own
headers (vendored unchanged from modelica/fmi-standard: they are not ours to split,
and they declare types, not functions). Cyclomatic complexity as lizard counts it by
default: 1 + every ``if``, loop, ``case``, ``&&``, ``||`` and ``?:``.

The check is only as good as the parse and the measure, so the other tests assert that
lizard read what is there (the files, a floor of functions, and functions known to exist
in each area: the compiled loop's ``check_plan``, the guard's ``fmi2Instantiate``, the
synthesis, the test hosts' ``main``) and that a sample function of CCN 16 is flagged
with its file, line and figure while one of CCN 15 is not.
"""

from __future__ import annotations

from pathlib import Path

import lizard
import pytest

ROOT = Path(__file__).resolve().parents[2]
TREES = ("sea_fmu", "tests")
LIMIT = 15

#: The FMI 2.0 and 3.0 standard headers, wherever the build keeps its copy.
STANDARD_HEADERS = frozenset({
    "fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h",
    "fmi3Functions.h", "fmi3FunctionTypes.h", "fmi3PlatformTypes.h",
})

#: At the time of writing lizard finds 576 functions in 29 files (492 in 37 before issue
#: 23 merged the FMI 2.0 and 3.0 plumbing); the floors leave room for merging more code
#: but not for a parse that silently finds nothing or one directory only.
MIN_FILES = 20
MIN_FUNCTIONS = 250

#: Functions that must be found (by name, in a file of that name): a parse that misses
#: them is not measuring the code.
EXPECTED = (
    ("cloop.c", "check_plan"),
    ("cloop.c", "cloop_step"),
    ("fmi2_guard.c", "fmi2Instantiate"),
    ("sea_synthesis.c", "sea_discretise"),
    ("sea_linalg.c", "sl_expm"),
    ("poly.c", "sp_roots"),
    ("sea_host.c", "main"),
    ("synth_driver.c", "main"),
    ("fmi3_host.c", "main"),
)


def c_files() -> list[Path]:
    """Every C source and header below the trees, the standard's headers left out."""
    found = []
    for tree in TREES:
        for path in sorted((ROOT / tree).rglob("*")):
            if (path.suffix in (".c", ".h") and path.is_file()
                    and path.name not in STANDARD_HEADERS):
                found.append(path)
    return found


def analyse(paths) -> dict:
    """lizard's reading of each file: {path: [function, ...]}."""
    return {path: lizard.analyze_file(str(path)).function_list for path in paths}


def over_limit(analysis: dict) -> list[str]:
    """"file:line: name has CCN n" for each function over LIMIT."""
    return [
        f"{path.relative_to(ROOT) if path.is_relative_to(ROOT) else path}:{f.start_line}: "
        f"{f.name} has CCN {f.cyclomatic_complexity}"
        for path, functions in analysis.items()
        for f in functions
        if f.cyclomatic_complexity > LIMIT
    ]


@pytest.fixture(scope="module")
def analysis():
    return analyse(c_files())


def test_lizard_reads_the_c_sources(analysis):
    """The parse found the files and the functions that are there (else the rule below
    would pass on nothing)."""
    n_functions = sum(len(functions) for functions in analysis.values())
    assert len(analysis) >= MIN_FILES, sorted(str(p.relative_to(ROOT)) for p in analysis)
    assert n_functions >= MIN_FUNCTIONS
    names = {(path.name, f.name) for path, functions in analysis.items() for f in functions}
    missing = [f"{file}: {name}" for file, name in EXPECTED if (file, name) not in names]
    assert not missing, f"lizard did not find: {', '.join(missing)}"
    assert all(f.cyclomatic_complexity >= 1 for fs in analysis.values() for f in fs)
    # the measure is the one the rule means: a function with branches counts them
    by_name = {(path.name, f.name): f for path, fs in analysis.items() for f in fs}
    assert by_name[("cloop.c", "cloop_step")].cyclomatic_complexity > 1


def test_the_rule_flags_a_function_over_the_limit(tmp_path):
    """The measure and the filter: a C function with 15 decisions (CCN 16) is named with
    its file, line and figure; one with 14 (CCN 15) is not."""
    def function(name: str, decisions: int) -> str:
        body = "".join(f"    if (x == {i}) {{\n        y += {i};\n    }}\n"
                       for i in range(decisions))
        return f"static int {name}(int x)\n{{\n    int y = 0;\n{body}    return y;\n}}\n"

    source = tmp_path / "sample.c"
    source.write_text(function("at_the_limit", LIMIT - 1) + function("over_it", LIMIT))
    found = analyse([source])
    assert {f.name: f.cyclomatic_complexity for f in found[source]} == {
        "at_the_limit": LIMIT, "over_it": LIMIT + 1}
    line = source.read_text().splitlines().index("static int over_it(int x)") + 1
    assert over_limit(found) == [f"{source}:{line}: over_it has CCN {LIMIT + 1}"]


def test_no_c_function_over_the_limit(analysis):
    """No C function of sea_fmu/ or tests/ has a cyclomatic complexity over 15."""
    over = over_limit(analysis)
    assert not over, (f"{len(over)} C function(s) over cyclomatic complexity {LIMIT} "
                      "(split them by responsibility):\n" + "\n".join(over))
