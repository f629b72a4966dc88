"""Scenario files (a package: :mod:`.schema`, :mod:`.location`, :mod:`.load`,
:mod:`.checks`, :mod:`.fmus`): what to co-simulate, with which parameters, and what to measure.

A scenario is a YAML file (read with ``yaml.safe_load`` semantics) validated by
the pydantic models below, every model with ``extra="forbid"`` and strict types
(an integer is accepted where a float is expected, nothing else is coerced)::

    name: load_fixed_sine            # results go to results/<name>/
    description: ...
    time: {start: 0.0, stop: 5.0, step: 0.001, output_interval: 0.001}
    instances:                       # Gauss-Seidel loops break at the sampled controller
      controller: {fmu: SeaController, parameters: {mode: 0, structure: 0}}
      plant: {fmu: SeaPlant, parameters: {load_mode: 0}}
    connections:
      - {from: controller.omega_d, to: plant.omega_d}
      - {from: plant.tau_L_meas, to: controller.tau_meas, factor: 1.0, offset: 0.0}
    sources:                         # on inputs; added to a connection on the same input
      controller.tau_ref: {kind: sine, amplitude: 0.033, frequency: 2.0}
    coupling: gauss-seidel           # or jacobi, or {method: gauss-seidel, order: [...]}
    record: [plant.tau_L, controller.omega_d]   # default: every output
    variants:                        # named parameter overrides
      two_dof: {controller.structure: 0}
      pi: {controller.structure: 1, controller.Kp: 204.0, controller.Ki: 111.0}
    grid:                            # each entry multiplies the variants
      - {param: controller.I_d, values: [0.00968, 0.0484], labels: [soft, stiff]}
    metrics:
      - {kind: tracking, reference: controller.tau_ref, output: plant.tau_L, after: 1.0}

``fmu`` is a built-in model name (``SeaPlant``, ``SeaController``, ``HumanArm``,
built on demand into the per-version cache; ``SeaPlantME``, the native plant as FMI
2.0 Model Exchange) or a path to any FMI 2.0 co-simulation FMU or FMI 2.0/3.0 Model
Exchange FMU (a ``.fmu`` file or an extracted folder). A Model Exchange instance
may say how the master integrates it, ``solver: {method: cvode | rk4 | euler, rtol:
1e-10, substeps: 10}`` (the defaults; :class:`sea_fmu.cosim.me.MeSettings`), its
inputs held over each communication step. A relative path is
resolved against the scenario file's folder; ``${VAR}`` expands an environment
variable and ``{builtin_dir}`` the folder of the built-in FMUs.

Sources (``kind``: fields; each also takes ``offset``, the value before ``start``):
``constant``: value; ``step``: height, start; ``ramp``: height, duration, start;
``sine``: amplitude, frequency [Hz], phase [rad], start; ``chirp``: amplitude,
f0, f1 [Hz], duration, method (linear | logarithmic), phase, start; ``table``:
file (CSV, relative to the scenario) with time_column/value_column, or points
``[[t, y], ...]``, and scale; ``noise``: variance or std, seed; ``sum``: terms.

Metrics (``kind``: fields; each also takes ``name`` and a window ``after``/``until``
[s]): ``tracking``: reference, output, command; ``noise``: signal, reference,
frequency (a sinusoid removed first); ``frf``: input, output, f_min, f_max,
method (etfe | h1), nperseg, reference_gain, theory (a controller instance whose
G1 is drawn beside); ``stiffness``: torque, angle, target (number or
``instance.parameter``), theory; ``damping``: signal, threshold.
Variables a metric reads are recorded automatically.

:func:`load_scenario` reports *every* problem it finds, each as
``file:line: path.to.field: message``, in one :class:`ScenarioError`;
:func:`validate_against_fmus` then checks each variable against the FMUs'
``modelDescription.xml`` and, for sea-fmu's own FMUs, the parameters of every
run with the core's own checks and the controller's step rule
(:func:`builtin_problems`), so that ``validate`` refuses what ``run`` would.
:func:`check_costs` bounds what the runs may cost and :func:`scenario_warnings`
lists what is valid but probably not meant (sources above the Nyquist
frequency of the step). Files, YAML, tables and grids are bounded by the
limits of :mod:`sea_fmu.cosim.limits`, checked before anything is run.
"""

