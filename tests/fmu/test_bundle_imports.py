"""The import check of a pythonfmu bundle (``sea_fmu.fmu.build._check_bundle``).

Before an FMU is written, every import of the code it bundles must resolve inside the
bundle, be the standard library, or be named in its requirements.txt; an import of a
shared name (``sea_fmu``, ``pythonfmu``, another build's ``seafmu_*``) is refused at any
depth, since the host's or another FMU's copy would run. A third-party import inside a
function (or a lambda's default, a nested function) is allowed: only a call runs it.
"""

from __future__ import annotations

import ast
import textwrap

import pytest

from sea_fmu.fmu.build import BuildError, _all_imports, _check_bundle

PACKAGE, TOP = "seafmu_0123456789ab", "seafmu_slave_0123456789ab"


def _imports(source: str) -> list[tuple[str, int, int, bool]]:
    return list(_all_imports(ast.parse(textwrap.dedent(source))))


def test_every_import_is_found_with_its_line_and_whether_it_runs_at_import():
    found = _imports("""\
        import os, json
        from . import sibling
        from ..up import thing

        class Model:
            import math                      # a class body runs at import

            def step(self):
                import control               # runs only when called
                def inner():
                    from numpy import linalg
                return inner

        @register(lambda: __import__("x"))
        def decorated(default=len):
            from scipy import signal

        if True:
            import sys
        """)
    assert sorted(found, key=lambda f: f[2]) == [
        ("os", 0, 1, True), ("json", 0, 1, True), ("", 1, 2, True), ("up", 2, 3, True),
        ("math", 0, 6, True), ("control", 0, 9, False), ("numpy", 0, 11, False),
        ("scipy", 0, 16, False), ("sys", 0, 19, True)]


def test_imports_come_in_the_order_of_ast_walk():
    source = textwrap.dedent("""\
        def f():
            import b
        import a
        class C:
            def g(self):
                import d
            import c
        """)
    tree = ast.parse(source)
    walked = [n.names[0].name for n in ast.walk(tree) if isinstance(n, ast.Import)]
    assert [m for m, *_ in _all_imports(tree)] == walked == ["a", "b", "c", "d"]


def _bundle(files: dict[str, str]) -> dict[str, bytes]:
    """``resources/``-relative path -> content of a bundle's Python files."""
    return {rel: textwrap.dedent(text).encode() for rel, text in files.items()}


def test_a_bundle_whose_imports_all_resolve_passes():
    _check_bundle(_bundle({
        f"{TOP}.py": f"from {PACKAGE}.core import model\nimport numpy\n",
        f"{PACKAGE}/__init__.py": "",
        f"{PACKAGE}/core/__init__.py": "",
        f"{PACKAGE}/core/model.py": "from . import helper\nimport math\n"
                                    "def tf():\n    import control\n",
        f"{PACKAGE}/core/helper.py": "from scipy import linalg\n",
    }), PACKAGE, TOP)


@pytest.mark.parametrize("source, problem", [
    ("import control\n", "imports control, which the FMU's requirements.txt does not name"),
    ("def f():\n    import sea_fmu.core\n", "imports sea_fmu.core by a shared name"),
    ("def f():\n    from pythonfmu import Fmi2Slave\n", "imports pythonfmu by a shared name"),
    ("import seafmu_fedcba987654.core\n", "imports seafmu_fedcba987654.core by a shared name"),
    (f"from {PACKAGE}.missing import x\n", f"imports {PACKAGE}.missing, which is not bundled"),
    (f"from {PACKAGE}.gone.missing import x\n",
     f"imports {PACKAGE}.gone.missing, which is not bundled"),
    ("from ..outside import x\n", "relative import of ..outside does not resolve inside the "
                                  "bundle"),
])
def test_an_import_the_fmu_cannot_satisfy_is_refused_naming_file_and_line(source, problem):
    files = _bundle({f"{TOP}.py": f"import os\n{source}", f"{PACKAGE}/__init__.py": ""})
    with pytest.raises(BuildError) as info:
        _check_bundle(files, PACKAGE, TOP)
    line = 1 + next(i for i, text in enumerate(source.splitlines(), 1)
                    if "import" in text)
    assert f"{TOP}.py:{line}: {problem}" in str(info.value)


def test_a_relative_import_of_a_module_the_bundle_lacks_is_refused():
    """``from .missing import x`` beside bundled modules: the package is there, the module
    is not (the FMU would fail only when a host loads it)."""
    files = _bundle({f"{TOP}.py": f"from {PACKAGE}.core import model\n",
                     f"{PACKAGE}/__init__.py": "", f"{PACKAGE}/core/__init__.py": "",
                     f"{PACKAGE}/core/model.py": "from .helper import x\nfrom . import model\n"})
    with pytest.raises(BuildError) as info:
        _check_bundle(files, PACKAGE, TOP)
    assert str(info.value).splitlines()[1:] == [
        f"  {PACKAGE}/core/model.py:1: relative import of .helper does not resolve inside the "
        "bundle"]
