"""Friction fits on synthetic rig data: recovery, interval coverage, robust loss, bootstrap, bad input."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from sysid.curves import AsymmetricStribeck, CoulombViscous, fit_friction
from sysid.errors import DimensionError, IdentifiabilityWarning, IdentificationError, OptionError


def _rel_err(fit, truth):
    return {k: abs(fit.params[k] / truth.params[k] - 1.0) for k in fit.free}


def test_stribeck_recovered_within_5_percent(friction_points, stribeck_true):
    w, m = friction_points(seed=1)
    fit = fit_friction(w, m)
    # acceptance (issue 6): every Stribeck parameter within 5 %; the intervals are far narrower
    # (M_off, the smallest, has std ~0.04 N m = 1.3 %), so 5 % is a > 3 sigma margin
    assert max(_rel_err(fit, stribeck_true).values()) < 0.05
    assert fit.free == ("M_off", "f_V", "M_C", "M_H", "c_H")
    assert fit.params["delta"] == 1.0 and "delta" not in fit.std
    # the residual rms estimates the torque noise (0.5 N m) to within sampling error (n=200: ~5 %)
    assert fit.sigma == pytest.approx(0.5, rel=0.15)
    assert fit.dof == w.size - 5 and fit.n == w.size


def test_stribeck_with_free_exponent(friction_points, stribeck_true):
    w, m = friction_points(seed=2)
    fit = fit_friction(w, m, delta="free")
    assert "delta" in fit.free
    # delta correlates with M_H and c_H, which widens their intervals; 5 % still holds here
    assert max(_rel_err(fit, stribeck_true).values()) < 0.05
    # and every error is within 4 of its standard deviations (a miss has probability ~6e-5 per parameter)
    for k in fit.free:
        assert abs(fit.params[k] - stribeck_true.params[k]) < 4 * fit.std[k]


def test_asymmetric_recovered(friction_points):
    truth = AsymmetricStribeck(40.0, 63.0, 40.0, 0.15, 45.0, 57.0, 30.0, 0.2)
    w, m = friction_points(seed=3, curve=truth)
    fit = fit_friction(w, m, model="asymmetric")
    # each direction has half the points of the symmetric test, so sigmas are ~1.4x larger: still < 5 %
    assert max(_rel_err(fit, truth).values()) < 0.05


def test_coverage_of_95_percent_intervals(friction_points, stribeck_true):
    # acceptance: the 95 % intervals cover the truth in at least 90 of 100 seeded repetitions for
    # every parameter (the nominal rate gives 95 +- 2.2; 90 is 2.3 binomial sigmas below it)
    hits = dict.fromkeys(("M_off", "f_V", "M_C", "M_H", "c_H"), 0)
    for seed in range(100, 200):
        w, m = friction_points(seed=seed)
        fit = fit_friction(w, m, n_starts=1)
        for k in hits:
            lo, hi = fit.ci95[k]
            hits[k] += lo <= stribeck_true.params[k] <= hi
    assert min(hits.values()) >= 90, hits


def test_multistart_finds_global_minimum_from_bad_guesses(friction_points, stribeck_true):
    # one start or three: the variable-projection grid puts the first start in the right basin
    w, m = friction_points(seed=4)
    one = fit_friction(w, m, n_starts=1)
    three = fit_friction(w, m, n_starts=3)
    assert three.info["cost"] <= one.info["cost"] * (1 + 1e-9)
    np.testing.assert_allclose(
        [one.params[k] for k in one.free], [three.params[k] for k in three.free], rtol=1e-6
    )  # the same optimum, to the optimiser's tolerance


def test_robust_loss_resists_outliers(friction_points, stribeck_true):
    w, m = friction_points(seed=5)
    m = m.copy()
    rng = np.random.default_rng(5)
    bad = rng.choice(w.size, 10, replace=False)  # 5 % gross errors of +-30 N m (a stuck sample)
    m[bad] += rng.choice([-30.0, 30.0], bad.size)
    plain = fit_friction(w, m)
    robust = fit_friction(w, m, loss="soft_l1")
    assert robust.method == "nls/soft_l1"
    err_plain = max(_rel_err(plain, stribeck_true).values())
    err_robust = max(_rel_err(robust, stribeck_true).values())
    # the outliers pull least squares off by > 5 %; the robust loss stays within the 5 % target
    assert err_plain > 0.05 and err_robust < 0.05
    # the sandwich standard deviations are honest: every error is within 4 of them
    for k in robust.free:
        assert abs(robust.params[k] - stribeck_true.params[k]) < 4 * robust.std[k]


def test_bootstrap_intervals_agree_with_jacobian_and_are_deterministic(friction_points):
    w, m = friction_points(seed=6)
    jac = fit_friction(w, m)
    b1 = fit_friction(w, m, ci="bootstrap", n_boot=200, seed=11)
    b2 = fit_friction(w, m, ci="bootstrap", n_boot=200, seed=11)
    assert b1.ci_method == "bootstrap" and b1.info["n_boot"] == 200
    assert dict(b1.ci95) == dict(b2.ci95)  # same seed, same resamples
    for k in jac.free:
        # with 200 replicates a bootstrap std has ~5 % sampling error; the Jacobian and bootstrap
        # stds of this nearly linear problem agree within 25 %
        assert b1.std[k] == pytest.approx(jac.std[k], rel=0.25)
    b3 = fit_friction(w, m, ci="bootstrap", n_boot=200, seed=12)
    assert dict(b3.ci95) != dict(b1.ci95)


def test_coulomb_viscous_is_exact_on_noise_free_data():
    truth = CoulombViscous(M_off=-2.0, f_V=35.0, M_C=12.0, units=("m/s", "N"))
    w = np.concatenate([-np.linspace(0.05, 1, 8), np.linspace(0.05, 1, 8)])
    fit = fit_friction(w, truth(w), model="coulomb-viscous", units=("m/s", "N"))
    np.testing.assert_allclose([fit.params[k] for k in truth.param_names], truth.vector, rtol=1e-9)
    assert fit.model.units == ("m/s", "N")


def test_one_sided_data_with_fixed_offset(friction_points, stribeck_true):
    w, m = friction_points(seed=7)
    pos = w > 0
    fit = fit_friction(w[pos], m[pos] - stribeck_true.M_off, fixed={"M_off": 0.0})
    assert "M_off" not in fit.free and fit.params["M_off"] == 0.0
    assert fit.params["M_C"] == pytest.approx(60.0, rel=0.05)


def test_bounds_are_respected(friction_points):
    w, m = friction_points(seed=8)
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        fit = fit_friction(w, m, bounds={"c_H": (0.2, 1.0)})
    assert 0.2 <= fit.params["c_H"] <= 1.0
    # the truth 0.15 is outside, so the estimate sits on the bound and the fit says so
    assert fit.info["at_bound"] == ("c_H",)
    assert any(issubclass(r.category, IdentifiabilityWarning) for r in rec)


def test_same_arguments_same_result(friction_points):
    w, m = friction_points(seed=9)
    a, b = fit_friction(w, m, delta="free"), fit_friction(w, m, delta="free")
    assert dict(a.params) == dict(b.params)
    np.testing.assert_array_equal(a.covariance, b.covariance)


W8 = np.array([-2.0, -1.0, -0.5, -0.1, 0.1, 0.5, 1.0, 2.0])
POS = np.linspace(0.1, 2.0, 12)  # one direction only


@pytest.mark.parametrize(
    "args, kwargs, exc, match",
    [
        ((W8[:4], W8[:4] * 10), {}, IdentificationError, "4 points are too few for the stribeck model"),
        ((np.repeat(W8[[0, 2, 5, 7]], 5), np.zeros(20)), {}, IdentificationError, "4 distinct velocities"),
        ((POS, POS * 10), {"model": "asymmetric"}, IdentificationError, "no negative velocities"),
        (
            (POS, POS * 10),
            {"model": "asymmetric-coulomb-viscous"},
            IdentificationError,
            "no negative velocities",
        ),
        ((POS, POS * 10), {}, IdentificationError, "one sign only cannot separate M_off"),
        ((np.append(W8, 0.0), np.append(W8, 0.0)), {}, IdentificationError, "velocity exactly 0"),
        ((W8, W8[:-1]), {}, DimensionError, "8 points but torque has 7"),
        ((W8, np.where(W8 > 0, np.nan, 1.0)), {}, Exception, "non-finite"),
        ((W8, W8), {"model": "dahl"}, OptionError, "unknown friction model"),
        ((W8, W8), {"loss": "l1"}, OptionError, "unknown loss"),
        ((W8, W8), {"delta": 2.0, "model": "coulomb-viscous"}, OptionError, "Stribeck models only"),
        ((W8, W8), {"fixed": {"M_x": 1.0}}, OptionError, "unknown parameter 'M_x'"),
        ((W8, W8), {"bounds": {"c_H": (1.0, 0.5)}}, OptionError, "lower bound must be below"),
        ((W8, W8), {"bounds": {"delta": (0.5, 2.0)}}, OptionError, "delta is held fixed"),
        ((W8, W8), {"ci": "bootstrap", "n_boot": 10}, OptionError, "n_boot=10"),
        ((W8, W8), {"n_starts": 0}, OptionError, "n_starts=0"),
    ],
)
def test_bad_input(args, kwargs, exc, match):
    with pytest.raises(exc, match=match):
        fit_friction(*args, **kwargs)
