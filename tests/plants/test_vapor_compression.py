"""The 11-state R134a vapour-compression cycle against PLANTS.md section 4.

Reference values are PLANTS.md's tables (operating point, poles, DC gains, reduced eigenvalues,
simulation ranges). They come from an independent implementation with less accurate property fits
(up to 0.12 K / 0.2 % against these fits' 0.005 K / 0.006 %), so the tolerances below allow for the
table's rounding plus that difference.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal

from plants import get_plant
from plants.base import Integrator
from plants.rig import Excitation, excitation_signal, experiment, run_experiment
from plants.vapor_compression import VaporCompression, VaporCompressionParams, ZoneCollapse
from sysid.errors import DimensionError, OptionError, PlantError

# PLANTS.md section 4, "States, inputs, outputs": operating value as printed
TABLE_X = {
    "Le1": 6.976, "Pe": 3.560e5, "he2": 4.1094e5, "Twe1": 280.93, "Twe2": 291.30, "Lc1": 1.588,
    "Pc": 1.3171e6, "hc3": 2.6385e5, "Twc1": 321.45, "Twc2": 320.17, "Twc3": 313.75,
}  # fmt: skip
# one unit in the last printed digit of each table value
TABLE_UNIT = {
    "Le1": 1e-3, "Pe": 1e2, "he2": 10.0, "Twe1": 0.01, "Twe2": 0.01, "Lc1": 1e-3, "Pc": 1e2, "hc3": 10.0,
    "Twc1": 0.01, "Twc2": 0.01, "Twc3": 0.01,
}  # fmt: skip
POLES_SLOW = [-0.0394, -0.0669 + 0.0185j, -0.0669 - 0.0185j, -0.0903, -0.1218 + 0.0695j, -0.1218 - 0.0695j]
POLES_FAST = [-0.537, -2.50, -5.21, -12.5, -26.3]
POLES_REFRIGERANT_WALLS_FROZEN = [-0.140, -0.487, -2.27, -5.36, -10.2, -24.7]
# DC gains for 5 % input steps: rows N, a_v, m_ae, m_ac; columns SH, Pe, Pc, T_air_e, T_air_c
DC_5PCT = np.array([
    [1.83, -9263, 10180, -0.255, 0.211],
    [-4.84, 8967, 13260, -0.208, 0.151],
    [1.42, 2359, 2866, 0.575, 0.077],
    [0.58, -1847, -16290, -0.024, -0.470],
])  # fmt: skip
DC_UNIT = np.array([
    [0.01, 1, 10, 0.001, 0.001],
    [0.01, 1, 10, 0.001, 0.001],
    [0.01, 1, 1, 0.001, 0.001],
    [0.01, 1, 10, 0.001, 0.001],
])  # fmt: skip
REDUCED = {
    "SP6": [-0.043, -0.068 + 0.010j, -0.068 - 0.010j, -0.093, -0.145 + 0.075j, -0.145 - 0.075j],
    "SP5*": [-0.046, -0.062, -0.073, -0.145 + 0.078j, -0.145 - 0.078j],
    "SP5-walls": [-0.044, -0.069, -0.073, -0.097, -0.175],
}
# "Simulated 600 s": SH, Pe, Pc, T_air_e, T_air_c ranges; Le1, Lc1, Lc2, Lc3, SC
RANGES_Y = {"SH": (3.4, 14.8), "Pe": (3.375e5, 3.740e5), "Pc": (12.92e5, 13.41e5), "T_air_e": (284.9, 286.1),
            "T_air_c": (316.8, 317.9)}  # fmt: skip
RANGES_Z = {"Le1": (5.9, 7.9), "Lc1": (1.46, 1.75), "Lc2": (9.2, 9.65), "Lc3": (0.89, 1.14), "SC": (4.5, 5.5)}


@pytest.fixture(scope="module")
def plant():
    return VaporCompression()


@pytest.fixture(scope="module")
def op(plant):
    return plant.operating_point()


@pytest.fixture(scope="module")
def lin(plant, op):
    return plant.jacobians(op.x, op.u)


def _match(computed, expected, rtol):
    """Each expected eigenvalue has a computed one within rtol of its magnitude (one-to-one, greedy)."""
    left = list(np.asarray(computed, dtype=complex))
    for p in expected:
        k = int(np.argmin([abs(c - p) for c in left]))
        assert abs(left[k] - p) <= rtol * abs(p), f"expected {p}, nearest {left[k]}"
        left.pop(k)


def _fit(y, yhat):
    return 100 * (1 - np.linalg.norm(y - yhat, axis=0) / np.linalg.norm(y - y.mean(axis=0), axis=0))


def _simulate_linear(A, B, C, D, dt, du, y0):
    """ZOH-exact discrete simulation of deviations ``du`` (N, nu) from zero state; returns y0 + dy."""
    Ad, Bd, Cd, Dd, _ = scipy.signal.cont2discrete((A, B, C, D), dt, method="zoh")
    x = np.zeros(A.shape[0])
    Y = np.empty((du.shape[0], C.shape[0]))
    for k, d in enumerate(du):
        Y[k] = Cd @ x + Dd @ d
        x = Ad @ x + Bd @ d
    return Y + y0


# ---------------------------------------------------------------------------------------------
# parameters, registry, design point
# ---------------------------------------------------------------------------------------------
def test_registered_with_units_sources_and_derived_geometry(plant):
    assert isinstance(get_plant("vapor_compression"), VaporCompression)
    rows = {r["name"]: r for r in plant.params.table()}
    assert all(r["unit"] and r["source"] for r in rows.values())
    assert rows["M0"]["source"] == rows["CdA_max"]["source"] == "derived: design_point()"
    # PLANTS.md "Parameters": A_cs and p_i of 4 x (8 mm) and 3 x (8 mm) circuits, to the printed digits
    from plants.vapor_compression import P

    assert plant._c[P.A_e] == pytest.approx(2.01e-4, abs=0.005e-4)
    assert plant._c[P.p_e] == pytest.approx(0.1005, abs=0.00005)
    assert plant._c[P.A_c] == pytest.approx(1.51e-4, abs=0.005e-4)
    assert plant._c[P.p_c] == pytest.approx(0.0754, abs=0.00005)


def test_splits_are_plants_md_variants(plant):
    assert plant.fast_states == plant.split("SP6").fast == ("Pe", "he2", "Lc1", "Pc", "hc3")
    assert set(plant.splits) == {"SP6", "SP5*", "SP5-walls"}
    for name in plant.splits:
        sp = plant.split(name)
        assert sorted(sp.slow + sp.fast) == sorted(plant.state_names)
    assert set(plant.split("SP5*").fast) - set(plant.split("SP6").fast) == {"Twc1"}
    assert set(plant.split("SP5-walls").fast) - set(plant.split("SP6").fast) == {"Le1"}
    assert not plant.split("SP5-walls").recommended


def test_design_point_reproduces_the_stored_charge_and_valve(plant):
    dp = plant.design_point()
    # the parameters store 8 significant digits of the design point
    assert dp.M0 == pytest.approx(plant.params.M0, rel=1e-7)
    assert dp.CdA_max == pytest.approx(plant.params.CdA_max, rel=1e-7)
    assert dp.superheat == pytest.approx(10.0, abs=1e-9)
    assert dp.subcooling == pytest.approx(5.0, abs=1e-9)
    assert dp.operating_point.residual < 1e-9
    # PLANTS.md: 0.7012 kg and 2.094e-6 m^2; the charge depends on the void fraction and the liquid
    # densities, where the fits differ by up to 0.2 %
    assert dp.M0 == pytest.approx(0.7012, rel=1e-3)
    assert dp.CdA_max == pytest.approx(2.094e-6, rel=1e-3)


def test_design_point_follows_other_targets(plant):
    base = plant.design_point()
    less_sh = plant.design_point(superheat=8.0)
    less_sc = plant.design_point(subcooling=4.0)
    for dp, sh, sc in ((less_sh, 8.0, 5.0), (less_sc, 10.0, 4.0)):
        assert dp.superheat == pytest.approx(sh, abs=1e-9) and dp.subcooling == pytest.approx(sc, abs=1e-9)
        x, u = dp.operating_point.x, dp.operating_point.u
        assert VaporCompression(dp.params).cycle(x, u).superheat == pytest.approx(sh, abs=1e-9)
    # less superheat: a longer two-phase evaporator zone holds more charge
    assert less_sh.operating_point.x[0] > base.operating_point.x[0] and less_sh.M0 > base.M0
    # less subcooling: a shorter liquid zone in the condenser holds less
    assert less_sc.M0 < base.M0


# ---------------------------------------------------------------------------------------------
# operating point
# ---------------------------------------------------------------------------------------------
def test_operating_point_matches_the_table(plant, op):
    assert op.residual < 1e-9
    for name, value in TABLE_X.items():
        # two units of the last printed digit: rounding plus the fit differences (hc3 is the most
        # sensitive: 0.12 K of liquid-fit error in PLANTS.md is 180 J/kg)
        assert op.x[plant.index("state", name)] == pytest.approx(value, abs=2 * TABLE_UNIT[name]), name
    y = dict(zip(plant.output_names, op.y, strict=True))
    # M0 and CdA_max are stored to 8 digits: SH and SC are 10 K and 5 K to about 1e-7 K
    assert y["SH"] == pytest.approx(10.0, abs=1e-6)
    assert y["T_air_e"] - 273.15 == pytest.approx(12.31, abs=0.01)
    assert y["T_air_c"] - 273.15 == pytest.approx(44.20, abs=0.01)


def test_cycle_quantities_and_energy_balance(plant, op):
    cs = plant.cycle(op.x, op.u)
    assert cs.subcooling == pytest.approx(5.0, abs=1e-6)  # 8 stored digits, as above
    assert cs.Lc2 == pytest.approx(9.386, abs=2e-3)  # two units of the printed digit
    assert cs.Lc3 == pytest.approx(1.026, abs=2e-3)
    assert cs.Lc2 + cs.Lc3 + op.x[5] == pytest.approx(plant.params.Lc, rel=1e-14)
    assert cs.x_in == pytest.approx(0.290, abs=1e-3)
    assert cs.m_comp == pytest.approx(0.03446, abs=1e-5)
    assert cs.m_valve == pytest.approx(cs.m_comp, rel=1e-12)  # steady state: one flow round the loop
    assert cs.Q_e == pytest.approx(5070, abs=10)
    assert cs.Q_c == pytest.approx(6480, abs=10)
    assert cs.W == pytest.approx(1410, abs=10)
    assert cs.COP == pytest.approx(3.59, abs=0.01)
    assert cs.T_dis - 273.15 == pytest.approx(74.6, abs=0.1)
    # PLANTS.md: the balance closes to 4e-11 W; air-side loads of kW, so 1e-6 W is rounding
    assert abs(cs.energy_balance) < 1e-6
    assert sum(cs.charge.values()) == pytest.approx(plant.params.M0, rel=1e-13)


# ---------------------------------------------------------------------------------------------
# linearisation
# ---------------------------------------------------------------------------------------------
def test_exact_jacobians_match_central_differences(plant, op, lin):
    num = plant.numerical_jacobians(op.x, op.u, rel=1e-5)  # PLANTS.md: rel = 1e-5 for the VCC
    for M, Mn, name in zip(lin, num, "ABCD", strict=True):
        # relative to the largest entry of each column (the derivative along one scaled direction);
        # the central differences' truncation and rounding are about 1e-7 of that
        col = np.abs(M).max(axis=0)
        err = np.abs(M - Mn).max(axis=0) / np.where(col > 0, col, 1.0)
        assert err.max() < 1e-6, f"{name}: {err.max():.2e}"


def test_solver_jacobian_is_close_to_the_exact_one(plant, op, lin):
    J = plant._jac_fun()(op.x, op.u)
    # forward differences with steps 1e-7 scales: O(1e-7) relative, plenty for Newton iterations
    np.testing.assert_allclose(J, lin[0], atol=1e-5 * np.abs(lin[0]).max())


def test_linearised_poles(plant, op, lin):
    A = lin[0]
    poles = np.linalg.eigvals(A)
    _match(poles, POLES_SLOW + POLES_FAST, rtol=0.01)
    # the same from the finite-difference linearisation PLANTS.md used
    _match(np.linalg.eigvals(plant.numerical_jacobians(op.x, op.u, rel=1e-5)[0]), POLES_SLOW + POLES_FAST, rtol=0.01)
    ir = [plant.index("state", n) for n in ("Le1", "Pe", "he2", "Lc1", "Pc", "hc3")]
    _match(np.linalg.eigvals(A[np.ix_(ir, ir)]), POLES_REFRIGERANT_WALLS_FROZEN, rtol=0.01)


def test_dc_gains_for_5_percent_steps(plant, op, lin):
    A, B, C, D = lin
    G = C @ np.linalg.solve(-A, B) + D
    steps = 0.05 * plant.nominal_input
    gains = (G * steps).T  # rows: inputs
    # 1 %, or one unit of the printed digit for the small entries
    tol = np.maximum(0.01 * np.abs(DC_5PCT), DC_UNIT)
    assert np.all(np.abs(gains - DC_5PCT) <= tol), np.round(gains, 4)


@pytest.mark.parametrize("variant", ["SP6", "SP5*", "SP5-walls"])
def test_residualised_eigenvalues_per_split(plant, lin, variant):
    A = lin[0]
    f = [plant.index("state", n) for n in plant.split(variant).fast]
    s = [i for i in range(plant.nx) if i not in f]
    Ar = A[np.ix_(s, s)] - A[np.ix_(s, f)] @ np.linalg.solve(A[np.ix_(f, f)], A[np.ix_(f, s)])
    # PLANTS.md prints two significant digits (-0.043 = +/-1.2 %): 3 % of the magnitude
    _match(np.linalg.eigvals(Ar), REDUCED[variant], rtol=0.03)


# ---------------------------------------------------------------------------------------------
# the two drivers of the same equations
# ---------------------------------------------------------------------------------------------
def test_compiled_and_numpy_drivers_agree(plant, op):
    rng = np.random.default_rng(11)
    X = op.x[:, None] + plant.state_scale[:, None] * rng.uniform(-1, 1, (plant.nx, 8))
    U = op.u[:, None] + plant.input_scale[:, None] * rng.uniform(-1, 1, (plant.nu, 8))
    F = plant._rhs_numpy(X, U)
    for k in range(8):
        f = plant.rhs(0.0, X[:, k], U[:, k])
        # the same expressions in another order (LU vs pivoted elimination): rounding only
        np.testing.assert_allclose(f, F[:, k], rtol=1e-9, atol=1e-9 * np.abs(F[:, k]).max())


def test_compiled_model_is_the_kernel_on_a_packed_vector(plant, op):
    """``compiled_model()``: the same kernel in the RHS_SIG form (what the compiled quasi-steady-state
    solver calls), so bit for bit the plant's rhs and output; NaN rates where rhs raises."""
    f, h, p = plant.compiled_model()
    rng = np.random.default_rng(12)
    for _ in range(6):
        x = op.x + plant.state_scale * rng.uniform(-1, 1, plant.nx)
        u = op.u + plant.input_scale * rng.uniform(-1, 1, plant.nu)
        dx, y = np.empty(plant.nx), np.empty(plant.ny)
        f(x, u, p, dx)
        h(x, u, p, y)
        np.testing.assert_array_equal(dx, plant.rhs(0.0, x, u))
        np.testing.assert_allclose(y, plant.output(x, u), rtol=1e-13)  # compiled vs numpy outputs
    x = op.x.copy()
    x[0] = 7.995  # the superheated zone 5 mm long, below L_min
    with pytest.raises(ZoneCollapse, match="zone e2"):
        plant.rhs(0.0, x, op.u)
    dx = np.zeros(plant.nx)
    f(x, op.u, p, dx)
    assert np.all(np.isnan(dx))
    # a plant with other parameters packs its own constants: one entry differs
    other = VaporCompression(VaporCompressionParams(cw_e=1800.0)).compiled_model()[2]
    assert other.shape == p.shape and set(other[other != p]) == {1800.0}


# ---------------------------------------------------------------------------------------------
# simulation
# ---------------------------------------------------------------------------------------------
def _rig_prbs(plant, duration, seed, scale=1.0):
    rd = plant.rig_defaults
    amp = {k: scale * v for k, v in rd.amplitude.items()}
    return Excitation("prbs", duration, rd.dt, amp, clock=rd.clock, order=rd.order, seed=seed)


def test_small_signal_consistency(plant, op, lin):
    # a tenth of the rig amplitudes: the nonlinear and the ZOH-discretised linear model agree
    U = excitation_signal(plant, _rig_prbs(plant, 300.0, seed=3, scale=0.1), op.u)
    e = run_experiment(plant, U, 1.0, x0=op)
    Y = plant.outputs_of(e.x_true, U)
    Yl = _simulate_linear(*lin, 1.0, U - op.u, op.y)
    fit = _fit(Y, Yl)
    assert np.all(fit >= 95.0), fit


def test_integration_accuracy_against_a_tight_reference(plant, op):
    U = excitation_signal(plant, _rig_prbs(plant, 120.0, seed=5), op.u)
    X = plant.simulate(op.x, U, 1.0)
    Xr = plant.simulate(op.x, U, 1.0, integrator=Integrator(method="LSODA", rtol=1e-10, atol_scale=1e-10))
    Y, Yr = plant.outputs_of(X[:-1], U), plant.outputs_of(Xr[:-1], U)
    err = np.abs(Y - Yr).max(axis=0) / (Yr.max(axis=0) - Yr.min(axis=0))
    assert err.max() < 1e-4, err


@pytest.mark.slow
def test_600_s_prbs_ranges_and_validity(plant, op):
    # PLANTS.md's record: independent 7-bit PRBS per input, clock 10 s, rig amplitudes, 1 Hz, 600 s.
    # check_dt=False: rig.check_sampling flags the 1 Hz that PLANTS.md prescribes, because the
    # compressor-speed-to-pressure response has 10-13 rad/s content (the -12.5 and -26 s^-1 modes);
    # under a held PRBS the sampled record is still exact (test_small_signal_consistency uses ZOH)
    exc = _rig_prbs(plant, 600.0, seed=0)
    e = experiment(plant, exc, sensors=plant.rig_defaults.sensors, check_dt=False)
    assert e.u.shape == (600, 4) and e.x_true.shape == (600, 11)
    Y = plant.outputs_of(e.x_true, e.u)
    cs = [plant.cycle(x, u) for x, u in zip(e.x_true, e.u, strict=True)]
    z = {
        "Le1": e.x_true[:, 0], "Lc1": e.x_true[:, 5], "Lc2": np.array([c.Lc2 for c in cs]),
        "Lc3": np.array([c.Lc3 for c in cs]), "SC": np.array([c.subcooling for c in cs]),
    }  # fmt: skip
    got = {n: Y[:, j] for j, n in enumerate(plant.output_names)} | z
    # "roughly": another PRBS realisation than PLANTS.md's, so each end within 30 % of the range width
    for name, (lo, hi) in (RANGES_Y | RANGES_Z).items():
        w = hi - lo
        span = (got[name].min(), got[name].max())
        assert abs(span[0] - lo) <= 0.3 * w and abs(span[1] - hi) <= 0.3 * w, (name, span)
    # physically valid: every zone present, superheat and subcooling positive, the noise as specified
    assert min(z["Lc2"].min(), z["Lc3"].min(), z["Le1"].min(), (8.0 - z["Le1"]).min()) > plant.params.L_min
    assert Y[:, 0].min() > 0 and z["SC"].min() > 0
    # the superheat sensor's noise as specified (600 samples: the sample std is within ~6 % of it)
    assert np.std(e.y[:, 0] - Y[:, 0]) == pytest.approx(plant.rig_defaults.sensors["SH"].noise_std, rel=0.15)


def test_same_seed_same_record(plant, op):
    exc = _rig_prbs(plant, 40.0, seed=9)
    a = experiment(plant, exc, sensors=plant.rig_defaults.sensors, check_dt=False)  # see above
    b = experiment(plant, exc, sensors=plant.rig_defaults.sensors, check_dt=False)
    np.testing.assert_array_equal(a.y, b.y)
    np.testing.assert_array_equal(a.x_true, b.x_true)


def test_flooding_the_evaporator_raises_zone_collapse(plant, op):
    # a 40 % wider valve floods the evaporator: the vapour zone vanishes and the model says so
    U = np.tile(op.u, (120, 1))
    U[:, 1] = 0.7
    with pytest.raises(ZoneCollapse, match="zone e2"):
        plant.simulate(op.x, U, 1.0)
    assert issubclass(ZoneCollapse, PlantError)


# ---------------------------------------------------------------------------------------------
# bad input
# ---------------------------------------------------------------------------------------------
def _state(plant, **kw):
    x = plant.initial_guess(plant.nominal_input)
    for k, v in kw.items():
        x[plant.index("state", k)] = v
    return x


@pytest.mark.parametrize(
    "call, exc, match",
    [
        (lambda pl: pl.rhs(0.0, _state(pl, Le1=7.99), pl.nominal_input), ZoneCollapse, "zone e2"),
        (lambda pl: pl.rhs(0.0, _state(pl, Le1=0.01), pl.nominal_input), ZoneCollapse, "zone e1"),
        (lambda pl: pl.rhs(0.0, _state(pl, Lc1=0.01), pl.nominal_input), ZoneCollapse, "zone c1"),
        (lambda pl: pl._rhs_numpy(_state(pl, Lc1=0.01)[:, None], pl.nominal_input[:, None]), ZoneCollapse, "zone c1"),
        (lambda pl: pl.rhs(0.0, _state(pl, Pe=1.2e5), pl.nominal_input), PlantError, "Pe=120000 Pa is outside"),
        (lambda pl: pl.rhs(0.0, _state(pl, Pc=2.5e6), pl.nominal_input), PlantError, "Pc=2.5e.06 Pa is outside"),
        (lambda pl: pl.cycle(np.zeros(10), pl.nominal_input), DimensionError, "x has 10 entries"),
        (lambda pl: pl.rhs(0.0, np.ones(10), pl.nominal_input), DimensionError, r"needs \(11,\) and \(4,\)"),
        (lambda pl: pl.jacobians(np.ones(11), np.ones(3)), DimensionError, "u has 3 entries"),
        (lambda pl: pl.outputs_of(np.ones((5, 11)), np.ones((4, 4))), DimensionError, r"should be \(4, 11\)"),
        (lambda pl: pl.outputs_of(np.ones((5, 11)), np.ones((4, 5))), DimensionError, "transpose"),
        (lambda pl: pl.design_point(superheat=-1.0), OptionError, "superheat=-1.0"),
        (lambda pl: pl.design_point(subcooling=float("nan")), OptionError, "subcooling"),
        (
            lambda pl: excitation_signal(pl, Excitation("prbs", 60.0, 1.0, {"a_v": 0.6}, clock=10.0)),
            PlantError,
            "exceeds the input limits",
        ),
        (lambda pl: VaporCompression(VaporCompressionParams().replace(M0=float("inf"))), OptionError, "finite"),
    ],
)
def test_bad_input_is_a_clear_error(plant, call, exc, match):
    with pytest.raises(exc, match=match):
        call(plant)


def test_a_state_outside_its_range_is_reported_by_the_rig(plant, op):
    # a run that starts with a flooded-looking evaporator: Le1 at its upper limit of 8 m
    x0 = op.x.copy()
    x0[0] = 8.0
    with pytest.raises(ZoneCollapse):
        run_experiment(plant, np.tile(op.u, (5, 1)), 1.0, x0=x0)
