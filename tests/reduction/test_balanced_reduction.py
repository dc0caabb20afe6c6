"""Balanced truncation and residualisation: Lyapunov factors, HSV, the 2*sum(HSV) bound, DC matching,
agreement with python-control / SLICOT, names and dt, the stable/unstable split, bad input."""

from __future__ import annotations

import warnings

import control
import numpy as np
import pytest
import scipy.linalg
from hypothesis import given, reject, settings
from hypothesis import strategies as st

from reduction import (
    balanced_reduction,
    compare,
    freqresp,
    gramian_factors,
    hankel_singular_values,
    hinf_norm,
    lyapunov_factor,
    stable_unstable_split,
)
from sysid.errors import DataError, DimensionError, OptionError
from sysid.models import statespace

try:
    import slycot
except ImportError:  # pragma: no cover - slycot is installed in the project venv
    slycot = None
needs_slycot = pytest.mark.skipif(
    slycot is None, reason="slycot is not installed (python-control's balred/hsvd need it)"
)

W = np.logspace(-2, 2, 60)


def error_norm(full, red):
    """||G - Gr||_inf by the Hamiltonian method (checked against SLICOT and a grid elsewhere)."""
    A = scipy.linalg.block_diag(full.A, red.A)
    B = np.vstack([full.B, red.B])
    C = np.hstack([full.C, -red.C])
    D = full.D - red.D
    if A.shape[0] == 0:
        return float(np.linalg.norm(D, 2))
    return hinf_norm(control.ss(A, B, C, D, full.dt))[0]


def rel_freq_diff(a, b, w=W):
    Ga, Gb = freqresp(a, w), freqresp(b, w)
    return float(np.max(np.abs(Ga - Gb)) / np.max(np.abs(Ga)))


# ---------------------------------------------------------------------------------------------
# Lyapunov factors and Hankel singular values
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("kind", ["continuous", "discrete"])
@pytest.mark.parametrize("n, m", [(1, 1), (4, 1), (9, 3), (30, 2)])
def test_lyapunov_factor_solves_the_lyapunov_equation(mk, kind, n, m):
    sys = mk.random_stable(n * 10 + m, n, m, 1, discrete=kind == "discrete")
    A, B = np.asarray(sys.A), np.asarray(sys.B)
    L = lyapunov_factor(A, B, kind=kind)
    assert np.allclose(L, np.tril(L))  # lower triangular
    X = (
        scipy.linalg.solve_discrete_lyapunov(A, B @ B.T)
        if kind == "discrete"
        else scipy.linalg.solve_continuous_lyapunov(A, -B @ B.T)
    )
    # both solvers are backward stable; these random systems keep the Lyapunov operator's
    # condition below ~1e3, so 1e-10 relative to ||X|| is a safe margin over 1e-13 (measured)
    np.testing.assert_allclose(L @ L.T, X, rtol=0, atol=1e-10 * np.abs(X).max())
    # the residual of the equation itself
    res = A @ X @ A.T - X + B @ B.T if kind == "discrete" else A @ X + X @ A.T + B @ B.T
    assert np.abs(res).max() < 1e-10 * np.abs(X).max() * max(1.0, np.abs(A).max())


def test_lyapunov_factor_with_a_zero_column_and_rank_deficiency(mk):
    # B with a zero column and rank 1 in a 5-state system: a semidefinite Gramian, which a plain
    # Cholesky factorisation of the solution would reject
    sys = mk.random_stable(3, 5, 2, 1)
    B = np.asarray(sys.B).copy()
    B[:, 1] = 0.0
    A = np.diag([-1.0, -2.0, -3.0, -4.0, -5.0])
    B[:, 0] = [1.0, 0.0, 0.0, 1.0, 0.0]  # modes 2, 3, 5 uncontrollable
    L = lyapunov_factor(A, B)
    X = scipy.linalg.solve_continuous_lyapunov(A, -B @ B.T)
    np.testing.assert_allclose(L @ L.T, X, atol=1e-14)  # |X| <= 0.5: eps-level agreement
    assert np.linalg.matrix_rank(L, tol=1e-12) == 2


@needs_slycot
def test_hsv_agree_with_python_control_hsvd(mk):
    sys = mk.random_stable(11, 8, 2, 3)
    ours = hankel_singular_values(sys)
    ref = control.hsvd(sys)
    # control.hsvd squares the problem (eigenvalues of Wo Wc): agreement to ~1e-12 of sigma_1
    np.testing.assert_allclose(ours, ref, rtol=0, atol=1e-10 * ref[0])
    assert np.all(np.diff(ours) <= 0)


@needs_slycot
def test_hsv_discrete_agree_with_slicot_ab09ad(mk):
    # python-control's hsvd refuses discrete time; SLICOT's AB09AD with DICO='D' is the reference
    sys = mk.random_stable(12, 7, 2, 2, discrete=True)
    ours = hankel_singular_values(sys)
    A, B, C = (np.asarray(m) for m in (sys.A, sys.B, sys.C))
    ref = slycot.ab09ad("D", "B", "N", 7, 2, 2, A, B, C, nr=7, tol=0.0)[-1]
    np.testing.assert_allclose(ours, ref, rtol=0, atol=1e-12 * ref[0])  # both square-root methods


@needs_slycot
def test_small_hsv_resolved_to_eps_of_the_largest(mk):
    # heat equation: HSV from 0.29 down to 1e-34. Square-root factors from Hammarling's method
    # resolve them to ~1e-13 sigma_1 absolute (measured 5e-14); factoring scipy's Gramians
    # instead would give ~6e-10 sigma_1 (measured), so this test tells the two apart
    sys = mk.heat_equation(50)
    ours = hankel_singular_values(sys)
    A, B, C = (np.asarray(m) for m in (sys.A, sys.B, sys.C))
    with warnings.catch_warnings():  # "order 50 > minimal order 19": expected, HSV are returned for all 50
        warnings.simplefilter("ignore")
        ref = slycot.ab09ad("C", "B", "N", 50, 1, 1, A, B, C, nr=50, tol=0.0)[-1]
    assert np.max(np.abs(ours - ref)) <= 1e-12 * ref[0]
    # and the decade-by-decade decay is real: sigma_10 / sigma_1 ~ 6e-8 in both
    np.testing.assert_allclose(ours[:10], ref[:10], rtol=1e-6)


def test_hsv_are_invariant_under_state_scaling(mk):
    # physical units: scale states by 1e-6 .. 1e6; the HSV are coordinate-free
    sys = mk.random_stable(5, 6, 1, 2)
    T = np.diag(10.0 ** np.array([-6, -3, 0, 2, 4, 6]))
    Ti = np.linalg.inv(T)
    scaled = statespace(Ti @ sys.A @ T, Ti @ sys.B, sys.C @ T, sys.D, 0)
    np.testing.assert_allclose(
        hankel_singular_values(scaled), hankel_singular_values(sys), rtol=1e-10
    )  # the diagonal pre-balancing removes the scaling exactly (powers of 2), leaving rounding


def test_gramian_factors_give_both_gramians(mk):
    sys = mk.random_stable(8, 5, 2, 2)
    Lc, Lo = gramian_factors(sys)
    A, B, C = (np.asarray(m) for m in (sys.A, sys.B, sys.C))
    P = scipy.linalg.solve_continuous_lyapunov(A, -B @ B.T)
    Q = scipy.linalg.solve_continuous_lyapunov(A.T, -C.T @ C)
    np.testing.assert_allclose(Lc @ Lc.T, P, atol=1e-10 * np.abs(P).max())
    np.testing.assert_allclose(Lo @ Lo.T, Q, atol=1e-10 * np.abs(Q).max())


# ---------------------------------------------------------------------------------------------
# the a-priori bound (property tests)
# ---------------------------------------------------------------------------------------------
# The H-infinity norm is computed by the Hamiltonian (Bruinsma-Steinbuch) method, which stops with
# the certificate ||E||_inf < (1 + 2e-10) * value, i.e. an upper bound, not a grid lower bound.
# Tolerance: the HSV carry an absolute error of a few eps * sigma_1 * n and the reduced model's
# error a relative one of eps * cond; 1e-9 * sigma_1 covers both with a wide margin, and matters
# only when the bound is attained (removing the last state attains it at w = 0 or infinity).
@settings(max_examples=300, deadline=None, derandomize=True)
@given(
    seed=st.integers(0, 2**31 - 1),
    n=st.integers(2, 16),
    m=st.integers(1, 3),
    p=st.integers(1, 3),
    frac=st.floats(0.0, 1.0),
    discrete=st.booleans(),
    method=st.sampled_from(["truncate", "residualize"]),
)
def test_error_bound_holds(mk, seed, n, m, p, frac, discrete, method):
    sys = mk.random_stable(seed, n, m, p, discrete=discrete)
    r = 1 + int(frac * (n - 2) + 0.5) if n > 2 else 1
    hsv = hankel_singular_values(sys)
    if np.sum(hsv > max(n, m, p) * np.finfo(float).eps * hsv[0]) < r:
        reject()  # a draw that is non-minimal to working precision: that order is refused (tested below)
    red = balanced_reduction(sys, r, method=method)
    err = error_norm(sys, red.sys)
    assert red.error_bound == pytest.approx(2 * red.hsv[r:].sum(), rel=1e-15)
    assert err <= red.error_bound + 1e-9 * red.hsv[0]
    # and never better than the first removed HSV (the Hankel-norm lower bound, Glover 1984)
    assert err >= red.hsv[r] * (1 - 1e-8)


def test_removing_the_last_state_attains_the_bound(mk):
    # one removed HSV of multiplicity one: ||G - Gr||_inf = 2 sigma_n exactly (Glover 1984, thm 9.6)
    sys = mk.random_stable(21, 5, 1, 1)
    for method in ("truncate", "residualize"):
        red = balanced_reduction(sys, 4, method=method)
        assert error_norm(sys, red.sys) == pytest.approx(red.error_bound, rel=1e-7)


# ---------------------------------------------------------------------------------------------
# agreement with python-control / SLICOT
# ---------------------------------------------------------------------------------------------
@needs_slycot
@pytest.mark.parametrize("method, cmethod", [("truncate", "truncate"), ("residualize", "matchdc")])
def test_reduced_models_agree_with_control_balred(mk, method, cmethod):
    sys = mk.random_stable(31, 9, 2, 2)
    ours = balanced_reduction(sys, 4, method=method).sys
    ref = control.balred(sys, 4, method=cmethod)
    # both are the same mathematical object (unique up to state coordinates): the frequency
    # responses agree to rounding; 1e-9 of the peak allows for different orthogonalisations
    assert rel_freq_diff(ours, ref) < 1e-9


@needs_slycot
@pytest.mark.parametrize("method", ["truncate", "residualize"])
def test_discrete_reduced_models_agree_with_slicot(mk, method):
    # control.balred hard-codes DICO='C' (control 0.10.2), so SLICOT is called directly with 'D'.
    # For residualisation the balancing-free variant JOB='N' is the reference: with JOB='B'
    # (slycot 0.7.1) AB09ND's discrete result misses the full model's DC gain by ~1 % on this
    # model, which no DC-matching method may do (JOB='N' matches it to rounding)
    sys = mk.random_stable(32, 8, 1, 2, discrete=True)
    A, B, C, D = (np.asarray(m) for m in (sys.A, sys.B, sys.C, sys.D))
    if method == "truncate":
        nr, Ar, Br, Cr, _ = slycot.ab09ad("D", "B", "N", 8, 1, 2, A, B, C, nr=3, tol=0.0)
        Dr = D
    else:
        nr, Ar, Br, Cr, Dr, _, _ = slycot.ab09nd(
            "D", "N", "N", 8, 1, 2, A, B, C, D, alpha=1.0, nr=3, tol1=0.0, tol2=0.0
        )
    ref = control.ss(Ar[:nr, :nr], Br[:nr], Cr[:, :nr], Dr, 0.1)
    ours = balanced_reduction(sys, 3, method=method).sys
    assert rel_freq_diff(ours, ref, np.linspace(0, np.pi / 0.1, 80)) < 1e-9


def test_discrete_residualisation_is_the_bilinear_image_of_the_continuous_one(mk):
    # the reason the continuous-time bound holds in discrete time: residualising x2[k+1] = x2[k]
    # equals residualising dx2/dt = 0 on the bilinear transform (same HSV, same balanced basis)
    sysd = mk.random_stable(41, 7, 2, 1, discrete=True)
    direct = balanced_reduction(sysd, 3, method="residualize").sys
    viac = mk.bilinear_to_discrete(
        balanced_reduction(mk.bilinear_to_continuous(sysd), 3, method="residualize").sys, 0.1
    )
    assert rel_freq_diff(direct, viac, np.linspace(0, np.pi / 0.1, 80)) < 1e-10
    np.testing.assert_allclose(
        hankel_singular_values(sysd), hankel_singular_values(mk.bilinear_to_continuous(sysd)), rtol=1e-9
    )


# ---------------------------------------------------------------------------------------------
# DC matching, names, dt, the state maps
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("discrete", [False, True])
def test_residualisation_matches_the_dc_gain(mk, discrete):
    sys = mk.random_stable(51, 8, 2, 2, discrete=discrete)
    dc = np.real(freqresp(sys, [0.0])[0])
    red = balanced_reduction(sys, 2, method="residualize")
    np.testing.assert_allclose(np.real(freqresp(red.sys, [0.0])[0]), dc, rtol=1e-10, atol=1e-12 * np.abs(dc).max())
    # truncation does not (a sanity check that the test can fail)
    tr = balanced_reduction(sys, 2, method="truncate")
    assert np.abs(np.real(freqresp(tr.sys, [0.0])[0]) - dc).max() > 1e-6 * np.abs(dc).max()


def test_discrete_dc_matching_on_a_sampled_physical_model(mk):
    sysd = mk.discretize(mk.servo_like(), 1e-3)
    red = balanced_reduction(sysd, 2, method="residualize")
    assert red.sys.dt == 1e-3
    g_full = control.dcgain(sysd)
    g_red = control.dcgain(red.sys)
    # x has DC gain 2, v (a velocity) 0; I - A22 has cond ~1e3 here, so 1e-9 of the largest gain is safe
    np.testing.assert_allclose(g_red, g_full, rtol=0, atol=1e-9 * np.abs(g_full).max())


@pytest.mark.parametrize("discrete", [False, True])
@pytest.mark.parametrize("method", ["truncate", "residualize"])
def test_names_dt_and_state_maps(mk, discrete, method):
    sys = mk.random_stable(61, 6, 2, 3, discrete=discrete, dt=0.05)
    red = balanced_reduction(sys, 3, method=method)
    assert red.sys.state_labels == ["bt1", "bt2", "bt3"]
    assert red.kept == ("bt1", "bt2", "bt3") and red.removed == ("bt4", "bt5", "bt6")
    assert red.sys.input_labels == sys.input_labels and red.sys.output_labels == sys.output_labels
    assert red.sys.dt == sys.dt
    assert red.method == ("bt" if method == "truncate" else "bt-dc")
    assert red.full_state_names == tuple(sys.state_labels)
    np.testing.assert_allclose(red.restrict @ red.lift, np.eye(3), atol=1e-10)
    # truncation is a Petrov-Galerkin projection: Ar = restrict A lift, Br = restrict B
    if method == "truncate":
        np.testing.assert_allclose(red.restrict @ sys.A @ red.lift, red.sys.A, atol=1e-10)
        assert not np.any(red.lift_u)
    # in continuous time the truncated states stay balanced: equal, diagonal Gramians = the kept
    # HSV (Pernebo & Silverman 1982); in discrete time they do not (the truncated Stein equations
    # gain the term A12 P22 A12^T), so there is nothing to check there
    if method == "truncate" and not discrete:
        Lc, Lo = gramian_factors(red.sys)
        np.testing.assert_allclose(Lc @ Lc.T, np.diag(red.hsv[:3]), atol=1e-9 * red.hsv[0])
        np.testing.assert_allclose(Lo @ Lo.T, np.diag(red.hsv[:3]), atol=1e-9 * red.hsv[0])


def test_residualisation_lift_puts_removed_states_on_their_quasi_steady_state(mk):
    sys = mk.random_stable(62, 6, 1, 1)
    red = balanced_reduction(sys, 2, method="residualize")
    xr, u = np.array([0.3, -1.2]), np.array([0.7])
    x = red.lift @ xr + red.lift_u @ u
    # along the reduced dynamics the full derivative projected on the kept coordinates is the reduced one
    np.testing.assert_allclose(red.restrict @ (sys.A @ x + sys.B @ u), red.sys.A @ xr + red.sys.B @ u, atol=1e-10)
    np.testing.assert_allclose(sys.C @ x + sys.D @ u, red.sys.C @ xr + red.sys.D @ u, atol=1e-10)


def test_full_order_is_a_balanced_realisation_with_zero_bound(mk):
    sys = mk.random_stable(63, 4, 1, 1)
    red = balanced_reduction(sys, 4)
    assert red.error_bound == 0.0
    assert rel_freq_diff(sys, red.sys) < 1e-10


# ---------------------------------------------------------------------------------------------
# unstable models
# ---------------------------------------------------------------------------------------------
def _unstable_model(mk):
    # stable part: a random 6-state model; unstable part: an integrator and a pole at +0.5
    s = mk.random_stable(71, 6, 2, 2)
    A = scipy.linalg.block_diag(np.asarray(s.A), [[0.0]], [[0.5]])
    rng = np.random.default_rng(71)
    B = np.vstack([np.asarray(s.B), rng.standard_normal((2, 2))])
    C = np.hstack([np.asarray(s.C), rng.standard_normal((2, 2))])
    T = rng.standard_normal((8, 8)) + 4 * np.eye(8)  # mix the coordinates
    Ti = np.linalg.inv(T)
    return statespace(Ti @ A @ T, Ti @ B, C @ T, s.D, 0, input_names=["a", "b"], output_names=["p", "q"])


def test_unstable_model_is_refused_without_the_split(mk):
    with pytest.raises(OptionError, match="unstable.*unstable='keep'"):
        balanced_reduction(_unstable_model(mk), 4)
    with pytest.raises(OptionError, match="unstable='keep'"):
        hankel_singular_values(_unstable_model(mk))


def test_stability_is_decided_pole_by_pole_not_against_the_fastest_mode():
    """MATLAB's stabsep boundary, Re p < -1e-9 max(1, |Im p|), floored at the rounding of computed
    eigenvalues (1000 eps rho). A -0.005 1/s mode beside a -1e7 1/s one is stable (a bound of 1e-9
    rho put it on the unstable side), and its Hankel singular values are scipy's; an integrator
    hidden by a rotation of the same model, computed as -3e-10, stays unstable."""
    A = np.diag([-5e-3, -1.0, -50.0, -1e7])
    B, C = np.ones((4, 1)), np.ones((1, 4))
    P = scipy.linalg.solve_continuous_lyapunov(A, -B @ B.T)
    Q = scipy.linalg.solve_continuous_lyapunov(A.T, -C.T @ C)
    ref = np.sort(np.sqrt(np.abs(np.linalg.eigvals(P @ Q))))[::-1]
    hsv = hankel_singular_values(statespace(A, B, C, [[0.0]], 0))
    np.testing.assert_allclose(hsv, ref, rtol=1e-8)
    assert balanced_reduction(statespace(A, B, C, [[0.0]], 0), 1).sys.nstates == 1
    R = np.linalg.qr(np.random.default_rng(4).standard_normal((4, 4)))[0]
    hidden = statespace(R @ np.diag([0.0, -1.0, -50.0, -1e7]) @ R.T, R @ B, C @ R.T, [[0.0]], 0)
    assert abs(np.linalg.eigvals(np.asarray(hidden.A)).real.max()) > 1e-10  # not an exact zero
    with pytest.raises(OptionError, match="1 unstable or marginally stable pole"):
        hankel_singular_values(hidden)
    with pytest.raises(OptionError, match="pass the stable part of stable_unstable_split"):
        gramian_factors(hidden)


@pytest.mark.parametrize("method", ["truncate", "residualize"])
def test_unstable_modes_kept_and_stable_part_reduced(mk, method):
    sys = _unstable_model(mk)
    red = balanced_reduction(sys, 4, method=method, unstable="keep")
    assert red.n_unstable == 2
    assert red.kept == ("bt1", "bt2", "btu1", "btu2")
    poles = np.sort_complex(np.linalg.eigvals(red.sys.A))
    unstable = poles[poles.real >= -1e-9]
    np.testing.assert_allclose(np.sort(unstable.real), [0.0, 0.5], atol=1e-8)  # kept exactly (rounding)
    # G - Gr = Gs - Gs_r: the bound holds on the stable parts
    split = stable_unstable_split(sys)
    split_r = stable_unstable_split(red.sys)
    err = error_norm(split.stable, split_r.stable)
    assert err <= red.error_bound + 1e-9 * red.hsv[0]
    np.testing.assert_allclose(red.hsv, hankel_singular_values(sys, unstable="keep"), rtol=1e-9)
    assert len(red.hsv) == 6


def test_order_below_the_unstable_count_is_refused(mk):
    with pytest.raises(OptionError, match="below the number of unstable modes 2"):
        balanced_reduction(_unstable_model(mk), 1, unstable="keep")


@pytest.mark.parametrize("name", ["load_emulator", "quarter_car"])
def test_split_path_on_a_physical_linearisation(name):
    """States in Pa beside rad/s: the ordered Schur form of the split (which LAPACK does not
    balance) gave the load emulator's small HSVs 95 % off; with the split path balanced first,
    ``unstable="keep"`` on a stable model is ``unstable="error"`` to rounding."""
    from plants import get_plant
    from reduction import freqresp

    p = get_plant(name)
    G = p.linearize(p.operating_point())
    keep = balanced_reduction(G, 4, method="residualize", unstable="keep")
    plain = balanced_reduction(G, 4, method="residualize", unstable="error")
    np.testing.assert_allclose(keep.hsv, plain.hsv, rtol=1e-9, atol=1e-12 * np.max(plain.hsv))
    w = np.logspace(-2, 3, 40)
    Fk, Fp = freqresp(keep.sys, w), freqresp(plain.sys, w)
    np.testing.assert_allclose(Fk, Fp, rtol=0, atol=1e-9 * np.abs(Fp).max())


def test_stable_unstable_split_adds_up(mk):
    sys = _unstable_model(mk)
    sp = stable_unstable_split(sys)
    assert sp.stable.nstates == 6 and sp.unstable.nstates == 2
    assert np.all(np.linalg.eigvals(sp.stable.A).real < 0)
    assert np.all(np.linalg.eigvals(sp.unstable.A).real >= -1e-12)
    w = np.logspace(-1, 2, 40)  # away from the integrator's pole at 0
    G = freqresp(sys, w)
    np.testing.assert_allclose(freqresp(sp.stable, w) + freqresp(sp.unstable, w), G, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(sp.transform @ sp.inverse, np.eye(8), atol=1e-10)
    assert sp.stable.input_labels == ["a", "b"] and sp.unstable.output_labels == ["p", "q"]


# ---------------------------------------------------------------------------------------------
# bad input
# ---------------------------------------------------------------------------------------------
def _nonminimal():
    # two modes of which one is uncontrollable: numerically minimal order 1
    return statespace(np.diag([-1.0, -2.0]), [[1.0], [0.0]], [[1.0, 1.0]], [[0.0]], 0)


BAD = [
    (
        "not a StateSpace",
        lambda mk: balanced_reduction(control.tf([1], [1, 1]), 1),
        DimensionError,
        "control.StateSpace",
    ),
    (
        "order 0",
        lambda mk: balanced_reduction(mk.random_stable(1, 3), 0),
        OptionError,
        r"order=0 must be an integer in 1\.\.3",
    ),
    ("order > n", lambda mk: balanced_reduction(mk.random_stable(1, 3), 4), OptionError, r"in 1\.\.3"),
    (
        "order float",
        lambda mk: balanced_reduction(mk.random_stable(1, 3), 2.0),
        OptionError,
        "must be an integer",
    ),
    (
        "order bool",
        lambda mk: balanced_reduction(mk.random_stable(1, 3), True),
        OptionError,
        "must be an integer",
    ),
    (
        "unknown method",
        lambda mk: balanced_reduction(mk.random_stable(1, 3), 1, method="hankel"),
        OptionError,
        "unknown method",
    ),
    (
        "unknown unstable",
        lambda mk: balanced_reduction(mk.random_stable(1, 3), 1, unstable="drop"),
        OptionError,
        "unknown unstable",
    ),
    (
        "static gain",
        lambda mk: balanced_reduction(statespace([], [], [], [[1.0]], 0), 1),
        OptionError,
        "static gain",
    ),
    (
        "NaN matrix",
        lambda mk: balanced_reduction(control.ss([[np.nan]], [[1.0]], [[1.0]], [[0.0]]), 1),
        DataError,
        "NaN",
    ),
    (
        "non-minimal order",
        lambda mk: balanced_reduction(_nonminimal(), 2),
        OptionError,
        "numerically minimal order 1",
    ),
    (
        "zero B",
        lambda mk: balanced_reduction(statespace(-np.eye(3), np.zeros((3, 1)), np.ones((1, 3)), [[0.0]], 0), 1),
        OptionError,
        "every Hankel singular value of the stable part is zero",
    ),
    (
        "entries whose squares overflow",
        lambda mk: balanced_reduction(statespace(-np.eye(2), [[1e200], [1.0]], [[1.0, 1.0]], [[0.0]], 0), 1),
        DataError,
        r"sys.B has an entry of 1e\+200",
    ),
    (
        "compare with a NaN reduced model",
        lambda mk: compare(mk.random_stable(1, 3), statespace([[np.nan]], [[1.0]], [[1.0]], [[0.0]], 0)),
        DataError,
        "reduced.A holds NaN",
    ),
    ("unstable factor", lambda mk: lyapunov_factor([[1.0]], [[1.0]]), OptionError, "Hurwitz"),
    (
        "unstable discrete factor",
        lambda mk: lyapunov_factor([[1.0]], [[1.0]], kind="discrete"),
        OptionError,
        "unit circle",
    ),
    (
        "factor shapes",
        lambda mk: lyapunov_factor(np.eye(2), np.ones((3, 1))),
        DimensionError,
        r"should be \(2, m\)",
    ),
    (
        "factor kind",
        lambda mk: lyapunov_factor(-np.eye(2), np.ones((2, 1)), kind="z"),
        OptionError,
        "unknown kind",
    ),
]


@pytest.mark.parametrize("call, exc, match", [b[1:] for b in BAD], ids=[b[0] for b in BAD])
def test_bad_input(mk, call, exc, match):
    with pytest.raises(exc, match=match):
        call(mk)
