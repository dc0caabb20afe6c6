"""Controller designs: the discrete laws, pole placement, LQG, two degrees of freedom, the linear loop."""

from __future__ import annotations

import math

import control
import numpy as np
import pytest
import scipy.linalg
import scipy.signal

from sysid.closedloop import (
    Controller,
    PIDGains,
    bessel_poles,
    closed_loop,
    design_model,
    lqg,
    pid,
    pid_place,
    pid_tune,
    place,
    two_dof,
)
from sysid.closedloop.controllers import _pole_error
from sysid.errors import DimensionError, OptionError, SolverError, StabilityWarning
from sysid.models import IdentifiedModel, statespace

#: the toy's controller sample time (tests/closedloop/conftest.py)
DT = 0.02

#: pole placements are exact up to rounding: eigenvalues of the small closed-loop matrices carry
#: errors of a few ulp times their conditioning; 1e-8 (relative) is the acceptance figure
POLE_TOL = 1e-8


def servo(a: float = 20.0, b: float = 500.0) -> control.StateSpace:
    """Continuous position loop ``b / (s (s + a))`` (the servo cylinder's load with a valve gain)."""
    return statespace(
        [[0.0, 1.0], [0.0, -a]],
        [[0.0], [b]],
        [[1.0, 0.0]],
        [[0.0]],
        0,
        input_names=["u"],
        output_names=["x"],
        state_names=["x", "v"],
    )


def loop_freq(model, ctrl: Controller, w: float) -> complex:
    """Open-loop ``L = -C_y(z) G(z)`` at ``z = exp(j w dt)`` (the loop broken at the command)."""
    dm = design_model(model, inputs=ctrl.inputs, controlled=ctrl.controlled, dt=ctrl.dt)
    z = np.exp(1j * w * ctrl.dt)
    cs = ctrl.statespace()
    A, B, C, D = (np.asarray(m) for m in (cs.A, cs.B, cs.C, cs.D))
    Cy = (C @ np.linalg.solve(z * np.eye(A.shape[0]) - A, B) + D)[0, 1] if A.size else D[0, 1]
    return complex(-Cy * dm.freqresp([w])[0, 0, 0])


def cl_poles(model, ctrl: Controller) -> np.ndarray:
    return np.linalg.eigvals(np.asarray(closed_loop(model, ctrl).A))


# ---------------------------------------------------------------------------------------------
# the Controller record
# ---------------------------------------------------------------------------------------------
def _ctrl(**changes):
    base = dict(
        Ac=[[0.5]],
        Bc=[[1.0, -1.0]],
        Cc=[[1.0]],
        Dc=[[0.0, 0.0]],
        Aw=[[0.0]],
        dt=0.1,
        inputs=("u",),
        measured=("y",),
        controlled=("y",),
        u0=[0.0],
        y0=[0.0],
        u_limits=None,
    )
    base.update(changes)
    return Controller(**base)


@pytest.mark.parametrize(
    "changes, exc, match",
    [
        ({"Ac": [[0.5, 0.0]]}, DimensionError, "Ac has shape"),
        ({"Bc": [[1.0]]}, DimensionError, r"Bc has shape \(1, 1\) but should be \(1, 2\)"),
        ({"Dc": [[np.nan, 0.0]]}, DimensionError, "non-finite"),
        ({"dt": 0.0}, OptionError, "dt=0.0 must be >"),
        ({"controlled": ("z",)}, OptionError, "not measured"),
        ({"inputs": ("u", "u")}, OptionError, "distinct"),
        ({"u_limits": [[1.0, -1.0]]}, OptionError, "low < high"),
        ({"u0": [0.0, 1.0]}, DimensionError, "u0 has 2 entries"),
    ],
)
def test_controller_rejects(changes, exc, match):
    with pytest.raises(exc, match=match):
        _ctrl(**changes)


def test_controller_is_frozen_and_describes_itself():
    c = _ctrl()
    with pytest.raises(AttributeError):
        c.dt = 1.0  # type: ignore[misc]
    assert not c.Ac.flags.writeable
    d = c.describe()
    assert d["strictly_proper"] is True and d["order"] == 1
    assert c.replace(u_limits=[[-1.0, 1.0]]).u_limits.tolist() == [[-1.0, 1.0]]
    ss = c.statespace()
    assert list(ss.input_labels) == ["r:y", "y:y"] and list(ss.output_labels) == ["u:u"] and ss.dt == 0.1


# ---------------------------------------------------------------------------------------------
# PID
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("disc", ["backward", "tustin"])
@pytest.mark.parametrize("weights", [(1.0, 0.0), (0.6, 0.5)])
def test_pid_is_the_continuous_law_under_the_substitution(toy_model, disc, weights):
    """C_d(z) = C(s(z)) for both channels (r and y), set-point weights included ([AH] sec. 3.4)."""
    g = PIDGains(Kp=40.0, Ki=90.0, Kd=6.0, Tf=0.03)
    b, c = weights
    ctrl = pid(toy_model, g, controlled="x", setpoint_weight=b, derivative_weight=c, discretization=disc)
    ss = ctrl.statespace()
    A, B, C, D = (np.asarray(m) for m in (ss.A, ss.B, ss.C, ss.D))
    h = DT
    for w in (0.1, 3.0, 40.0, 120.0):
        z = np.exp(1j * w * h)
        s = (z - 1) / (h * z) if disc == "backward" else 2 * (z - 1) / (h * (z + 1))
        H = C @ np.linalg.solve(z * np.eye(A.shape[0]) - A, B) + D
        want_r = g.Kp * b + g.Ki / s + g.Kd * c * s / (g.Tf * s + 1)
        want_y = -(g.Kp + g.Ki / s + g.Kd * s / (g.Tf * s + 1))
        # a two-state rational function evaluated two ways: agreement to rounding (1e-12 relative)
        np.testing.assert_allclose(H[0, 0], want_r, rtol=1e-12)
        np.testing.assert_allclose(H[0, 1], want_y, rtol=1e-12)


def test_pid_structure_and_defaults(toy_model):
    ctrl = pid(toy_model, PIDGains(10.0, 20.0), controlled="x")
    assert ctrl.nc == 1 and ctrl.design["states"] == ("integral",) and not ctrl.strictly_proper
    # PI default tracking time Ti = Kp/Ki ([AH] sec. 3.5)
    assert ctrl.design["tracking_time"] == pytest.approx(0.5)
    np.testing.assert_allclose(ctrl.Aw, [[DT / 0.5]])
    p = pid(toy_model, PIDGains(10.0, 20.0, 2.0, 0.05), controlled="x")
    assert p.design["tracking_time"] == pytest.approx(math.sqrt(0.5 * 0.2))
    assert np.all(pid(toy_model, PIDGains(10.0, 20.0), controlled="x", anti_windup="none").Aw == 0)
    # operating point of the model
    np.testing.assert_allclose(ctrl.u0, toy_model.u0)
    np.testing.assert_allclose(ctrl.y0, toy_model.y0[:1])


@pytest.mark.parametrize(
    "kwargs, exc, match",
    [
        ({"controlled": None}, OptionError, "choose the controlled"),
        ({"controlled": "v"}, OptionError, "unknown controlled output 'v'"),
        ({"controlled": "x", "discretization": "euler"}, OptionError, "unknown discretization"),
        ({"controlled": "x", "dt": 0.01}, OptionError, "differs from the model's sample time"),
        ({"controlled": "x", "gains": PIDGains(1.0, 0.0, 1.0, 0.0), "discretization": "tustin"}, OptionError, "Tf > 0"),
        ({"controlled": "x", "gains": "fast"}, OptionError, "PIDGains"),
        ({"controlled": "x", "tracking_time": 1e-4}, OptionError, "tracking_time"),
        ({"controlled": "x", "u_limits": [1.0, 2.0, 3.0]}, DimensionError, "u_limits"),
    ],
)
def test_pid_rejects(toy_model, kwargs, exc, match):
    gains = kwargs.pop("gains", PIDGains(1.0, 1.0))
    with pytest.raises(exc, match=match):
        pid(toy_model, gains, **kwargs)


def test_pid_gains_reject():
    with pytest.raises(OptionError, match="Tf"):
        PIDGains(1.0, Tf=-1.0)
    with pytest.raises(OptionError, match="finite"):
        PIDGains(math.inf)


def test_pid_place_servo_characteristic_polynomial():
    """s^3 + (a + b Kd) s^2 + b Kp s + b Ki: the gains follow in closed form."""
    a, b = 20.0, 500.0
    p = np.array([-30.0 + 20.0j, -30.0 - 20.0j, -40.0])
    g = pid_place(servo(a, b), p)
    c2, c1, c0 = np.real(np.poly(p))[1:]
    # three linear equations solved in floating point: 1e-12 relative
    np.testing.assert_allclose([g.Kd, g.Kp, g.Ki], [(c2 - a) / b, c1 / b, c0 / b], rtol=1e-12)
    # the continuous loop's poles where asked (acceptance figure)
    L = control.tf([g.Kd, g.Kp, g.Ki], [1.0, 0.0]) * control.tf([b], [1.0, a, 0.0])
    assert _pole_error(control.poles(control.feedback(L, 1)), p) < POLE_TOL


def test_pid_place_with_filter_and_first_order():
    # first order with a filter: 3 poles, 3 gains
    G1 = statespace([[-2.0]], [[3.0]], [[1.0]], [[0.0]], 0, input_names=["u"], output_names=["y"])
    p = np.array([-5.0, -6.0, -20.0])
    g = pid_place(G1, p, Tf=0.1)
    Cs = control.tf([g.Kp * g.Tf + g.Kd, g.Kp + g.Ki * g.Tf, g.Ki], [g.Tf, 1.0, 0.0])
    assert _pole_error(control.poles(control.feedback(Cs * control.tf([3.0], [1.0, 2.0]), 1)), p) < POLE_TOL
    # first order without a filter: a PI, two poles
    g = pid_place(G1, [-4.0, -5.0])
    assert g.Kd == 0.0
    assert _pole_error(np.roots([1.0, 2.0 + 3 * g.Kp, 3 * g.Ki]), [-4.0, -5.0]) < POLE_TOL


def test_pid_place_discrete_model_converges_to_the_continuous_poles(toy, linearized):
    """A discrete model is converted by the inverse ZOH: the gains are the continuous ones, and the
    discrete loop's poles approach exp(p dt) as dt -> 0 (backward Euler errs by O(|p| dt))."""
    p = np.array([-4.0 + 3.0j, -4.0 - 3.0j, -5.0])
    lin = toy.linearize(toy.operating_point())
    cont = IdentifiedModel(sys=lin)
    g_c = pid_place(cont, p, controlled="x")
    errs = []
    for dt in (4e-3, 1e-3):
        m = linearized(toy, dt)
        g = pid_place(m, p, controlled="x")
        # the inverse ZOH recovers the continuous model to ~1e-12: the gains agree to 1e-7
        np.testing.assert_allclose([g.Kp, g.Ki, g.Kd], [g_c.Kp, g_c.Ki, g_c.Kd], rtol=1e-7)
        z = cl_poles(m, pid(m, g, controlled="x"))
        s = np.log(z.astype(complex)) / dt
        slow = s[np.argsort(np.abs(s))[:3]]  # the fourth is the derivative's sampling pole near -1/dt
        errs.append(_pole_error(slow, p))
    # first-order convergence: 4x smaller dt, about 4x smaller error; and already within 10 % at 1 ms
    assert errs[1] < 0.35 * errs[0]
    assert errs[1] < 0.1


@pytest.mark.parametrize(
    "model, poles, kwargs, exc, match",
    [
        ("servo", [-1.0, -2.0], {}, OptionError, "has 3 poles; 2 were given"),
        ("servo", [-1.0, -2.0, -3.0, -4.0], {"Tf": 0.1}, OptionError, "places at most 3 poles"),
        ("servo", [-1.0 + 1j, -2.0, -3.0], {}, OptionError, "without its conjugate"),
        ("servo", [-1.0, -2.0, -3.0], {"Tf": -1.0}, OptionError, "Tf"),
        ("third", [-1.0, -2.0, -3.0, -4.0], {}, OptionError, "places at most 3"),
        ("feedthrough", [-1.0, -2.0], {}, OptionError, "strictly proper"),
    ],
)
def test_pid_place_rejects(model, poles, kwargs, exc, match):
    models = {
        "servo": servo(),
        "third": statespace(np.diag([-1.0, -2.0, -3.0]), np.ones((3, 1)), np.ones((1, 3)), [[0.0]], 0),
        "feedthrough": statespace([[-1.0]], [[1.0]], [[1.0]], [[0.5]], 0),
    }
    with pytest.raises(exc, match=match):
        pid_place(models[model], poles, **kwargs)


@pytest.mark.parametrize("form", ["pid", "pi"])
def test_pid_tune_meets_crossover_and_margin(toy_model, form):
    # a PI can only lag: its crossover must sit where the plant's phase is near -90 (the resonance)
    wc, pm = (8.0, 50.0) if form == "pid" else (5.0, 60.0)
    g = pid_tune(toy_model, controlled="x", form=form, crossover=wc, phase_margin=pm)
    ctrl = pid(toy_model, g, controlled="x")
    L = loop_freq(toy_model, ctrl, wc)
    # solved by brentq to 1e-14 in log(Td): gain and phase exact to ~1e-10
    assert abs(L) == pytest.approx(1.0, rel=1e-9)
    assert 180.0 + math.degrees(np.angle(L)) == pytest.approx(pm, abs=1e-7)
    if form == "pid":
        assert g.Ti == pytest.approx(4.0 * g.Td) and g.Tf == pytest.approx(g.Td / 10.0)
    assert np.max(np.abs(cl_poles(toy_model, ctrl))) < 1.0


def test_pid_tune_default_crossover_is_stable_and_negative_gain_flips(toy_model):
    g = pid_tune(toy_model, controlled="x")
    assert np.max(np.abs(cl_poles(toy_model, pid(toy_model, g, controlled="x")))) < 1.0
    neg = toy_model.replace(
        sys=statespace(
            toy_model.A, -toy_model.B, toy_model.C, toy_model.D, DT, input_names=["F"], output_names=["x", "Fs"]
        )
    )
    gn = pid_tune(neg, controlled="x")
    # the same design on -G is the negated one (rounding only)
    np.testing.assert_allclose([gn.Kp, gn.Ki, gn.Kd, gn.Tf], [-g.Kp, -g.Ki, -g.Kd, g.Tf], rtol=1e-9)


def test_pid_tune_infeasible_margin_and_instability_warning(toy_model):
    with pytest.raises(OptionError, match="cannot give 60 degrees"):
        pid_tune(toy_model, controlled="x", form="pi", crossover=20.0)
    with pytest.raises(OptionError, match="phase_margin"):
        pid_tune(toy_model, controlled="x", phase_margin=120.0)
    with pytest.raises(OptionError, match="Nyquist"):
        pid_tune(toy_model, controlled="x", crossover=1000.0)
    # a PI at 5 rad/s below a lightly damped resonance at 20 rad/s whose peak crosses 0 dB again
    # with the wrong phase: the tuner warns instead of returning the unstable loop silently
    G = control.ss(control.tf([400.0], [1.0, 1.0]) * control.tf([1.0], [1.0, 0.2, 400.0]))
    mats = scipy.signal.cont2discrete((np.asarray(G.A), np.asarray(G.B), np.asarray(G.C), np.asarray(G.D)), 0.005)
    res = statespace(*mats[:4], 0.005)
    with pytest.warns(StabilityWarning, match="does not stabilise"):
        pid_tune(res, form="pi", crossover=5.0)
    # the default crossover backs off until the loop is stable
    for form in ("pi", "pid"):
        g = pid_tune(res, form=form)
        assert np.max(np.abs(cl_poles(res, pid(res, g)))) < 1.0
    with pytest.raises(OptionError, match="unstable"):
        pid_tune(statespace([[1.02]], [[0.02]], [[1.0]], [[0.0]], DT))


# ---------------------------------------------------------------------------------------------
# pole placement
# ---------------------------------------------------------------------------------------------
def test_bessel_poles():
    s = bessel_poles(3, 10.0)
    # the magnitude-normalised prototype has |H(j wb)| = 1/sqrt(2)
    H = np.prod(-s) / np.prod(1j * 10.0 - s)
    assert abs(H) == pytest.approx(1 / math.sqrt(2), rel=1e-9)
    np.testing.assert_allclose(bessel_poles(3, 10.0, dt=0.01), np.exp(s * 0.01))
    with pytest.raises(OptionError):
        bessel_poles(0, 1.0)


@pytest.mark.parametrize("estimator", ["current", "predictor"])
@pytest.mark.parametrize("integral", [True, False])
def test_place_puts_the_loop_poles_where_asked(toy_model, estimator, integral):
    n = 2 + (1 if integral else 0)
    reg = np.exp(DT * np.array([-6.0 + 4.0j, -6.0 - 4.0j, -9.0][:n]))
    obs = np.exp(DT * np.array([-25.0 + 10.0j, -25.0 - 10.0j]))
    ctrl = place(toy_model, reg, observer_poles=obs, controlled="x", integral=integral, estimator=estimator)
    assert _pole_error(cl_poles(toy_model, ctrl), np.concatenate([reg, obs])) < POLE_TOL
    assert ctrl.design["estimator"] == estimator
    assert ctrl.strictly_proper == (estimator == "predictor")


def test_place_with_two_measurements_and_feedthrough(toy_model):
    """Measuring x and Fs; and a model with D != 0, which gets the predictor automatically."""
    ctrl = place(toy_model, measured=("x", "Fs"), controlled="x")
    want = np.concatenate([ctrl.design["regulator_poles"], ctrl.design["observer_poles"]])
    assert _pole_error(cl_poles(toy_model, ctrl), want) < POLE_TOL
    D = np.array([[0.001], [0.05]])
    mD = toy_model.replace(
        sys=statespace(toy_model.A, toy_model.B, toy_model.C, D, DT, input_names=["F"], output_names=["x", "Fs"])
    )
    ctrl = place(mD, controlled="x")
    assert ctrl.design["estimator"] == "predictor" and ctrl.strictly_proper
    want = np.concatenate([ctrl.design["regulator_poles"], ctrl.design["observer_poles"]])
    assert _pole_error(cl_poles(mD, ctrl), want) < POLE_TOL
    with pytest.raises(OptionError, match="current estimator needs D = 0"):
        place(mD, controlled="x", estimator="current")


def test_place_default_poles_and_feedforward(toy_model):
    ctrl = place(toy_model, controlled="x")
    wn = float(np.min(np.abs(np.log(toy_model.poles)))) / DT
    np.testing.assert_allclose(
        np.sort_complex(ctrl.design["regulator_poles"]), np.sort_complex(bessel_poles(3, wn, dt=DT))
    )
    # zero steady-state error with and without feedforward: closed-loop DC gain r -> x is 1
    for ff in (False, True):
        cl = closed_loop(toy_model, place(toy_model, controlled="x", feedforward=ff))
        # (I - A)^-1 of a loop with poles at |z| ~ 0.9: rounding 1e-12
        assert control.dcgain(cl)[0] == pytest.approx(1.0, rel=1e-9)
    cl = closed_loop(toy_model, place(toy_model, controlled="x", integral=False, feedforward=True))
    assert control.dcgain(cl)[0] == pytest.approx(1.0, rel=1e-9)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"poles": [0.5, 0.6]}, "3 regulator poles are needed"),
        ({"poles": [0.5, 0.6, 1.2]}, "inside the unit circle"),
        ({"poles": [0.5, 0.6, 0.7], "bandwidth": 3.0}, "either poles or bandwidth"),
        ({"observer_poles": [0.1]}, "2 observer poles are needed"),
        ({"estimator": "kalman"}, "unknown estimator"),
        ({"anti_windup": "clamp"}, "unknown anti_windup"),
        ({"controlled": ("x", "Fs")}, "at most as many outputs as it drives inputs"),
        ({"observer_speedup": -1.0}, "observer_speedup"),
    ],
)
def test_place_rejects(toy_model, kwargs, match):
    kwargs.setdefault("controlled", "x")
    with pytest.raises(OptionError, match=match):
        place(toy_model, **kwargs)


def test_hidden_modes_are_dropped_unless_unstable():
    """A stable mode the input cannot move is not designed for (one state + one integrator remain);
    an unstable one is an error; so is a pole set that cannot be placed."""
    m = statespace(np.diag([0.9, 0.8]), [[1.0], [0.0]], [[1.0, 1.0]], [[0.0]], 0.1)
    assert design_model(m).nx == 1 and design_model(m, minimal=False).nx == 2
    ctrl = place(m, [0.5, 0.6])
    # the design loop (minimal model) has the placed regulator and observer poles; the hidden
    # stable mode 0.8 stays in the full model, untouched by the controller
    assert _pole_error(cl_poles(m, ctrl), np.concatenate([[0.5, 0.6], ctrl.design["observer_poles"]])) < POLE_TOL
    full = design_model(m, minimal=False)
    assert _pole_error(np.linalg.eigvals(full.A), [0.9, 0.8]) < POLE_TOL
    bad = statespace(np.diag([0.9, 1.2]), [[1.0], [0.0]], [[1.0, 1.0]], [[0.0]], 0.1)
    with pytest.raises(OptionError, match="unstable mode .z = 1.2"):
        place(bad)
    with pytest.raises(SolverError, match="regulator poles"):
        place(m, [0.5, 0.5])  # a double pole with one input


def test_cyclic_state_no_output_sees_is_dropped(toy_model):
    """An angle integrating the velocity, not measured: the design works on the rest."""
    A = np.zeros((3, 3))
    A[:2, :2] = toy_model.A
    A[2, 2], A[2, 1] = 1.0, DT
    B = np.vstack([toy_model.B, [[0.0]]])
    C = np.hstack([toy_model.C, np.zeros((2, 1))])
    m = toy_model.replace(sys=statespace(A, B, C, toy_model.D, DT, input_names=["F"], output_names=["x", "Fs"]),
                          K=None, x0=None)  # fmt: skip
    assert design_model(m, controlled="x").nx == 2
    for make in (place, lqg):
        c1, c2 = make(toy_model, controlled="x"), make(m, controlled="x")
        # same loop: the hidden integrator is removed exactly (an orthogonal projection)
        assert _pole_error(cl_poles(m, c2), cl_poles(toy_model, c1)) < 1e-8


# ---------------------------------------------------------------------------------------------
# LQG
# ---------------------------------------------------------------------------------------------
def test_lqg_is_dlqr_plus_the_kalman_filter(toy_model):
    from estimators.kalman import LinearGaussianModel, steady_state

    Q = np.diag([1e4, 1.0])
    R = np.array([[0.1]])
    Qi = np.array([[50.0]])
    W = np.diag([1e-8, 1e-6])
    V = np.array([[1e-10]])
    ctrl = lqg(toy_model, Q=Q, R=R, Qi=Qi, W=W, V=V, controlled="x")
    dm = design_model(toy_model, controlled="x")
    Aa = np.block([[dm.A, np.zeros((2, 1))], [-DT * dm.C, np.eye(1)]])
    Ba = np.vstack([dm.B, np.zeros((1, 1))])
    Qa = scipy.linalg.block_diag(Q, Qi)
    K, _, E = control.dlqr(Aa, Ba, Qa, R)
    Kd = np.hstack([ctrl.design["Kx"], ctrl.design["Kz"]])
    # control.dlqr's gain is itself consistent with its Riccati equation to about 5e-10 here
    # (the gain recomputed from the closed loop's Lyapunov solution), ours to 1e-14
    np.testing.assert_allclose(Kd, K, rtol=1e-7)
    Acl = Aa - Ba @ Kd
    P = scipy.linalg.solve_discrete_lyapunov(Acl.T, Qa + Kd.T @ R @ Kd)
    np.testing.assert_allclose(np.linalg.solve(R + Ba.T @ P @ Ba, Ba.T @ P @ Aa), Kd, rtol=1e-11)
    ss = steady_state(LinearGaussianModel(A=dm.A, B=dm.B, C=dm.C, Q=W, R=V, dt=DT))
    np.testing.assert_allclose(ctrl.design["observer_gain"], ss.K, rtol=1e-10)
    np.testing.assert_allclose(ctrl.design["filter_gain"], ss.L, rtol=1e-10)
    # separation: the loop's poles are the LQR poles and the predictor's
    assert _pole_error(cl_poles(toy_model, ctrl), np.concatenate([E, ss.poles])) < POLE_TOL


def test_lqg_uses_the_identified_noise_model(toy_model):
    """With an innovations model and one output, the filter is the model's predictor: K is the model's."""
    Kid = np.array([[0.3], [2.0]])
    one = IdentifiedModel(
        sys=statespace(toy_model.A, toy_model.B, toy_model.C[:1], [[0.0]], DT, input_names=["F"], output_names=["x"]),
        K=Kid,
        noise_cov=[[1e-9]],
        u0=toy_model.u0,
        y0=toy_model.y0[:1],
    )
    ctrl = lqg(one)
    assert ctrl.design["noise"] == "model"
    # A - K C of the identified model is stable, so the Riccati solution is the model's own gain
    np.testing.assert_allclose(ctrl.design["observer_gain"], Kid, rtol=1e-8)


def test_lqg_bryson_defaults_and_errors(toy_model):
    ctrl = lqg(toy_model, controlled="x")
    dm = design_model(toy_model, controlled="x")
    # SISO Bryson weights: Q = C^T C / ys^2, R = 1/us^2 with us = 1 (no limits) and ys the peak of
    # the unit step response over 100 samples (the lightly damped toy overshoots its DC gain)
    _, (step,) = scipy.signal.dstep((dm.A, dm.B, dm.C, dm.D, DT), n=101)
    ys = float(np.max(np.abs(step)))
    assert ys > 1.3 * float(dm.gain()[0, 0])
    # the same sum of matrix powers two ways: rounding only
    np.testing.assert_allclose(ctrl.design["Q"], dm.C.T @ dm.C / ys**2, rtol=1e-10)
    np.testing.assert_allclose(ctrl.design["R"], [[1.0]])
    assert ctrl.design["noise"] == "default"
    # with limits the SISO design is the same controller (only the weights' ratio matters)
    lim = lqg(toy_model, controlled="x", u_limits=[-10.0, 10.0])
    np.testing.assert_allclose(lim.design["Kx"], ctrl.design["Kx"], rtol=1e-8)
    assert np.max(np.abs(cl_poles(toy_model, ctrl))) < 1.0
    with pytest.raises(OptionError, match="W and V go together"):
        lqg(toy_model, controlled="x", W=np.eye(2))
    with pytest.raises(OptionError, match="R must be positive definite"):
        lqg(toy_model, controlled="x", R=[[0.0]])
    with pytest.raises(DimensionError, match="Q has shape"):
        lqg(toy_model, controlled="x", Q=np.eye(3))
    with pytest.raises(OptionError, match="Qi weights the integrators"):
        lqg(toy_model, controlled="x", integral=False, Qi=[[1.0]])
    # an unstable mode the input cannot reach: no stabilising Riccati solution
    from sysid.closedloop.statefeedback import _dlqr

    with pytest.raises(SolverError, match="Riccati"):
        _dlqr(np.diag([1.2, 0.8]), np.array([[0.0], [1.0]]), np.eye(2), np.eye(1))


# ---------------------------------------------------------------------------------------------
# two degrees of freedom and the linear loop
# ---------------------------------------------------------------------------------------------
def test_two_dof_prefilter_multiplies_the_reference_response(toy_model):
    fb = pid(toy_model, PIDGains(40.0, 60.0, 8.0, 0.02), controlled="x")
    Tp = 0.3
    c2 = two_dof(fb, feedforward="none", prefilter_time=Tp)
    a = math.exp(-DT / Tp)
    for w in (0.3, 2.0, 9.0):
        z = np.exp(1j * w * DT)
        T1 = control.evalfr(closed_loop(toy_model, fb)[0, 0], z)
        T2 = control.evalfr(closed_loop(toy_model, c2)[0, 0], z)
        F = (1 - a) * z / (z - a)  # rf[k] = a rf[k-1] + (1 - a) r[k]
        # a composition of small exact state-space blocks: 1e-10
        np.testing.assert_allclose(T2, T1 * F, rtol=1e-10)


def test_two_dof_static_feedforward(toy_model):
    fb = pid(toy_model, PIDGains(40.0, 60.0, 8.0, 0.02), controlled="x")
    c2 = two_dof(fb, toy_model)
    G0 = float(design_model(toy_model, controlled="x").gain()[0, 0])
    assert c2.design["static_feedforward"][0][0] == pytest.approx(1 / G0)
    # the command's DC response to the reference is the model inverse in both; the feedforward
    # makes the command's instantaneous response larger by 1/G0
    cl1, cl2 = closed_loop(toy_model, fb), closed_loop(toy_model, c2)
    assert control.dcgain(cl2)[0] == pytest.approx(1.0, rel=1e-9)
    assert float(np.asarray(cl2.D)[1, 0] - np.asarray(cl1.D)[1, 0]) == pytest.approx(1 / G0, rel=1e-12)
    with pytest.raises(OptionError, match="already feeds the reference forward"):
        two_dof(place(toy_model, controlled="x", feedforward=True), toy_model)
    with pytest.raises(OptionError, match="needs the design model"):
        two_dof(fb)
    with pytest.raises(OptionError, match="adds nothing"):
        two_dof(fb, feedforward="none")


def test_closed_loop_rejects_other_objects(toy_model):
    with pytest.raises(OptionError, match="must be a Controller"):
        closed_loop(toy_model, "pid")


def test_design_model_discretises_continuous_models(toy):
    lin = toy.linearize(toy.operating_point())
    dm = design_model(lin, controlled="x", dt=DT)
    # cont2discrete's ZOH: expm of the block matrix, 1e-12
    np.testing.assert_allclose(dm.A, scipy.linalg.expm(np.asarray(lin.A) * DT), rtol=1e-12, atol=1e-14)
    with pytest.raises(OptionError, match="continuous-time; give the controller's sample time"):
        design_model(lin, controlled="x")
    with pytest.raises(OptionError, match="IdentifiedModel or a control.StateSpace"):
        design_model(np.eye(2))


@pytest.mark.parametrize("design", ["place", "lqg"])
def test_designs_do_not_depend_on_state_units(toy_model, design):
    """The same model with its velocity state in units 1e7 times smaller (m/s -> a Pa-like scale):
    the designs are basis-independent (output weights, input-disturbance noise), so the loop's
    poles must not move; balancing keeps the solvers accurate."""
    T = np.diag([1.0, 1e-7])  # x_scaled = T^-1 x
    A = np.linalg.solve(T, toy_model.A @ T)
    B = np.linalg.solve(T, toy_model.B)
    C = toy_model.C @ T
    scaled = toy_model.replace(
        sys=statespace(A, B, C, toy_model.D, DT, input_names=["F"], output_names=["x", "Fs"]), x0=None
    )
    make = place if design == "place" else lqg
    p1 = cl_poles(toy_model, make(toy_model, controlled="x"))
    p2 = cl_poles(scaled, make(scaled, controlled="x"))
    # Riccati solutions and placements of a 3-state problem: 1e-7 relative after balancing
    assert _pole_error(p2, p1) < 1e-7


@pytest.mark.parametrize("feedforward", [False, True])
def test_lqg_on_a_physical_model_does_not_depend_on_its_units(feedforward):
    """The servo cylinder's 6-state linearisation in SI units (m beside Pa) and with its states in
    their typical scales: the same regulator. In SI units the Riccati solution (control.dlqr) and
    the feedforward's condition test (cond 4e18 raw, 5.9 equilibrated) used to fail."""
    from plants import get_plant

    p = get_plant("servo_cylinder")
    G = p.linearize(p.operating_point())
    s = p.state_scale
    A, B, C = (np.asarray(m) for m in (G.A, G.B, G.C))
    Gs = statespace(A * (s[None, :] / s[:, None]), B / s[:, None], C * s[None, :], G.D, 0,
                    input_names=G.input_labels, output_names=G.output_labels)  # fmt: skip
    poles = [
        np.sort_complex(np.array(lqg(M, inputs="i", measured="x", controlled="x", dt=1e-3,
                                     feedforward=feedforward).design["regulator_poles"]))  # fmt: skip
        for M in (G, Gs)
    ]
    np.testing.assert_allclose(poles[0], poles[1], rtol=0, atol=1e-9)
