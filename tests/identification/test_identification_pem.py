"""sysid.pem: refinement improves (never worsens) the start, exact Jacobians, the innovations form,
several experiments, errors."""

from __future__ import annotations

import numpy as np
import pytest

from sysid import arx, metrics, pem, subspace
from sysid.data import Experiment
from sysid.errors import DataError, IdentificationError, OptionError
from sysid.models import IdentifiedModel, statespace


def _oe_case(seed: int, N: int = 4000, noise: float = 0.3):
    """SISO second-order system, output white noise (an output-error model)."""
    rng = np.random.default_rng(seed)
    A = np.array([[1.5, -0.7], [1.0, 0.0]])
    B = np.array([[1.0], [0.0]])
    C = np.array([[1.0, 0.5]])
    D = np.zeros((1, 1))
    out = []
    for _ in range(2):
        u = rng.standard_normal((N, 1))
        x = np.zeros(2)
        y = np.empty((N, 1))
        for t in range(N):
            y[t] = C @ x
            x = A @ x + B @ u[t]
        y += noise * y.std() * rng.standard_normal((N, 1))
        out.append(Experiment(u=u, y=y, dt=1.0))
    return A, B, C, D, out[0], out[1]


def test_pem_output_error_improves_a_biased_arx_start(gen):
    A, B, C, D, est, val = _oe_case(0)
    start = arx.arx(est, 2, 2, 1)  # ARX is biased on output-error data
    m = pem.pem(est, start)
    true = statespace(A, B, C, D, 1.0)
    ceiling = metrics.compare(true, val).fit[0, 0]
    f0 = metrics.compare(start.model, val).fit[0, 0]
    f1 = metrics.compare(m, val).fit[0, 0]
    # the biased start loses points; the output-error optimum is at the ceiling (N = 4000,
    # 4 free parameters: an excess validation error of order d/N)
    assert f0 < ceiling - 1.0
    assert f1 > ceiling - 0.2
    assert m.method == "pem" and m.provenance["pem"]["status"] == "refined"
    assert m.provenance["pem"]["cost_final"] < m.provenance["pem"]["cost_start"]
    assert np.all(m.K == 0)
    assert gen.pole_error(np.linalg.eigvals(A), m.poles) < 0.02


def test_pem_never_worsens_the_start(gen):
    # noise-free data and the true model as the start: nothing to improve, nothing lost
    rng = np.random.default_rng(1)
    A, B, C, D, _ = gen.random_system(3, 1, 1, rng)
    u = rng.standard_normal((1000, 1))
    exp = Experiment(u=u, y=gen.ref_simulate(A, B, C, D, u), dt=1.0, input_names=["u"], output_names=["y"])
    start = IdentifiedModel(sys=statespace(A, B, C, D, 1.0, input_names=["u"], output_names=["y"]))
    m = pem.pem(exp, start)
    assert m.provenance["pem"]["cost_final"] <= m.provenance["pem"]["cost_start"]
    assert m.fit["estimation"]["y"] > 100 - 1e-6
    # and from a subspace start on noisy data the estimation fit never drops
    case = gen.noisy_case(3, N=3000)
    s = subspace.n4sid(case.est, 6)
    p = pem.pem(case.est, s)
    # the criterion is the sum over channels of the squared normalised errors: each channel may
    # trade a little, the sum may not grow
    e0 = np.sum([(100 - v) ** 2 for v in s.fit["estimation"].values()])
    e1 = np.sum([(100 - v) ** 2 for v in p.fit["estimation"].values()])
    assert e1 <= e0 * (1 + 1e-12)


def test_pem_prediction_focus_estimates_the_noise_model(gen):
    rng = np.random.default_rng(2)
    A, B, C, D, _ = gen.random_system(2, 1, 1, rng)
    K = np.array([[0.4], [0.2]])
    while np.max(np.abs(np.linalg.eigvals(A - K @ C))) > 0.9:
        K *= 0.7
    data = []
    for _ in range(2):
        u = rng.standard_normal((5000, 1))
        e = 0.2 * rng.standard_normal((5000, 1))
        data.append(Experiment(u=u, y=gen.ref_simulate(A, B, C, D, u, K=K, e=e), dt=1.0))
    start = subspace.n4sid(data[0], 2)
    m = pem.pem(data[0], start, focus="prediction")
    assert m.provenance["pem"]["cost_final"] <= m.provenance["pem"]["cost_start"]
    # innovations variance 0.04: the estimate from 5000 samples is within a few per cent
    assert m.noise_cov[0, 0] == pytest.approx(0.04, rel=0.06)
    true = IdentifiedModel(sys=statespace(A, B, C, D, 1.0, input_names=["u1"], output_names=["y1"]), K=K)
    e_m = metrics.resid(m, data[1]).e[0].var()
    e_t = metrics.resid(true, data[1]).e[0].var()
    assert e_m < 1.01 * e_t
    # the noise model: the predictor poles (of A - K C) near the true ones
    assert gen.pole_error(np.linalg.eigvals(A - K @ C), np.linalg.eigvals(m.A - m.K @ m.C)) < 0.05


def test_pem_several_experiments_and_validation():
    A, B, C, D, est, val = _oe_case(4, N=1500)
    _, _, _, _, est2, _ = _oe_case(5, N=1500)
    start = subspace.n4sid([est, est2], 2)
    m = pem.pem([est, est2], start, val=val)
    assert len(m.provenance["x0_per_experiment"]) == 2
    assert m.fit["validation"]["y1"] == pytest.approx(metrics.compare(m, val).fit[0, 0], rel=1e-12)
    # accurate from both records: the poles to 0.01 (measured 0.0024) and the validation fit at the
    # noise ceiling, 100 (1 - 0.3 / sqrt(1 + 0.3^2)) = 71.3 % (measured 71.7 %)
    assert np.max(np.abs(np.sort_complex(np.linalg.eigvals(m.A)) - np.sort_complex(np.linalg.eigvals(A)))) < 0.01
    assert m.fit["validation"]["y1"] > 70.5
    assert m.provenance["pem"]["cost_final"] <= m.provenance["pem"]["cost_start"]


def test_pem_jacobian_is_exact():
    rng = np.random.default_rng(5)
    par = pem._Param(3, 1, 2, 1, True, True)
    A = 0.5 * np.eye(3) + 0.1 * rng.standard_normal((3, 3))
    B, C, D = rng.standard_normal((3, 1)), rng.standard_normal((2, 3)), rng.standard_normal((2, 1))
    K = 0.1 * rng.standard_normal((3, 2))
    u, y = rng.standard_normal((200, 1)), rng.standard_normal((200, 2))
    th = par.pack(A, B, C, D, K, [rng.standard_normal(3)])
    W = np.array([[1.0, 0.2], [0.0, 1.0]])
    for focus in ("simulation", "prediction"):
        prob = pem._Problem(par, [u], [y], W, D, focus)
        P = par.chart(th, D)
        # 3 states, 1 input, 2 outputs, D and K free, one x0: 29 parameters less 9 similarity
        assert P.shape == (29, 20)
        J = prob.jacobian(th, P)
        h = 1e-6
        Jn = np.column_stack(
            [(prob.residual(th + h * P[:, k]) - prob.residual(th - h * P[:, k])) / (2 * h) for k in range(20)]
        )
        # central differences: truncation O(h^2), round-off O(eps / h) relative
        np.testing.assert_allclose(J, Jn, atol=1e-7 * np.abs(Jn).max())


def test_balance_gives_equal_gramians(gen):
    import scipy.linalg

    rng = np.random.default_rng(6)
    A, B, C, _, _ = gen.random_system(4, 2, 1, rng)
    T, Tinv, hsv = pem.balance(A, B, C)
    Ab, Bb, Cb = Tinv @ A @ T, Tinv @ B, C @ T
    Wc = scipy.linalg.solve_discrete_lyapunov(Ab, Bb @ Bb.T)
    Wo = scipy.linalg.solve_discrete_lyapunov(Ab.T, Cb.T @ Cb)
    np.testing.assert_allclose(Wc, np.diag(hsv), atol=1e-9 * hsv[0])
    np.testing.assert_allclose(Wo, np.diag(hsv), atol=1e-9 * hsv[0])


@pytest.mark.parametrize(
    "init, kwargs, data_kw, exc, match",
    [
        ("arrays", {}, {}, OptionError, "init"),
        ("ok", {"focus": "ml"}, {}, OptionError, "focus"),
        ("ok", {"max_iter": 0}, {}, OptionError, "max_iter"),
        ("ok", {"tol": 2.0}, {}, OptionError, "tol"),
        ("unstable", {}, {}, IdentificationError, "unstable"),
        ("ok", {}, {"names": ["z"]}, DataError, "channels"),
        ("static", {}, {}, IdentificationError, "no states"),
    ],
)
def test_pem_errors(init, kwargs, data_kw, exc, match):
    rng = np.random.default_rng(0)
    exp = Experiment(
        u=rng.standard_normal((200, 1)),
        y=rng.standard_normal((200, 1)),
        dt=1.0,
        input_names=["u"],
        output_names=data_kw.get("names", ["y"]),
    )
    models = {
        "ok": statespace([[0.5]], [[1.0]], [[1.0]], [[0.0]], 1.0, input_names=["u"], output_names=["y"]),
        "unstable": statespace([[1.2]], [[1.0]], [[1.0]], [[0.0]], 1.0, input_names=["u"], output_names=["y"]),
        "static": statespace(
            np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), [[1.0]], 1.0, input_names=["u"], output_names=["y"]
        ),
    }
    start = np.eye(2) if init == "arrays" else IdentifiedModel(sys=models[init])
    with pytest.raises(exc, match=match):
        pem.pem(exp, start, **kwargs)
