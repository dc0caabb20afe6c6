"""The figures of subspace order selection (sysid.subspace.select_order), each recomputed by an
independent route rather than only checked for the order it picks.

* AIC and BIC: for every candidate ``n`` the model is fitted again by ``n4sid(data, n)`` with the
  selection's horizons (the same Hankel factor and SVD, so the same model), and its one-step
  prediction errors are computed here by a plain Kalman-predictor loop, from the initial state
  that minimises ``sum_t ||diag(w) e(t)||^2`` with ``w_i = 1/std(y_i)`` (the module docstring's
  "initial state estimated", weighted as :func:`sysid._lti.output_weights` documents), over the
  whole record by numpy's ``lstsq``. Then ``Lambda = E^T E / N`` and
  ``AIC = N ln det Lambda + 2 d``, ``BIC = N ln det Lambda + d ln N`` with
  ``d = n (nu + 2 ny) [+ ny nu]`` (Ljung 1999, ch. 16). Noisy data keep ``Lambda`` far above
  ``LAMBDA_FLOOR`` (1e-16 of the output variances, relative effect ~1e-14 here).
* The singular-value gap: on noise-free data of order 4 the largest gap
  ``log10(s_n / s_{n+1})`` is at ``n = 4``, and each entry is that ratio of the reported values.
* The normalisation of the singular values by ``sqrt(J)`` (J Hankel rows): the same system on
  records of length N and 2N gives the same values to within a few per cent (1/J would differ by
  a factor sqrt(2)).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from sysid import subspace
from sysid.data import Experiment


def noisy_record(gen, seed, n, nu, ny, N, *, feedthrough=False):
    """A random order-n system, white input, 10 % output noise, and an operating point."""
    rng = np.random.default_rng(seed)
    A, B, C, D, _ = gen.random_system(n, nu, ny, rng, feedthrough=feedthrough)
    u = rng.standard_normal((N, nu))
    y = gen.ref_simulate(A, B, C, D, u)
    y = y + 0.1 * y.std(axis=0) * rng.standard_normal(y.shape)
    return Experiment(u=u + 0.5, y=y + np.arange(1.0, ny + 1.0), dt=1.0)


def one_step_errors(A, B, C, D, K, u, y):
    """One-step prediction errors of x+ = A x + B u + K (y - C x - D u) from the weighted
    least-squares initial state (whole record)."""
    N, n = u.shape[0], A.shape[0]
    F = A - K @ C
    x = np.zeros(n)
    P = np.eye(n)  # F^t: the free response of the predictor state
    r = np.empty_like(y)
    Phi = np.empty((N, y.shape[1], n))
    for t in range(N):
        r[t] = y[t] - C @ x - D @ u[t]
        Phi[t] = C @ P
        x = F @ x + B @ u[t] + K @ (y[t] - D @ u[t])
        P = F @ P
    w = 1.0 / y.std(axis=0)
    x0 = np.linalg.lstsq((w[None, :, None] * Phi).reshape(-1, n), (w * r).reshape(-1), rcond=None)[0]
    return r - Phi @ x0


# the refits of the over-fitted candidates are unstable, and n4sid says so
@pytest.mark.filterwarnings("ignore::sysid.errors.StabilityWarning")
@pytest.mark.parametrize(
    "seed, nu, ny, feedthrough",
    [(7, 1, 2, False), (8, 2, 1, True)],
)
def test_aic_and_bic_match_the_prediction_errors_of_each_candidate(gen, seed, nu, ny, feedthrough):
    N = 2000
    exp = noisy_record(gen, seed, 3, nu, ny, N, feedthrough=feedthrough)
    sel = subspace.select_order(exp, orders=[1, 2, 3, 4, 5], feedthrough=feedthrough)
    u = exp.u - exp.u.mean(axis=0)  # offset="mean": deviations from the operating point
    y = exp.y - exp.y.mean(axis=0)
    for k, n in enumerate(sel.orders):
        m = subspace.n4sid(exp, n, horizon=sel.horizon, feedthrough=feedthrough)
        A, B, C, D = (np.asarray(getattr(m.sys, name)) for name in "ABCD")
        e = one_step_errors(A, B, C, D, m.K, u, y)
        ld = np.linalg.slogdet(e.T @ e / N)[1]
        d = n * (nu + 2 * ny) + (ny * nu if feedthrough else 0)
        # measured: agreement to 4e-11 absolute (criteria of order -1e4); the smallest change of a
        # formula (d without the K parameters, n ny fewer, at n = 1 with ny = 1) moves AIC by 2
        assert sel.aic[k] == pytest.approx(N * ld + 2 * d, abs=1e-4)
        assert sel.bic[k] == pytest.approx(N * ld + d * math.log(N), abs=1e-4)


def noise_free_record(gen, N):
    rng = np.random.default_rng(11)
    A, B, C, D, _ = gen.random_system(4, 1, 2, rng)
    u = rng.standard_normal((N, 1))
    return Experiment(u=u, y=gen.ref_simulate(A, B, C, D, u), dt=1.0)


@pytest.mark.parametrize("weighting", subspace.WEIGHTINGS)
def test_gap_figure_on_noise_free_data_of_order_four(gen, weighting):
    exp = noise_free_record(gen, 2000)
    with np.errstate(over="ignore", invalid="ignore"):  # over-fitted unstable candidates overflow
        sel = subspace.select_order(exp, orders=range(1, 8), weighting=weighting, horizon=(6, 7), offset="none")
    assert sel.gap_order == 4  # measured: 4 (gap 13.0 moesp/n4sid, 7.2 cva; the others below 1.2)
    sv = sel.singular_values
    expected = [math.log10(sv[n - 1] / sv[n]) for n in sel.orders]
    np.testing.assert_allclose(sel.gap, expected, rtol=1e-12)  # measured: identical


@pytest.mark.parametrize("weighting", ["moesp", "n4sid"])
def test_singular_values_do_not_scale_with_the_record_length(gen, weighting):
    # O_f W2 has J columns of data; divided by sqrt(J), its singular values estimate those of a
    # covariance-like limit and do not depend on N (cva's canonical correlations are not scaled)
    sv = []
    for N in (2000, 4000):
        exp = noise_free_record(gen, N)
        with np.errstate(over="ignore", invalid="ignore"):
            sel = subspace.select_order(exp, orders=[4], weighting=weighting, horizon=(6, 7), offset="none")
        sv.append(sel.singular_values[:4])
    # measured: ratios 0.997 .. 1.004 (1/J instead of 1/sqrt(J): 0.707)
    np.testing.assert_allclose(sv[1] / sv[0], 1.0, atol=0.1)
