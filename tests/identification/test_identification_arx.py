"""sysid.arx: exact recovery on noise-free ARX data, per-channel orders, experiments, IV, structure
search, delays, the state-space form, and the errors."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sysid import _lti, arx, metrics
from sysid.data import Experiment, concat
from sysid.errors import DataError, DimensionError, IdentificationError, OptionError


def _data(u, y, dt=1.0):
    return Experiment(u=u, y=y, dt=dt)


@settings(max_examples=12, deadline=None, derandomize=True)
@given(
    seed=st.integers(0, 2**31 - 1),
    ny=st.integers(1, 2),
    nu=st.integers(1, 2),
    na=st.integers(1, 3),
    nb=st.integers(1, 3),
    nk=st.integers(0, 2),
)
def test_noise_free_arx_is_recovered_exactly(gen, seed, ny, nu, na, nb, nk):
    rng = np.random.default_rng(seed)
    A, B, poles = gen.random_arx(na, nb, nk, ny, nu, rng)
    u = rng.standard_normal((400, nu))
    y = gen.arx_simulate(A, B, u)
    # offset="none": the data are generated around zero, and removing sample means would add a
    # constant the ARX model does not have
    r = arx.arx(_data(u, y), na, nb, nk, offset="none")
    # white input, well-conditioned regressors: parameters exact to rounding (the result's
    # polynomials run to the largest lag L of both)
    L = max(na, nk + nb - 1)
    assert r.A.shape == (L + 1, ny, ny) and r.B.shape == (L + 1, ny, nu)
    np.testing.assert_allclose(r.A[: na + 1], A, atol=1e-9)
    assert np.all(r.A[na + 1 :] == 0)
    np.testing.assert_allclose(r.B[: B.shape[0]], B, atol=1e-9)
    # acceptance: poles to 1e-8; the observer form of order ny L has the roots of det A(q) and,
    # when the delays reach beyond na, ny (L - na) poles at the origin
    assert gen.pole_error(np.concatenate([poles, np.zeros(ny * (L - na))]), r.poles) < 1e-8
    fit = np.array(list(r.model.fit["estimation"].values()))
    assert np.all(np.abs(fit - 100.0) < 1e-6)


def test_per_channel_orders(gen):
    rng = np.random.default_rng(1)
    na = np.array([[2, 1], [0, 1]])
    nb = np.array([[1, 2], [2, 0]])
    nk = np.array([[1, 0], [2, 1]])
    A = np.zeros((3, 2, 2))
    A[0] = np.eye(2)
    A[1] = [[-0.6, 0.2], [0.0, -0.5]]
    A[2] = [[0.1, 0.0], [0.0, 0.0]]
    B = np.zeros((4, 2, 2))
    B[1, 0, 0] = 1.0
    B[0, 0, 1], B[1, 0, 1] = 0.5, -0.3
    B[2, 1, 0], B[3, 1, 0] = 0.8, 0.4
    u = rng.standard_normal((600, 2))
    y = gen.arx_simulate(A, B, u)
    r = arx.arx(_data(u, y), na, nb, nk, offset="none")
    np.testing.assert_allclose(r.A[:3], A, atol=1e-10)
    assert np.all(r.A[3] == 0)
    np.testing.assert_allclose(r.B, B, atol=1e-10)
    assert len(r.params) == int(na.sum() + nb.sum()) == len(r.param_names)
    assert r.param_names[0] == "b[y1,u1,q^-1]"
    assert np.array_equal(r.model.orders["na"], na)


def test_experiments_are_not_joined(gen):
    rng = np.random.default_rng(2)
    A, B, _ = gen.random_arx(2, 2, 1, 1, 1, rng)
    parts = []
    for _ in range(3):
        u = rng.standard_normal((150, 1))
        parts.append(_data(u, gen.arx_simulate(A, B, u)))
    r = arx.arx(parts, 2, 2, 1, offset="none")
    # every regression row lies inside one record: exact
    np.testing.assert_allclose(r.A, A, atol=1e-10)
    assert r.N == 3 * (150 - 2)
    assert r.loss < 1e-25
    # the concatenated record has rows across the seams, which no ARX model explains
    joined = arx.arx(concat(parts), 2, 2, 1, offset="none")
    assert joined.loss > 1e-6


def test_parameter_covariance_matches_monte_carlo():
    a1, a2, b1, b2 = -1.5, 0.7, 1.0, 0.5
    ests, stds = [], []
    for s in range(120):
        rng = np.random.default_rng(1000 + s)
        u = rng.standard_normal(800)
        e = 0.2 * rng.standard_normal(800)
        y = np.zeros(800)
        for t in range(2, 800):
            y[t] = -a1 * y[t - 1] - a2 * y[t - 2] + b1 * u[t - 1] + b2 * u[t - 2] + e[t]
        r = arx.arx(_data(u, y), 2, 2, 1)
        ests.append(r.params)
        stds.append(r.std)
    mc = np.std(ests, axis=0, ddof=1)
    # 120 replications estimate a standard deviation to about 1/sqrt(2*120) = 6.5 %; 25 % allows
    # four of those
    np.testing.assert_allclose(np.mean(stds, axis=0), mc, rtol=0.25)
    np.testing.assert_allclose(np.mean(ests, axis=0), [b1, b2, a1, a2], atol=4 * mc.max() / np.sqrt(120) + 1e-3)


def test_instrumental_variables_remove_the_coloured_noise_bias():
    rng = np.random.default_rng(3)
    N = 20000
    u = rng.standard_normal(N)
    w = rng.standard_normal(N)
    v = w.copy()
    v[1:] += 0.9 * w[:-1]  # MA(1) equation error: LS is biased, IV is not
    y = np.zeros(N)
    for t in range(2, N):
        y[t] = 1.5 * y[t - 1] - 0.7 * y[t - 2] + u[t - 1] + 0.5 * u[t - 2] + v[t]
    true = np.array([1.0, 0.5, -1.5, 0.7])
    ls = arx.arx(_data(u, y), 2, 2, 1)
    iv = arx.arx(_data(u, y), 2, 2, 1, method="iv")
    iv4 = arx.arx(_data(u, y), 2, 2, 1, method="iv4")
    # LS: bias many standard deviations; IV and IV4: within 4 of their standard deviations
    assert np.max(np.abs(ls.params - true) / ls.std) > 10
    assert np.all(np.abs(iv.params - true) < 4 * iv.std)
    assert np.all(np.abs(iv4.params - true) < 4 * iv4.std)


def _iv_record(seed, N=1000):
    """The ARX(2, 2, 1) plant of the IV test with an MA(1) equation error (LS is biased on it)."""
    rng = np.random.default_rng(seed)
    u = rng.standard_normal(N)
    w = 0.3 * rng.standard_normal(N)
    v = w.copy()
    v[1:] += 0.9 * w[:-1]
    y = np.zeros(N)
    for t in range(2, N):
        y[t] = 1.5 * y[t - 1] - 0.7 * y[t - 2] + u[t - 1] + 0.5 * u[t - 2] + v[t]
    return _data(u, y)


def test_instrumental_variable_covariances_match_monte_carlo_and_iv4_is_more_efficient():
    """100 replications: the reported IV and IV4 standard deviations against the spread of the
    estimates (measured: IV within 19 %, IV4 within 8 %), and IV4's prefiltered instruments
    giving a smaller total variance than the plain IV's (measured 0.80 of it)."""
    ests = {"iv": [], "iv4": []}
    stds = {"iv": [], "iv4": []}
    for s in range(100):
        exp = _iv_record(2000 + s)
        for m in ests:
            r = arx.arx(exp, 2, 2, 1, method=m)
            ests[m].append(r.params)
            stds[m].append(r.std)
    mc = {m: np.std(ests[m], axis=0, ddof=1) for m in ests}
    for m in ests:
        # 100 replications estimate a standard deviation to about 7 %
        np.testing.assert_allclose(np.mean(stds[m], axis=0), mc[m], rtol=0.25)
    assert np.sum(mc["iv4"] ** 2) < 0.9 * np.sum(mc["iv"] ** 2)


def test_cross_output_parameter_covariance_matches_monte_carlo():
    """Two outputs with innovations correlated at 0.8 and the same regressors: the parameters
    of the two outputs are correlated too (``Sigma_12 (Phi^T Phi)^-1``); the reported
    covariance has those blocks (measured correlations 0.80 and -0.64 against 0.84 and -0.58)."""
    ests, covs = [], []
    L = np.linalg.cholesky([[1.0, 0.8], [0.8, 1.0]])
    for s in range(150):
        rng = np.random.default_rng(3000 + s)
        N = 600
        u = rng.standard_normal(N)
        e = 0.2 * rng.standard_normal((N, 2)) @ L.T
        y = np.zeros((N, 2))
        for t in range(1, N):
            y[t, 0] = 0.8 * y[t - 1, 0] + u[t - 1] + e[t, 0]
            y[t, 1] = 0.5 * y[t - 1, 1] - u[t - 1] + e[t, 1]
        one = np.ones((2, 1), dtype=int)
        r = arx.arx(_data(u[:, None], y), np.eye(2, dtype=int), one, one, offset="none")
        ests.append(r.params)
        covs.append(r.cov)
    assert r.param_names == ("b[y1,u1,q^-1]", "a[y1,y1,q^-1]", "b[y2,u1,q^-1]", "a[y2,y2,q^-1]")

    def corr(C):
        return C / np.sqrt(np.outer(np.diag(C), np.diag(C)))

    mc, rep = corr(np.cov(np.array(ests).T)), corr(np.mean(covs, axis=0))
    assert rep[0, 2] > 0.7 and rep[1, 3] < -0.5
    np.testing.assert_allclose(rep, mc, atol=0.1)


def test_criteria_are_ljungs_from_an_independent_regression():
    """loss, AIC, BIC and FPE of an ARX(2, 2, 1) against a least-squares fit made here with numpy
    (Ljung 1999, ch. 16: AIC = N log V + 2d, BIC = N log V + d log N, FPE = V (1 + d/N)/(1 - d/N))."""
    rng = np.random.default_rng(8)
    N = 400
    u = rng.standard_normal(N)
    y = np.zeros(N)
    for t in range(2, N):
        y[t] = 1.2 * y[t - 1] - 0.5 * y[t - 2] + u[t - 1] + 0.3 * u[t - 2] + 0.5 * rng.standard_normal()
    r = arx.arx(_data(u, y), 2, 2, 1, offset="none")
    Phi = np.column_stack([u[1:-1], u[:-2], -y[1:-1], -y[:-2]])
    theta, *_ = np.linalg.lstsq(Phi, y[2:], rcond=None)
    E = y[2:] - Phi @ theta
    n, d = E.size, 4
    V = float(E @ E) / n
    np.testing.assert_allclose(r.params, theta, rtol=1e-10)
    assert r.N == n
    assert r.loss == pytest.approx(V, rel=1e-10)
    assert r.aic == pytest.approx(n * np.log(V) + 2 * d, rel=1e-10)
    assert r.bic == pytest.approx(n * np.log(V) + d * np.log(n), rel=1e-10)
    assert r.fpe == pytest.approx(V * (1 + d / n) / (1 - d / n), rel=1e-10)


def test_state_space_form_is_the_arx_predictor(gen):
    rng = np.random.default_rng(4)
    A, B, _ = gen.random_arx(2, 2, 1, 2, 1, rng)
    u = rng.standard_normal((500, 1))
    y = gen.arx_simulate(A, B, u, 0.3 * rng.standard_normal((500, 2)))
    r = arx.arx(_data(u, y), 2, 2, 1, offset="none")
    m = r.model
    # one-step predictor of the innovations form
    yh = _lti.predict(m.A, m.B, m.C, m.D, m.K, u, y, 1, np.zeros(m.nx))
    # ARX predictor yhat(t) = (I - A(q)) y(t) + B(q) u(t); A - K C is a shift (nilpotent), so the
    # two agree exactly once the L = 2 first samples are past
    ref = np.zeros_like(y)
    for t in range(2, 500):
        ref[t] = -r.A[1] @ y[t - 1] - r.A[2] @ y[t - 2] + r.B[1] @ u[t - 1] + r.B[2] @ u[t - 2]
    np.testing.assert_allclose(yh[2:], ref[2:], atol=1e-12)
    assert m.method == "arx" and m.nx == 4 and m.orders["nx"] == 4


def test_arxstruc_selstruc_and_delayest(gen):
    rng = np.random.default_rng(5)
    A = np.array([[[1.0]], [[-1.2]], [[0.5]]])
    B = np.zeros((5, 1, 1))
    B[3:, 0, 0] = [1.0, 0.6]  # nk = 3, nb = 2
    u = rng.standard_normal((6000, 1))
    y = gen.arx_simulate(A, B, u, 0.3 * rng.standard_normal((6000, 1)))
    est, val = _data(u[:4000], y[:4000]), _data(u[4000:], y[4000:])
    assert arx.delayest(est).tolist() == [[3]]
    s = arx.arxstruc(est, val, na=range(1, 5), nb=range(1, 5), nk=[2, 3, 4])
    assert s.orders.shape == (48, 3) and s.val_fit.shape == (48, 1)
    # BIC is consistent: the true structure at this SNR and N
    assert arx.selstruc(s, "bic") == (2, 2, 3)
    # AIC and the validation criteria may over-fit, but the structure they pick contains the
    # true one (A lags 1..2, B lags 3..4)
    for c in ("aic", "fpe", "val", "val_loss"):
        na, nb, nk = arx.selstruc(s, c)
        assert na >= 2 and nk <= 3 and nk + nb - 1 >= 4
    # a fixed delay matrix from delayest
    s2 = arx.arxstruc(est, na=[2], nb=[2], nk=arx.delayest(est))
    assert s2.nk_matrix.tolist() == [[3]] and s2.orders.tolist() == [[2, 2, -1]]


def test_mimo_delayest(gen):
    rng = np.random.default_rng(6)
    A = np.zeros((2, 2, 2))
    A[0] = np.eye(2)
    A[1] = [[-0.7, 0.1], [0.2, -0.5]]
    B = np.zeros((4, 2, 2))
    B[1, 0, 0], B[2, 0, 0] = 1.0, 0.5
    B[3, 0, 1] = 0.8
    B[2, 1, 0] = 0.6
    B[0, 1, 1], B[1, 1, 1] = 1.0, -0.4
    u = rng.standard_normal((5000, 2))
    y = gen.arx_simulate(A, B, u, 0.1 * rng.standard_normal((5000, 2)))
    # nb = 1: one coefficient per window, so a window holding the true first lag wins outright
    assert arx.delayest(_data(u, y), na=1, nb=1, nk_max=5).tolist() == [[1, 3], [2, 0]]
    # too short for the regressions: 2 * 10 output lags + 6 lags of the other input + 1 tap = 27
    # parameters, on 40 - 10 = 30 rows: fine; on 36 - 10 = 26 rows: refused
    short = _data(u[:40], y[:40])
    assert arx.delayest(short, na=10, nb=1, nk_max=5).shape == (2, 2)
    with pytest.raises(IdentificationError, match="fits 27 parameters per regression but the data give 26 rows"):
        arx.delayest(_data(u[:36], y[:36]), na=10, nb=1, nk_max=5)


def test_validation_fit_and_iv_result_fields(gen):
    rng = np.random.default_rng(7)
    A, B, _ = gen.random_arx(2, 2, 1, 1, 1, rng)
    # raw data at an operating point: u around 2, y around G(1) 2 + 5
    u = rng.standard_normal((3000, 1)) + 2.0
    y = gen.arx_simulate(A, B, u, 0.05 * rng.standard_normal((3000, 1))) + 5.0
    r = arx.arx(_data(u[:2000], y[:2000]), 2, 2, 1, val=_data(u[2000:], y[2000:]))
    assert r.model.u0[0] == pytest.approx(u[:2000].mean(), rel=1e-14)
    assert r.model.y0[0] == pytest.approx(y[:2000].mean(), rel=1e-14)
    # the stored operating point makes the model right on raw validation data: the same fit as
    # the model on data centred by hand
    c = metrics.compare(r.model, _data(u[2000:], y[2000:]))
    assert c.fit[0, 0] == pytest.approx(r.model.fit["validation"]["y1"], rel=1e-12)
    centred = r.model.replace(u0=[0.0], y0=[0.0])
    c2 = metrics.compare(centred, _data(u[2000:] - r.model.u0, y[2000:] - r.model.y0))
    assert c2.fit[0, 0] == pytest.approx(c.fit[0, 0], rel=1e-10)
    assert c.fit[0, 0] > 90
    assert r.aic < r.bic and r.fpe > 0 and r.cov.shape == (4, 4)


@pytest.mark.parametrize(
    "args, kwargs, exc, match",
    [
        ((2, 2, 1), {"method": "ml"}, OptionError, "method"),
        (([[1, 2]], 2, 1), {}, DimensionError, "shape"),
        ((-1, 2, 1), {}, OptionError, "non-negative"),
        ((1.5, 2, 1), {}, OptionError, "integers"),
        ((2, "x", 1), {}, OptionError, "integer"),
        ((40, 40, 1), {}, IdentificationError, "too large"),
        ((2, 0, 1), {"method": "iv"}, OptionError, "input terms"),
    ],
)
def test_arx_errors(args, kwargs, exc, match):
    rng = np.random.default_rng(0)
    exp = _data(rng.standard_normal(60), rng.standard_normal(60))
    with pytest.raises(exc, match=match):
        arx.arx(exp, *args, **kwargs)


@pytest.mark.parametrize(
    "data, exc, match",
    [
        (_data(np.ones(100), np.arange(100.0)), IdentificationError, "constant"),
        (
            [
                _data(np.arange(100.0), np.sin(np.arange(100.0))),
                Experiment(u=np.arange(100.0), y=np.arange(100.0), dt=2.0),
            ],
            DataError,
            "dt",
        ),
    ],
)
def test_arx_data_errors(data, exc, match):
    with pytest.raises(exc, match=match):
        arx.arx(data, 1, 1, 1)


def test_nan_in_data_is_refused_at_the_experiment():
    with pytest.raises(DataError, match="non-finite"):
        Experiment(u=np.array([0.0, np.nan, 1.0]), y=np.zeros(3), dt=1.0)


def test_selstruc_errors():
    rng = np.random.default_rng(0)
    s = arx.arxstruc(_data(rng.standard_normal(200), rng.standard_normal(200)), na=[1], nb=[1])
    with pytest.raises(OptionError, match="validation"):
        arx.selstruc(s, "val")
    with pytest.raises(OptionError, match="criterion"):
        arx.selstruc(s, "mdl")
