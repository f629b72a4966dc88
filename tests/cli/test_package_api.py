"""``from sea_fmu import run, design`` (lazy: ``import sea_fmu`` stays cheap), the README's
Python example, ``sea-fmu design``'s normalised P(s) and ``sea-fmu --help``'s tagline,
each in a fresh interpreter."""

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def python(code: str, cwd: Path = ROOT) -> subprocess.CompletedProcess:
    """``code`` in a fresh interpreter (no timeout: the work is bounded)."""
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          cwd=cwd)


def sea_fmu(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "sea_fmu.cli", *args], capture_output=True,
                          text=True, cwd=ROOT)


def test_import_sea_fmu_loads_no_heavy_package():
    r = python("import json, sys, sea_fmu; print(json.dumps(sorted(m for m in "
               "('numpy', 'scipy', 'matplotlib', 'pydantic', 'yaml', 'typer', "
               "'sea_fmu.cosim.runner', 'sea_fmu.core.synthesis') if m in sys.modules)))")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout) == []


@pytest.mark.slow  # imports scipy and the runner in a fresh interpreter
def test_run_and_design_import_from_the_package():
    r = python("import json, sea_fmu\n"
               "from sea_fmu import run, design\n"
               "from sea_fmu.cosim.runner import run as run2\n"
               "from sea_fmu.core.synthesis import design as design2\n"
               "d = design(0)\n"
               "try:\n"
               "    sea_fmu.no_such_name\n"
               "    missing = False\n"
               "except AttributeError as exc:\n"
               "    missing = 'no_such_name' in str(exc)\n"
               "print(json.dumps({'same': run is run2 and design is design2,\n"
               "    'docs': bool(run.__doc__ and design.__doc__),\n"
               "    'all': all(n in sea_fmu.__all__ and n in dir(sea_fmu)\n"
               "               for n in ('run', 'design')),\n"
               "    'stable': d.is_internally_stable(), 'missing': missing}))")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout) == {"same": True, "docs": True, "all": True, "stable": True,
                                    "missing": True}


@pytest.mark.slow  # imports scipy and the runner in a fresh interpreter
def test_the_package_docstring_example_holds():
    r = python("import doctest, sea_fmu; f, n = doctest.testmod(sea_fmu); print(f, n)")
    assert r.returncode == 0, r.stderr
    failed, tried = map(int, r.stdout.split())
    assert failed == 0 and tried >= 4


@pytest.mark.slow
def test_the_readme_python_example_runs(tmp_path):
    """The README's Python block, as a user would paste it (from the repository root)."""
    readme = (ROOT / "README.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", readme, re.S)
    assert len(blocks) == 1 and blocks[0].startswith("from sea_fmu import design, run\n")
    code = blocks[0] + "\nprint(v.metrics['stiffness']['K'], design(0).C1.den[0])\n"
    r = python(code)
    assert r.returncode == 0, r.stderr
    K, c1_den = map(float, r.stdout.split())
    assert 0.05 < K < 0.09          # rendered stiffness near the 1.4 K_s target, 0.0678 N.m/rad
    assert c1_den == pytest.approx(3.45e-7, rel=1e-3)  # design.md: p = 3.450e-7 s^3 + ...


@pytest.mark.slow  # imports scipy and the runner in a fresh interpreter
def test_design_prints_p_normalised():
    """P(s) with a monic denominator: design.md's verified figures (Table 1):
    (3.2056 s + 94.38) / (s^3 + 74.78 s^2 + 2020.1 s)."""
    r = sea_fmu("design")
    assert r.returncode == 0, r.stderr
    lines = [ln for ln in r.stdout.splitlines() if "normalised (monic denominator)" in ln]
    assert len(lines) == 2  # under the 2-DOF design and under the PI (same plant)
    m = re.search(r"P\(s\) = \(([-\d.e+]+) s \+([-\d.e+]+)\) / \(s\^3 \+([-\d.e+]+) s\^2 "
                  r"\+([-\d.e+]+) s\)$", lines[0])
    assert m, lines[0]
    got = [float(x) for x in m.groups()]
    assert got == pytest.approx([3.2056, 94.38, 74.78, 2020.1], rel=5e-4)
    j = json.loads(sea_fmu("design", "--json").stdout)
    assert j["plant_monic"]["den"][0] == 1.0
    assert j["plant_monic"]["num"] == pytest.approx(
        [c / j["plant"]["den"][0] for c in j["plant"]["num"]], rel=1e-12)


def test_help_tagline_is_current():
    r = sea_fmu("--help")
    assert r.returncode == 0, r.stderr
    text = " ".join(r.stdout.split())
    assert "as FMI 2.0 FMUs" not in text
    for words in ("FMI 2.0 and 3.0", "Model Exchange", "native C or pythonfmu", "sweeps",
                  "identification", "hardware in the loop", "report"):
        assert words in text, words
