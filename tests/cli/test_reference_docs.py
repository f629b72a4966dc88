"""The generated references are current, every field is described, every link resolves."""

import re
from pathlib import Path

import pytest

from sea_fmu.cli import reference

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("rel", sorted(reference.DOCS))
def test_generated_reference_is_current(rel):
    text = getattr(reference, reference.DOCS[rel])()
    path = ROOT / rel
    assert path.is_file() and path.read_text() == text, \
        f"{rel} is stale: regenerate with {reference.REGENERATE} (from the repository root)"


def test_every_scenario_field_is_described():
    from sea_fmu.cosim.scenario import schema

    models = [m for m in vars(schema).values()
              if isinstance(m, type) and issubclass(m, schema.StrictModel)
              and m.__module__ == schema.__name__ and m.model_fields]
    assert len(models) >= 14
    missing = [f"{m.__name__}.{name}" for m in models for name, f in m.model_fields.items()
               if not f.description]
    assert not missing, f"fields without Field(description=...): {missing}"


def test_cli_reference_lists_every_option():
    import typer

    from sea_fmu.cli.app import app

    root = typer.main.get_command(app)
    ctx = root.context_class(root, info_name="sea-fmu")
    text = (ROOT / "docs" / "cli.md").read_text()
    names = root.list_commands(ctx)
    assert len(names) >= 9
    for name in names:
        assert f"## `sea-fmu {name}`" in text
        for p in root.get_command(ctx, name).params:
            if p.param_type_name == "option" and not p.hidden:
                assert f"`{reference.option_names(p)}" in text, (name, p.opts)


_LINK = re.compile(r"\[[^\]]*\]\(([^)\s]+)\)")


def _relative_links(path: Path):
    for target in _LINK.findall(path.read_text()):
        if re.match(r"^[a-z][a-z0-9+.-]*:", target) or target.startswith("#"):
            continue  # a URL, or an anchor in the same page
        yield target.split("#", 1)[0]


_PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]


@pytest.mark.parametrize("page", _PAGES, ids=[str(p.relative_to(ROOT)) for p in _PAGES])
def test_relative_links_resolve(page):
    broken = [t for t in _relative_links(page) if not (page.parent / t).exists()]
    assert not broken, f"{page.relative_to(ROOT)} links to missing files: {broken}"


def test_link_check_finds_a_broken_link(tmp_path):
    page = tmp_path / "page.md"
    page.write_text("[ok](page.md) [web](https://example.org) [gone](missing.md#x) [a](#top)")
    assert [t for t in _relative_links(page) if not (page.parent / t).exists()] == ["missing.md"]


@pytest.mark.slow  # regenerates from a copy of the tree
def test_check_names_the_stale_file_and_the_command(tmp_path):
    """``python -m sea_fmu.cli.reference --check`` in a fresh interpreter: exit 1 naming the
    stale file and the command when one file differs, 0 once regenerated."""
    import subprocess
    import sys

    (tmp_path / "docs").mkdir()
    for rel in reference.DOCS:
        (tmp_path / rel).write_text((ROOT / rel).read_text())
    (tmp_path / "docs" / "cli.md").write_text("# edited by hand\n")
    cmd = [sys.executable, "-m", "sea_fmu.cli.reference"]
    proc = subprocess.run([*cmd, "--check"], cwd=tmp_path, capture_output=True, text=True)
    assert proc.returncode == 1
    assert "docs/cli.md is stale: regenerate with python -m sea_fmu.cli.reference" in proc.stderr
    assert "scenario_format" not in proc.stderr
    assert subprocess.run(cmd, cwd=tmp_path, capture_output=True).returncode == 0
    proc = subprocess.run([*cmd, "--check"], cwd=tmp_path, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr


def test_readme_is_short_and_has_the_ci_test_command():
    readme = (ROOT / "README.md").read_text()
    assert len(readme.splitlines()) <= 150
    ci_command = (ROOT / ".ci" / "run").read_text().strip().splitlines()[-1]
    assert ci_command.startswith("python3 -m venv .venv")
    assert f"```sh\n{ci_command}\n```" in readme


def _collected(markexpr: str) -> list[str]:
    import subprocess
    import sys

    import waits

    proc = subprocess.run([sys.executable, "-m", "pytest", "--collect-only", "-q",
                           "-p", "no:cacheprovider", "-m", markexpr, str(ROOT / "tests")],
                          cwd=ROOT, capture_output=True, text=True, timeout=waits.SUBPROCESS)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    return sorted(line for line in proc.stdout.splitlines() if "::" in line)


@pytest.mark.slow
def test_the_quick_run_selects_every_test_its_marker_selects():
    """The README's quick run, ``-m "not slow"``, skips importing the modules marked slow
    as a whole (tests/conftest.py): it selects the same tests as the same expression
    written so the shortcut does not apply, and fewer than the full suite."""
    quick, plain, every = _collected("not slow"), _collected("(not slow)"), _collected("")
    assert quick == plain
    assert 0 < len(quick) < len(every)
