"""sysid.metrics against MATLAB's definitions, with hand-computed references.

Sources of the definitions:
- fit: MATLAB ``compare`` documentation, "fit = 100 (1 - norm(y - yhat) / norm(y - mean(y)))";
- NRMSE: MATLAB ``goodnessOfFit(yhat, y, 'NRMSE')`` = ``norm(y - yhat) / norm(y - mean(y))``;
- VAF: Verhaegen & Verdult, *Filtering and System Identification*, 2007, ch. 10;
- resid: MATLAB ``resid.m`` (``2.58 * r_ee(0) / sqrt(N)`` for the autocorrelation,
  ``2.58 sqrt(r_ee(0) r_uu(0) + 2 sum_k r_ee(k) r_uu(k)) / sqrt(N)`` for the cross-correlation,
  biased covariances without mean removal as ``covf``); chi-square tests of Ljung,
  *System Identification*, 2nd ed., 1999, ch. 16 (residual analysis).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.stats

from sysid import metrics
from sysid.data import Experiment
from sysid.errors import DataError, DimensionError, OptionError
from sysid.models import IdentifiedModel, statespace

# -------------------------------------------------------------------------------------------
# fit figures, by hand
# -------------------------------------------------------------------------------------------
Y = np.array([[1.0, 0.0], [2.0, 1.0], [3.0, 0.0], [4.0, 1.0]])
YHAT = np.array([[1.5, 0.0], [2.0, 0.0], [2.5, 0.0], [4.0, 0.0]])
# channel 1: mean 2.5, ||y - mean|| = sqrt(5), ||y - yhat|| = sqrt(0.5)
# channel 2: mean 0.5, ||y - mean|| = 1, ||y - yhat|| = sqrt(2)
NRMSE_REF = np.array([math.sqrt(0.5 / 5.0), math.sqrt(2.0)])
FIT_REF = 100.0 * (1.0 - NRMSE_REF)  # 68.377223398..., -41.421356237...
RMSE_REF = np.array([math.sqrt(0.5 / 4), math.sqrt(2.0 / 4)])
# VAF: channel 1 errors (-0.5, 0, 0.5, 0): var 0.125 against var(y) = 1.25 -> 90 %;
# channel 2 errors = y itself -> 0 %
VAF_REF = np.array([90.0, 0.0])


def test_fit_nrmse_rmse_vaf_hand_computed():
    # exact arithmetic on a handful of numbers: agreement to a few ulps
    np.testing.assert_allclose(metrics.nrmse(Y, YHAT), NRMSE_REF, rtol=1e-14)
    np.testing.assert_allclose(metrics.fit(Y, YHAT), FIT_REF, rtol=1e-14)
    np.testing.assert_allclose(metrics.fit(Y, YHAT), [68.37722339831621, -41.42135623730951], rtol=1e-14)
    np.testing.assert_allclose(metrics.rmse(Y, YHAT), RMSE_REF, rtol=1e-14)
    np.testing.assert_allclose(metrics.vaf(Y, YHAT), VAF_REF, rtol=1e-14, atol=1e-12)


def test_fit_one_dimensional_and_perfect():
    y = np.array([0.0, 1.0, -1.0, 2.0])
    assert metrics.fit(y, y).tolist() == [100.0]
    # the mean as the prediction scores exactly 0 %
    np.testing.assert_allclose(metrics.fit(y, np.full(4, y.mean())), [0.0], atol=1e-13)


def test_fit_of_a_diverging_prediction_is_minus_infinity():
    y = np.array([0.0, 1.0, 2.0])
    with np.errstate(all="ignore"):
        assert metrics.fit(y, np.array([0.0, np.inf, 1.0]))[0] == -np.inf


@pytest.mark.parametrize(
    "y, yhat, exc, match",
    [
        (np.ones((5, 1)), np.zeros((5, 1)), DataError, "constant"),
        (np.zeros((5, 2)), np.zeros((5, 1)), DimensionError, "shape"),
        (np.array([[1.0]]), np.array([[1.0]]), DataError, "at least 2"),
        (np.array([0.0, np.nan, 1.0]), np.zeros(3), DataError, "non-finite"),
    ],
)
def test_fit_errors(y, yhat, exc, match):
    with pytest.raises(exc, match=match):
        metrics.fit(y, yhat)


# -------------------------------------------------------------------------------------------
# compare
# -------------------------------------------------------------------------------------------
def _model(gen, seed, *, u0=None, y0=None, K=None):
    rng = np.random.default_rng(seed)
    A, B, C, D, _ = gen.random_system(3, 1, 2, rng)
    sys = statespace(A, B, C, D, 0.1, input_names=["u"], output_names=["y1", "y2"])
    return IdentifiedModel(sys=sys, u0=u0, y0=y0, K=K)


def test_compare_estimates_x0_and_reproduces_noise_free_data(gen):
    m = _model(gen, 1, u0=[0.5], y0=[1.0, -2.0])
    rng = np.random.default_rng(2)
    u = rng.standard_normal((300, 1))
    x0 = np.array([1.0, -2.0, 0.5])
    y = gen.ref_simulate(m.A, m.B, m.C, m.D, u, x0) + m.y0
    res = metrics.compare(m, Experiment(u=u + 0.5, y=y, dt=0.1, input_names=["u"], output_names=["y1", "y2"]))
    # noise-free data: the least-squares initial state is the true one (conditioning of the
    # 3-state observability matrix over 300 samples: errors at rounding level)
    np.testing.assert_allclose(res.x0[0], x0, atol=1e-9)
    np.testing.assert_allclose(res.yhat[0], y, atol=1e-9)
    np.testing.assert_allclose(res.fit, 100.0, atol=1e-7)
    assert res.fit.shape == (1, 2) and res.kstep is None


def test_compare_kstep_matches_reference_predictor(gen):
    rng = np.random.default_rng(3)
    A, B, C, D, _ = gen.random_system(3, 1, 2, rng)
    K = 0.2 * rng.standard_normal((3, 2))
    K *= 0.5 / max(0.5, np.max(np.abs(np.linalg.eigvals(A - K @ C))))
    sys = statespace(A, B, C, D, 1.0)
    m = IdentifiedModel(sys=sys, K=K)
    u = rng.standard_normal((120, 1))
    y = rng.standard_normal((120, 2))
    x0 = rng.standard_normal(3)
    exp = Experiment(u=u, y=y, dt=1.0, input_names=sys.input_labels, output_names=sys.output_labels)
    for k in (1, 2, 4):
        # reference: one-step predictor states by the loop, then k-1 open-loop steps
        xh = np.zeros((120, 3))
        xh[0] = x0
        for t in range(119):
            xh[t + 1] = A @ xh[t] + B @ u[t] + K @ (y[t] - C @ xh[t] - D @ u[t])
        ref = np.zeros((120, 2))
        for t in range(120):
            if t - k + 1 <= 0:
                x = x0.copy()
                for s in range(t):
                    x = A @ x + B @ u[s]
            else:
                x = xh[t - k + 1].copy()
                for s in range(t - k + 1, t):
                    x = A @ x + B @ u[s]
            ref[t] = C @ x + D @ u[t]
        res = metrics.compare(m, exp, kstep=k, x0=x0)
        # the engine and the loop round differently; both are backward stable
        np.testing.assert_allclose(res.yhat[0], ref, atol=1e-11)
    # kstep beyond the record is simulation
    sim = metrics.compare(m, exp, x0=x0).yhat[0]
    np.testing.assert_allclose(metrics.compare(m, exp, kstep=500, x0=x0).yhat[0], sim, atol=1e-12)


def test_compare_x0_is_least_squares_optimal(gen):
    m = _model(gen, 4)
    rng = np.random.default_rng(5)
    exp = Experiment(
        u=rng.standard_normal((200, 1)),
        y=rng.standard_normal((200, 2)),
        dt=0.1,
        input_names=["u"],
        output_names=["y1", "y2"],
    )
    res = metrics.compare(m, exp)

    def cost(x):
        # the criterion of compare's x0: the sum over outputs of the squared NRMSE of the fit
        return float(np.sum(metrics.nrmse(exp.y, metrics.compare(m, exp, x0=x).yhat[0]) ** 2))

    c0 = cost(res.x0[0])
    for i in range(3):
        step = np.eye(3)[i] * 1e-3
        # a least-squares minimum: moving away in any direction increases the cost
        assert cost(res.x0[0] + step) > c0 and cost(res.x0[0] - step) > c0


def test_compare_skip_and_several_experiments(gen):
    m = _model(gen, 6)
    rng = np.random.default_rng(7)
    exps = []
    for _ in range(2):
        u = rng.standard_normal((150, 1))
        y = gen.ref_simulate(m.A, m.B, m.C, m.D, u, rng.standard_normal(3)) + 0.1 * rng.standard_normal((150, 2))
        exps.append(Experiment(u=u, y=y, dt=0.1, input_names=["u"], output_names=["y1", "y2"]))
    res = metrics.compare(m, exps, skip=20)
    assert res.fit.shape == (2, 2) and res.x0.shape == (2, 3)
    for e, exp in enumerate(exps):
        np.testing.assert_allclose(res.fit[e], metrics.fit(exp.y[20:], res.yhat[e][20:]), rtol=1e-12)
    # pooled fit: one normalisation over both records
    num = sum(np.sum((exp.y[20:] - res.yhat[e][20:]) ** 2, axis=0) for e, exp in enumerate(exps))
    den = sum(np.sum((exp.y[20:] - exp.y[20:].mean(0)) ** 2, axis=0) for exp in exps)
    np.testing.assert_allclose(res.pooled_fit, 100 * (1 - np.sqrt(num / den)), rtol=1e-12)
    # pooled RMSE: over all evaluated samples of both records (2 x 130)
    np.testing.assert_allclose(res.pooled_rmse, np.sqrt(num / (2 * 130)), rtol=1e-12)
    np.testing.assert_allclose(res.rmse[1], metrics.rmse(exps[1].y[20:], res.yhat[1][20:]), rtol=1e-12)


@pytest.mark.parametrize(
    "kwargs, data_kw, exc, match",
    [
        ({}, {"nu": 2}, DimensionError, "inputs"),
        ({}, {"names": ["a", "b"]}, DataError, "channels"),
        ({}, {"dt": 0.2}, DataError, "dt"),
        ({"kstep": 0}, {}, OptionError, "kstep"),
        ({"x0": [1.0]}, {}, DimensionError, "states"),
        ({"x0": "guess"}, {}, OptionError, "x0"),
        ({"skip": 99}, {}, DataError, "skip"),
    ],
)
def test_compare_errors(gen, kwargs, data_kw, exc, match):
    m = _model(gen, 8)
    nu = data_kw.get("nu", 1)
    exp = Experiment(
        u=np.random.default_rng(0).standard_normal((100, nu)),
        y=np.random.default_rng(1).standard_normal((100, 2)),
        dt=data_kw.get("dt", 0.1),
        input_names=None if nu != 1 else ["u"],
        output_names=data_kw.get("names", ["y1", "y2"]),
    )
    with pytest.raises(exc, match=match):
        metrics.compare(m, exp, **kwargs)


# -------------------------------------------------------------------------------------------
# resid, by hand
# -------------------------------------------------------------------------------------------
def _static_model():
    # nx = 0, D = 0: the prediction errors are the measured outputs themselves
    return IdentifiedModel(
        sys=statespace(
            np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), [[0.0]], 1.0, input_names=["u"], output_names=["y"]
        )
    )


E_HAND = np.array([1.0, -1.0, 2.0, 0.0, -2.0, 1.0])
U_HAND = np.array([1.0, 0.0, -1.0, 2.0, 0.0, 1.0])


def test_resid_hand_computed():
    exp = Experiment(u=U_HAND, y=E_HAND, dt=1.0, input_names=["u"], output_names=["y"])
    r = metrics.resid(_static_model(), exp, max_lag=2)
    # R_ee(0..2) = 11/6, -5/6, -2/6;  R_uu(0..2) = 7/6, -2/6, 1/6 (biased, no mean removal)
    ree = np.array([-2 / 11, -5 / 11, 1.0, -5 / 11, -2 / 11])
    np.testing.assert_allclose(r.ree[:, 0, 0], ree, rtol=1e-14)
    # R_eu(tau) = 1/N sum e(t + tau) u(t): tau = -2..2 -> -3, 3, 0, -5, 6 (/6), normalised by
    # sqrt(R_ee(0) R_uu(0)) = sqrt(77)/6
    reu = np.array([-3.0, 3.0, 0.0, -5.0, 6.0]) / math.sqrt(77)
    np.testing.assert_allclose(r.reu[:, 0, 0], reu, rtol=1e-14, atol=1e-15)
    assert r.bound_ee == pytest.approx(2.58 / math.sqrt(6), rel=1e-15)
    # sum_{k=-2..2} r_ee(k) r_uu(k) = 1 + 2 ((-5/11)(-2/7) + (-2/11)(1/7)) = 93/77
    assert r.bound_eu[0, 0] == pytest.approx(2.58 * math.sqrt(93 / 77) / math.sqrt(6), rel=1e-14)
    # whiteness: N (r1^2 + r2^2) = 6 (25 + 4) / 121 = 174/121, chi2 with 2 dof
    assert r.whiteness_chi2[0] == pytest.approx(174 / 121, rel=1e-14)
    assert r.whiteness_p[0] == pytest.approx(math.exp(-174 / 121 / 2), rel=1e-12)  # chi2(2) sf = exp(-x/2)
    # independence: N r^T P^-1 r over lags 0..2, P_ab = sum_k r_ee(k) r_uu(k + a - b),
    # r_uu(0..4) = 1, -2/7, 1/7, 1/7, 0
    ruu = {0: 1.0, 1: -2 / 7, 2: 1 / 7, 3: 1 / 7, 4: 0.0}
    ree_k = {-2: -2 / 11, -1: -5 / 11, 0: 1.0, 1: -5 / 11, 2: -2 / 11}
    P = np.array([[sum(ree_k[k] * ruu[abs(k + a - b)] for k in range(-2, 3)) for b in range(3)] for a in range(3)])
    rv = reu[2:]
    chi = 6 * rv @ np.linalg.solve(P, rv)
    assert r.independence_chi2[0, 0] == pytest.approx(chi, rel=1e-10)
    assert r.independence_dof[0, 0] == 3
    assert r.independence_p[0, 0] == pytest.approx(scipy.stats.chi2.sf(chi, 3), rel=1e-10)


def test_resid_of_the_true_model_passes_and_a_wrong_one_fails(gen):
    rng = np.random.default_rng(11)
    A, B, C, D, _ = gen.random_system(2, 1, 1, rng)
    sys = statespace(A, B, C, D, 1.0, input_names=["u"], output_names=["y"])
    u = rng.standard_normal((4000, 1))
    y = gen.ref_simulate(A, B, C, D, u) + 0.1 * rng.standard_normal((4000, 1))
    exp = Experiment(u=u, y=y, dt=1.0, input_names=["u"], output_names=["y"])
    good = metrics.resid(IdentifiedModel(sys=sys), exp)
    # white output noise, right model: both tests pass at the 1 % level (fixed seed)
    assert good.white.all() and good.independent.all()
    assert good.N == 4000 and good.lags.tolist() == list(range(-25, 26))
    bad = statespace(A * 0.5, B, C, D, 1.0, input_names=["u"], output_names=["y"])
    wrong = metrics.resid(IdentifiedModel(sys=bad), exp)
    # wrong dynamics leave input-correlated, coloured residuals
    assert not wrong.white.any() and not wrong.independent.any()


@pytest.mark.parametrize(
    "kwargs, exc, match",
    [({"max_lag": 0}, OptionError, "max_lag"), ({"max_lag": 3}, DataError, "needs more than")],
)
def test_resid_errors(kwargs, exc, match):
    exp = Experiment(u=U_HAND, y=E_HAND, dt=1.0, input_names=["u"], output_names=["y"])
    with pytest.raises(exc, match=match):
        metrics.resid(_static_model(), exp, **kwargs)


def test_fit_figures_refuse_channel_first_arrays_and_nan_initial_states():
    with pytest.raises(DimensionError, match=r"more channels than samples; .* \(transpose"):
        metrics.fit(np.ones((2, 10)), np.ones((2, 10)))
    m = IdentifiedModel(sys=statespace([[0.5]], [[1.0]], [[1.0]], [[0.0]], 1.0))
    exp = Experiment(u=np.arange(20.0)[:, None] % 3, y=np.arange(20.0)[:, None] % 5, dt=1.0)
    with pytest.raises(DataError, match="x0 has non-finite values"):
        metrics.compare(m, exp, x0=[np.nan])
    with pytest.raises(DimensionError, match="x0 has 2 values but the model has 1 states"):
        metrics.compare(m, exp, x0=[0.0, 1.0])


def test_results_read_well_in_a_notebook():
    """A model's repr is a one-line summary, and an ARX result passed for a model says what to pass."""
    from sysid import arx, subspace

    rng = np.random.default_rng(3)
    u = rng.standard_normal((400, 1))
    y = np.convolve(u[:, 0], [0.0, 1.0, 0.5])[:400, None] + 0.01 * rng.standard_normal((400, 1))
    e = Experiment(u=u, y=y, dt=0.1)
    m = subspace.n4sid(e, 2)
    text = repr(m)
    assert "\n" not in text and len(text) < 300 and text.startswith("IdentifiedModel(method='moesp', nx=2")
    assert "stable=True" in text and "'estimation'" in text
    res = arx.arx(e, 1, 2, 1)
    with pytest.raises(OptionError, match="got ARXResult; pass its .model"):
        metrics.compare(res, e)
