"""Metrics on synthetic signals with known answers (sea_fmu.analysis.metrics)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import signal

from sea_fmu.analysis import metrics
from sea_fmu.analysis.metrics.noise import noise
from sea_fmu.analysis.metrics.tracking import tracking
from sea_fmu.core.sources import Chirp, Noise, grid

H = 1e-3


def test_tracking_of_a_known_error():
    t = grid(0.0, H, 4000)
    ref = 0.033 * np.sin(2 * np.pi * 2 * t)
    out = ref - 0.001 * np.sign(np.sin(2 * np.pi * 7 * t + 0.1))  # |e| = 1e-3 everywhere
    f = tracking(ref, out)
    assert f.rms_error == pytest.approx(1e-3, rel=1e-12)
    assert f.max_error == pytest.approx(1e-3, rel=1e-12)
    assert f.rms_reference == pytest.approx(0.033 / math.sqrt(2), rel=1e-3)
    assert f.relative_rms == pytest.approx(1e-3 / (0.033 / math.sqrt(2)), rel=1e-3)
    assert f.n_samples == 4000


def test_noise_removes_the_sinusoid_at_the_given_frequency():
    t = grid(0.0, H, 5000)
    n = Noise(std=0.002, seed=5).values(t)
    x = 0.3 + 0.033 * np.sin(2 * np.pi * 2 * t + 0.4) + n
    assert noise(x, t=t, frequency=2.0) == pytest.approx(np.std(n), rel=2e-3)
    assert noise(x + 1.0, reference=np.full_like(x, 1.0), t=t,
                         frequency=2.0) == pytest.approx(np.std(n), rel=2e-3)
    # without a frequency only a line is removed: the sine counts as "noise"
    assert noise(x) > 10 * np.std(n)


def _lstsq_noise(x, A):
    coef, *_ = np.linalg.lstsq(A, x, rcond=None)
    return float(np.std(x - A @ coef))


@pytest.mark.parametrize("n", [4000, 20_000])  # one cached basis, one made afresh
def test_noise_with_the_shared_basis_is_the_least_squares_residual(n):
    """The sinusoid's basis and its solver are made once per time grid and reused: each
    call gives what a fresh least-squares fit gives (1e-12 relative), for a new grid of
    the same length too (a grid of another step), and where the basis is rank-deficient
    (500 Hz sampled at 1 kHz: sin(2 pi f t) is zero at every sample) as ``lstsq`` with
    its cut-off."""
    from sea_fmu.analysis.metrics import noise as noise_module

    rng = np.random.default_rng(3)
    for t0, h, f in [(0.0, H, 2.0), (0.0, H, 2.0), (0.25, H, 2.0), (0.0, 2 * H, 2.0),
                     (0.0, H, 3.0), (0.0, H, 500.0)]:
        t = grid(t0, h, n)
        w = 2 * np.pi * f * t
        A = np.column_stack([np.ones_like(t), np.sin(w), np.cos(w)])
        for _ in range(2):
            x = 0.1 + 0.03 * np.sin(w + rng.uniform(0, 6)) + 1e-3 * rng.standard_normal(n)
            assert noise(x, t=t, frequency=f) == pytest.approx(_lstsq_noise(x, A), rel=1e-12)
    cached = [len(k[1]) // 8 for k in noise_module._BASES]
    assert (n in cached) == (n <= noise_module._CACHED_SAMPLES)
    assert len(noise_module._BASES) <= noise_module._MAX_BASES
    with pytest.raises(metrics.MetricError, match="different lengths"):
        noise(np.ones(10), t=grid(0.0, H, 11), frequency=2.0)


def _chirp_record(f0=0.2, f1=40.0, method="logarithmic", T=20.0, settle=1.0):
    c = Chirp(1.0, f0, f1, T, method, start=0.5)
    t = grid(0.0, H, int(round((T + 0.5 + settle) / H)) + 1)
    return t, c.values(t)


def test_etfe_of_a_known_discrete_filter_is_exact():
    """A record that starts and ends at rest gives Y/U = H(e^{j w h}) to rounding."""
    t, u = _chirp_record()
    b, a = signal.butter(2, 2 * 10.0 * H)        # 10 Hz digital Butterworth, fs = 1 kHz
    y = signal.lfilter(b, a, u)
    est = metrics.frf_estimate(t, u, y, 0.2, 40.0, "etfe")
    _, Hd = signal.freqz(b, a, worN=2 * np.pi * est.f * H)
    np.testing.assert_allclose(est.H, Hd, rtol=1e-6, atol=1e-9)
    f_b, phase, ref = metrics.frf_bandwidth(est.f, est.H, reference_gain=1.0)
    # -3 dB of a digital Butterworth designed at 10 Hz: exactly 10 Hz, phase -90 deg
    assert f_b == pytest.approx(10.0, rel=2e-3)
    assert phase == pytest.approx(-90.0, abs=0.5)


def test_h1_estimate_with_output_noise_and_coherence():
    t, u = _chirp_record(method="linear", T=40.0)
    b, a = signal.butter(1, 2 * 5.0 * H)
    y = signal.lfilter(b, a, u) + Noise(std=0.01, seed=2).values(t)
    est = metrics.frf_estimate(t, u, y, 0.5, 30.0, "h1", nperseg=4096)
    _, Hd = signal.freqz(b, a, worN=2 * np.pi * est.f * H)
    assert np.max(np.abs(est.H - Hd) / np.abs(Hd)) < 0.05
    assert np.median(est.coherence) > 0.95
    f_b, _, _ = metrics.frf_bandwidth(est.f, est.H, reference_gain=1.0)
    assert f_b == pytest.approx(5.0, rel=0.03)


def test_bandwidth_is_not_extrapolated_beyond_the_band():
    f = np.linspace(0.1, 5.0, 50)
    Hf = 1.0 / (1.0 + 1j * f / 12.0)               # first order, corner 12 Hz
    f_b, ph, _ = metrics.frf_bandwidth(f, Hf)
    assert math.isnan(f_b) and math.isnan(ph)


def test_bandwidth_of_a_first_order_lag_by_interpolation():
    f = np.logspace(-1, 2, 300)
    Hf = 1.0 / (1.0 + 1j * f / 12.0)
    f_b, ph, ref = metrics.frf_bandwidth(f, Hf, reference_gain=1.0)
    assert f_b == pytest.approx(12.0, rel=1e-3)
    assert ph == pytest.approx(-45.0, abs=0.2)


def test_frf_needs_excitation_in_the_band():
    t = grid(0.0, H, 2000)
    u = np.sin(2 * np.pi * 2 * t)
    with pytest.raises(metrics.MetricError):
        metrics.frf_estimate(t, u, u, 100.0, 200.0)


def test_rendered_stiffness_of_a_known_line_with_noise():
    phi = 1.38 * np.sin(2 * np.pi * 2 * grid(0, H, 3000))
    tau = 0.002 - 0.0484 * phi + Noise(std=1e-4, seed=1).values(phi)
    fit = metrics.rendered_stiffness(phi, tau)
    assert fit.K == pytest.approx(0.0484, rel=1e-3)
    assert fit.intercept == pytest.approx(0.002, abs=1e-5)
    assert fit.r2 > 0.999


def test_rendered_stiffness_needs_motion():
    with pytest.raises(metrics.MetricError, match="does not vary"):
        metrics.rendered_stiffness(np.zeros(10), np.ones(10))


@pytest.mark.parametrize("zeta, fn, offset", [(0.02, 8.0, 0.0), (0.1, 3.0, 0.3),
                                              (0.3, 7.4, -1.0)])
def test_damping_of_a_known_decaying_sinusoid(zeta, fn, offset):
    t = grid(0.0, H, 4000)
    wn = 2 * np.pi * fn
    wd = wn * math.sqrt(1 - zeta ** 2)
    x = offset + 0.5 * np.exp(-zeta * wn * t) * np.sin(wd * t + 0.7)
    d = metrics.decay(t, x)
    assert d.damping_ratio == pytest.approx(zeta, rel=2e-3)
    assert d.decay_ratio == pytest.approx(math.exp(-2 * math.pi * zeta / math.sqrt(1 - zeta**2)),
                                          rel=5e-3)
    assert d.frequency_hz == pytest.approx(wd / (2 * np.pi), rel=2e-3)
    assert d.n_extrema >= 3


def test_overdamped_response_gives_a_lower_bound_not_a_number():
    t = grid(0.0, H, 2000)
    x = np.exp(-20 * t) - np.exp(-60 * t)          # one hump, no oscillation
    d = metrics.decay(t, x)
    assert math.isnan(d.damping_ratio)
    assert d.damping_ratio_min == pytest.approx(metrics.overshoot_zeta(0.02))
    assert 0.77 < d.damping_ratio_min < 0.79


def test_overshoot_zeta_inverts_the_overshoot_formula():
    for z in (0.05, 0.3, 0.7):
        ratio = math.exp(-math.pi * z / math.sqrt(1 - z * z))
        assert metrics.overshoot_zeta(ratio) == pytest.approx(z, rel=1e-12)


def test_select_window():
    t = grid(0.0, 0.1, 11)
    assert metrics.select(t, 0.3, 0.5).sum() == 3
    assert metrics.select(t).all()


def test_signals_of_different_length_are_rejected():
    with pytest.raises(metrics.MetricError, match="lengths"):
        tracking(np.zeros(3), np.zeros(4))
