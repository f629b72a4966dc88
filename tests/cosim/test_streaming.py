"""Streamed recording: results unchanged, streaming passes agree, memory flat.

The reference results (``tests/data/scenario_reference.json``, written by
``tests/scenario_reference.py --write``) guard the streaming refactor against a change
of behaviour: they are the files every scenario gave before recording was streamed
(``sea-fmu run scenarios/X.yaml --native --out ...``, and without ``--native`` for
load_fixed_sine and impulse), and the streamed code must give the same ones. They are
compared as numbers with the tolerances stated in :mod:`scenario_reference`, not as
byte digests: the same code on another machine of the same kind differs in the last
digits, and the CSV's number of digits is a format, not a result.
``units.json``, each CSV's header and row count, and every override, count and text
of ``metrics.json``'s ``variants`` section are compared exactly. A change of a
scenario file or of the models changes them too: regenerate them only for a change
meant to change the results, after checking it is the only change.
"""

from __future__ import annotations

import dataclasses
import json
import math
import tracemalloc

import numpy as np
import pytest
import scenario_reference

from sea_fmu.analysis import metrics
from sea_fmu.core.sources import Chirp, Noise, Sine, Sum
from sea_fmu.cosim import plan as plan_mod
from sea_fmu.cosim import record, runner
from sea_fmu.cosim.compiled import run_as_master
from sea_fmu.cosim.master import Master
from sea_fmu.cosim.realtime import RESOLUTION, Pacer

pytestmark = pytest.mark.slow

SCENARIOS = scenario_reference.SCENARIOS

#: (scenario, native): every scenario on the native FMUs, two on the pythonfmu ones.
CASES = scenario_reference.CASES


@pytest.fixture(scope="module")
def reference():
    return scenario_reference.load()


@pytest.mark.parametrize(("name", "native"), CASES)
def test_scenario_results_are_those_before_streaming(tmp_path, reference, name, native):
    got = scenario_reference.run_case(name, native, tmp_path / name)
    problems = scenario_reference.compare(got, reference[scenario_reference.key(name, native)])
    assert not problems, "\n".join(problems[:20])


@pytest.mark.parametrize("change", ["row lost", "row order", "sampled value 1e-8 of range off",
                                    "other value 1e-6 of range off", "figure 1e-6 off"])
def test_the_reference_comparison_sees_what_a_streaming_bug_would_do(tmp_path, reference,
                                                                     change):
    """The tolerances are not so loose that they pass a changed result: a row lost or
    swapped, one value changed (at a sampled row, or anywhere: the mean sees it), a
    figure changed."""
    out = tmp_path / "impulse"
    scenario_reference.run_case("impulse", True, out)
    csv = out / "Id_1.0Ks.csv"
    lines = csv.read_text().splitlines(keepends=True)  # lines[i + 1] is row i
    col = lines[0].rstrip("\n").split(",").index("plant.phi_L")
    span = float(np.ptp(scenario_reference.read_csv(csv)[1][:, col]))
    sampled = scenario_reference.sampled_rows(len(lines) - 1)

    def nudge(row: int, by: float) -> None:
        cells = lines[row + 1].rstrip("\n").split(",")
        cells[col] = repr(float(cells[col]) + by)
        lines[row + 1] = ",".join(cells) + "\n"

    if change == "row lost":
        del lines[1500]
    elif change == "row order":
        lines[1001], lines[1002] = lines[1002], lines[1001]
    elif change.startswith("sampled"):
        nudge(sampled[len(sampled) // 2], 1e-8 * span)
    elif change.startswith("other"):
        row = sampled[len(sampled) // 2] + 1
        assert row not in sampled
        nudge(row, 1e-6 * span)
    else:
        metrics_json = out / "metrics.json"
        doc = json.loads(metrics_json.read_text())
        decay = doc["variants"]["Id_1.0Ks"]["metrics"]["decay"]
        decay["damping_ratio"] *= 1 + 1e-6
        metrics_json.write_text(json.dumps(doc))
    csv.write_text("".join(lines))
    problems = scenario_reference.compare(scenario_reference.summarise(out),
                                          reference["impulse_native"])
    assert problems and all("Id_1.0Ks" in p for p in problems), problems


# ----------------------------------------------------------------------------- streaming passes


def _close(a, b, rel):
    if isinstance(a, dict):
        assert set(a) == set(b)
        for k in a:
            _close(a[k], b[k], rel)
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b)
        for x, y in zip(a, b, strict=True):
            _close(x, y, rel)
    elif isinstance(a, float) and not isinstance(b, bool):
        assert (math.isnan(a) and math.isnan(b)) or a == pytest.approx(b, rel=rel, abs=1e-300)
    else:
        assert a == b


@pytest.fixture(scope="module")
def native_runs():
    """Every scenario's native run, kept whole (the figures ``compute`` gives)."""
    return {n: runner.run(SCENARIOS / f"{n}.yaml", write=False, progress=False, native=True)
            for n, native in CASES if native}


@pytest.mark.parametrize("name", [n for n, native in CASES if native])
@pytest.mark.parametrize("rows", [997, 4096])
def test_streaming_passes_give_the_figures_and_summaries_of_the_whole_record(native_runs,
                                                                            name, rows):
    res = native_runs[name]
    sc = res.scenario
    for v in res.variants.values():
        variant = next(x for x in sc.expand_variants() if x.name == v.name)
        context = metrics.Context(
            lambda inst, variant=variant: runner.effective_parameters(sc, res_infos(sc),
                                                                      variant, inst))
        grid = metrics.Grid(sc.time.start, sc.time.step, v.data.shape[0] and
                            sc.time.n_steps // (v.data.shape[0] - 1), v.data.shape[0])
        for mname, m in sc.active_metrics():
            s = metrics.stream(m, grid, context)
            for i in range(0, v.data.shape[0], rows):
                s.write(v.data[i:i + rows])
            got, _ = s.finish(context, v.data)
            want = v.metrics[mname]
            _close(got, want, rel=1e-9)
            assert metrics.KINDS[m.kind].summary(got) == metrics.KINDS[m.kind].summary(want)


_INFOS: dict = {}


def res_infos(sc):
    if sc.name not in _INFOS:
        from sea_fmu.cosim.scenario.checks import validate_against_fmus

        _INFOS[sc.name] = validate_against_fmus(sc)
    return _INFOS[sc.name]


@pytest.mark.parametrize("native", [True, False])
def test_a_streamed_run_writes_the_same_csv_and_prints_the_same_figures(tmp_path, monkeypatch,
                                                                        native):
    path = SCENARIOS / "load_fixed_sine.yaml"
    whole = runner.run(path, out_dir=tmp_path / "whole", plots=False, progress=False,
                       native=native, variants=["two_dof"], stop_time=2.0)
    monkeypatch.setattr(runner, "IN_MEMORY_BYTES", 0)
    monkeypatch.setattr(runner, "PLOT_ROWS", 300)
    streamed = runner.run(path, out_dir=tmp_path / "streamed", plots=True, progress=False,
                          native=native, variants=["two_dof"], stop_time=2.0)
    a, b = whole["two_dof"], streamed["two_dof"]
    assert (tmp_path / "whole" / "two_dof.csv").read_bytes() == \
        (tmp_path / "streamed" / "two_dof.csv").read_bytes()
    assert runner.summary_lines(whole) == runner.summary_lines(streamed)
    _close(b.metrics, a.metrics, rel=1e-9)
    assert b.decimation == 7 and a.decimation == 1
    assert np.array_equal(b.data[:-1], a.data[::7]) and b.data[-1] == a.data[-1]
    assert (tmp_path / "streamed" / "tracking.png").is_file()


def test_memmap_returns_the_record_as_a_map_of_the_same_values(tmp_path):
    path = SCENARIOS / "impulse.yaml"
    whole = runner.run(path, write=False, progress=False, native=True)
    mapped = runner.run(path, write=False, progress=False, native=True, memmap=tmp_path)
    for name, v in whole.variants.items():
        m = mapped[name].data
        assert isinstance(m, np.memmap) and not m.flags.writeable
        assert m.dtype == v.data.dtype and np.array_equal(np.asarray(m), v.data)
        assert runner.summary_lines(whole) == runner.summary_lines(mapped)


# ----------------------------------------------------------------------------- chunks


def _short_sine(native: bool):
    """load_fixed_sine for 0.3 s (two sources: the sine reference and the sensor noise)."""
    prep = runner.prepare(SCENARIOS / "load_fixed_sine.yaml", stop_time=0.3, write=False,
                          native=native)
    return prep.scenario, prep.infos


@pytest.mark.parametrize("engine", ["python", "compiled"])
def test_chunks_of_any_size_give_the_same_record(monkeypatch, engine):
    sc, infos = _short_sine(engine == "compiled")
    variant = sc.expand_variants()[0]

    def go():
        m = runner.build_master(sc, infos, variant)
        return m.run() if engine == "python" else run_as_master(m)

    want = go()
    monkeypatch.setattr(record, "CHUNK_ROWS", 7)
    monkeypatch.setattr(record, "SOURCE_CHUNK", 5)
    got = go()
    assert got.dtype == want.dtype and np.array_equal(got, want)


@pytest.mark.parametrize("source", [Sine(0.033, 2.0), Chirp(1.0, 0.0, 5.0, 1.0),
                                    Noise(variance=0.01, seed=7),
                                    Sum([Sine(1.0, 3.0), Noise(std=0.1, seed=3)], offset=0.5)],
                         ids=["sine", "chirp", "noise", "sum"])
def test_a_grid_signal_in_chunks_is_the_whole_grid_sampled_at_once(source):
    whole = source.on_grid(0.25, 1e-3, 1001)
    g = record.GridSignal(("i", "u"), source, 0.25, 1e-3, 1000)
    parts = np.concatenate([g.chunk(a, min(a + 333, 1001)) for a in range(0, 1001, 333)])
    assert np.array_equal(parts, whole)
    assert record.first_value(g) == whole[0]


@pytest.mark.parametrize("engine", ["python", "compiled"])
def test_lazy_sources_give_the_record_of_sampled_ones(monkeypatch, engine):
    sc, infos = _short_sine(engine == "compiled")
    variant = sc.expand_variants()[0]
    m = runner.build_master(sc, infos, variant)
    want = m.run() if engine == "python" else run_as_master(m)
    monkeypatch.setattr(record, "SOURCE_CHUNK", 64)
    p = m.plan
    lazy = record.lazy_sources(dict(sc.sources_built()), p.t0, p.h, p.n_steps)
    m2 = Master(dataclasses.replace(p, sources=lazy))
    got = m2.run() if engine == "python" else run_as_master(m2)
    assert np.array_equal(got, want)


def test_decimated_copy_keeps_every_dth_row_and_the_last():
    data = np.zeros(103, dtype=[("time", "f8"), ("x", "f8")])
    data["time"] = np.arange(103)
    s = record.DecimatedSink(data.dtype, 103, 10)
    for i in range(0, 103, 9):
        s.write(data[i:i + 9])
    assert s.every == 11
    assert list(s.result()["time"]) == list(range(0, 103, 11)) + [102]


# ----------------------------------------------------------------------------- memory


def _traced_peak(tmp_path, stop):
    out = tmp_path / f"run{stop}"
    tracemalloc.start()
    try:
        runner.run(SCENARIOS / "load_fixed_sine.yaml", out_dir=out, plots=False,
                   progress=False, native=True, variants=["two_dof"], stop_time=stop)
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def test_a_streamed_run_does_not_grow_with_its_length(tmp_path, monkeypatch):
    def lazy(ref, src, t0, h, n):
        g = record.GridSignal(ref, src, t0, h, n)
        g.check()
        return g

    monkeypatch.setattr(plan_mod, "_sample", lazy)   # plan.py samples sources whole today
    monkeypatch.setattr(runner, "IN_MEMORY_BYTES", 0)
    monkeypatch.setattr(runner, "PLOT_ROWS", 500)
    _traced_peak(tmp_path, 1.0)  # warm: the loop built, the modules imported
    # both runs fill the fixed buffers (CHUNK_ROWS rows and more)
    short = _traced_peak(tmp_path, 8.0)
    long = _traced_peak(tmp_path, 40.0)
    kept = 32_000 * 8 * 8  # what keeping the 32,000 more rows of 8 columns would cost
    assert long - short < kept / 8, (short, long)


# ----------------------------------------------------------------------------- realtime


def test_lateness_percentiles_from_the_histogram_are_exact_to_its_resolution():
    rng = np.random.default_rng(1)
    late = np.concatenate([rng.uniform(-1e-3, 0, 900), rng.uniform(0, 4e-3, 100)])
    p = Pacer(1e-3, late.size, budget=10**6)
    for x in late:
        p._count(float(x))
    p.n = late.size
    for q in (50, 99):
        exact = float(np.percentile(late, q, method="inverted_cdf"))
        assert exact <= p.percentile(q) <= exact + RESOLUTION * 1.0001
    assert p.stats()["lateness_max"] == late.max()


def test_a_long_paced_run_reports_its_status_periodically():
    """On a simulated clock that moves by each step's work (0.4 ms), by each sleep and by
    10 us per reading (the pacer's spin): the run is on time however often the pacer
    reads the clock, and 5 s of it give a status line about every second."""
    lines = []
    t = [0.0]

    def clock():
        t[0] += 1e-5
        return t[0]

    p = Pacer(1e-3, 5000, budget=0, clock=clock, sleep=lambda dt: t.__setitem__(0, t[0] + dt),
              status=lines.append, status_every=1.0)
    p.start()
    for _ in range(5000):
        t[0] += 4e-4  # the step's work
        p(1)
    assert p.overruns == 0 and 4.999 < t[0] < 5.01
    assert 3 <= len(lines) <= 5 and lines[0].startswith("paced ")


@pytest.mark.parametrize(("method", "nperseg", "rows"),
                         [("etfe", None, 1000), ("etfe", None, 70_000), ("h1", 2048, 3000),
                          ("h1", None, 5000)])
def test_the_frf_stream_is_the_whole_record_estimate(method, nperseg, rows):
    n, h = 40_001, 1e-3
    t = np.arange(n) * h
    rng = np.random.default_rng(5)
    u = Chirp(1.0, 0.1, 20.0, t[-1]).values(t) + 0.01 * rng.standard_normal(n)
    y = np.convolve(u, np.exp(-np.arange(200) * h * 30.0) * h * 30.0)[:n] + 0.3
    data = np.zeros(n, dtype=[("time", "f8"), ("a.u", "f8"), ("a.y", "f8")])
    data["time"], data["a.u"], data["a.y"] = t, u, y
    spec = metrics.KINDS["frf"].Spec(kind="frf", input="a.u", output="a.y", f_min=0.5,
                                     f_max=15.0, method=method, nperseg=nperseg, after=0.2)
    want = metrics.frf_estimate(t[t >= 0.2 - 1e-12], u[t >= 0.2 - 1e-12], y[t >= 0.2 - 1e-12],
                                0.5, 15.0, method, nperseg)
    s = metrics.stream(spec, metrics.Grid(0.0, h, 1, n), None)
    for i in range(0, n, rows):
        s.write(data[i:i + rows])
    got = s.estimate()
    assert np.array_equal(got.f, want.f)
    assert np.allclose(got.H, want.H, rtol=1e-11, atol=0)


def test_a_grid_signal_names_the_input_and_time_where_it_is_not_finite():
    from sea_fmu.core.sources import Constant, Step

    src = Sum([Constant(1e308), Step(1e308, start=0.5)])
    g = record.GridSignal(("ctrl", "tau_ref"), src, 0.0, 1e-3, 1000)
    with np.errstate(over="ignore"), \
            pytest.raises(plan_mod.SimulationError, match="not finite") as exc:
        g.check()
    assert (exc.value.instance, exc.value.variable) == ("ctrl", "tau_ref")
    assert exc.value.time == pytest.approx(0.5)


def test_parquet_is_streamed_beside_the_csv_with_the_same_values(tmp_path, monkeypatch):
    import pyarrow.parquet as pq

    monkeypatch.setattr(record, "CHUNK_ROWS", 300)
    res = runner.run(SCENARIOS / "impulse.yaml", out_dir=tmp_path / "r", plots=False,
                     progress=False, native=True, parquet=True)
    for name, v in res.variants.items():
        path = tmp_path / "r" / f"{name}.parquet"
        assert path in res.files
        table = pq.read_table(path)
        assert table.column_names == list(v.data.dtype.names)
        for col in table.column_names:
            assert np.array_equal(table[col].to_numpy(), v.data[col])
