"""Chi-square bands, NEES/NIS and the whiteness test."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from numpy.testing import assert_allclose

from estimators.consistency import (
    WARN_LEVEL,
    autocorrelation_time,
    chi2_band,
    from_statistic,
    nees,
    nees_test,
    nis,
    nis_test,
    warn_if_inconsistent,
    whiteness_test,
)
from sysid.errors import ConsistencyWarning, DataError, DimensionError, OptionError


def test_chi2_band_matches_the_closed_form_for_two_degrees_of_freedom():
    # chi-square with 2 degrees of freedom is exponential with mean 2: its p-quantile is
    # -2 ln(1 - p), an independent closed form
    lo, hi = chi2_band(2, level=0.95)
    assert lo == pytest.approx(-2 * math.log(0.975), rel=1e-12)
    assert hi == pytest.approx(-2 * math.log(0.025), rel=1e-12)
    # printed chi-square tables (one degree of freedom, four digits): the 0.025 and 0.975 points
    # are 0.000982 and 5.024
    lo1, hi1 = chi2_band(1)
    assert lo1 == pytest.approx(0.000982, rel=1e-3) and hi1 == pytest.approx(5.024, rel=1e-3)


def test_time_averaged_band_covers_the_mean_of_independent_statistics():
    rng = np.random.default_rng(0)
    dof, N, trials = 3, 50, 20000
    means = rng.chisquare(dof, size=(trials, N)).mean(axis=1)
    lo, hi = chi2_band(dof, level=0.95, n_samples=N)
    inside = np.mean((means >= lo) & (means <= hi))
    # 0.95 expected; the binomial standard deviation over 20000 trials is 0.0015, so +-0.006 is 4 sigma
    assert abs(inside - 0.95) < 0.006
    # the band narrows like 1/sqrt(N) around the mean dof
    lo2, hi2 = chi2_band(dof, level=0.95, n_samples=4 * N)
    assert (hi2 - lo2) == pytest.approx((hi - lo) / 2, rel=0.02)
    assert lo < dof < hi


def test_nis_and_nees_are_the_quadratic_forms():
    rng = np.random.default_rng(1)
    N, n = 200, 3
    M = rng.normal(size=(N, n, n))
    S = M @ np.transpose(M, (0, 2, 1)) + 0.1 * np.eye(n)
    e = rng.normal(size=(N, n))
    ref = np.array([e[k] @ np.linalg.inv(S[k]) @ e[k] for k in range(N)])
    # a Cholesky solve against an explicit inverse: rounding times the condition number (< 1e4)
    assert_allclose(nis(e, S), ref, rtol=1e-10)
    xt = rng.normal(size=(N, n))
    assert_allclose(nees(xt, xt - e, S), ref, rtol=1e-10)
    # one covariance for all samples, given as a matrix or as a broadcast stack
    S0 = S[0]
    one = nis(e, S0)
    assert_allclose(one, np.einsum("ij,jk,ik->i", e, np.linalg.inv(S0), e), rtol=1e-10)
    assert np.array_equal(one, nis(e, np.broadcast_to(S0, (N, n, n))))


def test_exact_gaussian_errors_pass_both_tests():
    rng = np.random.default_rng(2)
    N, n = 5000, 2
    L = np.array([[1.0, 0.0], [0.6, 0.4]])
    S = L @ L.T
    e = rng.normal(size=(N, n)) @ L.T
    t = nis_test(e, S)
    assert t.passed and t.dof == 2 and t.N == N
    # per-sample fraction: 0.95 expected, binomial standard deviation 0.003 over 5000 samples
    assert abs(t.fraction_inside - 0.95) < 0.012
    s = t.summary()
    assert s["band"][0] < 2 < s["band"][1] and s["passed"] is True
    # errors 20 % too large fail the time-averaged test (mean NIS 2.88, band about 2 +- 0.08)
    assert not nis_test(1.2 * e, S).passed
    ne = nees_test(np.zeros((N, n)), e, S)
    assert ne.name == "NEES" and ne.passed


def _ar1(phi: float, shape: tuple[int, int], rng: np.random.Generator) -> np.ndarray:
    """Unit-variance AR(1) sequences along axis 0."""
    w = rng.normal(size=shape) * math.sqrt(1 - phi**2)
    x = np.empty(shape)
    x[0] = rng.normal(size=shape[1:])
    for k in range(1, shape[0]):
        x[k] = phi * x[k - 1] + w[k]
    return x


def test_autocorrelation_time_of_an_ar1_sequence():
    rng = np.random.default_rng(5)
    # tau = (1 + phi) / (1 - phi) for AR(1); the estimate's relative standard error is about
    # sqrt(2 (2 M + 1) / N) with M ~ 10 lags summed: 5 % at N = 20000, so 15 % is 3 sigma
    for phi in (0.5, 0.9):
        x = _ar1(phi, (20000, 1), rng)[:, 0]
        assert autocorrelation_time(x) == pytest.approx((1 + phi) / (1 - phi), rel=0.15)
    assert autocorrelation_time(rng.normal(size=20000)) == pytest.approx(1.0, abs=0.1)
    assert autocorrelation_time(np.ones(10)) == 1.0


def test_nees_band_accounts_for_correlated_errors():
    """Consistent but time-correlated errors (as a filter's are): the effective-sample band accepts
    about 95 % of records, the band for independent samples far fewer."""
    rng = np.random.default_rng(6)
    trials, N, n = 300, 1000, 2
    ok = naive = 0
    for _ in range(trials):
        e = _ar1(0.9, (N, n), rng)  # each component N(0, 1): NEES with P = I is chi2_2 per sample
        t = nees_test(np.zeros((N, n)), e, np.eye(n))
        ok += t.passed
        naive += from_statistic("NEES", t.statistic, n).passed
        assert t.effective_samples < N / 5
    # the effective-sample chi-square is an approximation of the correlated mean's law; with 300
    # records the binomial standard deviation of the acceptance rate is 0.013: accept 0.95 +- 0.05
    assert abs(ok / trials - 0.95) < 0.05
    assert naive / trials < 0.6


def test_warning_only_when_far_outside():
    rng = np.random.default_rng(3)
    stat = rng.chisquare(2, size=1000)
    with warnings.catch_warnings():
        warnings.simplefilter("error", ConsistencyWarning)
        assert warn_if_inconsistent(from_statistic("NIS", stat, 2)) is False
    big = from_statistic("NIS", 3 * stat, 2)
    with pytest.warns(ConsistencyWarning, match="overconfident or diverging") as rec:
        assert warn_if_inconsistent(big, what="the test filter") is True
    msg = str(rec[0].message)
    assert msg.startswith("the test filter: time-averaged NIS") and f"{100 * WARN_LEVEL:g} % band" in msg
    # the size of the errors against the covariance: sqrt(mean NIS / dof), about sqrt(3)
    assert f"{math.sqrt(big.mean / 2):.3g}x larger" in msg
    with pytest.warns(ConsistencyWarning, match="pessimistic"):
        warn_if_inconsistent(from_statistic("NIS", stat / 4, 2))


def test_whiteness_accepts_white_and_rejects_correlated_innovations():
    rng = np.random.default_rng(4)
    N = 4000
    w = rng.normal(size=(N, 2))
    ok = whiteness_test(w)
    assert (
        ok.passed and ok.acf.shape == (25, 2) and ok.bound == pytest.approx(1.959964 / math.sqrt(N), rel=1e-6)
    )
    # about 5 % of white-noise autocorrelations fall outside the 95 % bound
    assert np.all(ok.fraction_outside <= 0.2)
    ar = np.empty(N)
    ar[0] = w[0, 0]
    for k in range(1, N):
        ar[k] = 0.3 * ar[k - 1] + w[k, 0]
    bad = whiteness_test(np.column_stack([ar, w[:, 1]]))
    assert not bad.passed
    # the lag-1 autocorrelation of an AR(1) process is its coefficient (standard error 1/sqrt(N) = 0.016)
    assert bad.acf[0, 0] == pytest.approx(0.3, abs=0.05)
    assert bad.p_value[0] < 1e-10 and bad.p_value[1] > 0.01
    # normalising by S makes correlated channels comparable: y = L w has correlated channels
    Lm = np.array([[2.0, 0.0], [1.5, 0.5]])
    y = w @ Lm.T
    assert whiteness_test(y, Lm @ Lm.T).passed
    assert whiteness_test(y, Lm @ Lm.T).whitened


@pytest.mark.parametrize(
    "fn, args, kwargs, exc, match",
    [
        (nis, (np.ones((5, 2)), np.eye(3)), {}, DimensionError, r"S has shape \(3, 3\)"),
        (nis, (np.ones((5, 2)), -np.eye(2)), {}, DataError, "not positive definite"),
        (nis, (np.full((5, 1), np.nan), np.eye(1)), {}, DataError, "non-finite"),
        (
            nees,
            (np.ones((5, 2)), np.ones((4, 2)), np.eye(2)),
            {},
            DimensionError,
            "5 samples but x_est has 4",
        ),
        (nees, (np.ones((5, 3)), np.ones((5, 2)), np.eye(2)), {}, DimensionError, r"should be \(N, 2\)"),
        (nis_test, (np.ones((5, 1)), np.eye(1)), {"level": 0.0}, OptionError, "level"),
        (chi2_band, (0,), {}, OptionError, "dof"),
        (chi2_band, (2,), {"n_samples": 0}, OptionError, "n_samples"),
        (whiteness_test, (np.ones((5, 1)),), {}, DataError, "at least 8"),
        (whiteness_test, (np.ones((50, 1)),), {"lags": 50}, OptionError, "lags"),
        (whiteness_test, (np.ones((50, 1)), -np.eye(1)), {}, DataError, "not positive definite"),
    ],
)
def test_bad_input_is_refused(fn, args, kwargs, exc, match):
    with pytest.raises(exc, match=match):
        fn(*args, **kwargs)


def test_a_channel_first_whiteness_record_is_named():
    with pytest.raises(DataError, match=r"at least 8 samples, got 2; .* shape \(2, 100\) look channel-first"):
        whiteness_test(np.zeros((2, 100)))
    with pytest.raises(DataError, match=r"at least 8 samples, got 3$"):
        whiteness_test(np.zeros((3, 2)))


def _reject_rate(N: int, ny: int, L: int, reps: int, seed: int) -> float:
    rng = np.random.default_rng(seed)
    return float(np.mean([not whiteness_test(rng.standard_normal((N, ny)), lags=L).passed for _ in range(reps)]))


def test_whiteness_test_has_its_nominal_size_on_short_records():
    """White noise is rejected about as often as the 5 % level says, down to 50 samples.

    Ljung-Box's N (N + 2) / (N - j) weights correct the variance (N - j) / N^2 of the sample
    autocorrelation normalised by the record's power. With each lag normalised by its own
    overlap the variance is 1 / (N - j), the correction counts twice: the earlier code rejected
    white noise in 20 % of 50-sample records, 14 % at 200, and 23.5 % family-wise for four
    channels at 200. Measured now (Ljung-Box's chi-square approximation is a little liberal when
    the lags are a large share of the record, more so in the Bonferroni tail of four channels):
    6.4 % at N = 50 (12 lags), 6.9 % at 200 (25 lags), family-wise 9.2 % for four channels at 200
    and 6.2 % at 1000.
    """
    assert 0.03 <= _reject_rate(50, 1, 12, 2000, 0) <= 0.085
    assert 0.03 <= _reject_rate(200, 1, 25, 1500, 1) <= 0.09
    assert 0.02 <= _reject_rate(200, 4, 25, 1000, 2) <= 0.12  # family-wise, Bonferroni over channels
    assert 0.02 <= _reject_rate(1000, 4, 25, 600, 3) <= 0.09


def test_ljung_box_statistic_and_p_value_by_hand():
    """Q = N (N + 2) sum_j r_j^2 / (N - j) with r_j the sample autocorrelation (np.correlate), p = chi2.sf(Q, L)."""
    import scipy.stats

    rng = np.random.default_rng(11)
    w = rng.standard_normal(60)
    w[1:] += 0.4 * w[:-1]  # correlated: a p-value well inside (0, 1)
    L, N = 8, w.size
    full = np.correlate(w, w, "full")[N - 1:]  # sum_k w_k w_{k+j}, j = 0, 1, ...
    r = full[1 : L + 1] / full[0]
    Q = N * (N + 2) * np.sum(r**2 / (N - np.arange(1, L + 1)))
    t = whiteness_test(w[:, None], lags=L)
    assert_allclose(t.acf[:, 0], r, rtol=1e-12)
    assert t.ljung_box[0] == pytest.approx(Q, rel=1e-12)
    assert t.p_value[0] == pytest.approx(scipy.stats.chi2.sf(Q, L), rel=1e-10)
    assert 1e-6 < t.p_value[0] < 0.05  # measured 1.3e-4


def test_whitening_by_a_constant_covariance_equals_the_per_sample_path():
    rng = np.random.default_rng(5)
    S = np.array([[2.0, 0.7, 0.1], [0.7, 1.0, -0.3], [0.1, -0.3, 0.5]])
    e = rng.standard_normal((120, 3)) @ np.linalg.cholesky(S).T
    a = whiteness_test(e, S)
    b = whiteness_test(e, np.repeat(S[None], 120, axis=0))
    assert_allclose(a.acf, b.acf, rtol=1e-12, atol=1e-15)
    # and it is the whitening L^-1 e (S = L L^T), not some other square root
    w = np.linalg.solve(np.linalg.cholesky(S), e.T).T
    assert_allclose(a.acf, whiteness_test(w).acf, rtol=1e-12, atol=1e-15)


def test_nis_and_nees_bands_are_the_two_sided_chi2_quantiles():
    import scipy.stats

    rng = np.random.default_rng(2)
    N, n = 400, 3
    e = rng.standard_normal((N, n))
    t = nis_test(e, np.eye(n))
    assert t.band == pytest.approx(chi2_band(n, level=0.95, n_samples=N), rel=1e-12)
    assert t.band[0] == pytest.approx(scipy.stats.chi2.ppf(0.025, n * N) / N, rel=1e-12)
    x = np.cumsum(0.1 * rng.standard_normal((N, n)), axis=0)  # correlated errors: fewer effective samples
    k = nees_test(x, np.zeros((N, n)), np.eye(n))
    ne = k.effective_samples
    assert ne < N / 5
    assert k.band == pytest.approx((scipy.stats.chi2.ppf(0.025, n * ne) / ne, scipy.stats.chi2.isf(0.025, n * ne) / ne),
                                   rel=1e-12)  # fmt: skip


def test_autocorrelation_time_against_a_direct_geyer_sum():
    """Geyer's initial positive sequence from np.correlate (linear, not circular, autocovariance)."""
    rng = np.random.default_rng(7)
    x = np.empty(100)
    x[0] = rng.standard_normal()
    for k in range(1, 100):
        x[k] = 0.95 * x[k - 1] + rng.standard_normal()
    d = x - x.mean()
    rho = np.correlate(d, d, "full")[99:] / np.dot(d, d)
    tau = -1.0
    for m in range(50):
        g = rho[2 * m] + rho[2 * m + 1]
        if g <= 0:
            break
        tau += 2 * g
    assert autocorrelation_time(x) == pytest.approx(tau, rel=1e-12)


def test_stationary_covariance_of_a_non_normal_model():
    """P = A P A^T + Q, from vec(P) = (I - A (x) A)^-1 vec(Q): the transposed equation differs for non-normal A."""
    from estimators.kalman import LinearGaussianModel, stationary_covariance

    A = np.array([[0.9, 1.0], [0.0, 0.5]])
    Q = np.array([[0.2, 0.05], [0.05, 0.1]])
    m = LinearGaussianModel(A=A, B=np.zeros((2, 0)), C=np.eye(2), Q=Q, R=np.eye(2), dt=1.0)
    P_ref = np.linalg.solve(np.eye(4) - np.kron(A, A), Q.ravel()).reshape(2, 2)
    assert_allclose(stationary_covariance(m), P_ref, rtol=1e-10)
