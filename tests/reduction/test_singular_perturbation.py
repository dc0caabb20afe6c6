"""Singular perturbation on named states: formulas (continuous, discrete), linear fast coordinates,
the time-scale diagnostic, participation factors, the fast-state suggestion, bad input."""

from __future__ import annotations

import warnings

import control
import numpy as np
import pytest

from reduction import freqresp, participation_factors, residualize, suggest_fast
from sysid.errors import DataError, DimensionError, OptionError, SolverError
from sysid.models import statespace

W = np.logspace(-2, 3, 60)


def rel_freq_diff(a, b, w=W):
    Ga, Gb = freqresp(a, w), freqresp(b, w)
    return float(np.max(np.abs(Ga - Gb)) / np.max(np.abs(Ga)))


def velocity_source(eps=1e-3, c=2.0, a=50.0, dt=None):
    """x' = v, v' = -(v - c xv)/eps, xv' = a (u - xv): the velocity v relaxes to c xv with time constant eps.

    The fast coordinate is the flow mismatch eta = v - c xv (PLANTS.md sec. 1, R2, in miniature).
    """
    A = np.array([[0.0, 1.0, 0.0], [0.0, -1.0 / eps, c / eps], [0.0, 0.0, -a]])
    B = np.array([[0.0], [0.0], [a]])
    C = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    return statespace(
        A, B, C, np.zeros((2, 1)), 0, input_names=["u"], output_names=["x", "v"], state_names=["x", "v", "xv"]
    )


# ---------------------------------------------------------------------------------------------
# the formulas
# ---------------------------------------------------------------------------------------------
@pytest.mark.skipif(not hasattr(control, "modred"), reason="python-control without modred")
def test_continuous_residualisation_agrees_with_control_modred(mk):
    sys = mk.random_stable(101, 6, 2, 2)
    red = residualize(sys, ["x2", "x5"])
    ref = control.modred(sys, [1, 4], method="matchdc")
    # the same four equations; both solve A22 by LU: agreement to rounding
    assert rel_freq_diff(red.sys, ref) < 1e-12
    assert red.kept == ("x1", "x3", "x4", "x6") and red.removed == ("x2", "x5")
    assert red.sys.state_labels == ["x1", "x3", "x4", "x6"]
    assert red.sys.input_labels == ["u1", "u2"] and red.sys.output_labels == ["y1", "y2"]
    assert red.sys.dt == 0 and red.method == "spa" and red.error_bound is None and red.hsv.size == 0


@pytest.mark.parametrize("discrete", [False, True])
def test_dc_gain_is_kept_and_the_lift_is_the_quasi_steady_state(mk, discrete):
    sys = mk.random_stable(102, 7, 2, 3, discrete=discrete, dt=0.02)
    red = residualize(sys, ["x1", "x4", "x6"])
    assert red.sys.dt == sys.dt
    dc = np.real(freqresp(sys, [0.0])[0])
    np.testing.assert_allclose(np.real(freqresp(red.sys, [0.0])[0]), dc, rtol=0, atol=1e-10 * np.abs(dc).max())
    # on the manifold x = lift xr + lift_u u: continuous dx_f/dt = 0, discrete x_f[k+1] = x_f[k]
    xr, u = np.array([0.4, -1.0, 2.0, 0.3]), np.array([1.5, -0.5])
    x = red.lift @ xr + red.lift_u @ u
    f = [0, 3, 5]
    nxt = sys.A @ x + sys.B @ u
    target = x[f] if discrete else np.zeros(3)
    np.testing.assert_allclose(nxt[f], target, atol=1e-10 * np.abs(x).max())
    # the kept states are the physical ones, the reduced dynamics their equations on the manifold
    np.testing.assert_allclose(x[[1, 2, 4, 6]], xr, atol=1e-14)
    np.testing.assert_allclose(nxt[[1, 2, 4, 6]], red.sys.A @ xr + red.sys.B @ u, atol=1e-10 * np.abs(nxt).max())
    np.testing.assert_allclose(sys.C @ x + sys.D @ u, red.sys.C @ xr + red.sys.D @ u, atol=1e-10)


def test_discrete_residualisation_is_the_bilinear_image_of_the_continuous_one(mk):
    # x_f[k+1] = x_f[k] in discrete time is dx_f/dt = 0 after z = (1 + s)/(1 - s), for any split
    sysd = mk.random_stable(103, 6, 1, 2, discrete=True)
    direct = residualize(sysd, ["x2", "x3"]).sys
    viac = mk.bilinear_to_discrete(residualize(mk.bilinear_to_continuous(sysd), ["x2", "x3"]).sys, 0.1)
    assert rel_freq_diff(direct, viac, np.linspace(0, np.pi / 0.1, 80)) < 1e-10


def test_discrete_residualisation_of_a_sampled_model_approaches_the_continuous_one(mk):
    # sampling fast enough, the discrete reduction of the sampled model and the continuous reduction
    # agree at low frequency: the two residualisations describe the same quasi-steady state
    sys = mk.servo_like()
    red_c = residualize(sys, ["xf"]).sys
    red_d = residualize(mk.discretize(sys, 1e-5), ["xf"]).sys
    w = np.logspace(-1, 2, 30)
    Gc, Gd = freqresp(red_c, w), freqresp(red_d, w)
    # ZOH sampling at 1e-5 s: a half-sample delay w dt/2 <= 5e-4 rad of phase, plus O(dt/tau_f) = 5 %
    # ... of the (already small) flapper correction; 2e-3 relative to the response is ample
    assert np.max(np.abs(Gc - Gd)) < 2e-3 * np.max(np.abs(Gc))


def test_state_scaling_does_not_matter(mk):
    # pressures in Pa beside positions in m: states scaled by 1e-7 .. 1e7 make the raw A22
    # condition number ~1e14, far above max_cond; residualisation is scale-invariant, and so is the
    # balanced condition number that residualize checks
    sys = mk.random_stable(104, 5, 1, 1)
    s = np.array([1.0, 1e-7, 1e7, 1.0, 1e3])
    T, Ti = np.diag(s), np.diag(1 / s)
    scaled = statespace(Ti @ sys.A @ T, Ti @ sys.B, sys.C @ T, sys.D, 0, state_names=sys.state_labels)
    A22 = np.asarray(scaled.A)[np.ix_([1, 2], [1, 2])]
    assert np.linalg.cond(A22) > 1e12
    a = residualize(sys, ["x2", "x3"])
    b = residualize(scaled, ["x2", "x3"])
    assert rel_freq_diff(a.sys, b.sys) < 1e-10
    assert b.cond < 1e3 and a.cond < 1e3


# ---------------------------------------------------------------------------------------------
# fast coordinates that are combinations of states
# ---------------------------------------------------------------------------------------------
def test_flow_mismatch_coordinate_gives_the_velocity_source_model():
    eps, c, a = 1e-3, 2.0, 50.0
    sys = velocity_source(eps, c, a)
    red = residualize(sys, ["eta"], coordinates={"eta": {"v": 1.0, "xv": -c}})
    assert red.kept == ("x", "xv") and red.removed == ("eta",)
    assert red.sys.state_labels == ["x", "xv"]
    # eta' = -eta/eps - c a (u - xv)  =>  eta = -eps c a (u - xv) on the manifold, so
    # x' = v = eta + c xv = c (1 + eps a) xv - eps c a u  and  v = c (1 + eps a) xv - eps c a u
    np.testing.assert_allclose(red.sys.A, [[0.0, c * (1 + eps * a)], [0.0, -a]], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(red.sys.B, [[-eps * c * a], [a]], rtol=1e-12)
    np.testing.assert_allclose(red.sys.C, [[1.0, 0.0], [0.0, c * (1 + eps * a)]], rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(red.sys.D, [[0.0], [-eps * c * a]], rtol=1e-12, atol=1e-15)
    # the lift recovers the physical velocity on the manifold: v = c xv + eta
    xr, u = np.array([0.1, 0.02]), np.array([0.03])
    x = red.lift @ xr + red.lift_u @ u
    assert x[1] == pytest.approx(c * xr[1] - eps * c * a * (u[0] - xr[1]), rel=1e-12)
    # time scales: boundary layer -1/eps, slow poles 0 and -a: epsilon = a * eps exactly
    ts = red.timescale
    assert ts.fast_rate == pytest.approx(1 / eps, rel=1e-12)
    assert ts.slow_rate == pytest.approx(a, rel=1e-12)
    assert ts.epsilon == pytest.approx(a * eps, rel=1e-12)


def test_residualising_the_state_itself_is_a_different_but_close_model():
    # holding v (instead of eta) quasi-steady gives v = c xv: the O(eps) correction is lost
    eps, c, a = 1e-3, 2.0, 50.0
    sys = velocity_source(eps, c, a)
    naive = residualize(sys, ["v"])
    np.testing.assert_allclose(naive.sys.A, [[0.0, c], [0.0, -a]], atol=1e-12)
    coord = residualize(sys, ["eta"], coordinates={"eta": {"v": 1.0, "xv": -c}})
    w = np.logspace(-1, 2.5, 40)
    e_naive = np.max(np.abs(freqresp(naive.sys, w) - freqresp(sys, w))[:, 0, 0] / np.abs(freqresp(sys, w))[:, 0, 0])
    e_coord = np.max(np.abs(freqresp(coord.sys, w) - freqresp(sys, w))[:, 0, 0] / np.abs(freqresp(sys, w))[:, 0, 0])
    assert e_coord < e_naive  # the right fast coordinate is the better approximation


def test_explicit_slow_states_choose_what_the_coordinate_replaces():
    eps, c, a = 1e-3, 2.0, 50.0
    sys = velocity_source(eps, c, a)
    # eta may instead stand in for xv, keeping (x, v): a legitimate, different coordinate system
    red = residualize(sys, ["eta"], coordinates={"eta": {"v": 1.0, "xv": -c}}, slow=["v", "x"])
    assert red.kept == ("x", "v")  # in the model's order
    # the position output integrates (infinite DC gain); the velocity channel's gain is c at DC.
    # At w = 1e-6 rad/s, 1e-8 of the full model's value stays far from both the O(w) drift and
    # the rounding of the integrator's 1/w
    g = freqresp(sys, [1e-6])[0, 1, 0]
    assert abs(g - c) < 1e-6
    assert abs(freqresp(red.sys, [1e-6])[0, 1, 0] - g) < 1e-8 * abs(g)
    assert not np.any(np.isfinite(freqresp(red.sys, [0.0])))  # a pole at s = 0: inf/nan, not an exception


def test_coordinates_mixed_with_plain_fast_states(mk):
    # the R2 pattern: plain fast states (the flapper) plus a combination (the flow mismatch)
    sys = mk.servo_like()
    red = residualize(sys, ["xf", "eta"], coordinates={"eta": {"v": 1.0, "xv": -0.5}})
    assert red.kept == ("x", "xv")
    assert red.sys.state_labels == ["x", "xv"]
    np.testing.assert_allclose(red.restrict, [[1, 0, 0, 0], [0, 0, 1, 0]])
    np.testing.assert_allclose(red.restrict @ red.lift, np.eye(2), atol=1e-14)


# ---------------------------------------------------------------------------------------------
# the time-scale diagnostic
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("discrete", [False, True])
def test_epsilon_of_a_triangular_two_time_scale_model(mk, discrete):
    # x2 is driven by x1 but does not act back: A22 = -100, A_r = -1, epsilon = 0.01 exactly;
    # the discrete model samples the same poles, so |ln z| / dt gives the same rates
    sys = statespace([[-1.0, 0.0], [1.0, -100.0]], [[1.0], [0.0]], [[0.0, 1.0]], [[0.0]], 0)
    if discrete:
        sys = mk.discretize(sys, 1e-3)
    ts = residualize(sys, [sys.state_labels[1]]).timescale
    assert ts.epsilon == pytest.approx(0.01, rel=1e-9)
    assert ts.pole_shift == pytest.approx(0.0, abs=1e-9)
    # a triangular A: the full poles are exactly the slow ones and the boundary layer's
    both = np.concatenate([ts.slow_poles, ts.fast_poles])
    np.testing.assert_allclose(np.sort(np.abs(ts.full_poles)), np.sort(np.abs(both)), rtol=1e-9)


@pytest.mark.parametrize("discrete", [False, True])
def test_pole_shift_is_relative_to_the_full_pole(mk, discrete):
    """A coupled pair, A = 10 [[-1, 1], [1, -100]]: the quasi-steady pole is 10 (-1 + 1/100) =
    -9.9 and the full slow pole 10 (-101 + sqrt(99^2 + 4)) / 2 = -9.89899; the shift is their
    distance over the full pole's size, 1.03e-4 (the absolute distance is ten times that)."""
    sys = statespace([[-10.0, 10.0], [10.0, -1000.0]], [[1.0], [0.0]], [[1.0, 0.0]], [[0.0]], 0)
    if discrete:
        sys = mk.discretize(sys, 1e-4)
    ts = residualize(sys, [sys.state_labels[1]]).timescale
    full_slow = 10.0 * (-101.0 + np.sqrt(99.0**2 + 4.0)) / 2.0
    # the discrete residualisation of the sampled model differs from the continuous one by O(rate dt)
    rel = 1e-3 if discrete else 1e-9
    assert ts.pole_shift == pytest.approx(abs(-9.9 - full_slow) / abs(full_slow), rel=rel)
    assert ts.epsilon == pytest.approx(9.9 / 1000.0, rel=rel)  # reduced pole over the boundary layer's A22


def test_an_invalid_split_shows_epsilon_above_one(mk):
    # residualising the load velocity v (about 5 rad/s) while keeping the spool (150 rad/s) and the
    # flapper (5000 rad/s) inverts the time scales: epsilon >> 1 says so
    sys = mk.servo_like()
    good = residualize(sys, ["xf"]).timescale
    bad = residualize(sys, ["v"]).timescale
    assert good.epsilon == pytest.approx(150 / 5000, rel=1e-6)  # spool over flapper
    assert bad.epsilon > 1


# ---------------------------------------------------------------------------------------------
# participation factors and the suggestion
# ---------------------------------------------------------------------------------------------
def test_participation_of_a_diagonal_model_is_the_identity():
    sys = statespace(
        np.diag([-3.0, -1.0, -200.0]),
        np.ones((3, 1)),
        np.ones((1, 3)),
        [[0.0]],
        0,
        state_names=["b", "a", "c"],
    )
    p = participation_factors(sys)
    np.testing.assert_allclose(p.rates, [1.0, 3.0, 200.0])
    # modes sorted by rate: a (1), b (3), c (200); each mode is one state
    np.testing.assert_allclose(p.factors, [[0, 1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-15)


def test_participation_is_unit_free_and_normalised(mk):
    sys = mk.random_stable(111, 6, 1, 1)
    s = 10.0 ** np.array([-5, 0, 3, -2, 6, 1])
    scaled = statespace(np.diag(1 / s) @ sys.A @ np.diag(s), np.diag(1 / s) @ sys.B, sys.C @ np.diag(s), sys.D, 0)
    a, b = participation_factors(sys), participation_factors(scaled)
    np.testing.assert_allclose(a.factors.sum(axis=0), 1.0, rtol=1e-12)
    np.testing.assert_allclose(b.factors, a.factors, atol=1e-9)  # p_ki = |l_ki r_ki| is scale-free
    np.testing.assert_allclose(b.rates, a.rates, rtol=1e-9)


def test_suggest_fast_finds_the_flapper_then_the_spool(mk):
    sys = mk.servo_like()
    s = suggest_fast(sys)  # largest rate gap: 150 -> 5000 (33x) beats 5 -> 150 (30x)
    assert s.fast == ("xf",) and s.slow == ("x", "v", "xv")
    assert s.gap == pytest.approx(5000 / 150, rel=1e-9)
    s2 = suggest_fast(sys, 2)
    assert s2.fast == ("xv", "xf")
    assert s2.gap == pytest.approx(150 / 5.0, rel=1e-6)
    assert s2.fast_share[3] > 0.99 and s2.fast_share[0] < 0.01
    # said in kept states (the CLI's --order), with only the neighbours that keep the pair together
    with pytest.raises(OptionError, match=r"keeping 1 of 4 states \(n_fast=3\) splits the complex pair .*; keep 2 st"):
        suggest_fast(sys, 3)
    pair = statespace([[-1.0, 5.0], [-5.0, -1.0]], [[1.0], [0.0]], [[1.0, 0.0]], [[0.0]], 0)
    with pytest.raises(OptionError, match="no order next to it keeps the pair together"):
        suggest_fast(pair, 1)


def test_an_integrator_is_never_suggested_as_fast():
    # rates 0 (integrator), 1, 100: the gap 0 -> 1 is infinite but an integrator is never fast
    A = np.array([[0.0, 1.0, 0.0], [0.0, -1.0, 1.0], [0.0, 0.0, -100.0]])
    sys = statespace(A, [[0.0], [0.0], [100.0]], [[1.0, 0.0, 0.0]], [[0.0]], 0, state_names=["p", "v", "i"])
    s = suggest_fast(sys)
    assert s.fast == ("i",) and s.gap == pytest.approx(100.0)


def test_a_near_integrator_does_not_decide_the_split():
    # rates 1e-4 (a leaky integrator), 1 and 100: the largest ratio (1e4, right above the
    # near-integrator) would leave only the integrator; the split goes to the 1 -> 100 gap instead
    A = np.array([[-1e-4, 1.0, 0.0], [0.0, -1.0, 1.0], [0.0, 0.0, -100.0]])
    sys = statespace(A, [[0.0], [0.0], [100.0]], [[1.0, 0.0, 0.0]], [[0.0]], 0, state_names=["p", "v", "i"])
    s = suggest_fast(sys)
    assert s.fast == ("i",) and s.gap == pytest.approx(100.0, rel=1e-3)
    assert suggest_fast(sys, 2).fast == ("v", "i")  # an explicit n_fast is taken as given


def test_suggestion_then_residualisation_round_trip(mk):
    sys = mk.servo_like()
    s = suggest_fast(sys, 2)
    red = residualize(sys, list(s.fast))
    assert red.kept == s.slow
    assert red.timescale.epsilon < 0.05


# ---------------------------------------------------------------------------------------------
# singular and badly conditioned fast blocks; bad input
# ---------------------------------------------------------------------------------------------
def test_integrator_in_the_fast_set_is_refused_with_the_condition_number():
    sys = statespace([[0.0, 1.0], [0.0, -10.0]], [[0.0], [1.0]], [[1.0, 0.0]], [[0.0]], 0, state_names=["p", "v"])
    with pytest.raises(OptionError, match=r"A22 of the fast set \['p'\] is singular .*condition number inf"):
        residualize(sys, ["p"])


def test_discrete_unit_pole_in_the_fast_set_is_refused():
    sys = statespace([[1.0, 0.01], [0.0, 0.5]], [[0.0], [1.0]], [[1.0, 0.0]], [[0.0]], 0.01, state_names=["p", "v"])
    with pytest.raises(OptionError, match=r"I - A22 \(discrete time\) .* is singular"):
        residualize(sys, ["p"])


def test_badly_conditioned_fast_block_reports_its_condition_number():
    # two fast states whose difference is an (almost) integrator: cond(A22) ~ 4e12
    A = np.array([[-1.0, 0.1, 0.1], [0.0, -1.0, 1.0], [0.0, 1.0, -1.0 - 1e-12]])
    sys = statespace(A, np.ones((3, 1)), np.ones((1, 3)), [[0.0]], 0, state_names=["s", "f1", "f2"])
    with pytest.raises(OptionError, match=r"condition number [0-9.]+e\+1[0-9] > 1e\+10"):
        residualize(sys, ["f1", "f2"])
    # a looser max_cond lets it through
    assert residualize(sys, ["f1", "f2"], max_cond=1e14).cond > 1e12


# ---------------------------------------------------------------------------------------------
# the corrected and invariant slow manifolds
# ---------------------------------------------------------------------------------------------
def two_time_scale(seed, eps, ns=3, nf=3, m=2, p=2):
    """``[[A11, A12], [A21/eps, A22/eps]]``: slow rates about 1, fast ones about 1/eps (A22 Hurwitz)."""
    rng = np.random.default_rng(seed)
    A11 = rng.standard_normal((ns, ns)) - 2.0 * np.eye(ns)
    A22 = rng.standard_normal((nf, nf))
    A22 -= (max(np.linalg.eigvals(A22).real) + 1.0) * np.eye(nf)
    A = np.block([[A11, rng.standard_normal((ns, nf))], [rng.standard_normal((nf, ns)) / eps, A22 / eps]])
    B = np.vstack([rng.standard_normal((ns, m)), rng.standard_normal((nf, m)) / eps])
    names = [f"s{i}" for i in range(ns)] + [f"f{i}" for i in range(nf)]
    sys = statespace(A, B, rng.standard_normal((p, ns + nf)), rng.standard_normal((p, m)), 0, state_names=names)
    return sys, names[ns:]


def slow_pole_error(red, sys, ns):
    """Largest distance of the reduced poles from the full model's ``ns`` slowest, relative to their size."""
    full = np.linalg.eigvals(np.asarray(sys.A))
    slow = full[np.argsort(np.abs(np.log(full)) if red.sys.dt else np.abs(full))][:ns]
    got = np.linalg.eigvals(np.asarray(red.sys.A))
    return max(float(np.min(np.abs(slow - g)) / np.abs(slow).min()) for g in got)


@pytest.mark.parametrize("discrete", [False, True])
@pytest.mark.parametrize("seed", range(6))
def test_the_invariant_manifold_keeps_the_slow_poles_and_every_manifold_the_steady_state(mk, seed, discrete):
    sys, fast = two_time_scale(seed, 0.05)
    if discrete:
        sys = mk.discretize(sys, 0.02)
    reds = {m: residualize(sys, fast, manifold=m) for m in ("quasi-steady", "corrected", "invariant")}
    # the exact slow manifold: the reduced poles are the full model's three slowest
    assert slow_pole_error(reds["invariant"], sys, 3) < 1e-9
    # ... which the quasi-steady reduction misses by O(epsilon), the corrected one by O(epsilon^2)
    errs = [slow_pole_error(reds[m], sys, 3) for m in ("quasi-steady", "corrected")]
    assert errs[1] < errs[0] and errs[0] > 1e-4
    A, B = np.asarray(sys.A), np.asarray(sys.B)
    x_ss = np.linalg.solve((np.eye(6) if discrete else 0) - A, B)  # steady state per unit input
    for m, r in reds.items():
        assert r.manifold == m and r.sys.state_labels == sys.state_labels[:3] and r.sys.dt == sys.dt
        Ar, Br = np.asarray(r.sys.A), np.asarray(r.sys.B)
        # the kept states' steady state, the lift's full state and the DC gain are exact on all three
        xr_ss = np.linalg.solve((np.eye(3) if discrete else 0) - Ar, Br)
        np.testing.assert_allclose(xr_ss, x_ss[:3], rtol=1e-8, atol=1e-10 * np.abs(x_ss).max())
        np.testing.assert_allclose(
            np.asarray(r.lift) @ xr_ss + np.asarray(r.lift_u), x_ss, rtol=1e-8, atol=1e-10 * np.abs(x_ss).max()
        )
        g, gr = (np.real(control.dcgain(s)) for s in (sys, r.sys))
        np.testing.assert_allclose(gr, g, rtol=1e-8, atol=1e-10 * np.abs(g).max())


@pytest.mark.parametrize("discrete", [False, True])
def test_the_invariant_manifold_of_weakly_separated_models(mk, discrete):
    """epsilon = 0.3: wherever the full model's three slowest rates are below the other three (no
    complex pair across the cut), the invariant manifold is found, and it is invariant:
    ``A lift = lift A_r`` (the unforced full model stays on it), an independent check."""
    found = 0
    for seed in range(40):
        sys, fast = two_time_scale(seed, 0.3)
        if discrete:
            sys = mk.discretize(sys, 0.05)
        p = np.linalg.eigvals(np.asarray(sys.A))
        rates = np.sort(np.abs(np.log(p)) / 0.05 if discrete else np.abs(p))
        if not rates[2] < rates[3] * (1 - 1e-6):
            with pytest.raises(SolverError, match="not separated from the next"):
                residualize(sys, fast, manifold="invariant")
            continue
        red = residualize(sys, fast, manifold="invariant")
        A, L, Ar = np.asarray(sys.A), np.asarray(red.lift), np.asarray(red.sys.A)
        np.testing.assert_allclose(A @ L, L @ Ar, atol=1e-9 * np.abs(A).max() * np.abs(L).max())
        assert slow_pole_error(red, sys, 3) < 1e-9
        found += 1
    assert found >= 20  # the others cut a complex pair (measured: 21 of 40 have the gap, in both time bases)


def test_the_invariant_manifold_with_integrators_and_coordinates():
    """The plants' own splits: the quarter car's R4 (a fast coordinate, eta = (vs - vu) - c xv, and a
    kept integrator-like creep mode), the rotary vane's (an integrating angle), the servo's R2
    (coordinate) and R4: the reduced poles are the full model's slowest, and the manifold invariant."""
    from plants import get_plant

    cases = (("quarter_car", "R4"), ("rotary_vane", None), ("servo_cylinder", "R2"), ("servo_cylinder", "R4"))
    for name, split in cases:
        plant = get_plant(name)
        G = plant.linearize()
        sp = plant.split(split)
        red = residualize(G, sp.fast, coordinates=plant.fast_coordinates(split) or None, manifold="invariant")
        A, L, Ar = np.asarray(G.A), np.asarray(red.lift), np.asarray(red.sys.A)
        scale = np.abs(A @ L).max()
        np.testing.assert_allclose(A @ L, L @ Ar, atol=1e-9 * scale, err_msg=name)
        p = np.linalg.eigvals(A)
        slow = np.sort_complex(p[np.argsort(np.abs(p))][: red.order])
        got = np.sort_complex(np.linalg.eigvals(Ar))
        np.testing.assert_allclose(got, slow, rtol=1e-8, atol=1e-9 * np.abs(p).max(), err_msg=name)


def test_pole_errors_fall_as_epsilon_and_epsilon_squared(mk):
    # halving epsilon halves the quasi-steady pole error and quarters the corrected one
    # ([1] sec. 2.2; the corrected manifold is one fixed-point step of the Riccati equation)
    e = {}
    for eps in (0.02, 0.01):
        sys, fast = two_time_scale(7, eps)
        e[eps] = [slow_pole_error(residualize(sys, fast, manifold=m), sys, 3) for m in ("quasi-steady", "corrected")]
    qs, corr = (e[0.02][k] / e[0.01][k] for k in (0, 1))
    assert 1.7 < qs < 2.3, qs
    assert 3.4 < corr < 4.6, corr


def test_the_corrected_manifold_is_the_zero_derivative_manifold(mk):
    """Continuous time: ``d^2 x_f/dt^2 = A_f (A x + B u) = 0`` (Gear et al.): the residualisation in
    the coordinates ``q = A_f x`` (the fast states' rates), an independent route to the same model."""
    sys, fast = two_time_scale(3, 0.1)
    A = np.asarray(sys.A)
    names = list(sys.state_labels)
    coords = {}
    for f in fast:
        row = A[names.index(f)]
        order = [f] + [n for n in names if n != f]  # the coordinate stands in for its own state
        coords[f"r_{f}"] = {n: float(row[names.index(n)]) for n in order}
    zdp = residualize(sys, list(coords), coordinates=coords)
    corr = residualize(sys, fast, manifold="corrected")
    for m in ("A", "B", "C", "D"):
        a, b = np.asarray(getattr(corr.sys, m)), np.asarray(getattr(zdp.sys, m))
        np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-12 * np.abs(b).max())


def test_the_invariant_manifold_refuses_a_fast_set_holding_a_slow_mode(mk):
    # residualising the load velocity of the servo-like chain (5 rad/s) under the spool (150 rad/s):
    # the quasi-steady reduction runs (and reports epsilon > 1); the invariant one refuses, since the
    # three slowest modes (load pair and spool) do not involve the flapper, which it would keep
    sys = mk.servo_like()
    assert residualize(sys, ["v"]).timescale.epsilon > 1
    with pytest.raises(SolverError, match=r"\['x', 'xv', 'xf'\] do not parametrise the full model's 3 slowest"):
        residualize(sys, ["v"], manifold="invariant")
    # one state would cut the load's complex pair: no 1-state slow invariant manifold
    with pytest.raises(SolverError, match="slowest mode is not separated from the next.*keep 2 states"):
        residualize(sys, ["v", "xv", "xf"], manifold="invariant")
    # the valid split: the flapper is fast, and its invariant manifold keeps the three slow poles
    red = residualize(sys, ["xf"], manifold="invariant")
    assert slow_pole_error(red, sys, 3) < 1e-9


BAD = [
    (
        "not a StateSpace",
        lambda s: residualize(control.tf([1], [1, 1]), ["x"]),
        DimensionError,
        "control.StateSpace",
    ),
    (
        "NaN",
        lambda s: residualize(control.ss([[np.nan]], [[1.0]], [[1.0]], [[0.0]]), ["x[0]"]),
        DataError,
        "NaN",
    ),
    ("unknown state", lambda s: residualize(s, ["xq"]), OptionError, r"unknown state\(s\) \['xq'\]"),
    ("empty", lambda s: residualize(s, []), OptionError, "fast set is empty"),
    (
        "all states",
        lambda s: residualize(s, ["x", "v", "xv", "xf"]),
        OptionError,
        "keep at least one slow state",
    ),
    ("bare string", lambda s: residualize(s, "xf"), OptionError, "must be a list of state names"),
    ("duplicate", lambda s: residualize(s, ["xf", "xf"]), OptionError, "more than once"),
    ("non-string name", lambda s: residualize(s, [3]), OptionError, "must hold state names"),
    (
        "coordinate unknown state",
        lambda s: residualize(s, ["e"], coordinates={"e": {"q": 1.0}}),
        OptionError,
        "coordinate 'e': unknown state 'q'",
    ),
    (
        "coordinate named as a state",
        lambda s: residualize(s, ["v"], coordinates={"v": {"v": 1.0, "xv": 2.0}}),
        OptionError,
        "has the name of a state",
    ),
    (
        "coordinate unused",
        lambda s: residualize(s, ["xf"], coordinates={"e": {"v": 1.0}}),
        OptionError,
        "defined but not listed in fast",
    ),
    (
        "coordinate zero",
        lambda s: residualize(s, ["e"], coordinates={"e": {"v": 0.0}}),
        OptionError,
        "only zero coefficients",
    ),
    (
        "coordinate inf",
        lambda s: residualize(s, ["e"], coordinates={"e": {"v": np.inf}}),
        OptionError,
        "must be finite",
    ),
    (
        "coordinate text",
        lambda s: residualize(s, ["e"], coordinates={"e": {"v": "one"}}),
        OptionError,
        "must be a number",
    ),
    (
        "coordinates not a mapping",
        lambda s: residualize(s, ["e"], coordinates=[("e", 1)]),
        OptionError,
        "must map a coordinate name",
    ),
    (
        "coordinate replaces a fast state",
        lambda s: residualize(s, ["xf", "e"], coordinates={"e": {"xf": 1.0, "v": 1.0}}),
        OptionError,
        "stands in for 'xf', which is already fast",
    ),
    (
        "slow and fast overlap",
        lambda s: residualize(s, ["xf"], slow=["x", "v", "xf"]),
        OptionError,
        "both as slow and as fast",
    ),
    ("slow count", lambda s: residualize(s, ["xf"], slow=["x", "v"]), OptionError, "list 3 slow states"),
    (
        "not a coordinate change",
        lambda s: residualize(s, ["e"], coordinates={"e": {"x": 1.0, "v": 1.0}}, slow=["x", "v", "xf"]),
        OptionError,
        "not a change of coordinates",
    ),
    ("max_cond", lambda s: residualize(s, ["xf"], max_cond=0.5), OptionError, "max_cond"),
    ("manifold", lambda s: residualize(s, ["xf"], manifold="exact"), OptionError, "unknown manifold 'exact'"),
    (
        "participation defective",
        lambda s: participation_factors(
            statespace([[-1.0, 1.0], [0.0, -1.0]], [[0.0], [1.0]], [[1.0, 0.0]], [[0.0]], 0)
        ),
        SolverError,
        "defective",
    ),
    ("suggest n_fast", lambda s: suggest_fast(s, 4), OptionError, r"n_fast=4 must be an integer in 1\.\.3"),
]


@pytest.mark.parametrize("call, exc, match", [b[1:] for b in BAD], ids=[b[0] for b in BAD])
def test_bad_input(mk, call, exc, match):
    with pytest.raises(exc, match=match):
        call(mk.servo_like())


def test_the_newton_polish_brings_the_invariant_manifold_to_rounding():
    """Slow modes that the kept coordinates see only weakly (cond(Q11) up to 4e4): the Schur
    graph ``K = Q21 Q11^-1`` leaves a Riccati residual up to 2e-16 of ``|A| (1 + |K|)^2``, and
    one Newton step on ``A21 + A22 K - K A11 - K A12 K = 0`` brings every case below 1e-17
    (measured at most 2.7e-18)."""
    from reduction.singular_perturbation import _invariant_manifold

    rng = np.random.default_rng(0)
    worst = 0.0
    for _ in range(100):
        lam = np.concatenate([-rng.uniform(0.1, 1.0, 3), -rng.uniform(50.0, 200.0, 3)])
        V = rng.standard_normal((6, 6))
        V[:3, :3] *= 1e-3
        A = V @ np.diag(lam) @ np.linalg.inv(V)
        K = _invariant_manifold(A, 3, 0.0, ["a", "b", "c"], 1e10)
        A11, A12, A21, A22 = A[:3, :3], A[:3, 3:], A[3:, :3], A[3:, 3:]
        R = A21 + A22 @ K - K @ A11 - K @ A12 @ K
        worst = max(worst, np.linalg.norm(R) / (np.linalg.norm(A) * (1.0 + np.linalg.norm(K)) ** 2))
    assert worst < 1e-17


def test_deadbeat_modes_give_a_finite_diagnostic_and_no_warning():
    """z = 0 (a deadbeat mode) has rate inf: kept and removed deadbeat modes are equally fast
    (epsilon 1), the pole shift of a deadbeat mode kept as one is 0, and numpy warns of nothing."""
    sys = statespace(np.diag([0.0, 0.5, 0.0]), np.ones((3, 1)), np.ones((1, 3)), [[0.0]], 0.1,
                     state_names=["a", "b", "c"])  # fmt: skip
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        ts = residualize(sys, ["c"]).timescale
    assert ts.epsilon == 1.0 and ts.pole_shift == 0.0
    fast_only = statespace(np.diag([0.5, 0.0]), np.ones((2, 1)), np.ones((1, 2)), [[0.0]], 0.1, state_names=["s", "f"])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert residualize(fast_only, ["f"]).timescale.epsilon == 0.0
