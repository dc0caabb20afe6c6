"""Uncertainty figures of the curve fits against independent references, formula by formula.

The fit tests elsewhere check that parameters are recovered and that intervals cover the truth; a
mutation-testing round showed that several single-factor changes of the uncertainty formulas pass
those tests. Each test here pins one formula to a reference computed without the library:

- the robust-loss sandwich with every IRLS weight equal to 1 is the HC1 covariance
  ``(X'X)^-1 X' diag(r^2) X (X'X)^-1 n/(n-k)`` (MacKinnon & White, J. Econometrics 29, 1985);
- the IRLS weights are ``rho'(z)`` of scipy's losses, ``rho`` as in the scipy documentation
  (itself checked against the cost scipy reports) and differentiated numerically;
- a residual bootstrap of a linear model with an intercept reproduces the exact OLS standard
  deviation ``sqrt(diag(rss/(n-k) (X'X)^-1))``, and its 95 % percentile interval is ~ +-1.96 std;
- the analytic Stribeck Jacobian equals central differences of the model at ``delta != 1``;
- the leakage covariance uses ``rss/(n-k)``, the monotone constraint keeps ``dQ/dp >= 0``,
  and a friction fit refuses ``n = k`` points.

Every data set has a fixed seed; the bootstrap tests use a few thousand replicates (Monte Carlo
error of a std ~ 1/sqrt(2 B) ~ 1.3 %) and run in about a second.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.optimize

from sysid.curves import AsymmetricStribeck, Stribeck, fit_friction, fit_leakage
from sysid.curves.nls import _irls_weights, _jac_asym, _jac_stribeck, _psi_prime
from sysid.errors import IdentificationError


def _cv_design(levels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Velocities of both signs at ``levels`` and the Coulomb-viscous regressors ``[1, w, sign w]``."""
    w = np.concatenate([-levels[::-1], levels])
    return w, np.column_stack([np.ones_like(w), w, np.sign(w)])


def _ols_std(X: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Exact OLS standard deviations ``sqrt(diag(rss/(n-k) (X'X)^-1))``."""
    c, *_ = np.linalg.lstsq(X, y, rcond=None)
    r = y - X @ c
    n, k = X.shape
    return np.sqrt(np.diag(float(r @ r) / (n - k) * np.linalg.inv(X.T @ X)))


# --------------------------------------------------------------------------------------------------
# robust losses
# --------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("loss", ["huber", "cauchy", "soft_l1"])
def test_robust_sandwich_with_unit_weights_is_hc1(loss):
    # heteroscedastic noise (sigma grows with |w|), so the HC1 sandwich differs from sigma^2 (X'X)^-1
    # (measured std ratios 1.00, 0.73, 0.71); the n/(n-k) factor is 12/9, 15 % in std
    w, X = _cv_design(np.array([0.2, 0.5, 0.9, 1.4, 2.0, 3.0]))
    rng = np.random.default_rng(21)
    y = X @ [3.0, 40.0, 60.0] + rng.normal(0.0, 0.2 + 0.5 * np.abs(w))
    # f_scale 1e4 N m against residuals below 1.9 N m: z < 4e-8, every weight is 1 to 4e-8 (huber: exactly 1)
    fit = fit_friction(w, y, model="coulomb-viscous", loss=loss, f_scale=1e4)
    c, *_ = np.linalg.lstsq(X, y, rcond=None)
    r = y - X @ c
    n, k = X.shape
    bread = np.linalg.inv(X.T @ X)
    hc1 = bread @ (X.T * r**2) @ X @ bread * n / (n - k)
    # measured: the fit's covariance equals HC1 to 4e-15 (huber) / 4e-8 (cauchy, soft_l1: the weights'
    # 1 - z) relative; without the n/dof factor it would be 25 % low
    np.testing.assert_allclose(fit.covariance, hc1, rtol=1e-5, atol=1e-12 * np.abs(hc1).max())
    # and it is not the homoscedastic covariance (so this test does see the meat)
    assert not np.allclose(np.sqrt(np.diag(hc1)), _ols_std(X, y), rtol=0.05)


def _rho_scipy_docs(loss: str, z: np.ndarray) -> np.ndarray:
    """``rho(z)`` of :func:`scipy.optimize.least_squares` as its documentation states it."""
    if loss == "huber":
        return np.where(z <= 1.0, z, 2.0 * np.sqrt(z) - 1.0)
    if loss == "soft_l1":
        return 2.0 * (np.sqrt(1.0 + z) - 1.0)
    if loss == "cauchy":
        return np.log1p(z)
    return np.arctan(z)


@pytest.mark.parametrize("loss", ["huber", "cauchy", "soft_l1", "arctan"])
def test_irls_weights_are_the_derivative_of_scipys_loss(loss):
    f_scale = 0.7
    # first: the documented rho is the one scipy minimises (cost = 1/2 sum f^2 rho(r^2/f^2))
    t = np.linspace(-2.0, 2.0, 9)
    y = 0.3 + 1.1 * t + np.array([0.1, -0.2, 3.0, 0.05, -0.1, 0.2, -2.5, 0.0, 0.15])
    res = scipy.optimize.least_squares(lambda x: x[0] + x[1] * t - y, [0.0, 0.0], loss=loss, f_scale=f_scale)
    z_fit = (res.fun / f_scale) ** 2
    assert res.cost == pytest.approx(0.5 * f_scale**2 * np.sum(_rho_scipy_docs(loss, z_fit)), rel=1e-12)
    # then the weights: rho'(z) by central differences (step 1e-6 of z; error ~1e-11), at residuals
    # from 0.05 to 20 scales (z from 0.0025 to 400), away from huber's kink at z = 1
    r = f_scale * np.array([-20.0, -4.0, -1.7, -0.6, -0.05, 0.3, 0.8, 1.3, 3.0, 9.0])
    z = (r / f_scale) ** 2
    h = 1e-6 * np.maximum(z, 1.0)
    want = (_rho_scipy_docs(loss, z + h) - _rho_scipy_docs(loss, z - h)) / (2 * h)
    # measured agreement 1e-10..3e-8 (arctan); a weight 1/z for huber or 1/sqrt(1+z) for cauchy is off by 1.3x-20x
    np.testing.assert_allclose(_irls_weights(r, loss, f_scale), want, rtol=1e-6)


@pytest.mark.parametrize("loss", ["soft_l1", "huber", "cauchy", "arctan"])
def test_psi_prime_is_the_derivative_of_the_influence_function(loss):
    """The sandwich's bread ``psi'(r)``: central differences of the influence ``psi(r) = w(r) r``, with
    the IRLS weights ``w`` checked against scipy's loss above, at residuals from 0.05 to 20 scales,
    away from huber's kink."""
    f_scale = 0.7
    r = f_scale * np.array([-20.0, -4.0, -1.7, -0.6, -0.05, 0.3, 0.8, 1.3, 3.0, 9.0])
    h = 1e-6 * f_scale
    want = ((r + h) * _irls_weights(r + h, loss, f_scale) - (r - h) * _irls_weights(r - h, loss, f_scale)) / (2 * h)
    # the IRLS weight psi/r in place of psi' (the defect this guards) differs by 3 % to 400x beyond 0.3 scales
    # (huber: w = f/|r| against psi' = 0 beyond its scale)
    np.testing.assert_allclose(_psi_prime(r, loss, f_scale), want, rtol=1e-7, atol=1e-9)


# --------------------------------------------------------------------------------------------------
# bootstrap
# --------------------------------------------------------------------------------------------------
def test_friction_bootstrap_matches_exact_ols_std():
    # n = 8 points, k = 3: the sqrt(n/dof) inflation of the resampled residuals is 26 % in std.
    # The model has an intercept (M_off), so the residuals are centred and the bootstrap variance
    # of this linear model is exactly rss/(n-k) (X'X)^-1 up to the Monte Carlo error (~1.3 %)
    w, X = _cv_design(np.array([0.3, 0.8, 1.5, 2.5]))
    y = X @ [3.0, 40.0, 60.0] + np.random.default_rng(7).normal(0.0, 0.5, w.size)
    fit = fit_friction(w, y, model="coulomb-viscous", ci="bootstrap", n_boot=3000, seed=1)
    assert fit.ci_method == "bootstrap" and fit.free == ("M_off", "f_V", "M_C")
    boot = np.array([fit.std[k] for k in fit.free])
    # measured ratios 1.00-1.02 (without the inflation: ~0.80)
    np.testing.assert_allclose(boot / _ols_std(X, y), 1.0, atol=0.05)
    # percentile 2.5/97.5 interval of a near-normal bootstrap distribution: +-1.96 std (measured
    # ratios 0.98-1.00; a 5/95 interval would give ~0.84)
    half = np.array([(fit.ci95[k][1] - fit.ci95[k][0]) / 2 for k in fit.free])
    np.testing.assert_allclose(half / (1.96 * boot), 1.0, atol=0.06)


def test_leakage_bootstrap_matches_exact_ols_std():
    # Q = q0 + q1 p with n = 8, k = 2 (inflation sqrt(8/6): 15 % in std); intercept q0 -> exact reference
    n = 8
    p = np.linspace(-9e6, 9e6, n)
    X = np.column_stack([np.ones(n), p])
    q = X @ [1e-6, 2e-12] + np.random.default_rng(3).normal(0.0, 2.5e-7, n)
    fit = fit_leakage(p, q, model="poly", degree=1, odd=False, zero_at_zero=False, ci="bootstrap", n_boot=4000)
    assert fit.free == ("q0", "q1")
    boot = np.array([fit.std[k] for k in fit.free])
    # measured ratios 0.99-1.01 (without the inflation: ~0.86)
    np.testing.assert_allclose(boot / _ols_std(X, q), 1.0, atol=0.05)
    half = np.array([(fit.ci95[k][1] - fit.ci95[k][0]) / 2 for k in fit.free])
    # measured 0.98 and 1.02 (5/95 percentiles: ~0.84)
    np.testing.assert_allclose(half / (1.96 * boot), 1.0, atol=0.06)


# --------------------------------------------------------------------------------------------------
# Jacobians, covariance, constraints, guards
# --------------------------------------------------------------------------------------------------
def _central_jacobian(curve, w: np.ndarray) -> np.ndarray:
    th = curve.vector
    J = np.empty((w.size, th.size))
    for j, name in enumerate(curve.param_names):
        h = 1e-6 * max(abs(th[j]), 1e-3)
        up = curve.with_params(**{name: th[j] + h})(w)
        dn = curve.with_params(**{name: th[j] - h})(w)
        J[:, j] = (up - dn) / (2 * h)
    return J


@pytest.mark.parametrize("delta", [0.5, 2.0])
def test_stribeck_jacobian_matches_finite_differences(delta):
    w = np.concatenate([-np.geomspace(0.02, 1.0, 7), np.geomspace(0.02, 1.0, 7)])
    curve = Stribeck(M_off=3.0, f_V=40.0, M_C=60.0, M_H=40.0, c_H=0.15, delta=delta)
    J, fd = _jac_stribeck(w, curve.vector), _central_jacobian(curve, w)
    # measured agreement < 3e-9 relative to each column's largest entry; dropping delta from
    # dM/dc_H is off by a factor 2 (delta = 0.5: half, delta = 2: double)
    scale = np.abs(fd).max(axis=0)
    np.testing.assert_allclose(J / scale, fd / scale, atol=1e-6)
    asym = AsymmetricStribeck(40.0, 63.0, 40.0, 0.15, 45.0, 57.0, 30.0, 0.2, delta=delta)
    Ja, fda = _jac_asym(w, asym.vector), _central_jacobian(asym, w)
    scale = np.where(np.abs(fda).max(axis=0) > 0, np.abs(fda).max(axis=0), 1.0)
    np.testing.assert_allclose(Ja / scale, fda / scale, atol=1e-6)


def test_leakage_covariance_uses_dof_not_n():
    # n = 6, k = 1: rss/n against rss/(n-1) is 9 % in std
    p = np.array([-9e6, -5e6, -1.5e6, 2e6, 6e6, 9.5e6])
    q = 2e-12 * p + np.random.default_rng(5).normal(0.0, 2.5e-7, p.size)
    fit = fit_leakage(p, q, model="laminar")
    want = _ols_std(p[:, None], q)[0]
    # measured: equal to 1e-15 relative (rss/n would be 9 % low)
    assert fit.std["q1"] == pytest.approx(want, rel=1e-9, abs=0.0)  # std ~1e-14: no absolute slack
    assert fit.dof == 5


def test_monotone_leakage_keeps_a_nonnegative_slope():
    # truth dQ/dp = q1 + 3 q3 p^2 turns negative at 0.8 p_max; least squares follows it, the
    # monotone fit must keep dQ/dp >= 0 over [0, p_max] (measured: it ends at ~0 at p_max)
    p_max = 9.8e6
    q1 = 2e-12
    q3 = -q1 / (3 * (0.8 * p_max) ** 2)
    p = np.linspace(-p_max, p_max, 41)
    q = q1 * p + q3 * p**3 + np.random.default_rng(9).normal(0.0, 2.5e-8, p.size)
    ls = fit_leakage(p, q, degree=3)
    mono = fit_leakage(p, q, degree=3, monotone=True)
    grid = np.linspace(0.0, p_max, 201)

    def slope(fit):
        # dQ/dp of the fitted polynomial, from its coefficients with numpy (not the model's derivative)
        poly = np.polynomial.Polynomial([0.0, fit.params["q1"], 0.0, fit.params["q3"]])
        return poly.deriv()(grid)

    # measured: least squares slope at p_max -0.56 q1; monotone min slope +9e-11 q1, at p_max (active)
    assert slope(ls)[-1] < -0.4 * q1
    assert slope(mono).min() >= -1e-6 * q1
    assert abs(slope(mono)[-1]) < 1e-3 * q1
    assert mono.info["active_constraints"] >= 1


def test_friction_fit_refuses_as_many_points_as_parameters():
    # coulomb-viscous has 3 parameters; 3 points of both signs at 3 distinct velocities would pass
    # every other check (levels, signs) but leave no degree of freedom
    w = np.array([-1.0, 0.5, 2.0])
    with pytest.raises(IdentificationError, match="3 points are too few .* at least 4"):
        fit_friction(w, 3.0 + 40.0 * w + 60.0 * np.sign(w), model="coulomb-viscous")
    # 4 points are accepted
    w4 = np.array([-1.0, 0.5, 1.2, 2.0])
    fit = fit_friction(w4, 3.0 + 40.0 * w4 + 60.0 * np.sign(w4), model="coulomb-viscous")
    assert fit.dof == 1


@pytest.mark.parametrize("loss", ["huber", "cauchy", "soft_l1"])
def test_robust_standard_deviations_match_the_spread_of_the_estimates(loss):
    """Monte Carlo: the reported std of a robust fit is the spread of its estimates over data sets.

    Coulomb-viscous, 60 points, noise N(0, 0.5) with 10 % of the points replaced by N(0, 5), 200
    seeded data sets, the default f_scale. The bread of the sandwich must be ``psi'``; with the IRLS
    weight in its place (the code before this test) every std was 20-50 % too small (median ratio
    0.54-0.79). Measured now: 0.89-0.98.
    """
    w, X = _cv_design(np.linspace(0.2, 3.0, 30))
    truth = X @ [3.0, 40.0, 60.0]
    est, rep = [], []
    for s in range(200):
        rng = np.random.default_rng(s)
        e = rng.normal(0.0, 0.5, w.size)
        bad = rng.random(w.size) < 0.1
        e[bad] = rng.normal(0.0, 5.0, int(bad.sum()))
        fit = fit_friction(w, truth + e, model="coulomb-viscous", loss=loss)
        est.append([fit.params[k] for k in fit.free])
        rep.append([fit.std[k] for k in fit.free])
    ratio = np.median(rep, axis=0) / np.std(est, axis=0, ddof=1)
    assert np.all((ratio > 0.8) & (ratio < 1.2)), ratio
