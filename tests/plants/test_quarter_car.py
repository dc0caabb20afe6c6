"""Plant 5, the quarter-car active suspension, against PLANTS.md section 5."""

from __future__ import annotations

import math

import control
import numpy as np
import pytest

from plants.base import Integrator
from plants.quarter_car import QuarterCar, QuarterCarParams, road_height, skyhook_reference
from plants.rig import Excitation, excitation_signal, experiment, run_experiment
from plants.servo_cylinder import ServoCylinder
from sysid.errors import OptionError, PlantError

DT = 1e-3


@pytest.fixture(scope="module")
def car() -> QuarterCar:
    return QuarterCar()


@pytest.fixture(scope="module")
def op(car):
    return car.operating_point()


def _inputs(car, op, duration, amplitude, clock, seed=0):
    """A PRBS input record with a consistent road (zr integrated from vr)."""
    U = excitation_signal(car, Excitation("prbs", duration, DT, amplitude, clock=clock, seed=seed), op.u)
    U[:, 1] = road_height(U[:, 2], DT)
    return U


def _scaled(sys, car):
    """The same transfer functions with the states scaled to unit size (the zeros are basis-independent,
    and the unscaled A spans 1e-2 ... 1e10)."""
    S = np.diag(car.state_scale)
    A, B, C = np.asarray(sys.A), np.asarray(sys.B), np.asarray(sys.C)
    return control.ss(np.linalg.solve(S, A @ S), np.linalg.solve(S, B), C @ S, np.asarray(sys.D))


def _near(got, expected, rel=0.01):
    """Every expected root has a computed one within ``rel`` of its magnitude."""
    for e in expected:
        assert np.abs(np.asarray(got) - e).min() < rel * abs(e), (e, got)


# -- parameters, operating point, linearisation -------------------------------------------------
def test_actuator_is_plant_1s(car):
    p, s = car.params, ServoCylinder().params
    assert all(r["unit"] and r["source"] for r in p.table())
    # the same cylinder and servovalve: alpha A, a and Kxi are plant 1's (PLANTS.md: alpha A = 1.513e10)
    assert p.alpha * p.A == pytest.approx(s.alpha, rel=1e-12)
    assert p.alpha == pytest.approx(4.515e13, rel=1e-3)
    assert p.a == pytest.approx(s.Kh * s.Kw / (s.Ao * s.Kf), rel=1e-12) == pytest.approx(154.0, rel=1e-3)
    assert p.Kxi == pytest.approx(s.Kt / s.Kw, rel=1e-12)
    assert (p.gamma, p.beta, p.Ps, p.xv_max) == (s.gamma, s.beta, s.Ps, s.xv_max)
    # PLANTS.md: body mode 1.21 Hz, wheel hop 9.42 Hz
    assert math.sqrt(p.ks / p.ms) / (2 * math.pi) == pytest.approx(1.21, rel=0.005)


def test_operating_point_is_the_static_equilibrium(car, op):
    assert op.residual < 1e-9
    np.testing.assert_array_equal(op.x, np.zeros(6))  # deviations: gravity and the static spring cancel
    np.testing.assert_array_equal(op.y, np.zeros(5))


@pytest.mark.parametrize("where", ["operating point", "loaded, moving, spool in the stop fade"])
def test_analytic_jacobians_match_central_differences(car, op, where):
    x, u = op.x.copy(), op.u.copy()
    if where != "operating point":
        x = np.array([2e-3, 0.05, -1e-3, -0.2, 2.5e6, -0.635e-3])
        u = np.array([-0.0195, 3e-3, 0.02])
    J, Jn = car.jacobians(x, u), car.numerical_jacobians(x, u)
    sx, su, sy = car.state_scale, car.input_scale, car.output_scale
    # scaled units, so that 1e-6 relative means the same for every entry (see the servo test)
    for M, Mn, rs, cs in zip(J, Jn, (sx, sx, sy, sy), (sx, su, sx, su), strict=True):
        S, Sn = M * cs / rs[:, None], Mn * cs / rs[:, None]
        np.testing.assert_allclose(S, Sn, rtol=1e-6, atol=1e-6 * np.abs(Sn).max())


def test_poles_match_plants_md(car, op):
    poles = np.linalg.eigvals(np.asarray(car.linearize(op).A))
    assert poles.size == 6
    _near(poles, [-0.0033, -0.150 + 23.04j, -0.150 - 23.04j, -154.0, -11.4 + 326j, -11.4 - 326j])
    # the lightly damped pairs: real parts to 1 % as well (the acceptance is 1 % of each value)
    for e in (-0.150 + 23.04j, -11.4 + 326j):
        assert poles[np.abs(poles - e).argmin()].real == pytest.approx(e.real, rel=0.01)


def test_force_zeros_are_the_passive_car_poles(car, op, siso_zeros):
    p = car.params
    sys = _scaled(car.linearize(op), car)
    zF = siso_zeros(sys[4, 0])
    _near(zF, [-1.47 + 7.20j, -1.47 - 7.20j, -9.58 + 58.03j, -9.58 - 58.03j])
    passive = np.array([
        [0, 1, 0, 0],
        [-p.ks / p.ms, -p.bs / p.ms, p.ks / p.ms, p.bs / p.ms],
        [0, 0, 0, 1],
        [p.ks / p.mu, p.bs / p.mu, -(p.ks + p.kt) / p.mu, -(p.bs + p.bt) / p.mu],
    ])  # fmt: skip
    _near(zF, np.linalg.eigvals(passive), rel=1e-6)
    assert zF.size == 4


def test_deflection_zeros_are_the_rigid_car_on_its_tyre(car, op, siso_zeros):
    p = car.params
    zd = siso_zeros(_scaled(car.linearize(op), car)[0, 0])
    _near(zd, [-0.143 + 23.33j, -0.143 - 23.33j])
    # d = 0 leaves both masses moving together on the tyre: (ms + mu) s^2 + bt s + kt
    _near(zd, np.roots([p.ms + p.mu, p.bt, p.kt]), rel=1e-6)
    assert zd.size == 2


# -- the fast/slow split ---------------------------------------------------------------------------
def _residualize(car, op, split):
    """The linearisation residualised over the fast coordinates of ``split`` (PLANTS.md section 0)."""
    cc = car.coordinate_change(split, op)
    q = cc.transform(car.linearize(op))
    A, B, C, D = (np.asarray(m) for m in (q.A, q.B, q.C, q.D))
    n = cc.n_slow
    K = np.linalg.solve(A[n:, n:], np.hstack([A[n:, :n], B[n:]]))  # A22^-1 [A21 B2]
    return control.ss(A[:n, :n] - A[:n, n:] @ K[:, :n], B[:n] - A[:n, n:] @ K[:, n:],
                      C[:, :n] - C[:, n:] @ K[:, :n], D - C[:, n:] @ K[:, n:])  # fmt: skip


def _step_nrmse(full, reduced):
    t = np.arange(0.0, 1.0, 1e-4)
    y = control.forced_response(full[:, 0], t, 1e-3 * np.ones_like(t)).outputs
    yr = control.forced_response(reduced[:, 0], t, 1e-3 * np.ones_like(t)).outputs
    return np.linalg.norm(y - yr, axis=1) / np.linalg.norm(y - y.mean(axis=1, keepdims=True), axis=1)


def test_flow_mismatch_split_reproduces_plants_md(car, op):
    p = car.params
    fast = car.fast_coordinates(op=op)
    c_v = p.gamma * math.sqrt(p.Ps) / (p.alpha * p.A)
    assert c_v == pytest.approx(328.5, rel=1e-3)  # PLANTS.md: c_v = Kq/(alpha A) = 328.5 (m/s)/m
    eta = {
        "vs": 1.0,
        "vu": -1.0,
        "xv": pytest.approx(-c_v, rel=1e-9),
        "pL": pytest.approx(p.beta / (p.alpha * p.A)),
    }
    assert fast == {"eta": eta} and car.splits["R4"].fast == ("eta", "pL")
    assert next(iter(fast["eta"])) == "vs" and car.fast_states == ("vs", "pL")  # eta takes the place of vs
    assert car.coordinate_change(op=op).slow == ("zs", "zu", "vu", "xv")
    red = _residualize(car, op, "R4")
    _near(np.linalg.eigvals(np.asarray(red.A)), [-0.0033, -0.143 + 23.33j, -0.143 - 23.33j, -154.0])
    # PLANTS.md, 1 mA valve step, 1 s window, NRMSE_fit of [d, a_s, a_u, tyre, F]; quoted to 2 digits
    np.testing.assert_allclose(_step_nrmse(car.linearize(op), red), [0.008, 0.31, 0.80, 0.18, 0.20], rtol=0.1)


@pytest.mark.parametrize("split", ["naive", "R3"])
def test_the_negative_splits_lose_the_body_reaction(car, op, split):
    assert not car.splits[split].recommended
    nrmse = _step_nrmse(car.linearize(op), _residualize(car, op, split))
    # PLANTS.md: a_s, a_u and tyre NRMSE_fit ~ 1.0 (the reduced model sees no body reaction)
    np.testing.assert_allclose(nrmse[1:4], 1.0, atol=0.05)


# -- skyhook reference model --------------------------------------------------------------------------
def test_skyhook_reference_model(car):
    p = car.params
    G = skyhook_reference()
    assert (
        G.input_labels == ["a_u"] and G.output_labels == ["d_ref"] and G.name == "skyhook_ref" and G.isctime()
    )
    wn, zeta = math.sqrt(p.ks / p.ms), 0.7
    assert wn == pytest.approx(7.614, rel=1e-3)
    assert 2 * zeta * math.sqrt(p.ms * p.ks) == pytest.approx(3091, rel=1e-3)  # b_sky
    tf = control.ss2tf(G)
    num, den = np.squeeze(tf.num[0][0]), np.squeeze(tf.den[0][0])
    # G_ref = -(s + 2 zeta wn) / (s (s^2 + 2 zeta wn s + wn^2)), normalised to a monic denominator
    np.testing.assert_allclose(num / den[0], [-1.0, -2 * zeta * wn], rtol=1e-12)
    np.testing.assert_allclose(den / den[0], [1.0, 2 * zeta * wn, wn**2, 0.0], rtol=1e-12, atol=1e-12)


def test_skyhook_reference_reproduces_the_ideal_skyhook_car(car):
    """Driven by the wheel acceleration of the ideal skyhook car, G_ref returns that car's deflection."""
    p = car.params
    b = 2 * 0.7 * math.sqrt(p.ms * p.ks)
    # ideal skyhook quarter car (PLANTS.md Fig. 9): body damped to the sky, no passive damper; inputs zr, vr
    A = np.array([
        [0, 1, 0, 0],
        [-p.ks / p.ms, -b / p.ms, p.ks / p.ms, 0],
        [0, 0, 0, 1],
        [p.ks / p.mu, 0, -(p.ks + p.kt) / p.mu, -p.bt / p.mu],
    ])  # fmt: skip
    _near(np.linalg.eigvals(A), [-5.32 + 4.99j, -5.32 - 4.99j, -0.85 + 59.2j, -0.85 - 59.2j])
    B = np.array([[0, 0], [0, 0], [0, 0], [p.kt / p.mu, p.bt / p.mu]])
    C = np.array([[1, 0, -1, 0], A[3]])  # d, a_u
    D = np.array([[0, 0], B[3]])
    ideal = control.ss(A, B, C, D)
    # D(s) = G_ref(s) A_u(s) holds whatever the wheel does (it is the body's equation alone), so for
    # each road input separately: compare the frequency responses, to rounding
    w = np.logspace(-1, 3, 50)
    G = np.squeeze(skyhook_reference()(1j * w))
    H = ideal(1j * w)  # (2 outputs, 2 inputs, len(w))
    np.testing.assert_allclose(G * H[1], H[0], rtol=1e-9, atol=1e-12 * np.abs(H[0]).max())


# -- road inputs --------------------------------------------------------------------------------------
def test_road_height_is_the_interval_mean_of_the_integrated_velocity():
    vr = np.array([1.0, 1.0, -2.0, 0.0, 3.0])
    zr = road_height(vr, 0.1, zr0=0.5)
    # the road passes through 0.5, 0.6, 0.7, 0.5, 0.5 at the sample times; held values are interval means
    np.testing.assert_allclose(zr, [0.55, 0.65, 0.6, 0.5, 0.65], rtol=1e-12)
    np.testing.assert_allclose(np.diff(zr), 0.1 * (vr[:-1] + vr[1:]) / 2, rtol=1e-12)  # trapezoidal


def test_road_experiment_generates_a_consistent_road(car):
    e = car.road_experiment(Excitation("prbs", 2.0, DT, {"vr": 0.02}, clock=0.02, seed=4))
    zr, vr = e.u[:, 1], e.u[:, 2]
    np.testing.assert_allclose(zr, road_height(vr, DT), rtol=0, atol=1e-15)
    np.testing.assert_array_equal(e.u[:, 0], 0.0)  # valve centred
    assert "road" in e.meta and e.meta["signal"]["amplitude"] == {"vr": 0.02}


# -- simulation -------------------------------------------------------------------------------------------
def test_valve_prbs_reproduces_plants_md_ranges(car, op):
    U = _inputs(car, op, 5.0, {"i": 2e-3}, 5e-3)
    X = car.simulate(op.x, U, DT)[:-1]
    Y = car.outputs_of(X, U)
    # PLANTS.md "Simulated 5 s": d -4.0...+0.7 mm, pL +/- 3.7 MPa; "roughly": within 10 % of the range width
    assert Y[:, 0].min() == pytest.approx(-4.0e-3, abs=0.47e-3)
    assert Y[:, 0].max() == pytest.approx(0.7e-3, abs=0.47e-3)
    assert np.abs(X[:, 4]).max() == pytest.approx(3.7e6, abs=0.74e6)


def test_road_prbs_reproduces_plants_md_ranges(car):
    e = car.road_experiment()  # PLANTS.md's road test: +/- 2 cm/s, clock 20 ms, 20 s, valve centred
    X = e.x_true
    tyre = X[:, 2] - e.u[:, 1]
    d = X[:, 0] - X[:, 2]
    # PLANTS.md "Simulated 20 s": tyre +/- 8.7 mm, pL +/- 4 MPa, d +/- 0.27 mm (10 % of the width)
    assert np.abs(tyre).max() == pytest.approx(8.7e-3, abs=1.74e-3)
    assert np.abs(X[:, 4]).max() == pytest.approx(4e6, abs=0.8e6)
    assert np.abs(d).max() == pytest.approx(0.27e-3, abs=0.054e-3)
    assert (
        np.abs(tyre).max() < 9.81 * (car.params.ms + car.params.mu) / car.params.kt
    )  # tyre stays in contact


def test_sixty_second_valve_prbs_with_rig_defaults_stays_physical(car):
    rd = car.rig_defaults
    assert not rd.centering  # see the next test
    exc = Excitation("prbs", 60.0, rd.dt, rd.amplitude, clock=rd.clock, seed=2)
    # run_experiment raises PlantError if a state leaves its physical range
    e = experiment(car, exc, sensors=rd.sensors, centering=None)
    X = e.x_true
    assert np.all(np.isfinite(e.y))
    assert np.all(np.abs(X[:, 4]) < car.params.Ps) and np.all(np.abs(X[:, 5]) < car.params.xv_max)
    # the deflection wanders (flow-gain asymmetry under load) but stays bounded: -5.5 ... +9.8 mm
    assert np.abs(X[:, 0] - X[:, 2]).max() < 0.02
    assert np.abs(X[:, 2]).max() < 9.81 * (car.params.ms + car.params.mu) / car.params.kt  # tyre in contact


def test_a_centring_loop_on_the_body_would_destabilise_the_locked_car(car, op):
    """Why the rig defaults close no centring loop: feeding zs back to i undamps the 23 rad/s mode."""
    sys = car.linearize(op)
    A, B = np.asarray(sys.A), np.asarray(sys.B)
    growth = [np.linalg.eigvals(A - g * np.outer(B[:, 0], np.eye(6)[0])).real.max() for g in (0.0, 0.1)]
    assert growth[0] < 0 < growth[1]


def test_small_signal_response_matches_the_linearisation(car, op):
    # valve +/- 0.1 mA and road velocity +/- 5 mm/s together (independent PRBS channels)
    U = _inputs(car, op, 2.0, {"i": 1e-4, "vr": 5e-3}, 5e-3, seed=3)
    X = car.simulate(op.x, U, DT)[:-1]
    Y = car.outputs_of(X, U)
    r = control.forced_response(control.c2d(car.linearize(op), DT, "zoh"), U=(U - op.u).T)
    yhat = r.outputs.T + op.y
    fit = 100 * (1 - np.linalg.norm(Y - yhat, axis=0) / np.linalg.norm(Y - Y.mean(axis=0), axis=0))
    assert np.all(fit >= 95.0), fit  # acceptance: fit >= 95 % on every output (measured: >= 99 %)


@pytest.mark.parametrize("record", ["valve", "road"])
def test_rk4_matches_a_tight_reference(car, op, record):
    amp, clock = ({"i": 2e-3}, 5e-3) if record == "valve" else ({"vr": 0.02}, 0.02)
    U = _inputs(car, op, 1.0, amp, clock)
    ref = car.simulate(op.x, U, DT, integrator=Integrator("LSODA", rtol=1e-10, atol_scale=1e-10))
    X = car.simulate(op.x, U, DT)
    Y, Yr = car.outputs_of(X[:-1], U), car.outputs_of(ref[:-1], U)
    err = np.abs(Y - Yr).max(axis=0) / np.ptp(Yr, axis=0)
    assert np.all(err < 1e-4), err  # acceptance 1e-4 of range; RK4 at 0.33 ms reaches ~1.2e-5
    assert np.all(np.ptp(Yr, axis=0) > 0)


# -- bad input -------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "call, exc, match",
    [
        (lambda c: experiment(c, Excitation("prbs", 1.0, DT, {"i": 0.03}, clock=5e-3)), PlantError,
         "exceeds the input limits"),
        (lambda c: run_experiment(c, np.zeros((10, 3)), DT, x0=[0.3, 0, 0, 0, 0, 0]), PlantError,
         "left its physical range"),
        (lambda c: c.road_experiment(Excitation("prbs", 1.0, DT, {"zr": 0.01, "vr": 0.02})), OptionError,
         "excite vr, not zr"),
        (lambda c: c.road_experiment(Excitation("prbs", 1.0, DT, {"i": 1e-3})), OptionError, "on vr"),
        (lambda c: c.road_experiment(Excitation("prbs", 1.0, DT, {"vr": 2.0})), PlantError, "input limits"),
        (lambda c: c.road_experiment(Excitation("prbs", 2.0, DT, {"vr": 0.05}, clock=0.5), zr0=0.199),
         OptionError, "leaves the zr range"),
        (lambda c: c.road_experiment("prbs"), OptionError, "Excitation"),
        (lambda c: road_height(np.ones((3, 1)), DT), OptionError, "1-D"),
        (lambda c: road_height(np.ones(3), 0.0), OptionError, "positive sample time"),
        (lambda c: skyhook_reference(zeta=0.0), OptionError, "positive damping ratio"),
        (lambda c: skyhook_reference(ServoCylinder().params), OptionError, "QuarterCarParams"),
        (lambda c: c.coordinate_change("R5"), OptionError, "unknown split"),
        (lambda c: QuarterCar(QuarterCarParams(ms=0.0)), OptionError, "finite and positive"),
        (lambda c: QuarterCar(QuarterCarParams(bt=-1.0)), OptionError, "tyre damping"),
    ],
)  # fmt: skip
def test_bad_input_is_a_clear_error(car, call, exc, match):
    with pytest.raises(exc, match=match):
        call(car)
