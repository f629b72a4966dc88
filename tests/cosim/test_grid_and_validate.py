"""The scenario key ``grid:`` (formerly ``sweeps:``) and what ``sea-fmu validate`` says:
paths resolved, runs counted (variants x grid values, and a sweep's samples x variants).
The CLI runs in a fresh interpreter (``python -m sea_fmu.cli``)."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

from sea_fmu.cosim.scenario.load import load_scenario

ROOT = Path(__file__).resolve().parents[2]
IMPULSE = (ROOT / "scenarios/impulse.yaml").read_text()


def cli(*args, cwd: Path) -> subprocess.CompletedProcess:
    """``sea-fmu <args>`` in a fresh interpreter (no timeout: the work is bounded)."""
    return subprocess.run([sys.executable, "-m", "sea_fmu.cli", *map(str, args)],
                          capture_output=True, text=True, cwd=cwd,
                          env={**os.environ, "PYTHONWARNINGS": "ignore"})


def old_key(tmp_path: Path) -> Path:
    assert "\ngrid:\n" in IMPULSE  # the shipped scenario uses the new key
    path = tmp_path / "old.yaml"
    path.write_text(IMPULSE.replace("\ngrid:\n", "\nsweeps:\n"))
    return path


def line_of(text: str, start: str) -> int:
    return next(i for i, ln in enumerate(text.splitlines(), 1) if ln.startswith(start))


def test_the_old_key_reads_as_the_new_one(tmp_path):
    new = tmp_path / "new.yaml"
    new.write_text(IMPULSE)
    a, b = load_scenario(old_key(tmp_path)), load_scenario(new)
    assert [v.name for v in a.expand_variants()] == [v.name for v in b.expand_variants()] \
        == ["Id_0.2Ks", "Id_1.0Ks", "Id_1.4Ks"]
    assert [v.overrides for v in a.expand_variants()] == [v.overrides for v in
                                                          b.expand_variants()]
    assert b.notes == []
    line = line_of(IMPULSE, "grid:")
    assert a.notes == [f"{tmp_path / 'old.yaml'}:{line}: sweeps: 'sweeps:' is now called "
                       f"'grid:' (a list that multiplies the variants, one letter away from "
                       f"sweep:, the sampling study of sea-fmu sweep); read as 'grid:', "
                       f"rename it in the file"]


@pytest.mark.slow  # a fresh interpreter: several seconds on a busy machine
def test_a_problem_in_the_old_section_is_named_at_its_line(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text(IMPULSE.replace("\ngrid:\n", "\nsweeps:\n").replace(
        "labels: [Id_0.2Ks, Id_1.0Ks, Id_1.4Ks]", "labels: [a]"))
    r = cli("validate", path.name, cwd=tmp_path)
    assert r.returncode == 2
    line = line_of(path.read_text(), "    labels: [a]")
    assert f"bad.yaml:{line}: grid[0].labels: has 1 labels for 3 values" in r.stderr
    assert "Traceback" not in r.stderr


@pytest.mark.slow  # a fresh interpreter: several seconds on a busy machine
def test_validate_prints_the_note_once(tmp_path):
    old_key(tmp_path)
    r = cli("validate", "old.yaml", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert r.stderr.count("'sweeps:' is now called 'grid:'") == 1
    assert r.stderr.startswith(f"warning: old.yaml:{line_of(IMPULSE, 'grid:')}: sweeps: ")
    assert "ok: old.yaml: 3 instances, 3 runs (3 grid values)" in r.stdout


@pytest.mark.slow
def test_run_prints_the_note_once_for_all_its_variants(tmp_path):
    old_key(tmp_path)
    r = cli("run", "old.yaml", "--stop-time", "0.6", "--no-plots", "--out", "out",
            cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert (r.stdout + r.stderr).count("'sweeps:' is now called 'grid:'") == 1
    assert sorted(p.name for p in (tmp_path / "out").glob("*.csv")) == [
        "Id_0.2Ks.csv", "Id_1.0Ks.csv", "Id_1.4Ks.csv"]


@pytest.mark.slow  # a fresh interpreter: several seconds on a busy machine
def test_both_keys_are_refused_naming_both(tmp_path):
    path = tmp_path / "both.yaml"
    path.write_text(IMPULSE.replace("\ngrid:\n", "\nsweeps:\n")
                    + "grid:\n  - {param: controller.I_d, values: [0.01]}\n")
    text = path.read_text()
    r = cli("validate", path.name, cwd=tmp_path)
    assert r.returncode == 2
    assert (f"both.yaml:{line_of(text, 'sweeps:')}: sweeps: 'sweeps:' and 'grid:' are the "
            f"same section ('sweeps:' is its old name); give only 'grid:' (line "
            f"{line_of(text, 'grid:')})") in r.stderr
    assert "Traceback" not in r.stderr and r.stdout == ""


@pytest.mark.slow  # a fresh interpreter: several seconds on a busy machine
def test_a_missing_fmu_is_shown_resolved(tmp_path):
    """A relative FMU path is shown as the absolute path looked for ('..' folded), with the
    scenario's folder it was resolved against; the line names the file."""
    sub = tmp_path / "cases"
    sub.mkdir()
    text = (ROOT / "scenarios/load_fixed_sine.yaml").read_text()
    assert "    fmu: SeaPlant\n" in text
    (sub / "s.yaml").write_text(text.replace("    fmu: SeaPlant\n",
                                             "    fmu: ../fmus/plant.fmu\n"))
    r = cli("validate", "cases/s.yaml", cwd=tmp_path)
    assert r.returncode == 2
    line = line_of((sub / "s.yaml").read_text(), "    fmu: ../fmus/plant.fmu")
    assert (f"cases/s.yaml:{line}: instances.plant.fmu: FMU '../fmus/plant.fmu' not found: "
            f"looked for {tmp_path.resolve() / 'fmus/plant.fmu'} (relative to the "
            f"scenario's folder {(tmp_path / 'cases').resolve()})") in r.stderr


@pytest.mark.slow
def test_validate_counts_the_runs_of_variants_grid_and_sweep(tmp_path):
    r = cli("validate", *(ROOT / f"scenarios/{n}.yaml" for n in
                          ("robustness", "impedance", "chirp")), cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    out = r.stdout.splitlines()
    assert out[0].endswith("robustness.yaml: 2 instances, 2 runs (2 variants), 5,000 steps "
                           "of 0.001 s; sweep: 512 samples x 2 variants = 1,024 runs")
    assert out[1].endswith("impedance.yaml: 2 instances, 12 runs (3 variants x 4 grid "
                           "values), 3,000 steps of 0.001 s")
    assert out[2].endswith("chirp.yaml: 2 instances, 1 run, 11,000 steps of 0.001 s")


@pytest.mark.slow
def test_validate_checks_the_sweep_section(tmp_path):
    text = (ROOT / "scenarios/robustness.yaml").read_text()
    assert "  samples: 512\n" in text and "  method: lhs\n" in text
    bad = tmp_path / "bad.yaml"
    bad.write_text(text.replace("  samples: 512\n", "  samples: 500\n")
                   .replace("  method: lhs\n", "  method: sobol\n"))
    r = cli("validate", bad.name, cwd=tmp_path)
    assert r.returncode == 2
    line = line_of(bad.read_text(), "  samples: 500")
    assert (f"bad.yaml:{line}: sweep.samples: method sobol needs a power of two samples"
            in r.stderr)
    assert "Traceback" not in r.stderr and "ok:" not in r.stdout


@pytest.mark.slow
def test_sweep_prints_the_note_once(tmp_path):
    text = (ROOT / "scenarios/robustness.yaml").read_text()
    assert text.count("\nmetrics:\n") == 1
    (tmp_path / "s.yaml").write_text(text.replace(
        "\nmetrics:\n", "\nsweeps:\n  - {param: plant.noise_variance, values: [0.01], "
        "labels: [n]}\n\nmetrics:\n"))
    r = cli("sweep", "s.yaml", "--only", "0", "--stop-time", "1.2", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert r.stderr.count("'sweeps:' is now called 'grid:'") == 1
    assert "sample 0 two_dof-n: ok" in r.stdout and "sample 0 pi-n: ok" in r.stdout
