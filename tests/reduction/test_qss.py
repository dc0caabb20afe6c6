"""Nonlinear singular perturbation (reduction.qss): the reduced plant's tangent is the linear
residualisation, its manifold is PLANTS.md's closed-form quasi-steady state, folds and repelling
manifolds are refused, it runs through plants.rig like any plant, and bad input is refused."""

from __future__ import annotations

import math

import numpy as np
import pytest

from plants import get_plant
from plants.base import Integrator
from plants.rig import Excitation, excitation_signal, experiment
from reduction import freqresp, residualize
from reduction.plants import plant_splits, qss_plant, rate_coordinates
from reduction.qss import QSSPlant, RateCoordinate
from sysid.errors import OptionError, PlantError


@pytest.fixture(scope="module")
def plant():
    """The plant registry's constructor (plants are cheap to build; the compiled kernels are cached)."""
    return get_plant


def dc_gain(sys) -> np.ndarray:
    return np.real(freqresp(sys, [0.0])[0])


def sorted_poles(sys) -> np.ndarray:
    p = np.linalg.eigvals(np.asarray(sys.A))
    return p[np.lexsort((p.imag, p.real))]


def assert_same_model(a, b, rtol: float, plant) -> None:
    """Poles equal to ``rtol`` of the largest pole; DC gains to ``rtol`` of the largest, in units of
    the plant's output and input scales (a velocity's DC gain to a current is 0 up to rounding beside
    the position's, so each entry is judged on the scale of the whole matrix)."""
    pa, pb = sorted_poles(a), sorted_poles(b)
    scale = max(1.0, float(np.max(np.abs(pb)))) if pb.size else 1.0
    np.testing.assert_allclose(pa, pb, rtol=0, atol=rtol * scale)
    w = plant.input_scale[None, :] / plant.output_scale[:, None]
    ga, gb = dc_gain(a) * w, dc_gain(b) * w
    np.testing.assert_allclose(ga, gb, rtol=0, atol=rtol * np.abs(gb).max())


SPLITS = [
    ("swashplate_pump", "pressure"),
    ("swashplate_pump", "pressure_current"),
    ("servo_cylinder", "R4"),
    ("servo_cylinder", "R2"),
    ("servo_cylinder", "R3'"),
    ("servo_cylinder", "R3"),
    ("quarter_car", "R4"),
    ("quarter_car", "naive"),
    ("rotary_vane", "hydraulic"),
    ("vapor_compression", "SP6"),
]


# ---------------------------------------------------------------------------------------------
# the tangent of the QSS plant is the linear residualisation
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("name, split", SPLITS)
def test_qss_plant_linearises_to_the_residualisation(plant, name, split):
    p = plant(name)
    op = p.operating_point()
    sp = plant_splits(p, op)[split]
    q = qss_plant(p, split, op=op, jacobian="differences" if name == "vapor_compression" else "plant")
    assert q.state_names == sp.slow  # physical states, a subset of the plant's, in its order
    assert set(q.state_names) <= set(p.state_names)
    lin = residualize(p.linearize(op), sp.fast, coordinates=sp.coordinates or None, slow=sp.slow)
    # analytic tangent (implicit function theorem on the nonlinear QSS conditions) against the
    # Schur complement of the linearisation: the same equations, both exact, so agreement to
    # rounding amplified by the conditioning of A22 (< 1e7 after balancing for these splits)
    tangent = q.linearize(q.restrict(op.x), op.u)
    assert tuple(tangent.state_labels) == sp.slow and tangent.dt == 0
    assert_same_model(tangent, lin.sys, 1e-6, p)


NUMERIC = [("swashplate_pump", "pressure"), ("servo_cylinder", "R4"), ("servo_cylinder", "R2"), ("quarter_car", "R4")]


@pytest.mark.parametrize("name, split", NUMERIC)
def test_central_differences_of_the_qss_plant_give_the_same_model(plant, name, split):
    """The nonlinear reduced plant itself (Newton solves inside every evaluation) differentiated."""
    p = plant(name)
    op = p.operating_point()
    sp = plant_splits(p, op)[split]
    q = qss_plant(p, split, op=op)
    smoothing = {"friction": "smoothed"} if hasattr(p, "sign_smoothing_jacobian") else {}
    num = q.linearize(q.restrict(op.x), op.u, method="numeric", **smoothing)
    # the parent differentiated the same way: both central differences with steps 1e-6 of the
    # states' scales see the same truncation of the 1e-3 friction-sign smoothing; the manifold is
    # solved to rounding (polished Newton), so the differences agree to about 1e-8
    full = p.linearize(op, method="numeric", **smoothing)
    lin = residualize(full, sp.fast, coordinates=sp.coordinates or None, slow=sp.slow)
    assert_same_model(num, lin.sys, 1e-6, p)


def test_numeric_linearisation_needs_the_smoothed_friction(plant):
    q = qss_plant(plant("servo_cylinder"), "R4")
    with pytest.raises(OptionError, match="friction='smoothed'"):
        q.linearize(method="numeric")


# ---------------------------------------------------------------------------------------------
# the manifold is PLANTS.md's quasi-steady state
# ---------------------------------------------------------------------------------------------
def test_pump_pressure_is_the_closed_form_quasi_steady_state(plant):
    p = plant("swashplate_pump")
    op = p.operating_point()
    q = qss_plant(p, "pressure", op=op)
    rng = np.random.default_rng(7)
    for theta, A_o in zip(rng.uniform(0.03, 0.28, 8), rng.uniform(1.5e-6, 4e-6, 8), strict=True):
        xs = np.array([3.0, theta, 0.0])
        x = q.lift(xs, np.array([op.u[0], A_o]))
        # sqrt(P) = [-K_RV + sqrt(K_RV^2 + 4 Ct K_D wp tan th)] / (2 Ct) (PLANTS.md sec. 3); the
        # Newton tolerance is 1e-8 of the pressure scale (1 MPa): 0.01 Pa
        assert x[3] == pytest.approx(float(p.pressure_qss(theta, A_o)), abs=0.02)
        np.testing.assert_array_equal(x[:3], xs)


def test_servo_flapper_quasi_steady_state_is_the_r4_spool_law(plant):
    p = plant("servo_cylinder")
    pp = p.params
    q = qss_plant(p, "R4")
    a, Kxi = pp.Kh * pp.Kw / (pp.Ao * pp.Kf), pp.Kt / pp.Kw  # PLANTS.md sec. 1: 154 1/s, 0.03244 m/A
    rng = np.random.default_rng(3)
    for _ in range(6):
        i = rng.uniform(-15e-3, 15e-3)
        xs = np.array([0.06, rng.uniform(-0.02, 0.02), rng.uniform(1e6, 5e6), rng.uniform(-3e-4, 3e-4)])
        x = q.lift(xs, [i])
        # xf = (Kt i - Kw xv)/Kf, vf = 0 (the flapper rows are linear: exact up to the tolerance)
        assert x[4] == pytest.approx((pp.Kt * i - pp.Kw * xs[3]) / pp.Kf, rel=1e-9, abs=1e-16)
        assert abs(x[5]) < 1e-8 * 0.02
        # dxv/dt = a (Kxi i - xv) inside the end stops (|xv| < 0.62 mm)
        assert q.rhs(0.0, xs, [i])[3] == pytest.approx(a * (Kxi * i - xs[3]), rel=1e-7)


def test_servo_r2_is_the_velocity_source_with_the_chain_rule_load_equation(plant):
    """eta = 0: alpha v = gamma xv sqrt(Ps - sgn(xv) pL) - beta pL; d(eta)/dt = 0: A pL = m dv/dt +
    b v + k x + Ff sgn(v) with dv/dt from the chain rule (PLANTS.md sec. 1, R2)."""
    p = plant("servo_cylinder")
    pp = p.params
    q = qss_plant(p, "R2")
    assert isinstance(q.coordinates["eta"], RateCoordinate)
    assert q.coordinates["eta"].gain == pytest.approx(-1.0 / pp.alpha, rel=1e-12)
    for xs, i in [((0.06, 2e-5), 3e-3), ((0.05, -4e-5), -6e-3), ((0.07, 1.5e-4), 8e-3)]:
        x = q.lift(xs, [i])
        _, v, pL, xv, _, _ = x
        sgn = math.tanh(xv / pp.xv_eps)
        q_valve = pp.gamma * xv * math.copysign(math.sqrt(abs(pp.Ps - sgn * pL)), pp.Ps - sgn * pL)
        assert pp.alpha * v == pytest.approx(q_valve - pp.beta * pL, rel=1e-7)
        f = p.rhs(0.0, x, np.array([i]))

        # the chain rule, here by central differences of q with a step independent of the solver's
        def flow(xv_, pL=pL):
            s = math.tanh(xv_ / pp.xv_eps)
            return pp.gamma * xv_ * math.sqrt(pp.Ps - s * pL)

        h = 1e-9
        dq_dxv = (flow(xv + h) - flow(xv - h)) / (2 * h)
        vdot = dq_dxv * f[3] / pp.alpha  # pL quasi-steady: d(beta pL)/dt = 0
        load = pp.m * vdot + pp.b * v + pp.k * x[0] + pp.Ff * math.tanh(v / pp.v_eps)
        # the directional derivative of the solver (step 1e-6 of the scales) and this one (1e-9 m on
        # xv) agree to ~1e-6 of the inertia term, itself a few % of A pL
        assert pp.A * pL == pytest.approx(load, rel=1e-6)


def test_rate_coordinates_are_recognised_from_the_published_tangents(plant):
    servo, car = plant("servo_cylinder"), plant("quarter_car")
    rc = rate_coordinates(servo, plant_splits(servo)["R2"])["eta"]
    assert (rc.rate_of, rc.replaces) == ("pL", "v")
    # eta = v - [q - beta pL]/alpha = -f_pL/alpha exactly (PLANTS.md sec. 1); the gain comes from the
    # plant's tangent (1 on v) over A[pL, v] = -alpha: equal to rounding
    assert rc.gain == pytest.approx(-1.0 / servo.params.alpha, rel=1e-12)
    rq = rate_coordinates(car, plant_splits(car)["R4"])["eta"]
    assert (rq.rate_of, rq.replaces) == ("pL", "vs")
    assert rq.gain == pytest.approx(-1.0 / (car.params.alpha * car.params.A), rel=1e-12)
    # v_rel = vs - vu is no state's rate: it stays a linear coordinate
    assert rate_coordinates(car, plant_splits(car)["naive"]) == {}


# ---------------------------------------------------------------------------------------------
# no root, or a repelling one
# ---------------------------------------------------------------------------------------------
def test_rotary_vane_manifold_is_refused_inside_the_stick_slip_region(plant):
    p = plant("rotary_vane")
    q = qss_plant(p, "hydraulic")  # at the 0.5 rad/s trim the hydraulic mode is attracting
    assert q.rhs(0.0, [0.0], q.op.u)[0] == pytest.approx(0.5, rel=1e-6)
    wc = p.critical_velocity()  # PLANTS.md: ~0.137 rad/s
    u_slow = np.array([0.3 * wc * p.derived()["D"] / p.params.Q_max, 0.0])  # no-load speed 0.3 omega_crit
    with pytest.raises(PlantError, match="not attracting"):
        q.lift([0.0], u_slow)
    with pytest.raises(PlantError, match="not attracting"):
        QSSPlant(p, ["omega", "p"], op=p.trim(0.5 * wc))


def test_no_root_is_a_plant_error(plant):
    p = plant("vapor_compression")
    q = qss_plant(p, "SP6", jacobian="differences")
    xs = q.restrict(q.op.x)
    xs[0] = 7.99  # Le1: 1 cm of superheated zone, below L_min = 2 cm: every iterate leaves the domain
    with pytest.raises(PlantError, match="vapor_compression"):
        q.lift(xs, q.op.u)


# ---------------------------------------------------------------------------------------------
# a Plant like any other
# ---------------------------------------------------------------------------------------------
def test_qss_plant_runs_through_the_rig_and_is_reproducible(plant):
    p = plant("swashplate_pump")
    q = qss_plant(p, "pressure")
    exc = Excitation("prbs", 0.3, 1e-3, {"V": 2.0}, clock=5e-3, seed=4)
    a = experiment(q, exc)
    b = experiment(q, exc)
    assert a.state_names == ("i", "theta", "omega") and a.x_true.shape == (300, 3)
    assert a.output_names == p.output_names and a.input_names == p.input_names
    np.testing.assert_array_equal(a.y, b.y)  # same seed and arguments: identical
    full = experiment(p, exc)
    # the 1.4 ms pressure lag is what is lost (PLANTS.md sec. 3): theta within 15 % of its PRBS range
    assert np.max(np.abs(a.y[:, 0] - full.y[:, 0])) < 0.15 * np.ptp(full.y[:, 0])
    assert q.provenance()["reduction"]["fast"] == ["P"]


def test_operating_point_is_the_parents_restricted(plant):
    p = plant("servo_cylinder")
    q = qss_plant(p, "R2")
    op, opq = p.operating_point(), q.operating_point()
    np.testing.assert_array_equal(opq.x, op.x[[0, 3]])
    np.testing.assert_array_equal(opq.u, op.u)
    # the reduced rates vanish there: |f_s| within the Newton tolerance (1e-8 of the scales times rates)
    assert np.all(np.abs(q.rhs(0.0, opq.x, opq.u)) <= 1e-9 * q.state_scale * 200.0)


def _without_kernels(p):
    """The same plant without :meth:`compiled_model`: what the QSS plant of a plant written in plain
    Python (no numba kernels) runs on, its Python solver."""
    cls = type(f"{type(p).__name__}InPython", (type(p),), {"compiled_model": lambda self: None})
    return cls(p.params)


def test_compiled_and_python_paths_agree(plant):
    p = plant("servo_cylinder")
    op = p.operating_point()
    q = qss_plant(p, "R2")
    qp = qss_plant(_without_kernels(p), "R2")
    assert q._model is not None and qp._model is None  # one compiled, one Python
    rng = np.random.default_rng(5)
    U = op.u + 2e-3 * np.repeat(np.sign(rng.standard_normal(15)), 20)[:, None]
    tight = Integrator("LSODA", rtol=1e-10, atol_scale=1e-10)
    X_rk4 = q.simulate(q.restrict(op.x), U, 1e-3)  # compiled RK4, numba Newton (finite differences)
    X_lsoda = q.simulate(q.restrict(op.x), U, 1e-3, integrator=tight)  # LSODA on the compiled rhs
    X_py = qp.simulate(q.restrict(op.x), U, 1e-3, integrator=tight)  # LSODA on the Python solver
    # two integrators: the difference is RK4's error at 1 ms (|lambda| h = 0.15 on the spool pole,
    # larger where v crosses the 1 mm/s friction smoothing): within the 1e-4 of the output range that
    # the plants' own RK4 steps are chosen for (plants/servo_cylinder.py)
    assert np.max(np.abs(X_rk4[:, 0] - X_lsoda[:, 0])) < 1e-4 * np.ptp(X_lsoda[:, 0])
    # two solvers of one manifold, each to its tolerance (1e-8 of the scales): measured 2e-9
    assert np.max(np.abs(X_py - X_lsoda) / q.state_scale) < 1e-7
    Xf = q.lift_trajectory(X_rk4[:-1], U)
    np.testing.assert_array_equal(Xf[:, [0, 3]], X_rk4[:-1])
    Y = q.outputs_of(X_rk4[:-1], U)
    np.testing.assert_allclose(Y[7], p.output(Xf[7], U[7]), rtol=1e-12)
    assert np.max(np.abs(qp.lift_trajectory(X_rk4[:-1], U) - Xf) / p.state_scale) < 1e-7  # measured 5e-9


@pytest.mark.parametrize("name, split", SPLITS)
def test_compiled_and_python_right_hand_sides_agree_on_every_split(plant, name, split):
    """The compiled solver's rhs (what LSODA calls) against the Python solver's, at points 5 % of the
    typical scales off the operating point: the same manifold to rounding (measured 1e-11 of the
    largest rate at most, the quarter car's R4)."""
    p = plant(name)
    op = p.operating_point()
    kw = {"jacobian": "differences"} if name == "vapor_compression" else {}
    q, qp = qss_plant(p, split, op=op, **kw), qss_plant(_without_kernels(p), split, op=op, **kw)
    assert q._model is not None and qp._model is None  # one compiled, one Python
    rng = np.random.default_rng(1)
    for _ in range(3):
        xs = q.restrict(op.x) + 0.05 * q.state_scale * rng.uniform(-1, 1, q.nx)
        u = op.u + 0.05 * q.input_scale * rng.uniform(-1, 1, q.nu)
        a, b = q.rhs(0.0, xs, u), qp.rhs(0.0, xs, u)
        assert np.max(np.abs(a - b)) <= 1e-8 * np.abs(b).max() + 1e-14 * q.state_scale.max(), (a, b)


def test_vcc_compiled_right_hand_side(plant):
    """The VCC (a scipy-integrated plant) runs its QSS plant on the compiled solver: LSODA calls it
    once per right-hand side. It agrees with the Python solver on 300 s of the rig PRBS, is
    reproducible, and a state the plant refuses is named as the plant names it."""
    p = plant("vapor_compression")
    op = p.operating_point()
    q = qss_plant(p, "SP6", op=op, jacobian="differences")
    qp = qss_plant(_without_kernels(p), "SP6", op=op, jacobian="differences")
    assert q._jac_fun() is None and qp._jac_fun() is not None  # LSODA's own differences of the cheap rhs
    rd = p.rig_defaults
    exc = Excitation("prbs", 300.0, rd.dt, dict(rd.amplitude), clock=rd.clock, order=rd.order, seed=0)
    U = excitation_signal(p, exc, op.u)
    xs0 = q.restrict(op.x)
    X = q.simulate(xs0, U, rd.dt)
    np.testing.assert_array_equal(q.simulate(xs0, U, rd.dt), X)  # the same memory at every start
    Xp = qp.simulate(xs0, U, rd.dt)
    Y, Yp = q.outputs_of(X[:-1], U), qp.outputs_of(Xp[:-1], U)
    # measured 5e-6 of the output ranges (the integrator's error test sees two slightly different
    # right-hand sides, each within the Newton tolerance)
    assert np.max(np.abs(Y - Yp) / np.ptp(Yp, axis=0)) < 1e-4
    # rates at points of the trajectory: the two solvers to their tolerance
    for k in (0, 57, 133, 250):
        np.testing.assert_allclose(q.rhs(0.0, X[k], U[k]), qp.rhs(0.0, X[k], U[k]), rtol=1e-5,
                                   atol=1e-7 * np.abs(qp.rhs(0.0, X[k], U[k])).max())  # fmt: skip
    xs = xs0.copy()
    xs[0] = 7.995  # Le1: the superheated zone 5 mm long
    with pytest.raises(PlantError, match="zone e2"):
        q.rhs(0.0, xs, op.u)


def test_compiled_rhs_from_fresh_memory_after_a_failure_and_on_read_only_arrays(plant):
    """Direct calls of the compiled rhs, outside a simulation: fresh memory far from the operating
    point, the call after a refused state, read-only inputs; each as the Python solver gives it."""
    p = plant("vapor_compression")
    op = p.operating_point()
    q = qss_plant(p, "SP6", op=op, jacobian="differences")
    qp = qss_plant(_without_kernels(p), "SP6", op=op, jacobian="differences")
    xs0 = q.restrict(op.x)

    def same(a, b):
        np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-6 * np.abs(b).max())

    far = xs0 + 0.5 * q.state_scale  # fresh memory anchors at the last root, not at this point
    same(q.rhs(0.0, far, op.u), qp.rhs(0.0, far, op.u))
    bad = xs0.copy()
    bad[0] = 7.995
    with pytest.raises(PlantError, match="zone e2"):
        q.rhs(0.0, bad, op.u)
    assert q._buf is None  # the failed call's memory is dropped, not reused
    near = xs0 + 0.02 * q.state_scale
    same(q.rhs(0.0, near, op.u), qp.rhs(0.0, near, op.u))
    ro_x, ro_u = near.copy(), op.u.copy()
    ro_x.setflags(write=False)
    ro_u.setflags(write=False)
    same(q.rhs(0.0, ro_x, ro_u), qp.rhs(0.0, near, op.u))
    X, U = np.tile(near, (3, 1)), np.tile(op.u, (3, 1))
    X.setflags(write=False)
    U.setflags(write=False)
    np.testing.assert_allclose(q.outputs_of(X, U), qp.outputs_of(X, U), rtol=1e-9)
    # the counters of the compiled solver after a scipy run, none after a Python one
    q.simulate(xs0, np.tile(op.u, (5, 1)), 1.0)
    qp.simulate(xs0, np.tile(op.u, (5, 1)), 1.0)
    assert q.last_run["residual_evaluations"] > 0 and qp.last_run == {}


def test_the_compiled_solvers_memory_is_one_flat_buffer():
    """The compiled solver keeps its memory (predictor, Jacobian, counters) in one vector between
    calls: the views partition it exactly, and a fresh one has nothing evaluated."""
    from reduction.qss import _newton_buffer, _newton_views

    ns, nf, nu = 3, 2, 4
    buf = _newton_buffer(ns, nf, nu)
    views = _newton_views(buf, ns, nf, nu)
    np.testing.assert_array_equal(views[7], [1.0, 0.0, 0.0, -1.0, 0.0])  # eta_0 = 1, no evaluations, not anchored
    for i, v in enumerate(views):
        v[...] = i + 1.0
    assert np.all(buf > 0) and buf.sum() == sum((i + 1.0) * v.size for i, v in enumerate(views))


def test_default_step_keeps_the_parents_lambda_h(plant):
    p = plant("servo_cylinder")
    r4, r2 = qss_plant(p, "R4"), qss_plant(p, "R2")
    # R4 keeps the friction-smoothing mode (5000 1/s), as stiff as the flapper it removes: the same step
    assert r4.integrator.max_step == pytest.approx(p.integrator.max_step, rel=0.05)
    # R2 leaves the spool (154 1/s) fastest: a step 33 times longer
    assert r2.integrator.max_step > 30 * p.integrator.max_step
    vcc = plant("vapor_compression")
    assert qss_plant(vcc, "SP6", jacobian="differences").integrator == vcc.integrator  # adaptive: kept


# ---------------------------------------------------------------------------------------------
# bad input
# ---------------------------------------------------------------------------------------------
ETA = {"eta": {"v": 1.0, "xv": -277.0}}


@pytest.mark.parametrize(
    "fast, kwargs, exc, match",
    [
        (["xf", "nope"], {}, OptionError, r"unknown state\(s\) \['nope'\]"),
        (["x", "v", "pL", "xv", "xf", "vf"], {}, OptionError, "keep at least one slow state"),
        ([], {}, OptionError, "fast set is empty"),
        ("xf", {}, OptionError, "list of state names"),
        (["xf", "xf"], {}, OptionError, "more than once"),
        (["xf"], {"coordinates": ETA}, OptionError, "not listed in fast"),
        (["xf", "vf"], {"slow": ["x", "v", "pL", "vf"]}, OptionError, "both as slow and as fast"),
        (["xf", "vf"], {"slow": ["x", "v"]}, OptionError, "list 4 slow states"),
        (["xf", "vf"], {"tol": 0.0}, OptionError, "tol"),
        (["xf", "vf"], {"max_iter": 0}, OptionError, "max_iter"),
        (["xf", "vf"], {"integrator": "rk4"}, OptionError, "Integrator"),
        (["xf", "vf"], {"jacobian": "exact"}, OptionError, "jacobian"),
        (["x", "xf"], {"coordinates": {"x": {"v": 1.0}}}, OptionError, "new name"),
        (["eta", "pL"], {"coordinates": {"eta": {"v": 1.0, "q": 2.0}}}, OptionError, "unknown state 'q'"),
        (["eta", "pL"], {"coordinates": {"eta": {"v": float("nan")}}}, OptionError, "finite number"),
        (["eta", "pL"], {"coordinates": {"eta": RateCoordinate("pL", -1e-10, "w")}}, OptionError, "unknown state"),
        (["eta", "v"], {"coordinates": {"eta": {"v": 1.0, "xv": -277.0}}}, OptionError, "already fast"),
        (
            ["eta", "pL"],
            {"coordinates": {"eta": {"x": 1.0}}, "slow": ["x", "xv", "xf", "vf"]},
            OptionError,
            "not a change of coordinates",
        ),
    ],
)
def test_bad_input_is_refused(plant, fast, kwargs, exc, match):
    with pytest.raises(exc, match=match):
        QSSPlant(plant("servo_cylinder"), fast, **kwargs)


@pytest.mark.parametrize(
    "args, match",
    [(("pL", 0.0, "v"), "nonzero"), (("pL", float("inf"), "v"), "finite"), ((1, -1.0, "v"), "state names")],
)
def test_bad_rate_coordinates_are_refused(args, match):
    with pytest.raises(OptionError, match=match):
        RateCoordinate(*args)


def test_a_non_plant_is_refused():
    with pytest.raises(OptionError, match="plants.base.Plant"):
        QSSPlant(object(), ["x"])  # type: ignore[arg-type]
