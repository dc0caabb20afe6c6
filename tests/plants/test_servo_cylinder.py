"""Plant 1, the electrohydraulic servo-cylinder, against PLANTS.md section 1.

Reference numbers are PLANTS.md's (an independent numpy/scipy implementation of the same
equations); tolerances say why they are what they are.
"""

from __future__ import annotations

import math

import control
import numpy as np
import pytest

from plants.base import Integrator
from plants.rig import Excitation, Sensor, excitation_signal, experiment, run_experiment
from plants.servo_cylinder import ServoCylinder, ServoCylinderParams, equilibrium
from sysid.errors import OptionError, PlantError
from sysid.models import minimal_realization

DT = 1e-3


@pytest.fixture(scope="module")
def plant() -> ServoCylinder:
    return ServoCylinder()


@pytest.fixture(scope="module")
def op(plant):
    return plant.operating_point()


def _fit(y, yhat):
    """MATLAB fit [%] per column: 100 (1 - ||y - yhat|| / ||y - mean(y)||)."""
    return 100 * (1 - np.linalg.norm(y - yhat, axis=0) / np.linalg.norm(y - y.mean(axis=0), axis=0))


def _linear_response(sys, op, U, dt):
    """Outputs of the linearisation discretised exactly (ZOH) at ``dt`` under the inputs ``U`` (N, nu)."""
    r = control.forced_response(control.c2d(sys, dt, "zoh"), U=(U - op.u).T)
    return r.outputs.T.reshape(len(U), -1) + op.y


def _residualize(plant, op, split):
    """The linearisation residualised over the fast coordinates of ``split`` (PLANTS.md section 0)."""
    cc = plant.coordinate_change(split, op)
    q = cc.transform(plant.linearize(op))
    A, B, C, D = (np.asarray(m) for m in (q.A, q.B, q.C, q.D))
    n = cc.n_slow
    K = np.linalg.solve(A[n:, n:], np.hstack([A[n:, :n], B[n:]]))  # A22^-1 [A21 B2]
    return control.ss(A[:n, :n] - A[:n, n:] @ K[:, :n], B[:n] - A[:n, n:] @ K[:, n:],
                      C[:, :n] - C[:, n:] @ K[:, :n], D - C[:, n:] @ K[:, n:])  # fmt: skip


def _prbs(plant, op, duration, amplitude, clock=5e-3):
    return excitation_signal(plant, Excitation("prbs", duration, DT, {"i": amplitude}, clock=clock), op.u)


# -- parameters and operating point -----------------------------------------------------------
def test_parameters_and_derived_quantities(plant):
    p = plant.params
    assert all(r["unit"] and r["source"] for r in p.table())
    # PLANTS.md "Derived quantities" and "consistency check", quoted to 3-4 digits
    assert p.Kt / p.Kw == pytest.approx(0.03244, rel=5e-4)
    assert p.Kh * p.Kw / (p.Ao * p.Kf) == pytest.approx(154.0, rel=5e-4)
    assert p.beta * p.A / p.alpha == pytest.approx(2.2e-14, rel=0.01)  # Ctm
    assert p.alpha / (4 * p.A) == pytest.approx(1.13e13, rel=0.01)  # beta_e / Vt


def test_operating_point_matches_plants_md(plant, op):
    assert op.residual < 1e-9
    x, v, pL, xv, xf, vf = op.x
    # PLANTS.md quotes x0 = 62.46 mm, pL0 = 2.985 MPa, xv0 = 0.712 um, i0 = 22 uA (3-4 digits)
    assert x == pytest.approx(62.46e-3, rel=2e-4)
    assert pL == pytest.approx(2.985e6, rel=2e-4)
    assert xv == pytest.approx(0.712e-6, rel=1e-3)
    assert op.u[0] == pytest.approx(22e-6, rel=0.01)
    assert abs(v) < 1e-12 and abs(xf) < 1e-15 and abs(vf) < 1e-12
    # the preload is k x0 = A pL0 = F0
    assert plant.params.k * x == pytest.approx(plant.params.F0, rel=1e-12)


def test_preload_parameter_moves_the_operating_point():
    pl = ServoCylinder(ServoCylinderParams(F0=500.0))
    op = pl.operating_point()
    assert op.residual < 1e-9
    assert op.x[0] == pytest.approx(500.0 / pl.params.k, rel=1e-9)
    assert op.u[0] == pytest.approx(pl.nominal_input[0], rel=1e-12)
    # the analytic equilibrium is the steady state (up to tanh(xv/1 nm) = 1, i.e. to ~1e-300)
    np.testing.assert_allclose(equilibrium(pl.params, op.u[0]), op.x, rtol=1e-12, atol=1e-15)


# -- linearisation ----------------------------------------------------------------------------
@pytest.mark.parametrize("where", ["operating point", "moving, spool in the stop fade"])
def test_analytic_jacobians_match_central_differences(plant, op, where):
    x, u = op.x.copy(), op.u.copy()
    if where != "operating point":
        x = np.array([0.07, 4e-3, 3.5e6, 0.635e-3, 2e-6, 1e-3])  # xv inside the last 30 um before the stop
        u = np.array([0.0195])
    J = plant.jacobians(x, u)
    Jn = plant.numerical_jacobians(x, u)
    sx, su, sy = plant.state_scale, plant.input_scale, plant.output_scale
    # compared in scaled units (each entry times its column scale over its row scale), so that
    # 1e-6 relative means the same for the 1e13 and the 1e0 entries; central differences with
    # steps 1e-6 * scale are exact to ~1e-9 here
    for M, Mn, rs, cs in zip(J, Jn, (sx, sx, sy, sy), (sx, su, sx, su), strict=True):
        S, Sn = M * cs / rs[:, None], Mn * cs / rs[:, None]
        np.testing.assert_allclose(S, Sn, rtol=1e-6, atol=1e-6 * np.abs(Sn).max())


def test_poles_match_plants_md(plant, op):
    poles = np.linalg.eigvals(np.asarray(plant.linearize(op).A))
    expected = [-0.0038, -157.3, -7.06 + 460.2j, -7.06 - 460.2j, -1763 + 4743j, -1763 - 4743j]
    for e in expected:
        # within 1 % of the pole's magnitude (the acceptance rule), and the real parts to 1 %
        d = np.abs(poles - e)
        assert d.min() < 0.01 * abs(e), (e, poles)
        assert poles[d.argmin()].real == pytest.approx(e.real, rel=0.01)


def test_friction_is_left_out_of_the_linearisation(plant, op):
    p = plant.params
    A = np.asarray(plant.linearize(op).A)
    A_smooth = np.asarray(plant.linearize(op, friction="smoothed").A)
    assert A[1, 1] == pytest.approx(-p.b / p.m, rel=1e-9)
    # the smoothed Coulomb slope at rest, Ff / v_eps = 1.2e5 N s/m, is what "smoothed" adds
    assert A_smooth[1, 1] == pytest.approx(-(p.b + p.Ff / p.v_eps) / p.m, rel=1e-9)
    np.testing.assert_array_equal(np.delete(A.ravel(), 7), np.delete(A_smooth.ravel(), 7))


def _scaled(sys, plant):
    """The same transfer functions with the states scaled to unit size (zeros are basis-independent)."""
    S = np.diag(plant.state_scale)
    A, B, C = np.asarray(sys.A), np.asarray(sys.B), np.asarray(sys.C)
    return control.ss(np.linalg.solve(S, A @ S), np.linalg.solve(S, B), C @ S, np.asarray(sys.D))


def test_force_zeros_are_the_load_poles_and_cancel_in_position(plant, op, siso_zeros):
    p = plant.params
    sys = _scaled(plant.linearize(op), plant)
    zF = siso_zeros(sys[1, 0])
    load = np.roots([p.m, p.b, p.k])
    # PLANTS.md: F/i zeros -6.458 +/- 25.007j = the roots of m s^2 + b s + k
    for z in (-6.458 + 25.007j, -6.458 - 25.007j):
        assert np.abs(zF - z).min() < 0.01 * abs(z)
    np.testing.assert_allclose(np.sort_complex(zF), np.sort_complex(load), rtol=1e-6)
    assert siso_zeros(sys[0, 0]).size == 0  # x/i: no finite zeros
    # x = F / (m s^2 + b s + k): the cascade has the load poles twice over, and they cancel
    cascade = control.series(sys[1, 0], control.tf2ss(control.tf([1.0], [p.m, p.b, p.k])))
    assert cascade.nstates == 8
    minimal = minimal_realization(cascade, rtol=1e-6)
    assert minimal.nstates == 6
    w = np.logspace(-1, 4, 40)
    np.testing.assert_allclose(np.squeeze(minimal(1j * w)), np.squeeze(sys[0, 0](1j * w)), rtol=1e-6)


# -- fast/slow splits ---------------------------------------------------------------------------
# PLANTS.md "Fast/slow splits": reduced poles and the 1 mA, 0.5 s step NRMSE_fit of x and F
SPLITS = {
    "R4": ([-0.0038, -154.0, -7.06 + 460j, -7.06 - 460j], 0.0001, 0.024),
    "R2": ([-0.0038, -154.0], 0.0067, 0.39),
    "R3'": ([-0.0038, -154.0, -1.76e5], 0.0067, 0.39),
    "R3": ([-0.0038, -7.06 + 460j, -7.06 - 460j], 0.045, 1.16),
}


@pytest.mark.parametrize("split", list(SPLITS))
def test_splits_reduce_to_plants_md_models(plant, op, split):
    poles, nrmse_x, nrmse_F = SPLITS[split]
    red = _residualize(plant, op, split)
    got = np.linalg.eigvals(np.asarray(red.A))
    assert got.size == len(poles)
    for e in poles:
        assert np.abs(got - e).min() < 0.01 * abs(e)
    t = np.arange(0.0, 0.5, 1e-4)
    full = control.forced_response(plant.linearize(op)[:, 0], t, 1e-3 * np.ones_like(t)).outputs
    approx = control.forced_response(red[:, 0], t, 1e-3 * np.ones_like(t)).outputs
    spread = np.linalg.norm(full - full.mean(axis=1, keepdims=True), axis=1)
    nrmse = np.linalg.norm(full - approx, axis=1) / spread
    # PLANTS.md quotes two significant digits: 10 % of the value, at least 1e-4 absolute
    assert nrmse[0] == pytest.approx(nrmse_x, rel=0.1, abs=1e-4)
    assert nrmse[1] == pytest.approx(nrmse_F, rel=0.1)
    assert plant.splits[split].recommended == (split != "R3")


def test_fast_coordinates_define_the_flow_mismatch_velocity(plant, op):
    p = plant.params
    # R4's fast coordinates are states; R2 adds the combination eta (and the state pL)
    assert (
        plant.fast_states == plant.splits["R4"].fast == ("xf", "vf") and plant.fast_coordinates(op=op) == {}
    )
    assert plant.splits["R2"].fast == ("xf", "vf", "eta", "pL")
    fast = plant.fast_coordinates("R2", op)
    assert list(fast) == ["eta"] and next(iter(fast["eta"])) == "v"  # eta takes the place of v
    eta = fast["eta"]
    Kq = p.gamma * math.sqrt(p.Ps - op.x[2])
    Kc = p.gamma * op.x[3] / (2 * math.sqrt(p.Ps - op.x[2]))
    assert Kq == pytest.approx(4.19e12, rel=1e-3) and Kc == pytest.approx(0.203, rel=1e-2)  # PLANTS.md
    assert eta["v"] == 1.0
    assert eta["xv"] == pytest.approx(-Kq / p.alpha, rel=1e-9)
    assert eta["pL"] == pytest.approx((p.beta + Kc) / p.alpha, rel=1e-9)


# -- simulation -----------------------------------------------------------------------------------
def test_open_loop_prbs_reproduces_plants_md_ranges(plant, op):
    U = _prbs(plant, op, 10.0, 2e-3)
    X = plant.simulate(op.x, U, DT)
    # PLANTS.md "Simulated 10 s": x 48.9-62.5 mm, v -34...+26 mm/s, pL 1.51-3.50 MPa, |xv| <= 0.066 mm.
    # "Roughly": each extreme within 10 % of PLANTS.md's range width (an independent PRBS generator).
    for col, (lo, hi), scale in ((0, (48.9, 62.5), 1e-3), (1, (-34.0, 26.0), 1e-3), (2, (1.51, 3.50), 1e6)):
        tol = 0.1 * (hi - lo)
        assert X[:, col].min() / scale == pytest.approx(lo, abs=tol)
        assert X[:, col].max() / scale == pytest.approx(hi, abs=tol)
    assert np.abs(X[:, 3]).max() == pytest.approx(0.066e-3, rel=0.1)
    # the drift is genuine (flow-gain asymmetry): x ends about 13 mm below x0
    assert op.x[0] - X[-1, 0] > 8e-3


def test_sixty_second_prbs_with_rig_defaults_stays_physical(plant, op):
    rd = plant.rig_defaults
    exc = Excitation("prbs", 60.0, rd.dt, rd.amplitude, clock=rd.clock, seed=1)
    # run_experiment raises PlantError if a state leaves its physical range
    e = experiment(plant, exc, sensors=rd.sensors, centering=rd.centering)
    X = e.x_true
    assert np.all(np.isfinite(e.y))
    assert np.all(np.abs(X[:, 2]) < plant.params.Ps)  # chamber pressures inside [tank, supply]
    assert np.all(np.abs(X[:, 3]) < plant.params.xv_max)  # spool inside its stroke
    # the weak centring loop holds the piston near x0 (open loop it would drift by ~14 mm per 10 s)
    assert np.abs(X[:, 0] - op.x[0]).max() < 5e-3
    assert np.all(np.abs(e.u[:, 0] - op.u[0]) <= 2e-3 + 0.1 * 5e-3 + 1e-12)  # PRBS + centring current


@pytest.mark.parametrize(
    "friction, amplitude",
    [
        # without friction: +/- 5 uA keeps the spool on one side of its null (xv0 = 0.71 um = 22 uA)
        ("none", 5e-6),
        # with friction, linearised with the smoothed slope: valid while |v| << v_eps (here < 0.02 v_eps)
        ("smoothed", 2e-6),
    ],
)
def test_small_signal_response_matches_the_linearisation(friction, amplitude):
    pl = ServoCylinder(ServoCylinderParams(Ff=0.0)) if friction == "none" else ServoCylinder()
    op = pl.operating_point()
    U = _prbs(pl, op, 2.0, amplitude)
    X = pl.simulate(op.x, U, DT)[:-1]
    Y = pl.outputs_of(X, U)
    sys = pl.linearize(op, friction="disturbance" if friction == "none" else "smoothed")
    fit = _fit(Y, _linear_response(sys, op, U, DT))
    assert np.all(fit >= 95.0), fit  # acceptance: fit >= 95 % on every output (measured: 99.9 %)


def test_rk4_matches_a_tight_reference(plant, op):
    U = _prbs(plant, op, 1.0, 2e-3)
    ref = plant.simulate(op.x, U, DT, integrator=Integrator("LSODA", rtol=1e-10, atol_scale=1e-10))
    X = plant.simulate(op.x, U, DT)
    Y, Yr = plant.outputs_of(X[:-1], U), plant.outputs_of(ref[:-1], U)
    err = np.abs(Y - Yr).max(axis=0) / np.ptp(Yr, axis=0)
    # acceptance: within 1e-4 of each output's range; RK4 at 0.125 ms reaches ~3e-5 (LSODA at
    # rtol 1e-10 agrees with Radau to 2e-8 of range, so the reference is exact at this level)
    assert np.all(err < 1e-4), err


def test_spool_stays_inside_its_end_stops_at_rated_current(plant, op):
    p = plant.params
    Kxi = p.Kt / p.Kw
    U = np.repeat([0.02, -0.02, 0.02, 0.015], 300)[:, None]
    X = plant.simulate(op.x, U, DT)
    assert np.abs(X[:, 3]).max() < p.xv_max
    # rated current drives the spool to Kxi 20 mA = 0.6489 mm, 1.1 um short of the stop and inside
    # the 30 um fade, which it enters at the full slew rate and then approaches slowly
    assert X[899, 3] == pytest.approx(Kxi * 0.02, rel=5e-3)
    # outside the fade the spool law is untouched: 15 mA settles at exactly Kxi i (the flapper rests)
    assert X[-1, 3] == pytest.approx(Kxi * 0.015, rel=1e-6)


# -- rig test protocols ---------------------------------------------------------------------------
@pytest.fixture(scope="module")
def friction_record(plant):
    return plant.friction_test(layout="record", seed=3)


def test_friction_test_measures_the_friction_curve(plant, friction_record):
    p = plant.params
    e = plant.friction_test(seed=3)
    assert e.output_names == ("velocity", "force") and e.input_names == ("v_ref",)
    assert e.output_units == ("m/s", "N") and e.N == 14
    v, F = e.y[:, 0], e.y[:, 1]
    assert np.all(np.sign(v) == np.sign(e.u[:, 0]))
    # the loop holds each set-point to within 3 % (the spring ramps the load during a hold)
    np.testing.assert_allclose(v, e.u[:, 0], rtol=0.03)
    # force = A pL - k x at constant velocity is the model's friction b v + Ff tanh(v/v_eps); the
    # means of ~400 samples of 1.7 N noise scatter by ~0.1 N, the residual acceleration adds < 0.05 N
    np.testing.assert_allclose(F, p.b * v + p.Ff * np.tanh(v / p.v_eps), atol=0.5)
    # the summary is the settled mean of the record
    (a, b) = friction_record.meta["settled"][0]
    assert e.y[0, 1] == pytest.approx(friction_record.y[a:b, 1].mean(), rel=1e-12)
    assert e.meta["n_settled"][0] == b - a and e.meta["protocol"] == "friction"


def test_friction_record_layout(plant, friction_record):
    r = friction_record
    assert r.input_names == ("v_ref", "i") and r.output_names == ("velocity", "force")
    assert r.dt == DT and r.N == 14 * 800 and len(r.meta["settled"]) == 14
    assert np.all(np.abs(r.u[:, 1]) <= 0.02)
    assert r.equals(plant.friction_test(layout="record", seed=3))  # same seed, same record


def test_leakage_test_recovers_the_cross_port_leakage(plant):
    p = plant.params
    e = plant.leakage_test(seed=5)
    assert e.output_names == ("pressure", "flow") and e.output_units == ("Pa", "m^3/s")
    assert e.input_names == ("i",)
    P, Q = e.y[:, 0], e.y[:, 1]
    # the pressure settles where the valve flow equals the leakage: gamma xv sqrt(Ps - sgn pL) = beta pL
    np.testing.assert_allclose(e.x_true[:, 2], [equilibrium(p, i)[2] for i in e.u[:, 0]], atol=200.0)
    assert P.max() > 5e6 and P.min() < -5e6 and np.all(np.diff(P) > 0)
    # flow = Ctm pL with Ctm = beta A / alpha; noise: 1e-9 m^3/s / sqrt(2000) per level (~2e-11)
    Ctm = p.beta * p.A / p.alpha
    np.testing.assert_allclose(Q, Ctm * P, atol=2e-10)
    slope = np.polyfit(P, Q, 1)[0]
    assert slope == pytest.approx(Ctm, rel=0.005)
    np.testing.assert_array_equal(e.x_true[:, 0], e.x_true[0, 0])  # the piston did not move


# -- bad input ----------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "call, exc, match",
    [
        (lambda pl, op: experiment(pl, Excitation("prbs", 1.0, DT, {"i": 0.03}, clock=5e-3)), PlantError,
         "exceeds the input limits"),
        (lambda pl, op: run_experiment(pl, np.full((10, 1), op.u[0]), DT, x0=[0.2, 0, 0, 0, 0, 0]),
         PlantError, "left its physical range"),
        (lambda pl, op: ServoCylinder(ServoCylinderParams(F0=4000.0)), PlantError, "beyond the supply"),
        (lambda pl, op: ServoCylinder(ServoCylinderParams(m=-1.0)), OptionError, "finite and positive"),
        (lambda pl, op: ServoCylinder(ServoCylinderParams(piston_locked=0.5)), OptionError, "piston_locked"),
        (lambda pl, op: pl.linearize(op, friction="coulomb"), OptionError, "unknown friction"),
        (lambda pl, op: pl.coordinate_change("R5", op), OptionError, "unknown split"),
        (lambda pl, op: pl.friction_test([0.2, -0.2], hold=0.1), PlantError, "beyond 90 % of the rated"),
        (lambda pl, op: pl.friction_test([0.05] * 4), OptionError, "beyond the stroke"),
        (lambda pl, op: pl.friction_test([0.01, math.nan]), OptionError, "finite set-points"),
        (lambda pl, op: pl.friction_test(layout="rows"), OptionError, "unknown layout"),
        (lambda pl, op: pl.friction_test(settle=1.0), OptionError, "settle"),
        (lambda pl, op: pl.friction_test(hold=0.005), OptionError, "hold"),
        (lambda pl, op: pl.friction_test(sensors={"force": Sensor()}), OptionError, "unknown outputs"),
        (lambda pl, op: pl.friction_test(ki=-1.0), OptionError, "PI gains"),
        (lambda pl, op: ServoCylinder(ServoCylinderParams(piston_locked=1.0)).friction_test(), OptionError,
         "locked"),
        (lambda pl, op: pl.leakage_test([0.0, 0.03]), PlantError, "rated"),
        (lambda pl, op: pl.leakage_test([1e-5]), OptionError, "at least two"),
        (lambda pl, op: pl.leakage_test(flow_sensor=1e-9), OptionError, "flow_sensor"),
    ],
)  # fmt: skip
def test_bad_input_is_a_clear_error(plant, op, call, exc, match):
    with pytest.raises(exc, match=match):
        call(plant, op)
