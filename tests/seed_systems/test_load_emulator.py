"""The load-emulator plant (plants/load_emulator.py; docs/seed_systems.md section 1): plant acceptance."""

from __future__ import annotations

import math

import control
import numpy as np
import pytest

from plants.base import Integrator
from plants.load_emulator import (
    LOAD_LOOP_STATES,
    ActualLoadParams,
    LoadEmulator,
    actual_load_model,
    actual_load_pressure,
    load_loop_model,
)
from plants.pi_groups import nondimensionalize
from plants.rig import Excitation, excitation_signal, experiment, run_experiment
from sysid.errors import OptionError, PlantError
from sysid.metrics import fit


def test_parameters_have_units_sources_and_the_derived_orifice_coefficient(emulator):
    rows = emulator.params.table()
    assert all(r["unit"] and r["source"] and r["description"] for r in rows)
    p = emulator.params
    assert emulator.params.derived()["K_r"] == pytest.approx(p.C_d * math.pi * p.d_m * math.sqrt(2 / p.rho), rel=1e-15)


def test_operating_point(emulator, emulator_op):
    op = emulator_op
    assert op.residual < 1e-9
    x = dict(zip(emulator.state_names, op.x, strict=True))
    p = emulator.params
    # the pilot and the displacement follow their commands exactly (E2, E8)
    assert x["theta"] == pytest.approx(0.6, rel=1e-12) and x["p_c"] == pytest.approx(p.K_i * 0.45, rel=1e-12)
    # flow continuity through the line (E3, E4): pump flow = valve flow = motor flow + leakage
    q_motor = p.D_m * x["omega"] + p.C_lm * x["P_2"]
    assert p.D_p * x["theta"] * x["omega_e"] - p.C_lp * x["P_1"] == pytest.approx(q_motor, rel=1e-9)
    # the shaft's torque balance (E5) and the absorbed power quoted in the class docstring
    assert emulator.load_torque(x["P_L"]) == pytest.approx(12.45, abs=0.01)
    assert float(emulator.absorbed_power(op.x)) == pytest.approx(2362, rel=1e-3)
    assert (x["omega"], x["P_L"] / 1e6, x["P_2"] / 1e6, x["P_1"] / 1e6) == pytest.approx(
        (189.7, 9.78, 5.71, 6.20), abs=0.01
    )


@pytest.mark.parametrize("where", ["operating point", "off the operating point"])
def test_analytic_jacobians_match_central_differences(emulator, emulator_op, where):
    x, u = emulator_op.x.copy(), emulator_op.u.copy()
    if where != "operating point":
        x = np.array([180.0, 0.55, 7.1e6, 6.3e6, 150.0, 11.0e6, 4e-5, 1.05e7])
        u = np.array([0.7, 0.3])
    J, Jn = emulator.jacobians(x, u), emulator.numerical_jacobians(x, u)
    sx, su, sy = emulator.state_scale, emulator.input_scale, emulator.output_scale
    # in scaled units, so that 1e-6 relative means the same for every entry (the raw A spans 1e-10 ... 1e13)
    for M, Mn, rs, cs in zip(J, Jn, (sx, sx, sy, sy), (sx, su, sx, su), strict=True):
        S, Sn = M * cs / rs[:, None], Mn * cs / rs[:, None]
        np.testing.assert_allclose(S, Sn, rtol=1e-6, atol=1e-6 * np.abs(Sn).max())


def test_poles(emulator, emulator_op):
    p = emulator.params
    poles = np.linalg.eigvals(np.asarray(emulator.linearize(emulator_op).A))
    # the pilot stage and the displacement control are decoupled first-order lags (E2, E8)
    assert np.sum(np.abs(poles + 1 / p.tau_p) < 1e-6 * 50) == 2  # both at -50 1/s
    # the drive's hydraulic mode: the motor inertia on the oil of both line volumes (the flow valve's
    # 0.5 MPa drop couples them): omega_h = sqrt(beta D_m^2 / ((V_1 + V_2) J)); 5 % covers the valve's
    # partial decoupling and the leakage
    wh = math.sqrt(p.beta * p.D_m**2 / ((p.V_1 + p.V_2) * p.J))
    drive = poles[np.argmin(np.abs(np.abs(poles) - wh))]
    assert abs(drive) == pytest.approx(wh, rel=0.05) and abs(drive.imag) > 5 * abs(drive.real)
    # the values tabulated in docs/seed_systems.md (from this model; 1e-4 guards the table)
    expected = [
        -14.678,
        -3.2041 + 34.783j,
        -3.2041 - 34.783j,
        -50.0,
        -50.0,
        -300.25 + 1387.1j,
        -300.25 - 1387.1j,
        -5519.9,
    ]
    for e in expected:
        assert np.min(np.abs(poles - e)) < 1e-4 * abs(e), e


def test_fast_slow_split(emulator, emulator_op):
    """The default split residualises the flow valve's drop dP = P_1 - P_2 and the relief valve's
    main stage with the load-loop volume; the mean line pressure stays slow, with the 5.5 Hz mode."""
    import reduction

    full = emulator.linearize(emulator_op)
    split = emulator.split()
    assert emulator.default_split == "valve" and split.fast == ("dP", "P_L", "x_m")
    sp = reduction.residualize(full, split.fast, coordinates=emulator.fast_coordinates(op=emulator_op))
    assert sp.kept == ("omega_e", "theta", "P_2", "omega", "p_c") and sp.sys.nstates == 5
    # the slow poles survive: -14.7, -3.2 +/- 34.8j, -50, -50 (the pair's damping rises to -2.9:
    # the removed line mode's share of it)
    got = np.sort_complex(np.linalg.eigvals(np.asarray(sp.sys.A)))
    for e in (-14.678, -3.2041 + 34.783j, -50.0):
        assert np.min(np.abs(got - e)) < 0.02 * abs(e) + 0.35, (e, got)
    assert sp.timescale.epsilon < 0.05  # measured 0.035
    # outputs in their typical scales, a decade below the slowest removed mode (22 Hz): 9.7 %
    su, sy = emulator.input_scale, emulator.output_scale
    w_max = 0.1 * sp.timescale.fast_rate
    full_s, red_s = (nondimensionalize(m, 1.0, input_scales=su, output_scales=sy) for m in (full, sp.sys))
    c = reduction.compare(full_s, red_s, omega=np.logspace(-1, np.log10(w_max), 200))
    assert c.max_rel_error(w_max) < 0.12
    # every pressure fast: the line-shaft resonance goes with them (epsilon 64) -- the negative case
    bad = emulator.split("pressures")
    assert not bad.recommended
    assert reduction.residualize(full, bad.fast).timescale.epsilon > 10


def test_load_loop_sees_the_plant_only_through_the_shaft_speed(emulator, emulator_op):
    """E6-E8 are the two-input system P_L = G_p omega + G_a i, exactly (the basis of the emulation design)."""
    rng = np.random.default_rng(5)
    idx = [emulator.index("state", n) for n in LOAD_LOOP_STATES]
    others = [j for j in range(emulator.nx) if j not in idx and j != emulator.index("state", "omega")]
    for _ in range(5):
        x = emulator_op.x * (1 + 0.05 * rng.standard_normal(emulator.nx))
        u = emulator_op.u * (1 + 0.05 * rng.standard_normal(emulator.nu))
        A, B, _, _ = emulator.jacobians(x, u)
        assert np.all(A[np.ix_(idx, others)] == 0.0) and B[idx, 0].tolist() == [0.0, 0.0, 0.0]
    G = load_loop_model(emulator, emulator_op)
    assert G.input_labels == ["omega", "i"] and G.output_labels == ["P_L"] and G.state_labels == list(LOAD_LOOP_STATES)
    # static gains from the relief-valve law, written out independently: Q = K_r x sqrt(P),
    # x = k_x (P - p_c - p_0) (the softplus is linear 24 widths from the seat)
    p = emulator.params
    P, xm = emulator_op.x[idx[0]], emulator_op.x[idx[1]]
    K_r = p.C_d * math.pi * p.d_m * math.sqrt(2 / p.rho)
    dQ_dP = K_r * (p.k_x * math.sqrt(P) + xm / (2 * math.sqrt(P))) + p.C_lg
    dQ_dpc = K_r * p.k_x * math.sqrt(P)
    gp, ga = control.dcgain(G).ravel()
    assert gp == pytest.approx(p.D_g / dQ_dP, rel=1e-8)
    assert ga == pytest.approx(p.K_i * dQ_dpc / dQ_dP, rel=1e-8)


def test_prbs_record_is_bounded_and_physically_valid(emulator):
    rd = emulator.rig_defaults
    e = experiment(emulator, Excitation("prbs", 60.0, rd.dt, rd.amplitude, clock=rd.clock, seed=0))
    X = e.x_true
    col = {n: X[:, j] for j, n in enumerate(emulator.state_names)}
    for n in ("P_1", "P_2", "P_L"):
        assert col[n].min() > 0.0 and col[n].max() < 35e6  # between tank and the rated 35 MPa
    # the load valve only dissipates: the gear pump never motors the shaft
    assert np.all(emulator.absorbed_power(X) > 0) and col["x_m"].min() >= 0.0
    assert 0.0 <= col["theta"].min() and col["theta"].max() <= 1.0
    assert col["omega"].min() > 150 and col["omega"].max() < 230
    # ranges quoted in docs/seed_systems.md (rounded there to 2-3 digits)
    assert (col["omega"].min(), col["omega"].max()) == pytest.approx((173.2, 199.7), abs=0.5)
    assert (col["P_L"].min() / 1e6, col["P_L"].max() / 1e6) == pytest.approx((9.02, 10.49), abs=0.05)


def test_small_signal_consistency_with_the_zoh_linearisation(emulator, emulator_op):
    rd = emulator.rig_defaults
    amp = {k: 0.1 * v for k, v in rd.amplitude.items()}
    e = experiment(emulator, Excitation("prbs", 5.0, rd.dt, amp, clock=rd.clock, seed=1), x0=emulator_op)
    lin = control.sample_system(emulator.linearize(emulator_op), rd.dt, method="zoh")
    du = e.u - emulator_op.u
    resp = control.forced_response(lin, T=np.arange(e.N) * rd.dt, U=du.T, X0=np.zeros(emulator.nx))
    yhat = emulator_op.y + resp.outputs.T
    f = fit(e.y, yhat)
    assert np.all(f >= 95.0), dict(zip(emulator.output_names, f.round(2), strict=True))


def test_rk4_matches_a_tight_radau_reference(emulator, emulator_op):
    rd = emulator.rig_defaults
    U = excitation_signal(emulator, Excitation("prbs", 0.2, rd.dt, rd.amplitude, clock=rd.clock, seed=3), emulator_op.u)
    X = emulator.simulate(emulator_op.x, U, rd.dt)
    Xr = emulator.simulate(emulator_op.x, U, rd.dt, integrator=Integrator("Radau", rtol=1e-10, atol_scale=1e-10))
    Y, Yr = emulator.outputs_of(X[:-1], U), emulator.outputs_of(Xr[:-1], U)
    assert np.all(np.max(np.abs(Y - Yr), axis=0) < 1e-4 * np.ptp(Yr, axis=0))


def test_actual_load_model():
    load, plant = ActualLoadParams(), LoadEmulator()
    G = actual_load_model(load, plant.params)
    w = np.array([100.0, 200.0])
    slope = np.diff(actual_load_pressure(w, load=load, plant_params=plant.params))[0] / 100.0
    assert control.dcgain(G) == pytest.approx(slope, rel=1e-12)  # the static load per speed
    hf = control.evalfr(G, 1e6j)
    assert abs(hf) == pytest.approx((load.b_bearing + load.c_roll) / plant.params.D_g, rel=1e-6)  # sinkage lag gone
    assert np.linalg.eigvals(np.asarray(G.A)) == pytest.approx([-1 / load.tau_soil])


def _step(p, u_s):
    U = np.tile(p.nominal_input, (400, 1))
    U[100:, 0] = u_s
    return U


@pytest.mark.parametrize(
    "call, exc, match",
    [
        (
            lambda p: excitation_signal(p, Excitation("prbs", 1.0, 1e-3, {"i": 0.6}, seed=0)),
            PlantError,
            "exceeds the input limits",
        ),
        (
            lambda p: excitation_signal(p, Excitation("prbs", 1.0, 1e-3, {"u_s": 0.5}, seed=0)),
            PlantError,
            "exceeds the input limits",
        ),
        # a sudden cut of the pump displacement: the shaft's inertia makes the motor suck its inlet
        # line below the vapour pressure (a real rig needs an anti-cavitation check valve there)
        (lambda p: run_experiment(p, _step(p, 0.3), 1e-3), PlantError, "P_2=.*left its physical range"),
        (
            lambda p: run_experiment(
                p, np.tile(p.nominal_input, (10, 1)), 1e-3, x0=np.r_[p.operating_point().x[:5], -2e5, 0, 9e6]
            ),
            PlantError,
            "P_L=.*left its physical range",
        ),
        (lambda p: load_loop_model(object()), OptionError, "LoadEmulator"),
        (lambda p: actual_load_model(ActualLoadParams(c_soil=-1.0)), OptionError, "resistive load"),
        (lambda p: actual_load_model(ActualLoadParams(tau_soil=0.0)), OptionError, "tau_soil"),
        (lambda p: actual_load_pressure(100.0, load=p.params), OptionError, "ActualLoadParams"),
    ],
)
def test_bad_input(emulator, call, exc, match):
    with pytest.raises(exc, match=match):
        call(emulator)
