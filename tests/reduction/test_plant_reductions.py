"""The source papers' reductions on the workbench's plants (PLANTS.md's splits and figures), linear
and nonlinear: vapour-compression SP6 / SP5* / walls-only, servo-cylinder R4 / R2 / R3, swashplate
pump {P} / {P, i}, quarter car R4 / naive; names and dt; discrete-time residualisation; the
quasi-steady-state plants against the full nonlinear plants on large-signal records."""

from __future__ import annotations

import math

import control
import numpy as np
import pytest

from plants import get_plant
from plants.rig import Excitation, excitation_signal
from plants.servo_cylinder import ServoCylinder, ServoCylinderParams
from reduction import compare, freqresp, residualize
from reduction.plants import discretize, plant_splits, qss_plant, reduce_plant
from sysid.errors import OptionError, SolverError

HZ = 2.0 * math.pi


@pytest.fixture(scope="module")
def plant():
    """The plant registry's constructor (plants are cheap to build; the compiled kernels are cached)."""
    return get_plant


def nrmse_fit(y, yr):
    return np.linalg.norm(y - yr, axis=0) / np.linalg.norm(y - y.mean(axis=0), axis=0)


def rel_energy(y, yr, y0):
    """``||y - yr|| / ||y - y0||`` per output: the time-domain counterpart of a relative FRF error."""
    return np.linalg.norm(y - yr, axis=0) / np.linalg.norm(y - y0, axis=0)


def printed(text: str) -> tuple[float, float]:
    """A figure as PLANTS.md prints it, and one unit of its last printed digit ("0.09" -> 0.09, 0.01)."""
    return float(text), 10.0 ** -len(text.split(".")[1])


def step_errors_after_the_step(cmp, j):
    """Max abs error [% of the full response's range] per output for a step in input ``j``, on the
    samples after the step (the rig's convention, ``plants.rig.run_experiment``: ``y[k]`` is taken at
    ``t_k`` before ``u[k]`` acts, so a step applied at ``t = 0`` is first seen at the next sample)."""
    y, yr = cmp.y_step[:, :, j], cmp.yr_step[:, :, j]
    return 100.0 * np.abs(y[1:] - yr[1:]).max(axis=0) / np.ptp(y, axis=0)


# ---------------------------------------------------------------------------------------------
# vapour-compression cycle (PLANTS.md sec. 4; CSM 2003: 11 -> 5 states)
# ---------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def vcc(plant):
    p = plant("vapor_compression")
    op = p.operating_point()
    reds = {s: reduce_plant(p, method="spa", split=s, op=op) for s in ("SP6", "SP5*", "SP5-walls")}
    # 300 s at 1 Hz: the window of PLANTS.md's step table, on the rig's sampling
    cmps = {s: compare(r.full, r.sys, t_final=300.0, n_samples=301) for s, r in reds.items()}
    return p, op, reds, cmps


def test_vcc_reduced_models_keep_the_physical_states_and_plants_md_poles(vcc):
    p, _, reds, _ = vcc
    assert reds["SP6"].sys.state_labels == ["Le1", "Twe1", "Twe2", "Twc1", "Twc2", "Twc3"]
    assert reds["SP5*"].sys.state_labels == ["Le1", "Twe1", "Twe2", "Twc2", "Twc3"]  # 11 -> 5
    assert reds["SP5-walls"].sys.state_labels == ["Twe1", "Twe2", "Twc1", "Twc2", "Twc3"]
    expected = {  # PLANTS.md sec. 4, "Fast/slow split" table, printed to 3 decimals
        "SP6": [-0.145 - 0.075j, -0.145 + 0.075j, -0.093, -0.068 - 0.010j, -0.068 + 0.010j, -0.043],
        "SP5*": [-0.145 - 0.078j, -0.145 + 0.078j, -0.073, -0.062, -0.046],
        "SP5-walls": [-0.175, -0.097, -0.073, -0.069, -0.044],
    }
    for s, ref in expected.items():
        got = np.linalg.eigvals(np.asarray(reds[s].sys.A))
        got = got[np.lexsort((got.imag, got.real))]
        ref = np.array(ref)
        # 3 printed decimals (5e-4) plus the refitted property fits, which move the operating point in
        # the fourth digit (plants/vapor_compression.py): 1.5e-3 s^-1
        np.testing.assert_allclose(got, ref[np.lexsort((ref.imag, ref.real))], rtol=0, atol=1.5e-3)


def test_vcc_step_errors_against_the_papers_bounds(vcc):
    """5 % compressor-speed steps, 300 s at 1 Hz: max abs error < 10 % of the response range on Pe and
    < 20 % on every output (the paper's bounds). Measured (%, SH, Pe, Pc, T_air_e, T_air_c):
    SP6 19.3, 13.9, 7.6, 4.3, 4.2; SP5* 18.4, 13.5, 10.0, 3.8, 22.3; walls-only 247, 45, 28, 368, 19.
    SP6 meets the 20 % bound; on Pe both 5-6 state models err 13-14 %, above the paper's 10 %: the
    quasi-steady manifold's slow poles are O(epsilon) off in this R134a model, whose time scales are
    separated only by epsilon = 0.29; the corrected and invariant manifolds meet the bound
    (test_vcc_corrected_and_invariant_manifolds_meet_the_papers_bounds)."""
    p, _, reds, cmps = vcc
    j = p.input_names.index("N")
    out = p.output_names
    e6, e5, ew = (step_errors_after_the_step(cmps[s], j) for s in ("SP6", "SP5*", "SP5-walls"))
    assert np.all(e6 < 20.0), dict(zip(out, e6, strict=True))
    for e in (e6, e5):
        assert 10.0 < e[out.index("Pe")] < 15.0  # the figure reported: above the paper's 10 %
    # SP5* trades the desuperheater wall Twc1 for Le1: the condenser air pays (22 %, just over 20 %)
    assert np.all(np.delete(e5, out.index("T_air_c")) < 20.0) and 20.0 < e5[out.index("T_air_c")] < 25.0
    # walls-only fails by an order of magnitude on the superheat and the evaporator air
    assert ew[out.index("SH")] > 200.0 and ew[out.index("T_air_e")] > 300.0
    assert reds["SP6"].reduction.timescale.epsilon == pytest.approx(0.287, abs=0.005)


def test_vcc_corrected_and_invariant_manifolds_meet_the_papers_bounds(vcc):
    """The quasi-steady reduction's 13.9 % on Pe is mostly its O(epsilon) error in the slow poles:
    its response leads the full model's and the error peaks 4 s after the step (the first sample
    carries 59 % of the peak), and the invariant manifold, which leaves out the same boundary layer
    but has the exact slow poles, errs 2.9 %. The corrected manifold (one Riccati step,
    O(epsilon^2)) and the invariant one keep the same six physical states and meet the paper's
    bounds. Measured (%, SH, Pe, Pc, T_air_e, T_air_c): corrected 5.2, 3.4, 7.5, 2.3, 2.7;
    invariant 4.4, 2.9, 7.4, 1.8, 2.8."""
    p, op, reds, cmps = vcc
    j = p.input_names.index("N")
    out = p.output_names
    k = out.index("Pe")
    c = cmps["SP6"]
    e_t = np.abs(c.y_step[:, k, j] - c.yr_step[:, k, j])
    # the peak at 4 s (the 1 Hz samples: 3-6 s brackets it), the first sample at 0.59 of it
    assert 3.0 <= c.t[1 + int(np.argmax(e_t[1:]))] <= 6.0 and e_t[1] < 0.65 * e_t[1:].max()
    full_poles = np.linalg.eigvals(np.asarray(reds["SP6"].full.A))
    slowest = np.sort_complex(full_poles[np.argsort(np.abs(full_poles))][:6])
    for m, pe in (("corrected", 3.4), ("invariant", 2.9)):
        r = reduce_plant(p, method="spa", split="SP6", op=op, manifold=m)
        assert r.sys.state_labels == reds["SP6"].sys.state_labels
        e = step_errors_after_the_step(compare(r.full, r.sys, t_final=300.0, n_samples=301), j)
        # the figure reported, to its printed digit; every output under half the 20 % bound
        assert e[k] == pytest.approx(pe, abs=0.1) and np.all(e < 10.0), dict(zip(out, e, strict=True))
        if m == "invariant":  # exact to rounding (measured 1e-14); 1e-9 leaves the eigensolver room
            np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(np.asarray(r.sys.A))), slowest, rtol=1e-9)
    # SP5* is not a two-time-scale split: its "fast" desuperheater wall (-0.090 1/s) is slower than
    # the kept pair (-0.12 +/- 0.07j), and five states would cut that pair, so there is no 5-state
    # invariant manifold; the corrected step makes the condenser air worse (41 % against 22 %)
    with pytest.raises(SolverError, match="a complex pair or a tie across the cut"):
        reduce_plant(p, method="spa", split="SP5*", op=op, manifold="invariant")
    r5 = reduce_plant(p, method="spa", split="SP5*", op=op, manifold="corrected")
    e5 = step_errors_after_the_step(compare(r5.full, r5.sys, t_final=300.0, n_samples=301), j)
    assert e5[out.index("T_air_c")] > 30.0


def test_vcc_no_five_state_physical_split_meets_the_papers_bounds(vcc):
    """11 -> 5 keeping physical states: five of SP6's six slow states (each dropped in turn), on
    every manifold. None meets both bounds on the compressor step (Pe < 10 %, every output
    < 20 %). None has an invariant manifold (five states would cut the -0.122 +/- 0.069j pair of
    the six slow poles), each removes a mode slower than a kept one (epsilon 0.6 for Twe1, 1.3 to
    200 for the others), and the nearest misses are PLANTS.md's SP5* (quasi-steady: Pe 13.5 %,
    T_air_c 22 %; corrected: Pe 4.4 %, T_air_c 41 %) and the split that drops Twc3 instead
    (quasi-steady: Pe 14.0 %, worst output 20.03 %)."""
    p, op, reds, _ = vcc
    j = p.input_names.index("N")
    k = p.output_names.index("Pe")
    full = reds["SP6"].full
    fast6 = list(reds["SP6"].reduction.removed)
    met, refused = [], []
    for drop in reds["SP6"].reduction.kept:
        for m in ("quasi-steady", "corrected", "invariant"):
            try:
                r = residualize(full, [*fast6, drop], manifold=m)
            except SolverError:
                refused.append((drop, m))
                continue
            e = step_errors_after_the_step(compare(full, r.sys, t_final=300.0, n_samples=301), j)
            if e[k] < 10.0 and np.all(e < 20.0):
                met.append((drop, m))
    assert met == [] and refused == [(s, "invariant") for s in reds["SP6"].reduction.kept]

def test_vcc_five_states_meet_the_papers_bounds_but_not_sp5_stars(vcc):
    """Five states are enough for the bounds when they need not be physical, but not SP5*'s five.

    Balanced residualisation to five states (combinations of all eleven) meets both bounds on the
    compressor step: measured 5.0, 1.2, 3.0, 6.2 and 10.2 % on SH, Pe, Pc, T_air_e and T_air_c.
    On SP5*'s physical states (Le1 and four walls), the manifold need not be a slow one either. The
    test tries every affine invariant manifold of five of the nine slowest modes (26 sets closed
    under conjugation), each exact for its modes and at steady state. None meets the bounds. The
    nearest miss drops the slowest mode (-0.039 1/s) and errs 3.9, 2.3, 18.6, 1.5 and 39 %, so it
    misses the 20 % bound by 1.95x. Choosing other modes does not rescue SP5*: five states can meet
    the bounds, but not these five.
    """
    import itertools

    p, op, reds, _ = vcc
    j = p.input_names.index("N")
    k = p.output_names.index("Pe")
    bt = reduce_plant(p, method="bt-dc", order=5, op=op)
    e_bt = step_errors_after_the_step(compare(bt.full, bt.sys, t_final=300.0, n_samples=301), j)
    assert e_bt[k] < 2.0 and np.all(e_bt < 11.0), e_bt  # measured Pe 1.2 %, worst 10.2 %

    full = reds["SP6"].full
    A, B, C, D = (np.asarray(m, dtype=float) for m in (full.A, full.B, full.C, full.D))
    names = list(full.state_labels)
    S = [names.index(s) for s in reds["SP5*"].sys.state_labels]
    Z = [i for i in range(len(names)) if i not in S]
    lam, V = np.linalg.eig(A)
    order = np.argsort(np.abs(lam))[:9]
    xbar = -np.linalg.solve(A, B)  # the equilibrium per unit input
    worst = []
    for sel in itertools.combinations(order, 5):
        ls = lam[list(sel)]
        if not all(np.min(np.abs(ls - np.conj(v))) < 1e-12 * abs(v) for v in ls):
            continue  # a set that splits a complex pair has no real invariant subspace
        W = np.hstack([V[:, list(sel)].real, V[:, list(sel)].imag])
        W = np.linalg.svd(W, full_matrices=False)[0][:, :5]  # a real basis of the modes' span
        KA = W[Z] @ np.linalg.inv(W[S])  # the subspace as a graph over the kept states
        KB = xbar[Z] - KA @ xbar[S]  # through the equilibrium for every constant input
        A12 = A[np.ix_(S, Z)]
        red = control.ss(A[np.ix_(S, S)] + A12 @ KA, B[S] + A12 @ KB, C[:, S] + C[:, Z] @ KA, D + C[:, Z] @ KB)
        # exact for its modes: the reduced poles are the chosen ones
        np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(np.asarray(red.A))), np.sort_complex(ls),
                                   rtol=1e-8)  # fmt: skip
        red = control.ss(red.A, red.B, red.C, red.D, inputs=full.input_labels, outputs=full.output_labels)
        e = step_errors_after_the_step(compare(full, red, t_final=300.0, n_samples=301), j)
        worst.append(max(e[k] / 10.0, float(np.max(e)) / 20.0))  # above 1: a bound is missed
    assert len(worst) >= 20 and min(worst) > 1.5, sorted(worst)[:3]  # measured: the best misses by 1.95x



def test_vcc_why_the_walls_only_split_fails(vcc):
    """With Le1 quasi-steady, the evaporator's liquid inventory has no memory: a compressor step makes
    the superheat jump at once (PLANTS.md: +6.5 K against a +2.4 K peak after 21 s, final +1.8 K)."""
    p, _, reds, cmps = vcc
    j, k = p.input_names.index("N"), p.output_names.index("SH")
    dN = 0.05 * 50.0
    jump = float(np.asarray(reds["SP5-walls"].sys.D)[k, j]) * dN  # the reduced model's instant response
    y = cmps["SP5-walls"].y_step[:, k, j] * dN
    assert jump == pytest.approx(6.55, abs=0.1)
    assert float(y.max()) == pytest.approx(2.4, abs=0.1) and 18.0 <= cmps["SP5-walls"].t[int(np.argmax(y))] <= 25.0
    assert float(y[-1]) == pytest.approx(1.83, abs=0.05)  # the DC gain, the same in every SP model
    # keeping Le1 (SP6) removes the jump: the superheat starts within 0.25 K of the full model
    assert abs(float(np.asarray(reds["SP6"].sys.D)[k, j]) * dN) < 0.25


def test_vcc_step_nrmse_is_plants_md_table(vcc):
    """PLANTS.md's step table (5 % steps on each of the 4 inputs, 5 outputs, 300 s), median and max of
    NRMSE_fit, then of NRMSE_pp, within 10 % (an independent implementation with 2-10x coarser
    property fits). Measured: walls-only 0.406 / 3.85, 0.053 / 0.736; SP6 0.098 / 0.364, 0.016 /
    0.118; SP5* 0.154 / 0.367, 0.025 / 0.110. So the model here is PLANTS.md's, and SP5*'s miss of the
    paper's max-error bounds (test_vcc_step_errors_against_the_papers_bounds) is that model's own."""
    cmps = vcc[3]
    table = {
        "SP5-walls": (0.42, 3.71, 0.053, 0.70),
        "SP6": (0.10, 0.37, 0.016, 0.12),
        "SP5*": (0.16, 0.37, 0.024, 0.11),
    }
    for s, (fit_med, fit_max, pp_med, pp_max) in table.items():
        fit, pp = np.asarray(cmps[s].step_nrmse_fit), np.asarray(cmps[s].step_nrmse_pp)
        got = (np.nanmedian(fit), np.nanmax(fit), np.nanmedian(pp), np.nanmax(pp))
        assert got == pytest.approx((fit_med, fit_max, pp_med, pp_max), rel=0.1), s


def test_vcc_nonlinear_qss_steps_and_prbs(vcc):
    """The nonlinear quasi-steady-state plants: the step within the all-output 20 % bound (Pe 14.1 %,
    above the paper's 10 %, as the linear quasi-steady reduction), and the article's PRBS fits. The
    bounds are not met on the PRBS (max errors 25, 15, 31, 4, 5 % of the range on SH, Pe, Pc,
    T_air_e, T_air_c over 300 s), and no manifold of SP6 could meet them there: on the same PRBS
    even the linear invariant SP6 (exact slow poles, only the boundary layer left out) errs 24 %
    of the range on Pc against the linear 11-state model, since every valve and fan switch
    excites the refrigerant modes the split removes."""
    p, op, _, _ = vcc
    N = 300
    U = np.tile(op.u, (N, 1))
    U[:, 0] *= 1.05
    X = p.simulate(op.x, U, 1.0)
    Y = p.outputs_of(X[1:], U)  # samples after the step
    rng = np.ptp(np.vstack([op.y, Y]), axis=0)
    # the exact complex-step Jacobian of the VCC costs 300 right-hand sides; Newton needs an approximate one
    q6 = qss_plant(p, "SP6", op=op, jacobian="differences")
    qw = qss_plant(p, "SP5-walls", op=op, jacobian="differences")
    Y6 = q6.outputs_of(q6.simulate(q6.restrict(op.x), U, 1.0)[1:], U)
    e6 = 100.0 * np.abs(Y - Y6).max(axis=0) / rng
    assert np.all(e6 < 20.0), e6  # measured 17.5, 14.1, 8.4, 5.2, 4.8
    Yw = qw.outputs_of(qw.simulate(qw.restrict(op.x), U, 1.0)[1:], U)
    k = p.output_names.index("SH")
    # the nonlinear walls-only manifold: +4.8 K one second after the step (continuation reaches it)
    assert Yw[0, k] - op.y[k] > 4.0 and Y[0, k] - op.y[k] < 0.3
    # 300 s of the rig PRBS (independent 7-bit registers, 10 s clock, +/-5 %, +/-3 % on a_v)
    rd = p.rig_defaults
    exc = Excitation("prbs", 300.0, rd.dt, dict(rd.amplitude), clock=rd.clock, order=rd.order, seed=1)
    Up = excitation_signal(p, exc, op.u)
    Yp = p.outputs_of(p.simulate(op.x, Up, rd.dt)[:-1], Up)
    Yq = q6.outputs_of(q6.simulate(q6.restrict(op.x), Up, rd.dt)[:-1], Up)
    fit = 100.0 * (1.0 - nrmse_fit(Yp, Yq))
    # the article's 5th-order PRBS fits were 59-87 % (PLANTS.md sec. 4): measured 71, 80, 68, 95, 92 %
    assert np.all(fit > 59.0), dict(zip(p.output_names, fit, strict=True))
    # the boundary layer on this PRBS: linear 11-state against linear invariant SP6, sampled
    dU = Up - op.u
    Gd = discretize(p.linearize(op), rd.dt)
    Y11, Y6 = (
        np.asarray(control.forced_response(s, U=dU.T, T=rd.dt * np.arange(len(dU))).outputs).T
        for s in (Gd, reduce_plant(p, method="spa", split="SP6", op=op, dt=rd.dt, manifold="invariant").sys)
    )
    e_bl = 100.0 * np.abs(Y11 - Y6).max(axis=0) / np.ptp(Yp, axis=0)
    assert e_bl[p.output_names.index("Pc")] > 20.0, e_bl


# ---------------------------------------------------------------------------------------------
# servo-cylinder (PLANTS.md sec. 1; Alleyne & Liu 1999)
# ---------------------------------------------------------------------------------------------
BAND = HZ * np.logspace(math.log10(0.5), math.log10(15.0), 300)  # PLANTS.md's 0.5-15 Hz


@pytest.fixture(scope="module")
def servo(plant):
    p = plant("servo_cylinder")
    op = p.operating_point()
    return p, op, {s: reduce_plant(p, method="spa", split=s, op=op) for s in ("R4", "R2", "R3")}


def test_servo_r2_velocity_source_is_valid_to_15_hz_and_the_valve_static_model_is_not(servo):
    _, _, reds = servo
    err = {s: compare(r.full, r.sys, omega=BAND).max_rel_error(BAND[-1]) for s, r in reds.items()}
    # PLANTS.md: 0.7 % (R4), 4.6 % (R2), 61 % (R3); the same model and parameters, so to rounding of
    # the printed figures
    assert err["R4"] == pytest.approx(0.007, abs=5e-4)
    assert err["R2"] < 0.10 and err["R2"] == pytest.approx(0.046, abs=5e-4)
    assert err["R3"] > 0.10 and err["R3"] == pytest.approx(0.61, abs=5e-3)
    # the manifolds that fix the VCC's step error (test_vcc_corrected_and_invariant_manifolds_...) do
    # not help here: R2 to 15 Hz errs 4.4 % corrected and 17.9 % invariant (4.6 % quasi-steady)
    r2 = {m: reduce_plant(reds["R2"].plant, method="spa", split="R2", manifold=m) for m in ("corrected", "invariant")}
    e2 = {m: compare(r.full, r.sys, omega=BAND).max_rel_error(BAND[-1]) for m, r in r2.items()}
    assert e2["corrected"] == pytest.approx(0.0435, abs=1e-3) and e2["invariant"] == pytest.approx(0.179, abs=2e-3)
    assert reds["R2"].sys.state_labels == ["x", "xv"] and reds["R3"].sys.state_labels == ["x", "v", "pL"]
    poles = np.sort(np.linalg.eigvals(np.asarray(reds["R2"].sys.A)).real)
    np.testing.assert_allclose(poles, [-154.0, -0.0038], rtol=2e-3)  # PLANTS.md: -154, -0.0038
    # R3 drops the spool (154 1/s) while it keeps the slower-to-neglect oil column (460 rad/s)
    assert reds["R3"].reduction.timescale.epsilon > 1.0 > reds["R2"].reduction.timescale.epsilon


def test_servo_r2_step_figures(servo):
    p, _, reds = servo
    c = compare(reds["R2"].full, reds["R2"].sys, t_final=0.5, n_samples=501)
    i = {n: p.output_names.index(n) for n in ("x", "F")}
    # PLANTS.md (1 mA, 0.5 s): x 0.0067 / 0.0020, F 0.39 / 0.089 (NRMSE_fit / NRMSE_pp)
    assert c.step_nrmse_fit[i["x"], 0] == pytest.approx(0.0067, abs=2e-4)
    assert c.step_nrmse_pp[i["x"], 0] == pytest.approx(0.0020, abs=1e-4)
    assert c.step_nrmse_fit[i["F"], 0] == pytest.approx(0.39, abs=0.01)
    assert c.step_nrmse_pp[i["F"], 0] == pytest.approx(0.089, abs=2e-3)


def test_servo_nonlinear_r4_tracks_the_rig_prbs(servo):
    """R4's linear relative error stays < 10 % up to 114 Hz, beyond the rig PRBS band (0.44/5 ms = 88
    Hz): the nonlinear R4 plant tracks the full plant's 4 s open-loop record within 10 % on every output."""
    p, op, reds = servo
    c = compare(reds["R4"].full, reds["R4"].sys, omega=HZ * np.logspace(-1, math.log10(88.0), 300))
    assert c.peak_rel_error < 0.10
    rd = p.rig_defaults
    U = excitation_signal(p, Excitation("prbs", 4.0, rd.dt, dict(rd.amplitude), clock=rd.clock, seed=3), op.u)
    q = qss_plant(p, "R4", op=op)
    Y = p.outputs_of(p.simulate(op.x, U, rd.dt)[:-1], U)
    Yq = q.outputs_of(q.simulate(q.restrict(op.x), U, rd.dt)[:-1], U)
    e = rel_energy(Y, Yq, op.y)
    assert np.all(e < 0.10), dict(zip(p.output_names, e, strict=True))  # measured 1-4 %


def test_servo_nonlinear_r2_tracks_within_its_band(servo):
    """R2 is the 0-15 Hz model: on a +/-2 mA PRBS with PLANTS.md's 20 ms clock for it, the position
    tracks within 10 %; on a 0.5-15 Hz multisine, position and force within 10 % once the Coulomb
    friction is off. With it (120 N), each velocity reversal rings the 73 Hz oil column that R2
    removes: the force then errs by about 47 %, a nonlinear effect no linear FRF shows."""
    p, op, _ = servo
    rd = p.rig_defaults
    q = qss_plant(p, "R2", op=op)
    U = excitation_signal(p, Excitation("prbs", 4.0, rd.dt, dict(rd.amplitude), clock=0.02, seed=3), op.u)
    Y = p.outputs_of(p.simulate(op.x, U, rd.dt)[:-1], U)
    Yq = q.outputs_of(q.simulate(q.restrict(op.x), U, rd.dt)[:-1], U)
    assert rel_energy(Y, Yq, op.y)[p.output_names.index("x")] < 0.10  # measured 1.4 %
    nyq = 0.5 / rd.dt
    ms = Excitation("multisine", 4.0, rd.dt, dict(rd.amplitude), band=(0.5 / nyq, 15.0 / nyq), seed=2)
    ix, iF = p.output_names.index("x"), p.output_names.index("F")
    errors = {}
    for Ff in (0.0, 120.0):
        ps = ServoCylinder(ServoCylinderParams(Ff=Ff))
        ops = ps.operating_point()
        qs = qss_plant(ps, "R2", op=ops)
        U = excitation_signal(ps, ms, ops.u)
        Y = ps.outputs_of(ps.simulate(ops.x, U, rd.dt)[:-1], U)
        Yq = qs.outputs_of(qs.simulate(qs.restrict(ops.x), U, rd.dt)[:-1], U)
        errors[Ff] = rel_energy(Y, Yq, ops.y)
    assert errors[0.0][ix] < 0.10 and errors[0.0][iF] < 0.10  # measured 0.2 %, 7.9 %
    assert errors[120.0][ix] < 0.10 and errors[120.0][iF] > 0.30  # the friction-excited ringing


# ---------------------------------------------------------------------------------------------
# swashplate pump (PLANTS.md sec. 3; Aly & Al-Marakeby)
# ---------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def pump(plant):
    p = plant("swashplate_pump")
    op = p.operating_point()
    reds = {s: reduce_plant(p, method="spa", split=s, op=op) for s in ("pressure", "pressure_current")}
    # 1 V step, 60 ms window (PLANTS.md)
    cmps = {s: compare(r.full, r.sys, t_final=0.06, n_samples=601) for s, r in reds.items()}
    return p, op, reds, cmps


@pytest.mark.parametrize(
    "split, poles, theta, P",
    [
        ("pressure", [-106.9 - 301.7j, -106.9 + 301.7j, -46.2], ("0.067", "0.021"), ("0.065", "0.021")),
        ("pressure_current", [-480.0, -67.7], ("0.29", "0.09"), ("0.36", "0.12")),
    ],
)
def test_pump_step_figures(pump, split, poles, theta, P):
    p, _, reds, cmps = pump
    got = np.linalg.eigvals(np.asarray(reds[split].sys.A))
    got = got[np.lexsort((got.imag, got.real))]
    np.testing.assert_allclose(got, np.sort_complex(np.array(poles)), rtol=2e-3)  # printed to 4 digits
    c, j = cmps[split], p.input_names.index("V")
    for name, (fit, pp) in (("theta", theta), ("P", P)):
        i = p.output_names.index(name)
        # PLANTS.md's figures, computed on its own sample grid: to one unit of the last printed digit
        for got, text in ((c.step_nrmse_fit[i, j], fit), (c.step_nrmse_pp[i, j], pp)):
            ref, unit = printed(text)
            assert got == pytest.approx(ref, abs=unit)


def test_pump_electrical_mode_is_not_fast(pump):
    """Te = L/R = 6.87 ms is longer than Tm = 1.31 ms: the 'fast' current is slower than the kept
    mechanical pair, so {P, i} has epsilon > 1 (invalid) while {P} separates (epsilon < 1)."""
    p, _, reds, _ = pump
    pp = p.params
    L = p.derived()["L"]
    assert L / pp.R == pytest.approx(pp.Te) and pp.Jd * pp.R / (pp.Kt * pp.Kb) == pytest.approx(1.31e-3, rel=0.01)
    assert reds["pressure_current"].reduction.timescale.epsilon > 1.0
    assert reds["pressure"].reduction.timescale.epsilon < 1.0


def test_pump_nonlinear_qss_on_the_rig_prbs(pump):
    """PLANTS.md: the nonlinear reduced model on the 10 s rig PRBS (voltage +/-2 V at 5 ms, orifice
    +/-10 % at 1 s): theta NRMSE_fit 0.019, P 0.28 (the 1.4 ms pressure lag is lost)."""
    p, op, _, _ = pump
    q = qss_plant(p, "pressure", op=op)
    U = p.rig_input(10.0, seed=0)
    Y = p.outputs_of(p.simulate(op.x, U, 1e-3)[:-1], U)
    Yq = q.outputs_of(q.simulate(q.restrict(op.x), U, 1e-3)[:-1], U)
    fit = nrmse_fit(Y, Yq)
    # measured 0.0185 and 0.248; PLANTS.md's figures come from another realisation of the same
    # registers and an independent implementation: 20 % (P's figure is set by the few orifice edges)
    assert fit[p.output_names.index("theta")] == pytest.approx(0.019, rel=0.2)
    assert fit[p.output_names.index("P")] == pytest.approx(0.28, rel=0.2)


# ---------------------------------------------------------------------------------------------
# quarter car (PLANTS.md sec. 5)
# ---------------------------------------------------------------------------------------------
def test_quarter_car_flow_mismatch_split_and_the_naive_one(plant):
    p = plant("quarter_car")
    op = p.operating_point()
    j = p.input_names.index("i")
    fits = {}
    for s in ("R4", "naive"):
        r = reduce_plant(p, method="spa", split=s, op=op)
        assert r.sys.state_labels == ["zs", "zu", "vu", "xv"]
        fits[s] = compare(r.full, r.sys, t_final=1.0, n_samples=1001)
    c = fits["R4"]
    o = {n: p.output_names.index(n) for n in ("d", "a_s", "tyre")}
    # PLANTS.md (1 mA valve step, 1 s): d 0.008 / 0.002, a_s 0.31 / 0.08, tyre 0.18 / 0.06
    # (one unit of the last printed digit, as for the pump)
    for n, (fit, pp) in {"d": ("0.008", "0.002"), "a_s": ("0.31", "0.08"), "tyre": ("0.18", "0.06")}.items():
        for got, text in ((c.step_nrmse_fit[o[n], j], fit), (c.step_nrmse_pp[o[n], j], pp)):
            ref, unit = printed(text)
            assert got == pytest.approx(ref, abs=unit)
    # the naive fast pair {vs - vu, pL} sets d'' = 0: a_s and tyre fit ~ 1.0 (PLANTS.md)
    assert fits["naive"].step_nrmse_fit[o["a_s"], j] > 0.95 and fits["naive"].step_nrmse_fit[o["tyre"], j] > 0.95


def test_quarter_car_nonlinear_r4_tracks_the_deflection(plant):
    """R4's linear relative error stays < 10 % up to 3.3 Hz (the locked-car mode, 23 rad/s with damping
    0.007, moves 1.3 %): on a 0.3-3 Hz multisine at the rig's +/-2 mA, the deflection tracks within 10 %."""
    p = plant("quarter_car")
    op = p.operating_point()
    r = reduce_plant(p, method="spa", split="R4", op=op)
    w = HZ * np.logspace(math.log10(0.3), math.log10(3.0), 200)
    G, Gr = freqresp(r.full, w), freqresp(r.sys, w)
    i, j = p.output_names.index("d"), p.input_names.index("i")
    assert np.max(np.abs(G[:, i, j] - Gr[:, i, j]) / np.abs(G[:, i, j])) < 0.10
    rd = p.rig_defaults
    nyq = 0.5 / rd.dt
    exc = Excitation("multisine", 10.0, rd.dt, dict(rd.amplitude), band=(0.3 / nyq, 3.0 / nyq), seed=2)
    U = excitation_signal(p, exc, op.u)
    q = qss_plant(p, "R4", op=op)
    Y = p.outputs_of(p.simulate(op.x, U, rd.dt)[:-1], U)
    Yq = q.outputs_of(q.simulate(q.restrict(op.x), U, rd.dt)[:-1], U)
    assert rel_energy(Y, Yq, op.y)[i] < 0.10  # measured 1.3 % on a 14 mm deflection range


# ---------------------------------------------------------------------------------------------
# names, dt, discrete time
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "name", ["servo_cylinder", "quarter_car", "swashplate_pump", "rotary_vane", "vapor_compression"]
)
def test_every_split_keeps_a_subset_of_the_state_names_and_dt(plant, name):
    p = plant(name)
    op = p.operating_point()
    for s, sp in plant_splits(p, op).items():
        for dt in (None, 1e-3 if name != "vapor_compression" else 1.0):
            r = reduce_plant(p, method="spa", split=s, op=op, dt=dt)
            labels = list(r.sys.state_labels)
            assert labels == [n for n in p.state_names if n in labels] and tuple(labels) == sp.slow
            assert r.sys.dt == (0 if dt is None else dt) and r.full.dt == r.sys.dt
            assert r.sys.input_labels == list(p.input_names) and r.sys.output_labels == list(p.output_names)


@pytest.mark.parametrize(
    "name, split, dt",
    [("servo_cylinder", "R4", 1e-3), ("swashplate_pump", "pressure", 1e-3), ("vapor_compression", "SP6", 1.0)],
)
def test_discrete_residualisation_against_the_continuous_one(plant, name, split, dt):
    """Residualising the ZOH model (x_f[k+1] = x_f[k]) against discretising the residualised continuous
    model: both keep the DC gain exactly; their poles differ by the O(dt) the discrete quasi-steady
    state implies."""
    p = plant(name)
    op = p.operating_point()
    rd = reduce_plant(p, method="spa", split=split, op=op, dt=dt)
    rc = discretize(reduce_plant(p, method="spa", split=split, op=op).sys, dt)

    def dc(s):  # C (I - A)^-1 B + D by one LU: the servo's 0.0038 1/s creep puts z within 4e-6 of 1
        A, B, C, D = (np.asarray(m, dtype=float) for m in (s.A, s.B, s.C, s.D))
        return C @ np.linalg.solve(np.eye(A.shape[0]) - A, B) + D

    g = dc(rd.sys)
    # both equal G(0): to rounding amplified by 1/(1 - z) of the slowest pole (<= 3e5): 1e-8
    np.testing.assert_allclose(g, dc(rc), rtol=0, atol=1e-8 * np.abs(g).max())
    pd, pc = (np.sort_complex(np.linalg.eigvals(np.asarray(s.A))) for s in (rd.sys, rc))
    # measured 4e-4 (servo), 3e-4 (pump), 1e-3 (VCC): the slow poles agree to a few 1e-3 of the unit circle
    np.testing.assert_allclose(pd, pc, rtol=0, atol=2e-3)


def test_balanced_truncation_of_an_integrating_plant_needs_the_split(plant):
    p = plant("rotary_vane")  # psi is an integrator
    with pytest.raises(OptionError, match="unstable|stable"):
        reduce_plant(p, method="bt", order=2)
    r = reduce_plant(p, method="bt", order=2, unstable="keep")
    assert r.reduction.n_unstable == 1 and r.sys.nstates == 2


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"method": "spa"}, "exactly one of split, fast or order"),
        ({"method": "spa", "split": "R9"}, "no split 'R9'"),
        ({"method": "spa", "fast": ["nope"]}, "unknown state"),
        ({"method": "spa", "fast": ["x", "v", "pL", "xv", "xf", "vf"]}, "keep at least one slow state"),
        ({"method": "bt"}, "needs order"),
        ({"method": "bt", "split": "R4"}, "order=R"),
        ({"method": "qss", "split": "R4", "dt": 1e-3}, "continuous-time"),
        ({"method": "pca", "order": 2}, "unknown method"),
        ({"method": "spa", "order": 6}, "order=6"),
    ],
)
def test_reduce_plant_refuses_bad_input(plant, kwargs, match):
    with pytest.raises(OptionError, match=match):
        reduce_plant(plant("servo_cylinder"), **kwargs)


# ---------------------------------------------------------------------------------------------
# the command line: sysid reduce PLANT
# ---------------------------------------------------------------------------------------------
def run_cli(capsys, argv):
    from sysid.cli import main

    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def test_cli_reduces_a_plant_by_split_with_physical_states(capsys, tmp_path, plant):
    from sysid.models import load_model

    out = tmp_path / "r2.json"
    code, stdout, err = run_cli(capsys, ["reduce", "servo_cylinder", "--method", "spa", "--split", "R2", "-o", out])
    assert code == 0, err
    m = load_model(out)
    p = plant("servo_cylinder")
    op = p.operating_point()
    assert m.state_names == ("x", "xv") and m.dt == 0 and m.method == "reduce-spa"
    np.testing.assert_array_equal(m.u0, op.u)
    np.testing.assert_array_equal(m.y0, op.y)
    assert m.output_units == p.output_units and m.provenance["split"] == "R2"
    ref = reduce_plant(p, method="spa", split="R2", op=op).sys
    w = np.logspace(-1, 3, 20)
    np.testing.assert_allclose(freqresp(m.sys, w), freqresp(ref, w), rtol=1e-12)  # JSON keeps repr precision
    assert "epsilon" in stdout and "x, xv" in stdout


def test_cli_discrete_plant_reduction_keeps_dt(capsys, tmp_path):
    from sysid.models import load_model

    out = tmp_path / "sp6.json"
    argv = ["reduce", "vapor_compression", "--method", "spa", "--split", "SP6", "--dt", "1", "-o", out]
    code, _, err = run_cli(capsys, argv)
    assert code == 0, err
    m = load_model(out)
    assert m.dt == 1.0 and m.state_names == ("Le1", "Twe1", "Twe2", "Twc1", "Twc2", "Twc3")


def test_cli_invariant_manifold_keeps_the_full_models_slow_poles(capsys, tmp_path):
    import json

    from sysid.models import load_model

    out = tmp_path / "sp6i.json"
    argv = ["reduce", "vapor_compression", "--method", "spa", "--split", "SP6", "--manifold", "invariant"]
    code, stdout, err = run_cli(capsys, [*argv, "--json", "-o", out])
    assert code == 0, err
    d = json.loads(stdout)
    assert d["reduction"]["manifold"] == "invariant" and d["reduction"]["order"] == 6
    m = load_model(out)
    full = np.linalg.eigvals(np.asarray(get_plant("vapor_compression").linearize().A))
    np.testing.assert_allclose(
        np.sort_complex(np.linalg.eigvals(np.asarray(m.sys.A))),
        np.sort_complex(full[np.argsort(np.abs(full))][:6]),
        rtol=1e-9,
    )


def test_cli_qss_writes_the_linearisation_and_reports_the_nonlinear_comparison(capsys, tmp_path, plant):
    import json

    from sysid.models import load_model

    out = tmp_path / "pump.json"
    argv = ["reduce", "swashplate_pump", "--method", "qss", "--split", "pressure", "--duration", "0.2"]
    code, stdout, err = run_cli(capsys, [*argv, "--json", "-o", out])
    assert code == 0, err
    d = json.loads(stdout)
    assert d["reduction"]["method"] == "qss" and d["reduction"]["kept"] == ["i", "theta", "omega"]
    nl = d["nonlinear"]
    assert set(nl["nrmse_fit"]) == {"theta", "P", "Q_out"} and nl["signal"]["duration"] == 0.2
    assert nl["nrmse_fit"]["theta"] < 0.2 and nl["wall_time_reduced_s"] > 0
    m = load_model(out)
    assert m.method == "reduce-qss" and m.state_names == ("i", "theta", "omega")
    p = plant("swashplate_pump")
    lin = reduce_plant(p, method="spa", split="pressure").sys
    # the QSS plant's tangent is the residualisation (test_qss.py): the same poles, to rounding
    np.testing.assert_allclose(
        np.sort_complex(np.linalg.eigvals(np.asarray(m.sys.A))),
        np.sort_complex(np.linalg.eigvals(np.asarray(lin.A))),
        rtol=1e-9,
    )


CLI_CASES = [
    ("unknown state", ["servo_cylinder", "--method", "spa", "--fast", "xq"], r"unknown state\(s\) \['xq'\]"),
    ("all states", ["swashplate_pump", "--method", "qss", "--fast", "i,theta,omega,P"], "keep at least one slow"),
    ("integrator for bt", ["rotary_vane", "--method", "bt", "--order", "2"], "--keep-unstable"),
    ("unknown split", ["servo_cylinder", "--method", "spa", "--split", "R9"], "no split 'R9'"),
    ("split with bt", ["servo_cylinder", "--method", "bt", "--split", "R4"], "--split only applies to spa and qss"),
    ("fast with bt", ["servo_cylinder", "--method", "bt", "--fast", "xf"], "--fast only applies to spa and qss"),
    ("duration with spa", ["servo_cylinder", "--method", "spa", "--split", "R4", "--duration", "1"], "--duration"),
    ("qss with dt", ["servo_cylinder", "--method", "qss", "--split", "R4", "--dt", "1e-3"], "continuous-time"),
    ("bad dt", ["servo_cylinder", "--method", "spa", "--split", "R4", "--dt", "-1"], "--dt"),
    ("unknown plant", ["servo_cylindre", "--method", "spa", "--split", "R4"], "neither a model file nor a plant"),
    ("order too large", ["servo_cylinder", "--method", "qss", "--order", "6"], r"1\.\.5"),
    (
        "manifold with qss",
        ["swashplate_pump", "--method", "qss", "--split", "pressure", "--manifold", "corrected"],
        "quasi-steady manifold only",
    ),
    (
        "manifold with bt",
        ["servo_cylinder", "--method", "bt", "--order", "3", "--manifold", "invariant"],
        "--manifold only applies to spa; bt takes --order R",
    ),
    (
        "no invariant manifold",
        ["vapor_compression", "--method", "spa", "--split", "SP5*", "--manifold", "invariant"],
        "no 5-state slow invariant manifold",
    ),
    (
        "unknown manifold",
        ["servo_cylinder", "--method", "spa", "--split", "R4", "--manifold", "exact"],
        "invalid choice",
    ),
]


@pytest.mark.parametrize("name, argv, match", CLI_CASES, ids=[c[0] for c in CLI_CASES])
def test_cli_bad_input_gives_one_error_line_and_exit_2(capsys, tmp_path, name, argv, match):
    import re

    out = tmp_path / "out.json"
    code, stdout, err = run_cli(capsys, ["reduce", *argv, "-o", out])
    assert code == 2
    lines = [ln for ln in err.splitlines() if ln.strip() and not ln.startswith(("comparing", "simulating"))]
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    assert re.search(match, lines[0]), lines[0]
    assert not out.exists() and stdout == ""


def test_cli_model_file_refuses_plant_options(capsys, tmp_path, plant):
    from sysid.models import IdentifiedModel, save_model

    src = tmp_path / "m.json"
    save_model(IdentifiedModel(sys=plant("swashplate_pump").linearize()), src)
    for extra in (["--method", "qss", "--fast", "P"], ["--method", "spa", "--split", "pressure"]):
        code, _, err = run_cli(capsys, ["reduce", src, *extra, "-o", tmp_path / "o.json"])
        assert code == 2 and "needs a plant as SOURCE" in err
