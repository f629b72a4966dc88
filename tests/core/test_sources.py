"""Signal sources (sea_fmu.core.sources): values, per-step sampling, reproducible noise."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sea_fmu.core.sources import (
    Chirp,
    Constant,
    Noise,
    Ramp,
    Sine,
    SourceError,
    Step,
    Sum,
    Table,
    grid,
)

T0, H, N = 0.0, 1e-3, 2001


def test_grid_is_t0_plus_n_h_without_accumulated_rounding():
    t = grid(0.1, 1e-3, 10001)
    assert t[-1] == 0.1 + 10000 * 1e-3
    acc = 0.1
    for _ in range(10000):
        acc += 1e-3
    assert acc != t[-1]  # what t += h would have given


@pytest.mark.parametrize("source, t, expected", [
    (Constant(2.5), [0.0, 1.0], [2.5, 2.5]),
    (Step(height=0.01, offset=-1.0, start=0.5), [0.0, 0.4999, 0.5, 2.0],
     [-1.0, -1.0, -0.99, -0.99]),
    (Ramp(height=2.0, duration=1.0, offset=1.0, start=1.0), [0.0, 1.0, 1.25, 2.0, 3.0],
     [1.0, 1.0, 1.5, 3.0, 3.0]),
    (Sine(amplitude=2.0, frequency=0.25, phase=0.0, offset=1.0, start=1.0),
     [0.0, 1.0, 2.0, 3.0], [1.0, 1.0, 3.0, 1.0]),
    (Table([0.0, 1.0, 3.0], [0.0, 10.0, 30.0], offset=1.0, scale=2.0), [-1.0, 0.5, 2.0, 5.0],
     [1.0, 11.0, 41.0, 61.0]),
], ids=["constant", "step", "ramp", "sine", "table"])
def test_known_values(source, t, expected):
    np.testing.assert_allclose(source.values(np.array(t)), expected, rtol=0, atol=1e-12)


def test_sum_adds_its_terms_and_its_offset():
    s = Sum([Step(1.0, start=0.5), Constant(2.0)], offset=0.5)
    np.testing.assert_allclose(s.values(np.array([0.0, 1.0])), [2.5, 3.5])


@pytest.mark.parametrize("method", ["linear", "logarithmic"])
def test_chirp_instantaneous_frequency_is_the_derivative_of_its_phase(method):
    c = Chirp(amplitude=1.0, f0=0.5, f1=20.0, duration=4.0, method=method, start=0.5)
    t = np.linspace(0.6, 4.4, 40)
    # phase by unwrapping the analytic signal numerically: f = dtheta/dt / 2 pi
    dt = 1e-6
    theta = np.arcsin(np.clip(c.values(t), -1, 1))
    theta2 = np.arcsin(np.clip(c.values(t + dt), -1, 1))
    f_num = np.abs(theta2 - theta) / dt / (2 * np.pi)
    f = c.frequency(t)
    # arcsin is only invertible away from the peaks: compare where |y| < 0.9
    ok = np.abs(c.values(t)) < 0.9
    np.testing.assert_allclose(f_num[ok], f[ok], rtol=1e-3)
    assert f[0] < f[-1]
    if method == "logarithmic":  # equal time per octave
        tau = (t - 0.5) / 4.0
        np.testing.assert_allclose(f, 0.5 * 40.0 ** tau)


def test_chirp_is_offset_outside_the_sweep():
    c = Chirp(amplitude=1.0, f0=0.0, f1=5.0, duration=2.0, offset=0.3, start=1.0)
    np.testing.assert_array_equal(c.values(np.array([0.0, 0.999, 3.001, 9.0])), 0.3)
    assert c.values(np.array([1.0]))[0] == pytest.approx(0.3)  # sin(0) at the start


@pytest.mark.parametrize("source", [
    Constant(1.0), Step(1.0, start=0.3), Ramp(1.0, 0.5, start=0.2), Sine(1.0, 3.0, 0.1),
    Chirp(0.033, 0.0, 5.0, 1.5, start=0.1), Chirp(0.01, 0.2, 50.0, 1.5, "logarithmic"),
    Table([0, 1, 2], [0, 1, -1]), Noise(variance=0.01, seed=4),
    Sum([Sine(1.0, 2.0), Noise(std=0.1, seed=1), Step(0.5, start=1.0)]),
], ids=lambda s: type(s).__name__)
def test_per_step_sampler_gives_the_vectorised_values(source):
    vec = source.on_grid(T0, H, N)
    sampler = source.sampler(T0, H)
    per_step = np.array([sampler(n) for n in range(N)])
    np.testing.assert_allclose(per_step, vec, rtol=1e-15, atol=1e-15)


def test_noise_is_reproducible_and_has_the_asked_variance():
    a = Noise(variance=0.01, seed=7).on_grid(0.0, 1e-3, 200_000)
    b = Noise(variance=0.01, seed=7).on_grid(0.0, 1e-3, 200_000)
    c = Noise(variance=0.01, seed=8).on_grid(0.0, 1e-3, 200_000)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)
    # sample variance of 2e5 draws: relative standard error sqrt(2/n) = 0.3 %
    assert np.var(a) == pytest.approx(0.01, rel=0.015)
    assert abs(np.mean(a)) < 5 * 0.1 / math.sqrt(a.size)


def test_noise_std_and_variance_are_the_same_thing():
    assert np.array_equal(Noise(std=0.1, seed=3).on_grid(0, 1e-3, 100),
                          Noise(variance=0.1 ** 2, seed=3).on_grid(0, 1e-3, 100))


def test_noise_sampler_rejects_out_of_order_steps():
    s = Noise(std=1.0).sampler(0.0, 1e-3)
    s(0)
    s(1)
    assert s(1) == s(1)  # the current sample may be read again
    with pytest.raises(SourceError, match="in order"):
        s(5)


def test_table_from_csv_by_name_and_by_index(tmp_path):
    p = tmp_path / "ref.csv"
    p.write_text("# a comment\ntime,torque,other\n0,0,5\n1,0.02,6\n2,0.02,7\n")
    t = Table.from_csv(p, "time", "torque")
    np.testing.assert_allclose(t.values(np.array([0.5, 3.0])), [0.01, 0.02])
    t2 = Table.from_csv(p, 0, 2)
    np.testing.assert_allclose(t2.values(np.array([0.5])), [5.5])
    q = tmp_path / "noheader.csv"
    q.write_text("0,1\n1,3\n")
    np.testing.assert_allclose(Table.from_csv(q).values(np.array([0.5])), [2.0])


@pytest.mark.parametrize("text, col, match", [
    ("time,x\n0,1\n1,oops\n", "x", "line 3"),
    ("time,x\n0,1\n", "y", "no column 'y'"),
    ("time,x\n1,1\n0,2\n", "x", "strictly increasing"),
    ("time,x\n0,nan\n", "x", "not finite"),
])
def test_table_from_csv_errors_name_the_problem(tmp_path, text, col, match):
    p = tmp_path / "bad.csv"
    p.write_text(text)
    with pytest.raises(SourceError, match=match):
        Table.from_csv(p, "time", col)


def test_table_missing_file(tmp_path):
    with pytest.raises(SourceError, match="cannot read"):
        Table.from_csv(tmp_path / "nope.csv")


@pytest.mark.parametrize("text, line", [
    ("# c1\n# c2\ntime,x\n0,1\n\n# c3\n1,oops\n", 7),
    ("time,x\n# c\n0,1\n# c\n0,2\n", 5),
    ("time,x\n0,1\n1,inf\n", 3),
    ('time,x\n0,"1\n2"\n1,1\n', 2),  # a quoted cell spanning two lines: where it starts
])
def test_table_errors_name_the_line_of_the_file_counting_comments(tmp_path, text, line):
    p = tmp_path / "t.csv"
    p.write_text(text)
    with pytest.raises(SourceError, match=f"line {line}:"):
        Table.from_csv(p, "time", "x")


def test_table_must_be_a_regular_file(tmp_path):
    """A folder, a FIFO or a device is refused before it is read (no hang, no memory)."""
    import os

    fifo = tmp_path / "fifo.csv"
    os.mkfifo(fifo)
    for path in (tmp_path, fifo, "/dev/zero"):
        with pytest.raises(SourceError, match="not a regular file"):
            Table.from_csv(path)


@pytest.mark.parametrize("limit, value, text, match", [
    ("MAX_TABLE_BYTES", 20, "time,x\n" + "0,1\n" * 10, "larger than the limit of 20 bytes"),
    ("MAX_TABLE_ROWS", 3, "".join(f"{i},1\n" for i in range(5)), "more than MAX_TABLE_ROWS"),
])
def test_table_size_limits(tmp_path, monkeypatch, limit, value, text, match):
    from sea_fmu.core import sources

    monkeypatch.setattr(sources, limit, value)
    p = tmp_path / "t.csv"
    p.write_text(text)
    with pytest.raises(SourceError, match=match):
        Table.from_csv(p)


@pytest.mark.parametrize("data, match", [
    (b"time,x\n0,\xff\n", "not UTF-8"),
    (b"time,x\n0,1\x00\n", "line 2"),
])
def test_table_binary_content_is_a_source_error(tmp_path, data, match):
    p = tmp_path / "t.csv"
    p.write_bytes(data)
    with pytest.raises(SourceError, match=match):
        Table.from_csv(p)


@pytest.mark.parametrize("make, field", [
    (lambda: Ramp(1.0, duration=0.0), "duration"),
    (lambda: Sine(1.0, frequency=-1.0), "frequency"),
    (lambda: Chirp(1.0, 0.0, 5.0, 1.0, method="logarithmic"), "f0"),
    (lambda: Chirp(1.0, 1.0, 5.0, 1.0, method="cubic"), "method"),
    (lambda: Noise(), "variance"),
    (lambda: Noise(variance=1.0, std=1.0), "variance"),
    (lambda: Noise(std=-1.0), "std"),
    (lambda: Noise(std=1.0, seed=-2), "seed"),
    (lambda: Step(float("nan")), "height"),
    (lambda: Constant(True), "value"),
    (lambda: Sum([]), "terms"),
])
def test_bad_settings_raise_source_error_naming_the_field(make, field):
    with pytest.raises(SourceError, match=f"^{field}:"):
        make()


def test_source_error_is_a_value_error():
    assert issubclass(SourceError, ValueError)
