"""sysid.recipes: integrating outputs identified through their rates (difference, integrate), the
recipe table and the recipe runner."""

from __future__ import annotations

import json

import numpy as np
import pytest

from plants import get_plant
from sysid import metrics, recipes, subspace
from sysid.data import Experiment
from sysid.errors import DataError, OptionError
from sysid.models import IdentifiedModel, statespace
from sysid.recipes import RECIPES, Recipe

DT = 0.01
#: a stable rate model: states x (2), input u; outputs the rate r = C_r x and v = C_v x
A = np.array([[0.95, 0.1], [-0.1, 0.95]])
B = np.array([[0.2], [0.1]])
C = np.array([[1.0, 0.5], [0.3, -1.0]])
#: spring-like coupling of the force output to the position, F = K_SPRING p + C_F x
K_SPRING = 40.0
C_F = np.array([[0.5, 0.2]])


def _record(gen, seed: int, *, N: int = 3000, bias: float = 0.0, p0: float = 0.0, force: bool = False):
    """Raw outputs [p, v] (and F): p integrates the rate, p(t) = p(t-1) + dt (r(t) + bias)."""
    rng = np.random.default_rng(seed)
    u = rng.standard_normal((N, 1))
    y = gen.ref_simulate(A, B, C, np.zeros((2, 1)), u, rng.standard_normal(2))
    p = p0 + DT * np.cumsum(y[:, 0] + bias)
    cols = [p, y[:, 1]]
    names = ["p", "v"]
    if force:
        x = _states(u, y)
        cols.append(K_SPRING * p + x @ C_F[0])
        names.append("F")
    return Experiment(u=u, y=np.column_stack(cols), dt=DT, input_names=["u"], output_names=names)


def _states(u, y):
    """States of the rate model along the record, recovered from its two outputs (C invertible)."""
    return np.linalg.solve(C, y.T).T


def test_difference_is_the_backward_difference(gen):
    e = _record(gen, 1, N=50)
    d = recipes.difference(e, ["p"])[0]
    assert d.N == 49 and d.t0 == pytest.approx(DT)
    np.testing.assert_allclose(d.y[:, 0], np.diff(e.y[:, 0]) / DT, rtol=1e-12)
    np.testing.assert_array_equal(d.y[:, 1], e.y[1:, 1])
    np.testing.assert_array_equal(d.u, e.u[1:])
    assert d.output_units[0] == "1/s"
    assert d.meta["history"][-1]["op"] == "difference" and tuple(d.meta["history"][-1]["outputs"]) == ("p",)


def test_integrated_model_reproduces_the_integrating_output(gen):
    est, val = _record(gen, 2), _record(gen, 3, p0=0.7)
    rate = subspace.n4sid(recipes.difference(est, ["p"]), 2, offset="none")
    m = recipes.integrate(rate, ["p"], est, val=val)
    # noise-free data of a 2nd-order rate model: the integrated model is exact, its extra pole at
    # z = 1 is fixed, not estimated, and the level of the new record is its initial state
    c = metrics.compare(m, val)
    np.testing.assert_allclose(c.fit[0], 100.0, atol=1e-6)
    assert np.sort(np.abs(m.poles))[-1] == 1.0 and m.nx == 3
    assert m.state_names[-1] == "p_int" and m.orders["rate_order"] == 2
    # the units are the raw records' again (the rate model's p is in 1/s: a unitless level)
    assert rate.output_units[0] == "1/s" and m.output_units == est.output_units
    assert m.fit["validation"]["p"] == pytest.approx(100.0, abs=1e-6)
    info = m.provenance["integrating"]
    assert tuple(info["outputs"]) == ("p",) and info["rate_model_stable"] is True
    assert m.provenance["stable"] is False and m.provenance["spectral_radius"] == 1.0
    np.testing.assert_allclose(m.provenance["x0_per_experiment"][0], m.x0, rtol=0, atol=0)
    # innovations: e_p = dt e_r, the integrator takes the unit gain, the predictor is stable
    np.testing.assert_allclose(m.noise_cov[0, 0], DT**2 * rate.noise_cov[0, 0], rtol=1e-12)
    assert np.max(np.abs(np.linalg.eigvals(m.A - m.K @ m.C))) < 1.0


def test_operating_input_is_where_the_rate_is_zero(gen):
    # the rig holds the plant at an input offset: the mean rate is not zero and the raw means are
    # no equilibrium of the integrator
    rng = np.random.default_rng(4)
    u = 0.3 + rng.standard_normal((4000, 1))
    y = gen.ref_simulate(A, B, C, np.zeros((2, 1)), u - 0.1)  # zero rate at u = 0.1
    est = Experiment(u=u, y=np.column_stack([DT * np.cumsum(y[:, 0]), y[:, 1]]), dt=DT, output_names=["p", "v"])
    rate = subspace.n4sid(recipes.difference(est, ["p"]), 2)
    m = recipes.integrate(rate, ["p"], est)
    # held at its operating input the model's integrator stays put: G_r(1) (u0' - u0) = -y0_r
    rate_gain = (rate.C @ np.linalg.solve(np.eye(2) - rate.A, rate.B))[0]
    np.testing.assert_allclose(rate_gain @ (m.u0 - rate.u0), -rate.y0[0], rtol=1e-10)
    held = metrics.compare(
        m,
        Experiment(u=np.full((500, 1), m.u0[0]), y=np.zeros((500, 2)) + [1.0, 2.0], dt=DT, output_names=["p", "v"]),
        x0="zero",
    )
    np.testing.assert_allclose(held.yhat[0], np.broadcast_to(m.y0, (500, 2)), atol=1e-12)
    # and it is the true zero-rate input, to the transient's share of the record means (1/N)
    assert m.u0[0] == pytest.approx(0.1, abs=2e-3)


def test_drift_state_absorbs_a_rate_bias(gen):
    est, val = _record(gen, 5), _record(gen, 6, bias=0.05)
    rate = subspace.n4sid(recipes.difference(est, ["p"]), 2, offset="none")
    plain = recipes.integrate(rate, ["p"], est)
    drift = recipes.integrate(rate, ["p"], est, drift=True)
    # a constant rate bias in the validation record (0.05 against a rate RMS of ~0.5) is a ramp
    # that the plain model cannot follow; with the bias state compare estimates it
    assert metrics.compare(plain, val).fit[0, 0] < 90.0
    c = metrics.compare(drift, val)
    np.testing.assert_allclose(c.fit[0], 100.0, atol=1e-6)
    assert c.x0[0, -1] == pytest.approx(0.05, rel=1e-8)
    assert drift.state_names[-1] == "p_rate_bias" and drift.nx == 4
    # in the innovations form the bias is forgotten over one estimation record: predictor pole 1 - 1/N
    lam = np.sort(np.abs(np.linalg.eigvals(drift.A - drift.K @ drift.C)))
    assert lam[-1] == pytest.approx(1 - 1 / est.N, abs=1e-12)


def test_level_coupling_is_fitted(gen):
    est, val = _record(gen, 7, force=True), _record(gen, 8, force=True, p0=-0.4)
    # the rate model with F's dependence on the states only (F = 40 p + C_F x): the coupling step
    # recovers the 40 exactly from noise-free data
    rate = IdentifiedModel(
        sys=statespace(A, B, np.vstack([C, C_F]), np.zeros((3, 1)), DT, input_names=["u"], output_names=["p", "v", "F"])
    )
    coupled = recipes.integrate(rate, ["p"], est, coupling=True)
    assert coupled.provenance["integrating"]["coupling"]["F"]["p"] == pytest.approx(K_SPRING, rel=1e-9)
    assert coupled.provenance["integrating"]["coupling"]["v"]["p"] == pytest.approx(0.0, abs=1e-9)
    np.testing.assert_allclose(metrics.compare(coupled, val).fit[0], 100.0, atol=1e-6)
    # identified: the rate model takes what its states can of F's level, the coupling the rest
    ident = subspace.n4sid(recipes.difference(est, ["p"]), 2, offset="none")
    f_plain = metrics.compare(recipes.integrate(ident, ["p"], est), val).fit[0, 2]
    f_coupled = metrics.compare(recipes.integrate(ident, ["p"], est, coupling=True), val).fit[0, 2]
    assert f_coupled > f_plain + 10


@pytest.mark.parametrize(
    "call, exc, match",
    [
        (lambda e, m: recipes.difference(e, ["q"]), DataError, "not an output"),
        (lambda e, m: recipes.difference(e, ["p", "p"]), OptionError, "twice"),
        (
            lambda e, m: recipes.difference(Experiment(u=np.ones((2, 1)), y=np.ones((2, 1)), dt=1.0), ["y1"]),
            DataError,
            "too short",
        ),
        (lambda e, m: recipes.integrate("model", ["p"], e), OptionError, "IdentifiedModel"),
        (lambda e, m: recipes.integrate(m, ["p"], e.replace(output_names=["a", "b"])), DataError, "channels"),
    ],
)
def test_tool_errors(gen, call, exc, match):
    e = _record(gen, 9, N=300)
    m = subspace.n4sid(recipes.difference(e, ["p"]), 2)
    with pytest.raises(exc, match=match):
        call(e, m)


@pytest.mark.parametrize(
    "kw, match",
    [
        ({"order": 0}, "order"),
        ({"order": True}, "order"),
        ({"orders": (4, 2)}, "orders"),
        ({"arx_orders": (0, 3)}, "arx_orders"),
        ({"drift": True}, "integrating"),
        ({"coupling": True}, "integrating"),
        ({"arx_criterion": "val"}, "arx_criterion"),
        ({"pem_iterations": 0}, "pem_iterations"),
        ({"weighting": "ssarx"}, "weighting"),
        ({"criterion": "mdl"}, "criterion"),
        ({"offset": "median"}, "offset"),
        ({"pem_focus": "both"}, "pem_focus"),
        ({"feedthrough": 1}, "feedthrough"),
        ({"integrating": "psi"}, "integrating"),
    ],
)
def test_recipe_errors(kw, match):
    with pytest.raises(OptionError, match=match):
        Recipe(**kw)


def test_recipe_table():
    # the five rig plants (and the bicycle seed system) have recipes; what they name exists; the
    # summary is JSON
    rigs = {"servo_cylinder", "rotary_vane", "swashplate_pump", "quarter_car", "vapor_compression"}
    assert set(RECIPES) == rigs | {"bicycle"}
    for name, r in RECIPES.items():
        plant = get_plant(name)
        assert set(r.integrating) <= set(plant.output_names), name
        assert r.reason, name
        assert json.loads(json.dumps(r.to_dict()))["integrating"] == list(r.integrating)
    assert recipes.recipe_for("load_emulator") is recipes.DEFAULT_RECIPE
    with pytest.raises(OptionError, match="registry name"):
        recipes.recipe_for(3)


def test_identify_runs_the_three_methods(gen):
    est, val = _record(gen, 10, N=1500), _record(gen, 11, N=800)
    r = Recipe(order=2, integrating=("p",), offset="none", arx_orders=(1, 4))
    res = recipes.identify(est, r, val=val, quick=True)
    for m in (res.arx, res.n4sid, res.pem):
        assert m.output_names == ("p", "v") and tuple(m.provenance["recipe"]["integrating"]) == ("p",)
        assert set(m.fit["validation"]) == {"p", "v"}
    # quick: the ARX grid stops at 3; noise-free data of an exact structure: every model fits
    assert res.arx_orders[0] <= 3 and res.n4sid.nx == 3
    assert min(res.n4sid.fit["validation"].values()) > 99.99
    with pytest.raises(OptionError, match="Recipe"):
        recipes.identify(est, {"order": 2})
