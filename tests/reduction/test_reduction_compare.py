"""Full against reduced: error figures, responses against python-control, the H-infinity norm
against SLICOT and a dense grid, the 10 % bandwidth on an analytic case, bad input."""

from __future__ import annotations

import math

import control
import numpy as np
import pytest
import scipy.linalg
import scipy.signal

from reduction import balanced_reduction, compare, freqresp, hinf_norm, residualize
from reduction.compare import _errors
from sysid.errors import DimensionError, OptionError
from sysid.models import statespace

try:
    import slycot
except ImportError:  # pragma: no cover
    slycot = None
needs_slycot = pytest.mark.skipif(slycot is None, reason="slycot is not installed (control.linfnorm needs it)")


def two_lags(eps=0.01):
    """G = 1 / ((s + 1)(eps s + 1)) as states (y, z): the lag eps is the fast state z."""
    A = np.array([[-1.0, 1.0], [0.0, -1.0 / eps]])
    return statespace(
        A,
        [[0.0], [1.0 / eps]],
        [[1.0, 0.0]],
        [[0.0]],
        0,
        input_names=["u"],
        output_names=["y"],
        state_names=["y", "z"],
    )


def dense_sigma_max(sys, w):
    return np.linalg.svd(freqresp(sys, w), compute_uv=False)[:, 0]


# ---------------------------------------------------------------------------------------------
# error figures
# ---------------------------------------------------------------------------------------------
def test_error_formulas_on_hand_made_records():
    y = np.array([0.0, 1.0, 2.0, 3.0, 4.0])[:, None]
    yr = y + np.array([0.0, 0.5, 0.0, -0.5, 0.0])[:, None]
    mx, fit, pp = _errors(y, yr)
    assert mx[0] == pytest.approx(100 * 0.5 / 4.0)
    assert fit[0] == pytest.approx(math.sqrt(0.5) / math.sqrt(10.0))  # ||e|| / ||y - mean y||
    assert pp[0] == pytest.approx(math.sqrt(0.5 / 5) / 4.0)  # rms(e) / (max y - min y)
    flat = np.ones((5, 1))
    assert np.all(np.isnan(_errors(flat, flat + 0.1)))  # nothing to normalise by


def test_identical_models_compare_perfectly(mk):
    sys = mk.random_stable(201, 4, 2, 2)
    c = compare(sys, sys)
    assert np.all(c.step_max_error_pct == 0) and np.all(c.prbs_nrmse_fit == 0)
    # G - G as a 8-state parallel model cancels to rounding, not to an exact zero
    assert c.hinf_error <= 1e-13 * c.hinf_full and c.peak_rel_error <= 1e-13
    assert c.bandwidth == math.inf
    assert c.hinf_method == "hamiltonian"


def test_bandwidth_and_errors_of_a_dropped_fast_lag():
    # Gr = 1/(s + 1) is G = 1/((s + 1)(eps s + 1)) with the lag residualised. The relative error
    # |G - Gr| / |G| = |1 - (1 + j eps w)| = eps w reaches 10 % at w_b = 0.1 / eps = 10 rad/s
    eps = 0.01
    G = two_lags(eps)
    red = residualize(G, ["z"])
    np.testing.assert_allclose(red.sys.A, [[-1.0]])
    c = compare(G, red.sys, t_final=8.0)
    wb = 0.1 / eps
    # the grid has 400 points over 5 decades (ratio 1.029); linear interpolation in log w of a
    # smooth curve is exact to far better than 1e-3 relative
    assert c.bandwidth == pytest.approx(wb, rel=1e-3)
    # ||G - Gr||_inf = max_w eps w / ((1 + w^2)(1 + eps^2 w^2))^(1/2), found on a fine grid
    w = np.logspace(-3, 4, 200001)
    e = eps * w / np.sqrt((1 + w**2) * (1 + eps**2 * w**2))
    assert c.hinf_error == pytest.approx(e.max(), rel=1e-8)
    assert c.hinf_error_omega == pytest.approx(w[np.argmax(e)], rel=1e-3)
    assert c.hinf_full == pytest.approx(1.0, rel=1e-12)  # |G(0)| = 1
    # the step: y(t) = 1 - (e^-t - eps e^-t/eps)/(1 - eps) against 1 - e^-t
    t = c.t
    y = 1 - (np.exp(-t) - eps * np.exp(-t / eps)) / (1 - eps)
    yr = 1 - np.exp(-t)
    np.testing.assert_allclose(c.y_step[:, 0, 0], y, atol=1e-12)  # exact ZOH: rounding only
    np.testing.assert_allclose(c.yr_step[:, 0, 0], yr, atol=1e-12)
    mx, fit, pp = _errors(y[:, None], yr[:, None])
    assert c.step_max_error_pct[0, 0] == pytest.approx(mx[0], rel=1e-9)
    assert c.step_nrmse_fit[0, 0] == pytest.approx(fit[0], rel=1e-9)
    assert c.step_nrmse_pp[0, 0] == pytest.approx(pp[0], rel=1e-9)
    # max error of a dropped lag eps: about eps of the range (here 0.93 %)
    assert 0.5 < c.step_max_error_pct[0, 0] < 1.0


def test_prbs_responses_match_scipy_lsim(mk):
    sys = mk.random_stable(202, 5, 2, 2)
    red = balanced_reduction(sys, 3).sys
    c = compare(sys, red, t_final=10.0, n_samples=501)
    # scipy's lsim with a zero-order hold of the same PRBS (constant between samples)
    for s, y in ((sys, c.y_prbs), (red, c.yr_prbs)):
        lti = scipy.signal.StateSpace(np.asarray(s.A), np.asarray(s.B), np.asarray(s.C), np.asarray(s.D))
        d = lti.to_discrete(c.t[1], method="zoh")
        _, yd, _ = scipy.signal.dlsim(d, c.u_prbs)
        np.testing.assert_allclose(y, yd, atol=1e-10 * np.abs(yd).max())
    assert c.u_prbs.shape == (c.t_prbs.size, 2) and set(np.unique(c.u_prbs)) == {-1.0, 1.0}


@pytest.mark.parametrize("discrete", [False, True])
def test_step_responses_match_python_control(mk, discrete):
    sys = mk.random_stable(203, 4, 2, 1, discrete=discrete, dt=0.05)
    red = balanced_reduction(sys, 2, method="residualize").sys
    c = compare(sys, red, t_final=5.0)
    if discrete:
        assert c.t.size == 101 and c.dt == 0.05  # the model's own sampling
    ref = control.step_response(sys, T=c.t)
    # control returns (ny, nu, N); ours is time-first (N, ny, nu)
    np.testing.assert_allclose(c.y_step, np.moveaxis(ref.outputs.reshape(1, 2, -1), -1, 0), atol=1e-10)


@pytest.mark.parametrize("discrete", [False, True])
def test_freqresp_matches_python_control(mk, discrete):
    sys = mk.random_stable(204, 6, 2, 3, discrete=discrete, dt=0.1)
    w = np.logspace(-2, math.log10(0.999 * math.pi / 0.1), 50)  # control warns at Nyquist
    ref = control.frequency_response(sys, w)
    G = freqresp(sys, w)
    np.testing.assert_allclose(G, np.moveaxis(ref.complex.reshape(3, 2, -1), -1, 0), rtol=1e-10, atol=1e-13)


@pytest.mark.parametrize("discrete", [False, True])
def test_freqresp_of_badly_scaled_states(mk, discrete):
    """States in units 1e-6 .. 1e8 apart (metres beside pascals): the same response as the
    well-scaled realisation."""
    sys = mk.random_stable(206, 8, 2, 3, discrete=discrete, dt=0.1)
    t = 10.0 ** np.array([-6.0, -3.0, 0.0, 2.0, 4.0, 6.0, 7.0, 8.0])
    A, B, C, D = (np.asarray(m) for m in (sys.A, sys.B, sys.C, sys.D))
    scaled = statespace(A * (t[None, :] / t[:, None]), B / t[:, None], C * t[None, :], D, sys.dt)
    w = np.concatenate([[0.0], np.logspace(-4, math.log10(0.99 * math.pi / 0.1), 40)])
    G, Gs = freqresp(sys, w), freqresp(scaled, w)
    np.testing.assert_allclose(Gs, G, rtol=1e-8, atol=1e-10 * np.abs(G).max())


def test_freqresp_of_a_stiff_physical_linearisation():
    """The load emulator's 8 states (rad/s, Pa, m; poles from -3 to -5520 1/s): against LU solves
    of ``(jw I - A) X = B`` point by point. Without the balancing, the Schur back substitution lost
    every digit at low frequency here (150 % error at DC)."""
    from plants import get_plant

    p = get_plant("load_emulator")
    sys = p.linearize(p.operating_point())
    A, B, C, D = (np.asarray(m) for m in (sys.A, sys.B, sys.C, sys.D))
    w = np.array([0.0, 1e-3, 0.1, 10.0, 35.0, 1400.0, 1e5])
    ref = np.stack([C @ np.linalg.solve(1j * wk * np.eye(8) - A, B) + D for wk in w])
    G = freqresp(sys, w)
    for k in range(w.size):  # relative to each frequency's largest entry
        np.testing.assert_allclose(G[k], ref[k], rtol=0, atol=1e-9 * np.abs(ref[k]).max())


def test_compare_in_discrete_time_keeps_the_sample_time(mk):
    sys = mk.random_stable(205, 6, 1, 2, discrete=True, dt=0.01)
    red = residualize(sys, ["x2", "x4"])
    c = compare(sys, red.sys)
    assert c.dt == 0.01 and np.allclose(np.diff(c.t), 0.01)
    assert c.omega[-1] == pytest.approx(math.pi / 0.01)  # up to Nyquist
    # residualisation keeps the DC gain: the step errors vanish at the end of a long window
    long = compare(sys, red.sys, t_final=50.0)
    np.testing.assert_allclose(long.yr_step[-1], long.y_step[-1], atol=1e-9)


def test_max_rel_error_over_a_band():
    c = compare(two_lags(0.01), residualize(two_lags(0.01), ["z"]).sys)
    sel = c.omega <= 15.0
    assert c.max_rel_error(15.0) == pytest.approx(float(c.rel_error[sel].max()))
    # eps w = 0.15 at 15 rad/s; the last grid point below 15 rad/s is within 3 % of it
    assert c.max_rel_error(15.0) == pytest.approx(0.15, rel=0.03)
    with pytest.raises(OptionError, match="no grid frequency"):
        c.max_rel_error(1e-9)


def test_a_kept_unstable_part_gives_the_exact_error_and_a_changed_one_the_grid(mk):
    """An integrator kept unchanged: G - Gr is the stable parts' difference, here
    -1/((s + 1)(s + 100)), whose norm 0.01 (at w = 0) the Hamiltonian method gives exactly; a grid
    only approaches it as w -> 0. ||G||_inf itself is infinite."""
    A = np.array([[0.0, 1.0, 0.0], [0.0, -1.0, 1.0], [0.0, 0.0, -100.0]])
    sys = statespace(A, [[0.0], [0.0], [100.0]], [[1.0, 0.0, 0.0]], [[0.0]], 0, state_names=["p", "v", "i"])
    red = residualize(sys, ["i"])
    c = compare(sys, red.sys, t_final=5.0)
    assert c.hinf_method == "hamiltonian (stable parts; the unstable parts are equal)"
    assert c.hinf_error == pytest.approx(0.01, rel=1e-9) and c.hinf_full == math.inf
    w = np.logspace(math.log10(c.omega[0]), math.log10(c.omega[-1]), 100001)
    e = np.abs(freqresp(sys, w) - freqresp(red.sys, w))[:, 0, 0]
    assert e.max() <= c.hinf_error * (1 + 1e-9)
    # an integrator with another gain: G - Gr is unbounded at w = 0, and only the grid is left
    other = statespace(np.asarray(red.sys.A), 1.1 * np.asarray(red.sys.B), np.asarray(red.sys.C), [[0.0]], 0,
                       state_names=list(red.sys.state_labels))  # fmt: skip
    g = compare(sys, other, t_final=5.0)
    assert g.hinf_method == "grid" and g.summary()["frequency"]["hinf_method"] == "grid"
    e = np.abs(freqresp(sys, w) - freqresp(other, w))[:, 0, 0]
    assert g.hinf_error == pytest.approx(e.max(), rel=1e-6)  # the grid's lower bound, refined


@pytest.mark.parametrize("method", ["truncate", "residualize"])
def test_a_pole_at_the_nyquist_frequency_kept_by_balanced_reduction(mk, method):
    """z = -1 sits on the comparison grid's last point (pi / dt), where both responses are infinite
    and a grid's difference is rounding (on a reviewer's model: 1.55 against an a-priori bound of
    0.94). With the unstable part kept, the error is the stable parts', and meets the bound."""
    stable = mk.random_stable(3, 5, 2, 2, discrete=True, dt=0.1)
    A = scipy.linalg.block_diag(np.asarray(stable.A), [[-1.0]])
    B = np.vstack([np.asarray(stable.B), np.ones((1, stable.ninputs))])
    C = np.hstack([np.asarray(stable.C), np.ones((stable.noutputs, 1))])
    sys = statespace(A, B, C, np.asarray(stable.D), 0.1, input_names=stable.input_labels,
                     output_names=stable.output_labels)  # fmt: skip
    red = balanced_reduction(sys, 3, method=method, unstable="keep")
    c = compare(sys, red.sys)
    assert c.omega[-1] == pytest.approx(math.pi / 0.1)
    assert c.hinf_method.startswith("hamiltonian (stable parts")
    assert c.hinf_error <= red.error_bound * (1 + 1e-9)
    # the stable part of sys is `stable`, and it is what was reduced
    assert c.hinf_error == pytest.approx(compare(stable, balanced_reduction(stable, 2, method=method).sys).hinf_error,
                                         rel=1e-6)  # fmt: skip


# ---------------------------------------------------------------------------------------------
# the H-infinity norm
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("discrete", [False, True])
@pytest.mark.parametrize("seed", range(6))
def test_hinf_norm_against_slicot_and_a_dense_grid(mk, seed, discrete):
    sys = mk.random_stable(300 + seed, 3 + seed, 1 + seed % 3, 1 + seed % 2, discrete=discrete, dt=0.1)
    norm, w = hinf_norm(sys)
    # the value is attained: it is sigma_max at the returned frequency (a true lower bound)
    at = np.linalg.norm(np.asarray(sys.D), 2) if math.isinf(w) else dense_sigma_max(sys, [w])[0]
    assert at == pytest.approx(norm, rel=1e-12)
    # never below a dense grid (the grid is a lower bound of the norm)
    top = math.pi / 0.1 if discrete else 1e4
    grid = dense_sigma_max(sys, np.concatenate([[0.0], np.logspace(-4, math.log10(top), 20001)])).max()
    assert norm >= grid * (1 - 1e-12)
    # and not below SLICOT's AB13DD (which we have seen overestimate by ~1e-9 relative; ours carries
    # the certificate norm < (1 + 2e-10) * true value from the Hamiltonian test)
    if slycot is not None:
        ref = control.linfnorm(sys)[0]
        assert norm == pytest.approx(ref, rel=1e-7)


@pytest.mark.parametrize("name", ["load_emulator", "swashplate_pump"])
def test_hinf_norm_of_stiff_physical_linearisations(name):
    """B and C in mixed units (Pa, rad/s, V): the Hamiltonian is balanced by LAPACK; the pencil
    was not, and its crossings near the peak were missed (0.06 % and 0.3 % below it)."""
    from plants import get_plant

    p = get_plant(name)
    sys = p.linearize(p.operating_point())
    h, wh = hinf_norm(sys)
    w = np.logspace(math.log10(wh) - 0.05, math.log10(wh) + 0.05, 4001)  # around the peak
    grid = max(np.linalg.svd(G, compute_uv=False)[0] for G in freqresp(sys, w))
    assert grid <= h * (1 + 1e-9) and h <= grid * (1 + 1e-6)


def test_hinf_norm_of_a_lightly_damped_resonance():
    # zeta = 1e-3: the peak 1/(2 zeta sqrt(1 - zeta^2)) = 500.00025 sits in a band of relative width
    # 2e-3 that a coarse grid misses; the Hamiltonian iteration does not
    z, wn = 1e-3, 7.0
    sys = statespace([[0.0, 1.0], [-(wn**2), -2 * z * wn]], [[0.0], [wn**2]], [[1.0, 0.0]], [[0.0]], 0)
    norm, w = hinf_norm(sys)
    assert norm == pytest.approx(1 / (2 * z * math.sqrt(1 - z**2)), rel=1e-9)
    assert w == pytest.approx(wn * math.sqrt(1 - 2 * z**2), rel=1e-6)


def test_hinf_norm_peak_at_infinity():
    # G = 2 - 1/(s + 1): |G| rises from 1 at DC to 2 at infinity
    sys = statespace([[-1.0]], [[1.0]], [[-1.0]], [[2.0]], 0)
    norm, w = hinf_norm(sys)
    assert norm == pytest.approx(2.0, rel=1e-12) and w == math.inf


# ---------------------------------------------------------------------------------------------
# bad input
# ---------------------------------------------------------------------------------------------
BAD = [
    (
        "reduced not a StateSpace",
        lambda g: compare(g, control.tf([1], [1, 1])),
        DimensionError,
        "control.StateSpace",
    ),
    (
        "other channels",
        lambda g: compare(g, statespace([[-1.0]], [[1.0]], [[1.0]], [[0.0]], 0, input_names=["w"], output_names=["y"])),
        DimensionError,
        "same channels",
    ),
    (
        "other dt",
        lambda g: compare(
            g, statespace([[0.5]], [[1.0]], [[1.0]], [[0.0]], 0.1, input_names=["u"], output_names=["y"])
        ),
        DimensionError,
        "different sample times",
    ),
    ("t_final", lambda g: compare(g, g, t_final=-1.0), OptionError, "t_final"),
    ("n_samples", lambda g: compare(g, g, n_samples=3), OptionError, "n_samples"),
    ("rel_tol", lambda g: compare(g, g, rel_tol=1.5), OptionError, "rel_tol"),
    ("omega negative", lambda g: compare(g, g, omega=[-1.0, 1.0]), OptionError, "omega"),
    ("omega shape", lambda g: compare(g, g, omega=[[1.0]]), DimensionError, "omega has shape"),
    ("prbs_periods", lambda g: compare(g, g, prbs_periods=0), OptionError, "prbs_periods"),
    (
        "hinf unstable",
        lambda g: hinf_norm(statespace([[1.0]], [[1.0]], [[1.0]], [[0.0]], 0)),
        OptionError,
        "asymptotically stable",
    ),
    ("hinf rtol", lambda g: hinf_norm(g, rtol=0.5), OptionError, "rtol"),
]


@pytest.mark.parametrize("call, exc, match", [b[1:] for b in BAD], ids=[b[0] for b in BAD])
def test_bad_input(call, exc, match):
    with pytest.raises(exc, match=match):
        call(two_lags())
