"""The suite tests what users install: the package from site-packages, not the source tree."""

from __future__ import annotations

import importlib.metadata
import json
import site
from pathlib import Path

import pytest

import sea_fmu

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[2]


def _editable() -> bool:
    """Whether the sea-fmu installed in this interpreter's site-packages is editable."""
    for dist in importlib.metadata.distributions(path=site.getsitepackages()):
        if dist.metadata["Name"] == "sea-fmu":
            text = dist.read_text("direct_url.json")
            return bool(text and json.loads(text).get("dir_info", {}).get("editable"))
    return False


def test_the_tests_import_the_installed_package():
    """CI installs with a plain ``pip install '.[test]'``; there the package the tests
    import must be the installed copy (``python -m pytest`` from the checkout would put
    the source tree first on ``sys.path``; the README runs ``.venv/bin/pytest``)."""
    if _editable():
        pytest.skip("editable install: the source tree is the installed package")
    assert Path(sea_fmu.__file__).resolve().parent != ROOT / "sea_fmu", sea_fmu.__file__


def test_the_installed_package_carries_what_the_builds_need():
    from sea_fmu.cosim.scenario.fmus import scenarios_dir
    from sea_fmu.fmu.build import RECIPES, fmu_source_dir

    src = fmu_source_dir()
    assert all((src / r.script).is_file() for r in RECIPES.values())
    assert (scenarios_dir() / "load_fixed_sine.yaml").is_file()
    c_tree = Path(sea_fmu.__file__).resolve().parent / "fmu" / "c"
    assert (c_tree / "core" / "fmu_core.c").is_file()
    assert (c_tree / "headers" / "fmi2" / "fmi2Functions.h").is_file()


def test_every_package_of_the_source_tree_is_installed():
    """pyproject.toml lists the packages by hand (fmu_src/ and scenarios/ are mapped into
    the package): a subpackage missing from that list installs nothing."""
    source = sorted(p.parent.relative_to(ROOT).as_posix().replace("/", ".")
                    for p in (ROOT / "sea_fmu").rglob("__init__.py"))
    installed = Path(sea_fmu.__file__).resolve().parent
    missing = [name for name in source
               if not (installed.parent / name.replace(".", "/") / "__init__.py").is_file()]
    assert missing == []
