"""Excitation signals: the m-sequence laws, crest factors, bands, levels and reproducibility."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sysid import signals
from sysid.errors import OptionError


@pytest.mark.parametrize("order", [2, 3, 4, 5, 7, 10, 11, 13, 16])
def test_mseq_period_balance_autocorrelation(order):
    P = 2**order - 1
    s = signals.mseq(order)
    assert s.shape == (P,)
    # balance: 2**(n-1) ones and one fewer zero per period (Golomb's first postulate)
    assert int(s.sum()) == 2 ** (order - 1)
    # two-valued periodic autocorrelation of the +/-1 sequence: 1 at lag 0, -1/P elsewhere
    x = 2.0 * s - 1.0
    r = np.fft.ifft(np.abs(np.fft.fft(x)) ** 2).real / P
    np.testing.assert_allclose(r[0], 1.0, atol=1e-12)
    np.testing.assert_allclose(r[1:], -1.0 / P, atol=1e-12)


@pytest.mark.parametrize("order", [5, 9, 12])
def test_mseq_has_exact_period(order):
    P = 2**order - 1
    x = signals.prbs(3 * P, order=order)[:, 0]
    np.testing.assert_array_equal(x[:P], x[P : 2 * P])
    # no shorter period: the sequence differs from every proper shift of itself
    for d in [q for q in range(1, P) if P % q == 0]:
        assert not np.array_equal(x[:P], np.roll(x[:P], d))


def test_primitive_polynomials_are_distinct_and_primitive():
    polys = signals.primitive_polynomials(10, 4)
    assert len(set(polys)) == 4
    for p in polys:
        s = signals.mseq(10, poly=p)
        assert int(s.sum()) == 512


def test_prbs_levels_clock_and_default_order():
    x = signals.prbs(1000, 1, clock=4, levels=(2.0, 5.0))
    assert set(np.unique(x)) == {2.0, 5.0}
    # the level changes only on clock edges
    edges = np.flatnonzero(np.diff(x[:, 0])) + 1
    assert np.all(edges % 4 == 0)
    # default register: the shortest whose period covers the record (ceil(1000/4) = 250 bits ->
    # n = 8, P = 255): the bits are the first 250 of the order-8 m-sequence, high level for a 1
    bits = x[::4, 0]
    np.testing.assert_array_equal((bits == 5.0).astype(int), signals.mseq(8)[:250])


def test_prbs_band_is_idinput_clock():
    np.testing.assert_array_equal(signals.prbs(300, band=(0, 0.25)), signals.prbs(300, clock=4))


def test_prbs_shifted_channels_uncorrelated_over_a_period():
    order = 9
    P = 2**order - 1
    x = signals.prbs(P, 3, order=order, channels="shifted")
    c = x.T @ x / P
    # off-diagonal periodic cross-correlation of shifted m-sequences is -1/P
    np.testing.assert_allclose(c[~np.eye(3, dtype=bool)], -1.0 / P, atol=1e-12)
    # channel j is channel 0 delayed by j floor(P / nu) bits (as documented), not by any shift
    for j in (1, 2):
        np.testing.assert_array_equal(x[:, j], np.roll(x[:, 0], j * (P // 3)))


def test_prbs_independent_channels_reproducible_and_distinct():
    a = signals.prbs(2000, 3, channels="independent", seed=4)
    b = signals.prbs(2000, 3, channels="independent", seed=4)
    np.testing.assert_array_equal(a, b)
    assert np.max(np.abs(np.corrcoef(a.T)[np.triu_indices(3, 1)])) < 0.1


@pytest.mark.parametrize("phase", ["schroeder", "min-crest"])
def test_multisine_32_tones_flat_spectrum(phase):
    N = 4096
    x = signals.multisine(N, 1, band=(0.0, 0.5), n_tones=32, phase=phase)[:, 0]
    X = np.abs(np.fft.rfft(x))
    lines = np.flatnonzero(X > 1e-8 * X.max())
    assert lines.size == 32
    # flat amplitude spectrum over the excited lines, nothing outside the band
    np.testing.assert_allclose(X[lines], X[lines][0], rtol=1e-9)
    assert lines.max() <= N // 4  # 0.5 of Nyquist


def test_multisine_crest_factor():
    # the issue asks for a crest factor below 1.8 for a 32-tone multisine (min-crest, the default);
    # Schroeder's phases alone reach about 1.73 on consecutive lines, 1.9 on a spread grid
    for N, band in [(1024, (0, 0.5)), (4096, (0, 1)), (1000, (0.1, 0.3)), (2000, (0, 0.05))]:
        x = signals.multisine(N, 1, band=band, n_tones=32)
        assert signals.crest_factor(x)[0] < 1.8, (N, band)


def test_multisine_zippered_channels_are_orthogonal_and_periodic():
    x = signals.multisine(2048, 2, band=(0, 0.4), periods=2)
    np.testing.assert_allclose(x[:1024], x[1024:], atol=1e-12)
    X = np.abs(np.fft.rfft(x[:1024], axis=0)) > 1e-8
    assert not np.any(X[:, 0] & X[:, 1])
    np.testing.assert_allclose(np.max(np.abs(x), axis=0), 1.0)


def test_gaussian_respects_band_and_std():
    x = signals.gaussian(8192, 2, band=(0.1, 0.3), std=2.0, seed=1)
    np.testing.assert_allclose(x.std(axis=0), 2.0, rtol=1e-12)
    f = np.fft.rfftfreq(8192) * 2
    X = np.abs(np.fft.rfft(x, axis=0))
    outside = (f < 0.1) | (f > 0.3)
    assert X[outside].max() < 1e-9 * X.max()


def test_rbs_switching_probability():
    x = signals.rbs(200_000, 1, p_switch=0.2, seed=0)[:, 0]
    p = np.mean(np.diff(x) != 0)
    # binomial standard error sqrt(0.2*0.8/2e5) = 9e-4: 5 sigma
    assert abs(p - 0.2) < 5e-3
    assert set(np.unique(x)) == {-1.0, 1.0}


def test_steps_levels_and_holds():
    x = signals.steps(5000, 1, levels=(1.0, 3.0), hold=(20, 40), seed=2)[:, 0]
    assert x.min() >= 1.0 and x.max() <= 3.0
    change = np.flatnonzero(np.diff(x)) + 1
    holds = np.diff(np.concatenate([[0], change]))
    assert holds.min() >= 20 and holds.max() <= 40


def test_sine_and_chirp():
    dt = 0.001
    x = signals.sine(1000, dt, 50.0, amplitudes=2.0)[:, 0]
    X = np.abs(np.fft.rfft(x))
    assert np.argmax(X) == 50  # 50 Hz on a 1 s record: DFT bin 50
    c = signals.chirp(10000, dt, 1.0, 100.0)[:, 0]
    assert abs(c).max() <= 1.0 + 1e-12
    # the linear sweep in closed form: sin(2 pi (f0 t + (f1 - f0) t^2 / (2 T))), T the last sample
    t = dt * np.arange(10000)
    T = t[-1]
    ref = np.sin(2 * np.pi * (1.0 * t + (100.0 - 1.0) * t**2 / (2 * T)))
    np.testing.assert_allclose(c, ref, atol=1e-9)
    c2 = signals.chirp(10000, dt, 1.0, 100.0, amplitude=0.5, offset=3.0)[:, 0]
    np.testing.assert_allclose(c2, 3.0 + 0.5 * ref, atol=1e-9)
    # instantaneous frequency rises: more zero crossings in the last tenth than in the first
    zc = lambda s: np.count_nonzero(np.diff(np.sign(s)))  # noqa: E731
    assert zc(c[-1000:]) > 5 * zc(c[:1000])


@settings(max_examples=25, deadline=None)
@given(
    kind=st.sampled_from(["prbs", "rbs", "gaussian", "steps", "multisine"]),
    N=st.integers(64, 3000),
    nu=st.integers(1, 3),
    seed=st.integers(0, 2**31),
)
def test_every_signal_is_time_first_and_reproducible(kind, N, nu, seed):
    fn = getattr(signals, kind)
    kw = {"seed": seed} if kind != "prbs" else {"channels": "independent", "seed": seed}
    if kind == "multisine":
        kw["band"] = (0.0, 1.0)
    a, b = fn(N, nu, **kw), fn(N, nu, **kw)
    assert a.shape == (N, nu) and a.dtype == np.float64
    np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda: signals.prbs(1), "N=1"),
        (lambda: signals.prbs(100, clock=0), "clock"),
        (lambda: signals.prbs(100, levels=(1, 1)), "low < high"),
        (lambda: signals.prbs(100, channels="weird"), "channels"),
        (lambda: signals.multisine(100, band=(0.5, 0.2)), "band"),
        (lambda: signals.multisine(100, n_tones=100, band=(0, 0.1)), "do not fit"),
        (lambda: signals.multisine(100, periods=3), "periods"),
        (lambda: signals.sine(100, 0.01, 60.0), "Nyquist"),
        (lambda: signals.chirp(100, 0.01, 0.0, 10.0, method="logarithmic"), "f0 > 0"),
        (lambda: signals.rbs(100, p_switch=0.0), "p_switch"),
        (lambda: signals.steps(100, hold=(5, 2)), "hold"),
        (lambda: signals.gaussian(100, seed=-1), "seed"),
        (lambda: signals.primitive_polynomials(40), "2..32"),
    ],
)
def test_bad_signal_options(call, match):
    with pytest.raises(OptionError, match=match):
        call()
