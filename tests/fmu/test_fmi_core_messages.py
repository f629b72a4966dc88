"""The version-neutral C core names the function of the FMI version the host called.

One core (``sea_fmu/fmu/c/core``) serves the FMI 2.0 and 3.0 adapters,
which hand it the name of the function the host called; so a refused call of an FMI 3.0
FMU names the ``fmi3`` function (never ``fmi2DoStep``) and the FMI 3.0 words
(``instantiationToken``, ``fmi3Reset``), and an FMI 2.0 FMU the ``fmi2`` ones. Checked on
the native SeaPlant (co-simulation) and SeaPlantME (model exchange) of both versions
through fmpy, with the FMU's log captured.
"""

from __future__ import annotations

import shutil

import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Model, FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE
from fmpy.fmi3 import FMU3Model, FMU3Slave, fmi3LogMessageCallback

from sea_fmu.fmu import native, native3

pytestmark = pytest.mark.slow

if shutil.which("cc") is None and shutil.which("gcc") is None:
    pytest.skip("no C compiler", allow_module_level=True)


@pytest.fixture(scope="module")
def fmus() -> dict[tuple[str, str], str]:
    return {("cs", "2.0"): str(native.build_native_fmus(names=["SeaPlant"])["SeaPlant"]),
            ("cs", "3.0"): str(native3.build_fmi3_fmus(names=["SeaPlant"])["SeaPlant"]),
            **{("me", v): str(p) for v, p in native3.build_me_fmus().items()}}


def _instance(path: str, kind: str, version: str, messages: list[str]):
    md = read_model_description(path)
    unzipped = extract(path)
    if version == "2.0":
        cls = FMU2Slave if kind == "cs" else FMU2Model
        ident = (md.coSimulation or md.modelExchange).modelIdentifier
        fmu = cls(guid=md.guid, unzipDirectory=unzipped, modelIdentifier=ident)

        def log(env, name, status, category, message):
            messages.append(message.decode())

        logger = fmi2CallbackLoggerTYPE(log)
        callbacks = fmi2CallbackFunctions()
        callbacks.logger = logger
        fmu._keep = (logger, callbacks)
        fmu.instantiate(callbacks=callbacks, loggingOn=True)
    else:
        cls = FMU3Slave if kind == "cs" else FMU3Model
        ident = (md.coSimulation or md.modelExchange).modelIdentifier
        fmu = cls(guid=md.instantiationToken, unzipDirectory=unzipped, modelIdentifier=ident)

        def log(env, status, category, message):
            messages.append(message.decode())

        logger = fmi3LogMessageCallback(log)
        fmu._keep = (logger,)
        fmu.instantiate(loggingOn=True, logMessage=logger)
    return fmu


def _refused(fmu, kind: str) -> str:
    """A call the state machine does not allow in the instantiated state."""
    with pytest.raises(Exception):
        if kind == "cs":
            fmu.doStep(0.0, 1e-3)
        else:
            fmu.enterContinuousTimeMode()
    return "DoStep" if kind == "cs" else "EnterContinuousTimeMode"


@pytest.mark.parametrize("kind", ["cs", "me"])
@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_a_refused_call_names_the_function_of_the_version_called(fmus, kind, version):
    messages: list[str] = []
    fmu = _instance(fmus[kind, version], kind, version, messages)
    function = _refused(fmu, kind)
    ours, other = ("fmi2", "fmi3") if version == "2.0" else ("fmi3", "fmi2")
    text = "\n".join(messages)
    assert f"{ours}{function} must not be called in the instantiated state" in text, text
    # the error state then points at this version's way out, and nothing names the other
    with pytest.raises(Exception):
        fmu.exitInitializationMode()
    text = "\n".join(messages)
    assert f"{ours}Reset, {ours}SetFMUstate" in text.replace("FMUState", "FMUstate"), text
    assert other not in text, text
    fmu.freeInstance()
