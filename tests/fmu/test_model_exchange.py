"""SeaPlantME (the plant as FMI 2.0 / 3.0 Model Exchange) against the co-simulation plant.

Reference: the native FMI 2.0 co-simulation SeaPlant (RK4 substeps of max_substep =
1e-4 s, the paper's Table 1 plant). The ME plant is integrated by
sea_fmu.cosim.me.MeSlave (inputs held over each 1 ms step, as the co-simulation
plant holds them) or by fmpy.simulate_fmu. Tolerances (max |tau_L difference| over
the run, N.m; the runs' peaks are 0.03 to 3.6 N.m), measured on this plant and
stated in docs/fmi3_and_me.md:

    solver                      no crossing     slack / end-stop crossings
    CVODE, rtol 1e-10           1e-6            1e-6
    RK4, 10 substeps (h/10)     1e-12           1e-4   (events at the substep end)
    Euler, 100 substeps         2e-5            2e-3   (first order)
"""

from __future__ import annotations

import math

import fmpy
import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
from fmpy.validation import validate_fmu

from sea_fmu.core import interface
from sea_fmu.cosim.me import MeSettings, MeSlave
from sea_fmu.fmu import native, native3

pytestmark = pytest.mark.slow

K_S = interface.variable("SeaPlant", "K_s")[1].start
H = 1e-3
CVODE, RK4, EULER = MeSettings("cvode"), MeSettings("rk4", substeps=10), \
    MeSettings("euler", substeps=100)
#: (settings, tolerance without crossings, with crossings) [N.m]
TOL = {"cvode": (1e-6, 1e-6), "rk4": (1e-12, 1e-4), "euler": (2e-5, 2e-3)}


@pytest.fixture(scope="module")
def fmus():
    return {"cs": native.build_native_fmus(), "me": native3.build_me_fmus()}


class _Inst:
    """A co-simulation (FMU2Slave) or ME (MeSlave) instance with name-based access."""

    def __init__(self, path, name, settings=None):
        md = read_model_description(str(path))
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.type = {v.name: v.type for v in md.modelVariables}
        if settings is None:
            self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path)),
                                 modelIdentifier=md.coSimulation.modelIdentifier,
                                 instanceName=name)
        else:
            self.fmu = MeSlave(md, extract(str(path)), name, settings)
        self.fmu.instantiate()

    def set(self, name, value):
        kind, vr = self.type[name], [self.vr[name]]
        if kind in ("Real", "Float64"):
            self.fmu.setReal(vr, [float(value)])
        elif kind in ("Integer", "Int32"):
            self.fmu.setInteger(vr, [int(value)])
        else:
            self.fmu.setBoolean(vr, [bool(value)])

    def get(self, name):
        if self.type[name] in ("Integer", "Int32"):
            return float(self.fmu.getInteger([self.vr[name]])[0])
        return self.fmu.getReal([self.vr[name]])[0]

    def start(self):
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()


PLANT_OUT = ("tau_L", "tau_L_meas", "phi_A", "omega_A", "phi_L", "slack", "at_stop")


def closed_loop(plant, ctl, params, sources, n):
    """The scenarios' Gauss-Seidel loop (controller first), plant outputs per step."""
    for inst, obj in (("controller", ctl), ("plant", plant)):
        for k, v in params[inst].items():
            obj.set(k, v)
    ctl.start()
    plant.start()
    rows = []
    for k in range(n):
        t = k * H
        rows.append([plant.get(v) for v in PLANT_OUT])
        ctl.set("tau_meas", plant.get("tau_L_meas"))
        ctl.set("phi_L_meas", plant.get("phi_L"))
        for (inst, name), f in sources.items():
            if inst == "controller":
                ctl.set(name, f(t))
        ctl.fmu.doStep(t, H)
        plant.set("omega_d", ctl.get("omega_d"))
        for (inst, name), f in sources.items():
            if inst == "plant":
                plant.set(name, f(t))
        plant.fmu.doStep(t, H)
    rows.append([plant.get(v) for v in PLANT_OUT])
    return np.array(rows)


def open_loop(plant, params, n, amp, freq, tau_h):
    """The plant alone: omega_d = amp sin(2 pi freq t), tau_h = tau_h sin(2 pi 0.7 t)."""
    for k, v in params.items():
        plant.set(k, v)
    plant.start()
    rows = []
    for k in range(n):
        t = k * H
        rows.append([plant.get(v) for v in PLANT_OUT])
        plant.set("omega_d", amp * math.sin(2 * math.pi * freq * t))
        plant.set("tau_h", tau_h * math.sin(2 * math.pi * 0.7 * t))
        plant.fmu.doStep(t, H)
    rows.append([plant.get(v) for v in PLANT_OUT])
    return np.array(rows)


def sine(amplitude, frequency):
    return lambda t: amplitude * math.sin(2 * math.pi * frequency * t)


NOISE_OFF = {"noise_variance": 0.0}
#: Closed-loop cases of the paper's scenarios (noise off: the ME noise is another sequence).
CLOSED = [
    ("fig9_two_dof", {"controller": {"mode": 0, "Ts": H, "structure": 0},
                      "plant": {"load_mode": 0, **NOISE_OFF}},
     {("controller", "tau_ref"): sine(0.033, 2.0)}),
    ("fig9_pi", {"controller": {"mode": 0, "Ts": H, "structure": 1, "Kp": 204.0, "Ki": 111.0},
                 "plant": {"load_mode": 0, **NOISE_OFF}},
     {("controller", "tau_ref"): sine(0.033, 2.0)}),
    ("impedance_1.0Ks", {"controller": {"mode": 1, "structure": 0, "B_d": 0.0, "Ts": H,
                                        "I_d": 1.0 * K_S, "compensator": True,
                                        "compensator_kind": 0},
                         "plant": {"load_mode": 1}},
     {("plant", "phi_L_in"): sine(1.3793, 2.0)}),
]
FREE = {"load_mode": 2, "J_L": 0.002, "b_L": 0.01}
#: Open-loop runs that cross cable slack and the end stops (n steps; CS flags checked).
CROSSING = [("fixed_slack_and_stop", {"load_mode": 0}, 50.0, 1.0, 0.0, 330),
            ("free_slack_and_stop", FREE, 40.0, 2.0, 1.0, 400)]


@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_me_fmus_validate(fmus, version):
    assert validate_fmu(str(fmus["me"][version])) == []


@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_me_interface_extends_seaplant(fmus, version):
    md = read_model_description(str(fmus["me"][version]))
    rows = [(v.name, v.valueReference, v.causality) for v in md.modelVariables]
    plant = [(v.name, vr, v.causality) for vr, v in enumerate(interface.variables("SeaPlant"))]
    assert rows[:len(plant)] == plant
    assert md.numberOfContinuousStates == 5 and md.numberOfEventIndicators == 4
    assert [d.variable.name for d in md.derivatives] == \
        ["der(x.phi_A)", "der(x.omega_A)", "der(x.z)", "der(x.phi_L)", "der(x.omega_L)"]


@pytest.mark.parametrize("case, params, sources", CLOSED, ids=[c[0] for c in CLOSED])
def test_me_plant_reproduces_the_paper_scenarios(fmus, case, params, sources):
    """Fig. 9 and the 1.0 K_s impedance task, 0.6 s: ME (CVODE, FMI 3.0) vs CS plant."""
    n = 600
    ref = closed_loop(_Inst(fmus["cs"]["SeaPlant"], "plant"),
                      _Inst(fmus["cs"]["SeaController"], "controller"), params, sources, n)
    me = closed_loop(_Inst(fmus["me"]["3.0"], "plant", CVODE),
                     _Inst(fmus["cs"]["SeaController"], "controller"), params, sources, n)
    assert np.max(np.abs(ref[:, 0])) > 0.02
    assert np.max(np.abs(me[:, 0] - ref[:, 0])) <= TOL["cvode"][0], case


@pytest.mark.parametrize("settings", [RK4, EULER], ids=["rk4", "euler"])
def test_me_plant_fixed_step_solvers_fig9(fmus, settings):
    """Fig. 9 (2-DOF), 0.3 s, FMI 2.0 ME with the fixed-step solvers."""
    case, params, sources = CLOSED[0]
    ref = closed_loop(_Inst(fmus["cs"]["SeaPlant"], "plant"),
                      _Inst(fmus["cs"]["SeaController"], "controller"), params, sources, 300)
    me = closed_loop(_Inst(fmus["me"]["2.0"], "plant", settings),
                     _Inst(fmus["cs"]["SeaController"], "controller"), params, sources, 300)
    assert np.max(np.abs(me[:, 0] - ref[:, 0])) <= TOL[settings.solver][0]


@pytest.mark.parametrize("settings", [CVODE, RK4, EULER], ids=["cvode", "rk4", "euler"])
@pytest.mark.parametrize("case, params, amp, freq, tau_h, n", CROSSING,
                         ids=[c[0] for c in CROSSING])
def test_me_plant_across_slack_and_end_stops(fmus, case, params, amp, freq, tau_h, n, settings):
    ref = open_loop(_Inst(fmus["cs"]["SeaPlant"], "plant"), params, n, amp, freq, tau_h)
    plant = _Inst(fmus["me"]["3.0"], "plant", settings)
    me = open_loop(plant, params, n, amp, freq, tau_h)
    slack, stop = PLANT_OUT.index("slack"), PLANT_OUT.index("at_stop")
    assert np.any(ref[:, slack] > 0) and np.any(ref[:, stop] > 0), "the run must cross"
    assert np.max(np.abs(me[:, 0] - ref[:, 0])) <= TOL[settings.solver][1]
    # the modes switch where the co-simulation plant's flags do, at every step
    assert np.array_equal(me[:, slack], ref[:, slack])
    assert np.array_equal(me[:, stop], ref[:, stop])
    # no chattering: one state event per crossing of a surface (slack and stop of the
    # two springs may coincide: e0 is half the travel), at most two per flag change
    changes = np.count_nonzero(np.diff(ref[:, slack])) + np.count_nonzero(np.diff(ref[:, stop]))
    assert 1 <= plant.fmu.state_events <= 2 * changes


@pytest.mark.parametrize("solver, options", [("CVode", {"relative_tolerance": 1e-10}),
                                             ("Euler", {"output_interval": 2e-5,
                                                        "step_size": 2e-5})],
                         ids=["cvode", "euler"])
@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_fmpy_simulate_me_plant_into_slack(fmus, version, solver, options):
    """fmpy.simulate_fmu runs the ME plant through slack and the end stop (a constant
    command drives the fixed-handle plant there at 0.33 s) like the CS plant."""
    start = {"load_mode": 0, "omega_d": 30.0}
    cs = fmpy.simulate_fmu(str(fmus["cs"]["SeaPlant"]), stop_time=0.4, output_interval=H,
                           start_values=start, output=["tau_L", "slack"])
    kw = {"output_interval": H, **options}
    me = fmpy.simulate_fmu(str(fmus["me"][version]), stop_time=0.4, solver=solver,
                           start_values=start, output=["tau_L", "slack"], **kw)
    # the rows at the CS plant's communication points (an event may add a row)
    rows = np.searchsorted(me["time"], cs["time"] - 1e-9)
    assert np.allclose(me["time"][rows], cs["time"], rtol=0, atol=1e-9)
    assert cs["slack"][-1] > 0
    assert np.count_nonzero(me["slack"][rows] != cs["slack"]) <= 1  # the crossing's step
    tol = TOL["cvode" if solver == "CVode" else "euler"][1]
    assert np.max(np.abs(me["tau_L"][rows] - cs["tau_L"])) <= tol


@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_me_state_save_restore_and_serialisation(fmus, version):
    """A state saved at 0.25 s replays the same 0.2 s (crossing slack) when restored
    directly and through its serialised bytes; corrupted bytes are refused."""
    plant = _Inst(fmus["me"][version], "plant", CVODE)
    for k, v in FREE.items():
        plant.set(k, v)
    plant.set("noise_variance", 0.01)
    plant.start()
    fmu = plant.fmu
    get, put = fmu.getFMUState, fmu.setFMUState
    ser, deser = fmu.serializeFMUState, fmu.deserializeFMUState

    def run(k0, n):
        out = []
        for k in range(k0, k0 + n):
            t = k * H
            plant.set("omega_d", 40.0 * math.sin(2 * math.pi * 2.0 * t))
            plant.set("tau_h", math.sin(2 * math.pi * 0.7 * t))
            plant.fmu.doStep(t, H)
            out.append([plant.get(v) for v in PLANT_OUT])
        return np.array(out)

    run(0, 250)
    state = get()
    blob = ser(state)
    first = run(250, 200)
    assert np.any(first[:, PLANT_OUT.index("slack")] > 0)
    put(state)
    again = run(250, 200)
    put(deser(blob))
    third = run(250, 200)
    assert np.array_equal(first, again) and np.array_equal(first, third)
    corrupt = bytearray(blob)
    corrupt[-1] ^= 0xFF
    with pytest.raises(Exception, match="status 3"):
        deser(bytes(corrupt))


# ---------------------------------------------------------------------------- the master
@pytest.mark.parametrize("structure", [0, 1], ids=["two_dof", "pi"])
def test_master_runs_fig9_with_the_me_plant(fmus, structure):
    """sea_fmu.cosim.master.Master steps the FMI 2.0 ME plant through MeSlave (CVODE)
    in the Fig. 9 loop, within the stated tolerance of the CS plant."""
    from sea_fmu.core.sources import Sine
    from sea_fmu.cosim.master import Master
    from sea_fmu.cosim.plan import Connection, InstanceConfig

    ctrl = {"mode": 0, "structure": structure, **({"Kp": 204.0, "Ki": 111.0}
                                                   if structure else {})}

    def run(plant_path):
        conns = [Connection(("controller", "omega_d"), ("plant", "omega_d")),
                 Connection(("plant", "tau_L_meas"), ("controller", "tau_meas")),
                 Connection(("plant", "phi_L"), ("controller", "phi_L_meas"))]
        m = Master([InstanceConfig("controller", fmus["cs"]["SeaController"], ctrl),
                    InstanceConfig("plant", plant_path, {"load_mode": 0, **NOISE_OFF})],
                   conns, sources={("controller", "tau_ref"): Sine(0.033, 2.0)},
                   record=[("plant", "tau_L"), ("plant", "slack")], start=0.0, stop=0.5,
                   step=H)
        return m.run()

    ref, got = run(fmus["cs"]["SeaPlant"]), run(fmus["me"]["2.0"])
    assert np.max(np.abs(ref["plant.tau_L"])) > 0.02
    assert np.max(np.abs(got["plant.tau_L"] - ref["plant.tau_L"])) <= TOL["cvode"][0]
