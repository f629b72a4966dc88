"""Fixtures shared by several test files, and the suite's hypothesis profile."""

import os
import re
import signal
import textwrap

import pytest
from fmu_harness import build_script_fmu

# The suite tests a foreground process: run from a background job or nohup, the shell
# gives pytest SIGINT ignored, and sea-fmu rightly keeps ignoring a signal ignored from
# the start (sea_fmu.core.waiting.ignored_from_start), in this process and in the CLIs
# it starts. So SIGINT gets Python's default handler here, as in a terminal, before
# any test runs; the tests of the background case ignore it in their child explicitly.
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)

try:
    from hypothesis import HealthCheck, settings
except ImportError:  # the tests that use hypothesis skip without it
    settings = None
if settings is not None:
    # The suite must pass on a busy machine: no per-example deadline (the
    # default 200 ms fails an example that a loaded machine merely runs slowly) and no
    # "too slow" health check (it times data generation). A test's own @settings still
    # sets everything else; HYPOTHESIS_PROFILE picks another registered profile.
    settings.register_profile("sea-fmu", deadline=None,
                              suppress_health_check=[HealthCheck.too_slow])
    settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "sea-fmu"))

#: A module-level ``pytestmark = ...`` statement (continuation lines included).
_PYTESTMARK = re.compile(r"^pytestmark\s*=(.*(?:\n[ \t]+.*)*)", re.MULTILINE)


def pytest_ignore_collect(collection_path, config):
    """The quick run (``-m "not slow"``) does not import the modules marked slow as a
    whole: every test of theirs would be deselected, and importing the 54 of them cost a
    third of the quick run's collection. Any other selection collects everything."""
    if (" ".join((config.getoption("markexpr") or "").split()) != "not slow"
            or collection_path.suffix != ".py" or not collection_path.name.startswith("test_")):
        return None
    mark = _PYTESTMARK.search(collection_path.read_text(encoding="utf-8"))
    return True if mark and "pytest.mark.slow" in mark.group(1) else None


NAN_SLAVE = textwrap.dedent('''
    from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real
    from pythonfmu.enums import Fmi2Initial


    class SeaTestNanMaster(Fmi2Slave):
        """Output y = u until t >= t_nan, then NaN (a test FMU that fails)."""

        def __init__(self, **kwargs):
            super().__init__(**kwargs)
            self.t_nan = 0.05
            self.u = 0.0
            self.y = 0.0
            self.register_variable(Real("t_nan", causality=Fmi2Causality.parameter,
                                        variability=Fmi2Variability.fixed))
            self.register_variable(Real("u", causality=Fmi2Causality.input))
            self.register_variable(Real("y", causality=Fmi2Causality.output,
                                        initial=Fmi2Initial.exact))

        def do_step(self, t, h):
            self.y = float("nan") if t + h >= self.t_nan - 1e-12 else self.u
            return True
''')


@pytest.fixture(scope="session")
def nan_fmu(tmp_path_factory):
    return build_script_fmu(tmp_path_factory, "seatest_nan_master", NAN_SLAVE)


@pytest.fixture(scope="session")
def cli():
    """typer's CliRunner for ``sea_fmu.cli.app``."""
    from typer.testing import CliRunner

    return CliRunner()


@pytest.fixture(scope="session")
def python_fmus():
    """The built-in pythonfmu FMUs (built into the per-version cache if need be)."""
    from sea_fmu.fmu.build import fmu_path

    return {n: fmu_path(n) for n in ("SeaPlant", "SeaController", "HumanArm")}


@pytest.fixture(scope="session")
def native_fmus():
    """The native C FMUs (built into the per-version cache if need be)."""
    from sea_fmu.fmu.native import build_native_fmus

    return build_native_fmus()
