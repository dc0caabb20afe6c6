"""The shared numerics in sysid._lti: the Schur/lfilter simulation engine, k-step prediction,
least-squares initial states, the block QR accumulator, the Kalman gain, data preparation."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

from sysid import _lti
from sysid.data import Experiment
from sysid.errors import DataError, IdentificationError, OptionError


@pytest.mark.parametrize("n", [1, 2, 3, 5, 8])
def test_simulate_matches_the_state_recursion(gen, n):
    rng = np.random.default_rng(n)
    A, B, C, D, _ = gen.random_system(n, 2, 3, rng, feedthrough=True)
    u = rng.standard_normal((700, 2))
    x0 = rng.standard_normal(n)
    y = _lti.simulate(A, B, C, D, u, x0)[0]
    ref = gen.ref_simulate(A, B, C, D, u, x0)
    # both are backward-stable evaluations of the same recursion; differences at rounding level
    # relative to the signal (cond(T) < 100 for the random similarity)
    np.testing.assert_allclose(y, ref, atol=1e-12 * np.abs(ref).max())


def test_simulate_defective_and_marginal_matrices(gen):
    # a Jordan block (repeated pole, defective) and an integrator: no eigenvector basis needed
    A = np.array([[0.9, 1.0, 0.0], [0.0, 0.9, 1.0], [0.0, 0.0, 0.9]])
    B, C, D = np.ones((3, 1)), np.array([[1.0, -1.0, 2.0]]), np.zeros((1, 1))
    u = np.random.default_rng(0).standard_normal((400, 1))
    ref = gen.ref_simulate(A, B, C, D, u, np.ones(3))
    np.testing.assert_allclose(_lti.simulate(A, B, C, D, u, np.ones(3))[0], ref, atol=1e-11 * np.abs(ref).max())
    Ai = np.array([[1.0]])
    ref = gen.ref_simulate(Ai, np.ones((1, 1)), np.ones((1, 1)), D, u)
    np.testing.assert_allclose(_lti.simulate(Ai, np.ones((1, 1)), np.ones((1, 1)), D, u)[0], ref, atol=1e-11)


def test_long_records_run_block_by_block(gen):
    # more samples than one time block of the engine: the state is carried across blocks
    rng = np.random.default_rng(3)
    A, B, C, D, _ = gen.random_system(4, 1, 1, rng)
    u = rng.standard_normal((40000, 1))
    y, x = _lti.simulate(A, B, C, D, u, np.ones(4), states=True)
    ref = gen.ref_simulate(A, B, C, D, u, np.ones(4))
    np.testing.assert_allclose(y, ref, atol=1e-11 * np.abs(ref).max())
    np.testing.assert_allclose(x[1:], x[:-1] @ A.T + u[:-1] @ B.T, atol=1e-11 * np.abs(x).max())


def test_simulate_badly_scaled_matrices(gen):
    # the observer form of an ARX model with outputs in Pa, rad and m^3/s has entries from 1e-4 to
    # 1e8; an unbalanced Schur form of such a matrix put a diagonal entry at 1.04 for poles below
    # 0.93 and the simulation grew to 1e34. A diagonal similarity changes nothing but the scaling.
    rng = np.random.default_rng(12)
    A, B, C, D, _ = gen.random_system(6, 1, 3, rng)
    S = np.diag(10.0 ** np.array([-4.0, -2.0, 0.0, 3.0, 6.0, 8.0]))
    Si = np.linalg.inv(S)
    As, Bs, Cs = S @ A @ Si, S @ B, C @ Si
    u = rng.standard_normal((3000, 1))
    ref = gen.ref_simulate(A, B, C, D, u)
    y = _lti.simulate(As, Bs, Cs, D, u)[0]
    # the balancing scales by powers of 2 (exact); what is left is rounding of the Schur
    # decomposition of a matrix with cond(S) = 1e12, well below 1e-9 of the signal
    np.testing.assert_allclose(y, ref, atol=1e-9 * np.abs(ref).max())
    rec = _lti.Recursion(As)
    np.testing.assert_allclose(rec.Z @ rec.T @ rec.Zinv, As, atol=1e-12 * np.abs(As).max())


def test_trajectory_states_and_outputs_match_the_recursion(gen):
    rng = np.random.default_rng(21)
    A, B, C, D, _ = gen.random_system(5, 2, 3, rng)
    u = rng.standard_normal((500, 2))
    x0 = rng.standard_normal(5)
    x = np.empty((500, 5))
    xt = x0.copy()
    for t in range(500):  # the recursion, written out
        x[t] = xt
        xt = A @ xt + B @ u[t]
    rec = _lti.Recursion(A)
    np.testing.assert_allclose(rec.trajectory(B, u, x0), x, rtol=1e-12, atol=1e-12 * np.abs(x).max())
    np.testing.assert_allclose(rec.trajectory(B, u, x0, C, D), x @ C.T + u @ D.T, rtol=1e-12,
                               atol=1e-12 * np.abs(x).max())  # fmt: skip
    # a strided view of the input gives what its contiguous copy gives
    np.testing.assert_array_equal(rec.trajectory(B, u[::2], x0), rec.trajectory(B, u[::2].copy(), x0))
    # a static map (no states)
    empty = _lti.Recursion(np.zeros((0, 0)))
    np.testing.assert_array_equal(empty.trajectory(np.zeros((0, 2)), u, np.zeros(0), np.zeros((3, 0)), D), u @ D.T)
    assert empty.trajectory(np.zeros((0, 2)), u, np.zeros(0)).shape == (500, 0)


def test_estimate_x0_weights_outputs_by_their_spread(gen):
    rng = np.random.default_rng(13)
    A, B, C, D, _ = gen.random_system(4, 1, 2, rng)
    K = np.zeros((4, 2))
    u = rng.standard_normal((800, 1))
    y = gen.ref_simulate(A, B, C, D, u, rng.standard_normal(4)) + 0.05 * rng.standard_normal((800, 2))
    x0 = _lti.estimate_x0(A, B, C, D, K, u, y)
    # the same estimate whatever the units of an output (the weights are 1 / std): output 2 in
    # units a million times smaller changes nothing
    scale = np.array([1.0, 1e6])
    x0s = _lti.estimate_x0(A, B, scale[:, None] * C, scale[:, None] * D, K, u, y * scale)
    np.testing.assert_allclose(x0s, x0, rtol=1e-8, atol=1e-10)
    # unweighted least squares in those units lets output 2 choose x0 alone
    x0u = _lti.estimate_x0(A, B, scale[:, None] * C, scale[:, None] * D, K, u, y * scale, weight=np.ones(2))
    assert np.linalg.norm(x0u - x0) > 1e-3 * np.linalg.norm(x0)
    np.testing.assert_allclose(_lti.output_weights(y * scale), 1 / (y * scale).std(0), rtol=1e-12)
    np.testing.assert_array_equal(_lti.output_weights(np.c_[y[:, 0], np.ones(800)]), [1 / y[:, 0].std(), 0.0])


def test_estimate_x0_recovers_the_initial_state(gen):
    rng = np.random.default_rng(4)
    A, B, C, D, _ = gen.random_system(5, 1, 2, rng)
    K = np.zeros((5, 2))
    u = rng.standard_normal((3000, 1))
    x0 = rng.standard_normal(5)
    y = gen.ref_simulate(A, B, C, D, u, x0)
    # noise-free data determine x0 (observable pair); rows after the transient are left out
    np.testing.assert_allclose(_lti.estimate_x0(A, B, C, D, K, u, y), x0, atol=1e-9)
    np.testing.assert_allclose(_lti.estimate_x0(A, B, C, D, K, u, y, samples=60), x0, atol=1e-8)


def test_qr_accumulator_matches_one_qr():
    rng = np.random.default_rng(5)
    M = rng.standard_normal((10000, 13))
    acc = _lti.QRAccumulator(13, rows_per_block=1000)
    acc.add(M[:3333])
    acc.add(M[3333:])
    R = acc.R
    R1 = scipy.linalg.qr(M, mode="r")[0][:13]
    # equal up to the signs of the rows; Gram matrices agree to rounding
    np.testing.assert_allclose(np.abs(R), np.abs(R1), atol=1e-10)
    np.testing.assert_allclose(R.T @ R, M.T @ M, rtol=1e-11, atol=1e-9)
    assert acc.rows == 10000


@pytest.mark.parametrize("ncols", [1, 5, 40, 80])
def test_qr_accumulator_single_block_matches_dgeqrf(ncols):
    rng = np.random.default_rng(ncols)
    M = rng.standard_normal((700, ncols)) * np.logspace(0, 6, ncols)  # badly scaled columns
    acc = _lti.QRAccumulator(ncols, rows_per_block=700)
    acc.add(M)
    R1 = scipy.linalg.qr(M, mode="r")[0][:ncols]
    # up to the signs of the rows (the accumulator factors [0; M]: dlarfg's sign of a zero pivot)
    np.testing.assert_allclose(np.abs(acc.R), np.abs(R1), rtol=1e-10, atol=1e-9 * np.abs(R1).max())


def test_qr_accumulator_rejects_non_finite_rows():
    acc = _lti.QRAccumulator(3, rows_per_block=10)
    M = np.ones((10, 3))
    M[4, 1] = np.nan
    with pytest.raises(IdentificationError, match="non-finite"):
        acc.add(M)


def test_kalman_gain_on_a_physical_model_in_mixed_units():
    """The servo cylinder sampled at 1 kHz (m beside Pa): the semidefinite projection of
    ``Q - S R^-1 S^T`` works in the states' own spreads; in raw units it cleared the noise of the
    position (K 16 % off). Reference: scipy's balanced DARE solver."""
    import control

    from plants import get_plant

    p = get_plant("servo_cylinder")
    G = control.c2d(p.linearize(p.operating_point()), 1e-3)
    A, C = np.asarray(G.A), np.asarray(G.C)
    n, ny = A.shape[0], C.shape[0]
    # correlated process noise, as the sample covariances of the subspace residuals are
    M = np.random.default_rng(3).standard_normal((n, n)) / np.sqrt(n)
    D = np.diag(1e-2 * p.state_scale)
    Q = D @ M @ M.T @ D
    R = np.diag((1e-3 * p.output_scale) ** 2)
    K, Lam = _lti.kalman_gain(A, C, Q, np.zeros((n, ny)), R, p.output_scale**2)
    P = scipy.linalg.solve_discrete_are(A.T, C.T, Q, R)
    Kref = A @ P @ C.T @ np.linalg.inv(C @ P @ C.T + R)
    # each gain entry relative to its own units: output scale over state scale
    unit = p.state_scale[:, None] / p.output_scale[None, :]
    np.testing.assert_allclose(K / unit, Kref / unit, rtol=0, atol=1e-7 * np.abs(Kref / unit).max())


def test_kalman_gain_matches_the_riccati_solution(gen):
    rng = np.random.default_rng(6)
    A, _, C, _, _ = gen.random_system(3, 1, 2, rng)
    M = rng.standard_normal((5, 5))
    cov = M @ M.T / 5 + 0.1 * np.eye(5)
    Q, S, R = cov[:3, :3], cov[:3, 3:], cov[3:, 3:]
    K, Lam = _lti.kalman_gain(A, C, Q, S, R, np.ones(2))
    P = scipy.linalg.solve_discrete_are(A.T, C.T, Q, R, s=S)
    np.testing.assert_allclose(Lam, C @ P @ C.T + R, rtol=1e-9)
    np.testing.assert_allclose(K, (A @ P @ C.T + S) @ np.linalg.inv(Lam), rtol=1e-8, atol=1e-12)
    assert np.max(np.abs(np.linalg.eigvals(A - K @ C))) < 1
    # noise-free residuals (R at rounding level): no noise model
    K0, _ = _lti.kalman_gain(A, C, 1e-30 * Q, 1e-30 * S, 1e-30 * R, np.ones(2))
    assert np.all(K0 == 0)


def test_prepare_operating_point_and_trends():
    rng = np.random.default_rng(7)
    t = np.arange(500)
    u = rng.standard_normal((500, 1)) + 3.0
    y = rng.standard_normal((500, 1)) + 0.01 * t[:, None] - 1.0
    exps = [Experiment(u=u, y=y, dt=0.5), Experiment(u=u[:200] + 1, y=y[:200], dt=0.5)]
    p = _lti.prepare(exps, "mean")
    allu = np.concatenate([u, u[:200] + 1])
    np.testing.assert_allclose(p.u0, allu.mean(0), rtol=1e-14)
    np.testing.assert_allclose(p.u[0], u - allu.mean(0), rtol=1e-14)
    lin = _lti.prepare(exps[0], "linear")
    # linear detrending: zero mean and no remaining slope in every channel
    np.testing.assert_allclose(lin.y[0].mean(0), 0, atol=1e-12)
    np.testing.assert_allclose(np.polyfit(t, lin.y[0][:, 0], 1)[0], 0, atol=1e-14)
    assert lin.trends[0]["y_slope_per_s"]["y1"] == pytest.approx(0.02, abs=0.002)
    none = _lti.prepare(exps[0], "none")
    assert np.all(none.u0 == 0) and np.array_equal(none.u[0], u)


@pytest.mark.parametrize(
    "exps, offset, exc, match",
    [
        ([Experiment(u=np.ones(50), y=np.arange(50.0), dt=1.0)], "mean", IdentificationError, "constant"),
        ([Experiment(u=np.arange(50.0), y=np.ones(50), dt=1.0)], "mean", IdentificationError, "constant"),
        ([Experiment(u=np.zeros((50, 0)), y=np.arange(50.0), dt=1.0)], "mean", IdentificationError, "no input"),
        (
            [
                Experiment(u=np.arange(50.0), y=np.arange(50.0), dt=1.0),
                Experiment(u=np.arange(50.0), y=np.arange(50.0), dt=1.0, output_names=["z"]),
            ],
            "mean",
            DataError,
            "channels",
        ),
        ([Experiment(u=np.arange(50.0), y=np.arange(50.0), dt=1.0)], "median", OptionError, "offset"),
    ],
)
def test_prepare_errors(exps, offset, exc, match):
    with pytest.raises(exc, match=match):
        _lti.prepare(exps, offset)


def test_estimate_x0_for_kstep_predictions(gen):
    rng = np.random.default_rng(8)
    A, B, C, D, _ = gen.random_system(3, 1, 2, rng)
    K = 0.1 * rng.standard_normal((3, 2))
    u = rng.standard_normal((400, 1))
    x0 = rng.standard_normal(3)
    # data of the model itself with zero innovations: every k-step predictor reproduces them from
    # the true x0, so the least-squares x0 is the true one
    y = gen.ref_simulate(A, B, C, D, u, x0)
    for k in (1, 3, None):
        np.testing.assert_allclose(_lti.estimate_x0(A, B, C, D, K, u, y, k), x0, atol=1e-8)


def test_modal_and_schur_bd_regressions_agree(gen):
    from sysid import subspace

    rng = np.random.default_rng(9)
    A, B, C, D, _ = gen.random_system(4, 2, 2, rng, feedthrough=True)
    u = rng.standard_normal((600, 2))
    y = gen.ref_simulate(A, B, C, D, u, rng.standard_normal(4)) + 0.01 * rng.standard_normal((600, 2))
    Bm, Dm, (xm, ym) = subspace._bd_simulation(A, C, [u], [y], True)
    Bs, Ds, (xs, _) = subspace._bd_schur(A, C, [u], [y], True)
    # the same least-squares problem in two bases: equal to rounding
    np.testing.assert_allclose(Bm, Bs, atol=1e-10)
    np.testing.assert_allclose(Dm, Ds, atol=1e-10)
    np.testing.assert_allclose(xm[0], xs[0], atol=1e-9)
    # the joint estimate's x0 minimises over x0 alone: it is the least-squares x0 for its B, D
    # (the regression weighs the outputs as given: unit weights)
    x0 = _lti.estimate_x0(A, Bm, C, Dm, np.zeros((4, 2)), u, y, weight=np.ones(2))
    np.testing.assert_allclose(x0, xm[0], atol=1e-9)
    # and its fitted outputs are the simulation from that x0 (rows kept: one block)
    ref = gen.ref_simulate(A, Bm, C, Dm, u, xm[0])
    np.testing.assert_allclose(ym[0], ref, atol=1e-10 * np.abs(ref).max())
    np.testing.assert_allclose(Bm, B, atol=0.01)  # 1 % noise, 600 samples
