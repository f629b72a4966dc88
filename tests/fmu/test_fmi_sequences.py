"""Random FMI call sequences never crash the host and get the statuses FMI 2.0 allows.

A hypothesis rule-based state machine drives one FMU through ctypes (the raw
functions of fmpy's ``FMU2Slave``, so no status is turned into an exception):
instantiate (also with a wrong GUID), setupExperiment, enter/exit
initialisation, get/set of every type (good values, NaN, unknown value
references, outputs, constants), doStep with good and bad times and step sizes,
get/set/free/serialise/deserialise FMU states (also NULL, another instance's, a
freed one, a pointer to junk, garbage, truncated and other-model bytes),
terminate, reset and freeInstance. A model of the FMI 2.0 co-simulation state
machine (section 4.2.4 of the standard) predicts each status:

* a legal call with good arguments returns fmi2OK;
* a call the current state does not allow, or with bad arguments, returns
  fmi2Error (the instance is then in the error state) or, for ``doStep``,
  fmi2Discard (stepFailed) - and logs at least one message;
* fmi2Fatal never (it is allowed only after a Fatal, and none may come first);
* every Real output a getter returns with fmi2OK is finite.

Each machine (one FMU of one kind: the pythonfmu FMUs SeaPlant, SeaController
and HumanArm behind their guard library, and the native FMUs) runs in a
subprocess, so a crash shows as a death by signal; each call is printed
before it is made, so the output ends with the sequence that killed it.

The number of examples comes from a hypothesis profile: ``ci`` (the default,
derandomised, about 10 s a machine) or ``explore`` (random, ten times more),
chosen with ``SEA_FMU_FMI_PROFILE``.
"""

from __future__ import annotations

import ctypes
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow

PROFILE_ENV = "SEA_FMU_FMI_PROFILE"
MODELS = ("SeaPlant", "SeaController", "HumanArm")
OTHER = {"SeaPlant": "HumanArm", "SeaController": "SeaPlant", "HumanArm": "SeaController"}
TS = 1e-3  # SeaController's default sample time (not changed here)

OK, WARNING, DISCARD, ERROR, FATAL = range(5)
COUNTS: dict[tuple[str, str], int] = {}  # (function, status) -> calls, printed at the end
_NAMES = ("OK", "Warning", "Discard", "Error", "Fatal", "Pending")

# Modes of the FMI 2.0 co-simulation state machine (UNKNOWN: after restoring a state
# taken outside stepComplete, where the standard does not fix the mode).
NONE, INSTANTIATED, INIT, STEP_COMPLETE, STEP_FAILED, TERMINATED, ERROR_MODE, UNKNOWN = (
    "none", "instantiated", "initializationMode", "stepComplete", "stepFailed", "terminated",
    "error", "unknown")
LIVE = {INSTANTIATED, INIT, STEP_COMPLETE, STEP_FAILED, TERMINATED, ERROR_MODE}
ALLOWED = {  # function -> modes in which the standard allows it
    "SetupExperiment": {INSTANTIATED},
    "EnterInitializationMode": {INSTANTIATED},
    "ExitInitializationMode": {INIT},
    "Terminate": {STEP_COMPLETE, STEP_FAILED},
    "Reset": LIVE,
    "Get": {INIT, STEP_COMPLETE, STEP_FAILED, TERMINATED, ERROR_MODE},
    "Set": {INSTANTIATED, INIT, STEP_COMPLETE},
    "State": LIVE,
    "DoStep": {STEP_COMPLETE},
}


# --------------------------------------------------------------------------- the machine
def make_machine(path: str, other_path: str, model: str, kind: str, unzip: str):
    """The RuleBasedStateMachine class for the FMU at ``path`` (run in the subprocess)."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import (
        FMU2Slave,
        fmi2CallbackAllocateMemoryTYPE,
        fmi2CallbackFreeMemoryTYPE,
        fmi2CallbackFunctions,
        fmi2CallbackLoggerTYPE,
        fmi2FMUstate,
    )
    from fmpy.fmi2 import calloc as fmpy_calloc
    from fmpy.fmi2 import free as fmpy_free
    from hypothesis import strategies as st
    from hypothesis.stateful import (
        RuleBasedStateMachine,
        initialize,
        invariant,
        precondition,
        rule,
    )

    md = read_model_description(path)
    folder = extract(path, unzipdir=os.path.join(unzip, "fmu"))
    other_md = read_model_description(other_path)
    other_folder = extract(other_path, unzipdir=os.path.join(unzip, "other"))
    variables = md.modelVariables
    by_type: dict[str, list] = {}
    for v in variables:
        by_type.setdefault(v.type, []).append(v)
    bad_vr = max(v.valueReference for v in variables) + 100
    messages: list[tuple[int, str]] = []

    def log(env, name, status, category, message):
        messages.append((status, (message or b"").decode("utf-8", "replace")))

    callbacks = fmi2CallbackFunctions()
    callbacks.logger = fmi2CallbackLoggerTYPE(log)
    callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(fmpy_calloc)
    callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(fmpy_free)
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=folder,
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName="m")
    lib = fmu.dll  # fmpy set the argtypes and restypes of its functions
    resources = Path(folder, "resources").as_uri().encode()
    other_fmu = FMU2Slave(guid=other_md.guid, unzipDirectory=other_folder,
                          modelIdentifier=other_md.coSimulation.modelIdentifier,
                          instanceName="o")
    junk = ctypes.create_string_buffer(b"\x5a" * 64)

    def instantiate(library, guid, folder_uri, name):
        return library.fmi2Instantiate(name, 1, guid, folder_uri, ctypes.byref(callbacks), 0,
                                       1)

    def serialize(library, c, state) -> bytes | None:
        size = ctypes.c_size_t()
        if library.fmi2SerializedFMUstateSize(c, state, ctypes.byref(size)) != OK:
            return None
        buf = (ctypes.c_char * size.value)()
        if library.fmi2SerializeFMUstate(c, state, buf, size) != OK:
            return None
        return bytes(buf)

    def initialised(library, guid, folder_uri, name):
        c = instantiate(library, guid, folder_uri, name)
        assert c, f"{name}: fmi2Instantiate failed: {messages[-3:]}"
        for call in (lambda: library.fmi2SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0),
                     lambda: library.fmi2EnterInitializationMode(c),
                     lambda: library.fmi2ExitInitializationMode(c),
                     lambda: library.fmi2DoStep(c, 0.0, TS, 1)):
            assert call() == OK, messages[-3:]
        return c

    # another instance of this FMU (its states are foreign here) and a state of another model
    peer = initialised(lib, md.guid.encode(), resources, b"peer")
    peer_state = fmi2FMUstate()
    assert lib.fmi2GetFMUstate(peer, ctypes.byref(peer_state)) == OK
    o = initialised(other_fmu.dll, other_md.guid.encode(),
                    Path(other_folder, "resources").as_uri().encode(), b"other")
    o_state = fmi2FMUstate()
    assert other_fmu.dll.fmi2GetFMUstate(o, ctypes.byref(o_state)) == OK
    other_blob = serialize(other_fmu.dll, o, o_state)
    assert other_blob is not None
    other_fmu.dll.fmi2FreeFMUstate(o, ctypes.byref(o_state))
    other_fmu.dll.fmi2Terminate(o)
    other_fmu.dll.fmi2FreeInstance(o)

    settable = {"parameter", "input"}
    good_h = ([TS, 2 * TS, 5 * TS] if model == "SeaController" else [1e-3, 2.5e-3, 1e-2])
    bad_h = [0.0, -1e-3, math.nan, math.inf] + ([1.5e-3] if model == "SeaController" else [])

    class Machine(RuleBasedStateMachine):
        def __init__(self):
            super().__init__()
            self.c = None
            self.mode = NONE
            self.t = 0.0
            self.t0 = 0.0
            self.poisoned_inputs: set[str] = set()
            self.poisoned_params = False
            self.states: list[tuple[fmi2FMUstate, str, float, frozenset, bool]] = []
            self.freed: list[int] = []
            self.blobs: list[tuple[bytes, str, float, frozenset, bool]] = []

        # ---------------------------------------------------------------- helpers
        def call(self, what: str, fn, *args):
            n = len(messages)
            print(f"  {what}", flush=True)
            status = fn(*args)
            if not what.startswith("fmi2Instantiate"):
                key = (what.partition("(")[0], _NAMES[status] if 0 <= status < 6 else status)
                COUNTS[key] = COUNTS.get(key, 0) + 1
            assert status != FATAL, f"{what} returned fmi2Fatal: {messages[n:]}"
            if status in (DISCARD, ERROR):
                assert len(messages) > n, f"{what} returned {_NAMES[status]} and logged nothing"
            return status

        def expect(self, what: str, status: int, allowed: set[int]):
            assert status in allowed, (f"{what} in mode {self.mode}: fmi2{_NAMES[status]}, "
                                       f"expected {sorted(_NAMES[s] for s in allowed)}; "
                                       f"log: {messages[-3:]}")

        def allowed(self, function: str) -> bool:
            return self.mode in ALLOWED[function]

        def legal(self, function: str) -> bool:
            """Rules for legal calls: so most sequences get somewhere (illegal_call: the rest)."""
            return self.c is not None and (self.mode == UNKNOWN or self.allowed(function))

        def after(self, status: int, ok_mode: str | None = None) -> None:
            if self.mode == UNKNOWN:
                if status == ERROR:
                    self.mode = ERROR_MODE
                elif status == OK and ok_mode is not None:
                    self.mode = ok_mode
                return
            if status == ERROR:
                self.mode = ERROR_MODE
            elif status == DISCARD:
                self.mode = STEP_FAILED
            elif ok_mode is not None:
                self.mode = ok_mode

        def simple(self, what: str, function: str, fn, ok_mode: str | None, *args,
                   bad_args: bool = False) -> int:
            status = self.call(what, fn, self.c, *args)
            if self.mode == UNKNOWN:
                self.expect(what, status, {OK, ERROR, DISCARD, WARNING})
            elif self.allowed(function) and not bad_args:
                self.expect(what, status, {OK})
            else:
                self.expect(what, status, {ERROR})
            self.after(status, ok_mode)
            return status

        # ---------------------------------------------------------------- life cycle
        @initialize(steps=st.sampled_from(["instantiated", "initialised", "stepped"]))
        def start(self, steps):
            """Most sequences start from a working instance (else few would reach doStep)."""
            self.instantiate()
            if steps != "instantiated":
                self.setup_experiment(0.0)
                self.enter_initialization_mode()
                self.exit_initialization_mode()
            if steps == "stepped":
                self.do_step(good_h[0])

        @precondition(lambda self: self.c is None)
        @rule()
        def instantiate(self):
            self.c = self.call("fmi2Instantiate", instantiate, lib, md.guid.encode(), resources,
                               b"m")
            assert self.c, f"fmi2Instantiate failed: {messages[-3:]}"
            self.mode, self.t, self.t0 = INSTANTIATED, 0.0, 0.0
            self.poisoned_inputs, self.poisoned_params = set(), False
            self.states = []

        @rule()
        def instantiate_with_a_wrong_guid(self):
            n = len(messages)
            c = instantiate(lib, b"{00000000-0000-0000-0000-000000000000}", resources, b"w")
            print("  fmi2Instantiate with a wrong GUID", flush=True)
            assert not c, "an instance with a wrong GUID"
            assert len(messages) > n, "a wrong GUID refused without a message"

        @precondition(lambda self: self.legal("SetupExperiment"))
        @rule(t0=st.sampled_from([0.0, 0.5]))
        def setup_experiment(self, t0):
            status = self.simple(f"fmi2SetupExperiment(t0={t0})", "SetupExperiment",
                                 lib.fmi2SetupExperiment, None, 0, 0.0, t0, 0, 0.0)
            if status == OK and self.mode == INSTANTIATED:
                self.t0 = self.t = t0

        @precondition(lambda self: self.legal("EnterInitializationMode"))
        @rule()
        def enter_initialization_mode(self):
            self.simple("fmi2EnterInitializationMode", "EnterInitializationMode",
                        lib.fmi2EnterInitializationMode, INIT)

        @precondition(lambda self: self.legal("ExitInitializationMode"))
        @rule()
        def exit_initialization_mode(self):
            what = "fmi2ExitInitializationMode"
            status = self.call(what, lib.fmi2ExitInitializationMode, self.c)
            if self.mode == UNKNOWN:
                self.expect(what, status, {OK, ERROR})
            elif self.allowed("ExitInitializationMode"):
                self.expect(what, status, {ERROR} if self.poisoned_params
                            else {OK, ERROR} if self.poisoned_inputs else {OK})
            else:
                self.expect(what, status, {ERROR})
            self.after(status, STEP_COMPLETE)
            if status == OK:
                self.t = self.t0

        @precondition(lambda self: self.legal("Terminate"))
        @rule()
        def terminate(self):
            self.simple("fmi2Terminate", "Terminate", lib.fmi2Terminate, TERMINATED)

        @precondition(lambda self: self.c is not None)
        @rule()
        def reset(self):
            status = self.simple("fmi2Reset", "Reset", lib.fmi2Reset, INSTANTIATED)
            if status == OK:
                self.t = self.t0 = 0.0
                self.poisoned_inputs, self.poisoned_params = set(), False

        @precondition(lambda self: self.c is not None)
        @rule()
        def free_instance(self):
            print("  fmi2FreeInstance", flush=True)
            lib.fmi2FreeInstance(self.c)
            self.freed.extend(entry[0].value for entry in self.states)
            self.c, self.mode, self.states = None, NONE, []

        @precondition(lambda self: self.c is not None and self.mode != UNKNOWN)
        @rule(data=st.data())
        def illegal_call(self, data):
            calls = {
                "SetupExperiment": lambda: lib.fmi2SetupExperiment(self.c, 0, 0.0, self.t, 0, 0.0),
                "EnterInitializationMode": lambda: lib.fmi2EnterInitializationMode(self.c),
                "ExitInitializationMode": lambda: lib.fmi2ExitInitializationMode(self.c),
                "Terminate": lambda: lib.fmi2Terminate(self.c),
                "DoStep": lambda: lib.fmi2DoStep(self.c, self.t, good_h[0], 1),
                "Get": lambda: lib.fmi2GetReal(self.c, (ctypes.c_uint * 1)(0), 1,
                                               (ctypes.c_double * 1)()),
            }
            illegal = sorted(f for f in calls if not self.allowed(f))
            if not illegal:
                return
            function = data.draw(st.sampled_from(illegal))
            status = self.call(f"fmi2{function} in {self.mode} (illegal)", calls[function])
            self.expect(function, status, {ERROR})
            self.after(status)

        # ---------------------------------------------------------------- get and set
        def _settable(self, v) -> bool:
            if v.variability == "constant" or v.causality not in settable:
                return False
            if self.mode in (INSTANTIATED, INIT):
                return True
            return self.mode == STEP_COMPLETE and v.causality == "input"

        def _set(self, v, value, nan: bool = False):
            vr = (ctypes.c_uint * 1)(v.valueReference)
            if v.type == "Real":
                fn, arr = lib.fmi2SetReal, (ctypes.c_double * 1)(value)
            elif v.type in ("Integer", "Enumeration"):
                fn, arr = lib.fmi2SetInteger, (ctypes.c_int * 1)(value)
            elif v.type == "Boolean":
                fn, arr = lib.fmi2SetBoolean, (ctypes.c_int * 1)(value)
            else:
                fn, arr = lib.fmi2SetString, (ctypes.c_char_p * 1)(value)
            what = f"fmi2Set{v.type}({v.name}={value!r})"
            status = self.call(what, fn, self.c, vr, 1, arr)
            if self.mode == UNKNOWN:
                self.expect(what, status, {OK, ERROR})
            elif self.allowed("Set") and self._settable(v):
                self.expect(what, status, {OK, ERROR} if nan else {OK})
            else:
                self.expect(what, status, {ERROR})
            self.after(status)
            if status == OK and self.mode != ERROR_MODE:
                if v.causality == "input":
                    (self.poisoned_inputs.add if nan else self.poisoned_inputs.discard)(v.name)
                elif nan:
                    self.poisoned_params = True

        def _good_value(self, v, data):
            if v.causality == "input" and v.type == "Real":
                return data.draw(st.sampled_from([0.0, 0.01, -0.02, 0.1]))
            if v.type == "Real":
                return float(v.start)
            if v.type in ("Integer", "Enumeration"):
                return int(v.start)
            if v.type == "Boolean":
                return 1 if str(v.start).lower() in ("true", "1") else 0
            return str(v.start).encode()

        @precondition(lambda self: self.c is not None)
        @rule(data=st.data())
        def set_a_good_value(self, data):
            v = data.draw(st.sampled_from(variables))
            self._set(v, self._good_value(v, data))

        @precondition(lambda self: self.c is not None)
        @rule(data=st.data())
        def set_nan(self, data):
            v = data.draw(st.sampled_from([v for v in by_type["Real"]
                                           if v.causality in ("parameter", "input")]))
            self._set(v, math.nan, nan=True)

        @precondition(lambda self: self.c is not None)
        @rule(type_=st.sampled_from(["Real", "Integer", "Boolean", "String"]),
              get=st.booleans())
        def unknown_value_reference(self, type_, get):
            vr = (ctypes.c_uint * 1)(bad_vr)
            ctype = {"Real": ctypes.c_double, "Integer": ctypes.c_int, "Boolean": ctypes.c_int,
                     "String": ctypes.c_char_p}[type_]
            buf = (ctype * 1)()
            if type_ == "String" and not get:
                buf[0] = b"x"
            fn = getattr(lib, f"fmi2{'Get' if get else 'Set'}{type_}")
            what = f"fmi2{'Get' if get else 'Set'}{type_}(vr={bad_vr})"
            status = self.call(what, fn, self.c, vr, 1, buf)
            self.expect(what, status, {ERROR})
            self.after(status)

        @precondition(lambda self: self.c is not None)
        @rule(type_=st.sampled_from(["Real", "Integer", "Boolean", "String"]))
        def get_every_variable(self, type_):
            vs = by_type.get(type_, [])
            if not vs:
                return
            vr = (ctypes.c_uint * len(vs))(*(v.valueReference for v in vs))
            ctype = {"Real": ctypes.c_double, "Integer": ctypes.c_int, "Boolean": ctypes.c_int,
                     "String": ctypes.c_char_p}[type_]
            buf = (ctype * len(vs))()
            status = self.simple(f"fmi2Get{type_}(all)", "Get", getattr(lib, f"fmi2Get{type_}"),
                                 None, vr, len(vs), buf)
            if status == OK and type_ == "Real":
                for v, x in zip(vs, buf, strict=True):
                    if v.causality == "output":
                        assert math.isfinite(x), f"output {v.name} = {x!r} returned with OK"

        # ---------------------------------------------------------------- stepping
        @precondition(lambda self: self.legal("DoStep"))
        @rule(h=st.sampled_from(good_h))
        def do_step(self, h):
            what = f"fmi2DoStep(t={self.t!r}, h={h!r})"
            status = self.call(what, lib.fmi2DoStep, self.c, self.t, h, 1)
            if self.mode == UNKNOWN:
                self.expect(what, status, {OK, DISCARD, ERROR})
            elif not self.allowed("DoStep"):
                self.expect(what, status, {ERROR})
            elif self.poisoned_inputs:
                self.expect(what, status, {DISCARD, ERROR})
            else:
                self.expect(what, status, {OK})
            self.after(status)
            if status == OK:
                self.t += h
                self.mode = STEP_COMPLETE

        @precondition(lambda self: self.c is not None)
        @rule(data=st.data())
        def do_step_badly(self, data):
            if data.draw(st.booleans()):
                t, h = self.t + data.draw(st.sampled_from([0.5, -1e-3, 1e-4])), good_h[0]
            else:
                t, h = self.t, data.draw(st.sampled_from(bad_h))
            what = f"fmi2DoStep(t={t!r}, h={h!r}) (bad)"
            status = self.call(what, lib.fmi2DoStep, self.c, t, h, 1)
            self.expect(what, status, {DISCARD, ERROR})
            self.after(status)

        # ---------------------------------------------------------------- FMU states
        def _restored(self, mode, t, poisoned, params):
            self.t = t
            self.poisoned_inputs, self.poisoned_params = set(poisoned), params
            if mode == STEP_COMPLETE:
                self.mode = STEP_COMPLETE
            else:  # the standard does not say in which mode such a state puts the FMU
                self.mode, self.t0 = UNKNOWN, t

        @precondition(lambda self: self.c is not None)
        @rule()
        def get_state(self):
            state = fmi2FMUstate()
            status = self.simple("fmi2GetFMUstate", "State", lib.fmi2GetFMUstate, None,
                                 ctypes.byref(state))
            if status == OK:
                assert state, "fmi2GetFMUstate returned OK and no state"
                self.states.append((state, self.mode, self.t, frozenset(self.poisoned_inputs),
                                    self.poisoned_params))

        @precondition(lambda self: self.c is not None and self.states)
        @rule(data=st.data())
        def set_state(self, data):
            state, mode, t, poisoned, params = data.draw(st.sampled_from(self.states))
            status = self.simple("fmi2SetFMUstate(own)", "State", lib.fmi2SetFMUstate, None,
                                 state)
            if status == OK:
                self._restored(mode, t, poisoned, params)

        @precondition(lambda self: self.c is not None and self.states)
        @rule(data=st.data())
        def free_state(self, data):
            entry = data.draw(st.sampled_from(self.states))
            address = entry[0].value
            status = self.simple("fmi2FreeFMUstate", "State", lib.fmi2FreeFMUstate, None,
                                 ctypes.byref(entry[0]))
            if status == OK:
                self.states.remove(entry)
                self.freed.append(address)

        @precondition(lambda self: self.c is not None)
        @rule(which=st.sampled_from(["NULL", "another instance's", "freed", "junk"]),
              function=st.sampled_from(["Set", "Serialize", "Free"]))
        def a_bad_state(self, which, function):
            if which == "freed" and not self.freed:
                return
            # the allocator may hand a freed address to a live state again; then junk stands
            # in (refused alike), so the calls made never depend on the allocator: a
            # replay by hypothesis must make the same calls (else FlakyStrategyDefinition)
            live = {entry[0].value for entry in self.states}
            freed = [a for a in self.freed if a not in live]
            address = {"NULL": None, "another instance's": peer_state.value,
                       "freed": freed[-1] if freed else ctypes.addressof(junk),
                       "junk": ctypes.addressof(junk)}[which]
            state = fmi2FMUstate(address)
            what = f"fmi2{function}FMUstate({which})"
            if function == "Set":
                status = self.call(what, lib.fmi2SetFMUstate, self.c, state)
            elif function == "Serialize":
                size = ctypes.c_size_t()
                status = self.call(what, lib.fmi2SerializedFMUstateSize, self.c, state,
                                   ctypes.byref(size))
            else:
                status = self.call(what, lib.fmi2FreeFMUstate, self.c, ctypes.byref(state))
            if function == "Free" and which == "NULL" and self.allowed("State"):
                self.expect(what, status, {OK})  # the standard: a NULL state is ignored
            elif function == "Free" and which == "NULL" and self.mode == UNKNOWN:
                self.expect(what, status, {OK, ERROR})
            else:
                self.expect(what, status, {ERROR})
            self.after(status)

        @precondition(lambda self: self.c is not None and self.states)
        @rule(data=st.data())
        def serialize_state(self, data):
            state, mode, t, poisoned, params = data.draw(st.sampled_from(self.states))
            size = ctypes.c_size_t()
            status = self.simple("fmi2SerializedFMUstateSize", "State",
                                 lib.fmi2SerializedFMUstateSize, None, state, ctypes.byref(size))
            if status != OK:
                return
            buf = (ctypes.c_char * size.value)()
            status = self.simple("fmi2SerializeFMUstate", "State", lib.fmi2SerializeFMUstate,
                                 None, state, buf, size)
            if status == OK:
                self.blobs.append((bytes(buf), mode, t, poisoned, params))

        def _deserialize(self, what, blob, good, entry=None):
            state = fmi2FMUstate()
            status = self.call(what, lib.fmi2DeSerializeFMUstate, self.c, blob, len(blob),
                               ctypes.byref(state))
            if self.mode == UNKNOWN:
                self.expect(what, status, {OK, ERROR})
            elif good and self.allowed("State"):
                self.expect(what, status, {OK})
            else:
                self.expect(what, status, {ERROR})
            self.after(status)
            if status == OK:
                self.states.append((state, *entry[1:]))

        @precondition(lambda self: self.c is not None and self.blobs)
        @rule(data=st.data())
        def deserialize_state(self, data):
            entry = data.draw(st.sampled_from(self.blobs))
            self._deserialize("fmi2DeSerializeFMUstate", entry[0], True, entry)

        @precondition(lambda self: self.c is not None)
        @rule(data=st.data(), which=st.sampled_from(["garbage", "truncated", "other model",
                                                     "empty"]))
        def deserialize_bad_bytes(self, data, which):
            if which == "truncated" and not self.blobs:
                return
            blob = {"garbage": bytes(range(256)) * 4,
                    "truncated": self.blobs[0][0][:len(self.blobs[0][0]) // 2] if self.blobs
                    else b"",
                    "other model": other_blob,
                    "empty": b""}[which]
            self._deserialize(f"fmi2DeSerializeFMUstate({which})", blob, False)

        @invariant()
        def never_fatal_never_unknown_state_without_instance(self):
            assert self.c is not None or self.mode == NONE

        def teardown(self):
            if self.c is not None:
                lib.fmi2FreeInstance(self.c)
                self.c = None

    Machine.peer = peer
    Machine.lib = lib
    return Machine


def run_machine(path: str, other_path: str, model: str, kind: str, unzip: str) -> None:
    """Run the state machine of one FMU (the subprocess's entry point)."""
    from hypothesis import HealthCheck, Phase, settings
    from hypothesis.stateful import run_state_machine_as_test

    settings.register_profile("ci", max_examples=200, stateful_step_count=50,
                              derandomize=True, deadline=None, database=None,
                              suppress_health_check=list(HealthCheck),
                              phases=[Phase.explicit, Phase.generate, Phase.shrink])
    settings.register_profile("explore", max_examples=250, stateful_step_count=50,
                              deadline=None, database=None,
                              suppress_health_check=list(HealthCheck))
    profile = os.environ.get(PROFILE_ENV, "ci")
    machine = make_machine(path, other_path, model, kind, unzip)
    run_state_machine_as_test(machine, settings=settings.get_profile(profile))
    machine.lib.fmi2FreeInstance(machine.peer)
    print("calls by status:", ", ".join(f"{f} {s}: {n}" for (f, s), n in sorted(COUNTS.items())))
    print("MACHINE PASSED", flush=True)


# --------------------------------------------------------------------------- the tests
@pytest.fixture(scope="session")
def fmus(tmp_path_factory) -> dict[str, dict[str, Path]]:
    from sea_fmu.fmu.build import build_fmus
    from sea_fmu.fmu.native import build_native_fmus

    root = tmp_path_factory.mktemp("sequences")
    return {"pythonfmu": dict(build_fmus(root / "pythonfmu", names=MODELS)),
            "native": dict(build_native_fmus(root / "native", names=MODELS))}


@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("kind", ["pythonfmu", "native"])
def test_random_fmi_call_sequences(fmus, kind, model, tmp_path):
    """No signal death, no fmi2Fatal, only the statuses the FMI 2.0 state machine allows."""
    code = ("import os, sys; sys.path[:0] = [sys.argv[1], os.path.dirname(sys.argv[1])]; "
            "import test_fmi_sequences as t; "
            "t.run_machine(*sys.argv[2:])")
    run = subprocess.run([sys.executable, "-c", code, str(Path(__file__).parent),
                          str(fmus[kind][model]), str(fmus[kind][OTHER[model]]), model, kind,
                          str(tmp_path)],
                         capture_output=True, text=True, timeout=600, cwd=tmp_path)
    tail = (run.stdout[-3000:] + "\n" + run.stderr[-6000:])
    assert run.returncode >= 0, f"{kind} {model}: killed by signal {-run.returncode}:\n{tail}"
    assert run.returncode == 0 and "MACHINE PASSED" in run.stdout, f"{kind} {model}:\n{tail}"
