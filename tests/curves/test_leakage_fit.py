"""Leakage fits on synthetic locked-rotor data: curve accuracy, coverage, constraints, model selection."""

from __future__ import annotations

import numpy as np
import pytest

from sysid.curves import (
    LaminarLeakage,
    OrificeLeakage,
    PolynomialLeakage,
    fit_friction,
    fit_leakage,
    select_model,
)
from sysid.errors import DataError, DimensionError, IdentificationError, OptionError, SolverError

P_GRID = np.linspace(-9.8e6, 9.8e6, 2001)


def _curve_error(fit, truth) -> float:
    """Largest deviation of the fitted curve from the truth over the measured range, / range of Q."""
    return float(np.max(np.abs(fit.model(P_GRID) - truth(P_GRID))) / np.ptp(truth(P_GRID)))


@pytest.mark.parametrize("degree", [3, 5, 7])
def test_odd_polynomial_within_2_percent_of_range(leakage_points, leakage_true, degree):
    p, q = leakage_points(seed=1)
    fit = fit_leakage(p, q, degree=degree)
    # acceptance (issue 6): the fitted curve within 2 % of the flow range; with 1 % flow noise on
    # 41 points the curve's std is ~0.3 % of range for degree 3, ~0.6 % for degree 7
    assert _curve_error(fit, leakage_true) < 0.02
    assert fit.free == tuple(f"q{k}" for k in range(1, degree + 1, 2))
    assert fit.method == "ls"


def test_general_degree_6_as_in_the_paper(leakage_points, leakage_true):
    p, q = leakage_points(seed=2)
    fit = fit_leakage(p, q, degree=6, odd=False)
    assert fit.free == ("q1", "q2", "q3", "q4", "q5", "q6")
    assert _curve_error(fit, leakage_true) < 0.02  # as above; 6 coefficients on 41 points


def test_coefficients_and_coverage(leakage_points, leakage_true):
    # the 95 % t intervals of a linear least-squares fit are exact under Gaussian noise; pressure
    # noise (10 kPa) adds a small errors-in-variables term. Acceptance: >= 90 of 100 cover the truth.
    hits = {"q1": 0, "q3": 0}
    for seed in range(100):
        p, q = leakage_points(seed=seed)
        fit = fit_leakage(p, q)
        for k in hits:
            lo, hi = fit.ci95[k]
            hits[k] += lo <= leakage_true.params[k] <= hi
    assert min(hits.values()) >= 90, hits


def test_laminar_and_orifice_recover_their_own_laws():
    p = np.linspace(-1e7, 1e7, 21)
    lam = fit_leakage(p, LaminarLeakage(3e-12)(p), model="laminar")
    ori = fit_leakage(p, OrificeLeakage(4e-9)(p), model="orifice")
    # noise-free data of a one-parameter law: recovered to rounding
    assert lam.params["q1"] == pytest.approx(3e-12, rel=1e-12)
    assert ori.params["K_or"] == pytest.approx(4e-9, rel=1e-12)
    assert isinstance(ori.model, OrificeLeakage) and isinstance(lam.model, LaminarLeakage)


def test_monotone_constraint_active(leakage_points):
    # a curve that dips (negative slope near p=0) cannot be fitted monotone without an active constraint
    truth = PolynomialLeakage((1, 3), (-2e-13, 1e-26))
    p, q = leakage_points(seed=3, curve=truth)
    free = fit_leakage(p, q)
    mono = fit_leakage(p, q, monotone=True)
    assert free.model.derivative(0.0) < 0
    assert mono.method == "cvxpy/CLARABEL"
    # dQ/dp >= 0 on the whole range, up to the solver's feasibility tolerance (1e-8 relative)
    slope = mono.model.derivative(np.linspace(0, 9.8e6, 500))
    assert np.all(slope >= -1e-8 * np.max(np.abs(slope)))
    assert mono.info["active_constraints"] == 1
    # an active constraint removes one direction: one dof back, and a singular covariance
    assert mono.dof == free.dof + 1
    assert np.linalg.matrix_rank(mono.covariance, tol=1e-12 * np.max(np.abs(mono.covariance))) == 1


def test_monotone_inactive_equals_least_squares(leakage_points):
    p, q = leakage_points(seed=4)
    ls, qp = fit_leakage(p, q), fit_leakage(p, q, monotone=True)
    assert qp.info["active_constraints"] == 0
    # the QP solution equals the LS one to the interior-point solver's tolerance (~1e-8 relative)
    for k in ls.free:
        assert qp.params[k] == pytest.approx(ls.params[k], rel=1e-6)
        assert qp.std[k] == pytest.approx(ls.std[k], rel=1e-5)


def test_coefficient_bound(leakage_points):
    p, q = leakage_points(seed=5)
    fit = fit_leakage(p, q, bounds={"q3": (None, 1e-27)})
    assert fit.params["q3"] == pytest.approx(1e-27, rel=1e-6)  # active at the bound, to solver tolerance
    assert fit.std["q3"] == pytest.approx(0.0, abs=1e-6 * 1e-27)


def test_infeasible_constraints_raise_solver_error(leakage_points):
    p, q = leakage_points(seed=6)
    with pytest.raises(SolverError, match="infeasible"):
        fit_leakage(p, q, model="laminar", monotone=True, bounds={"q1": (None, -1e-13)})


def test_bootstrap_for_leakage(leakage_points):
    p, q = leakage_points(seed=7)
    ls = fit_leakage(p, q)
    bs = fit_leakage(p, q, ci="bootstrap", n_boot=300, seed=1)
    for k in ls.free:
        # 300 replicates: bootstrap std within ~20 % of the exact one (sampling error ~4 % plus the
        # residual bootstrap's sqrt(n/dof) inflation approximation)
        assert bs.std[k] == pytest.approx(ls.std[k], rel=0.2)


@pytest.mark.parametrize("criterion", ["bic", "aic", "cv"])
def test_selection_picks_degree_3(leakage_points, criterion):
    p, q = leakage_points(seed=8)
    cands = {f"deg {d}": (lambda x, y, d=d: fit_leakage(x, y, degree=d)) for d in (1, 3, 5, 7)}
    sel = select_model(p, q, cands, criterion=criterion, folds=5, seed=0)
    # degree 1 misses the 20 % cubic share by far more than the noise; degrees 5 and 7 add
    # parameters that the data do not need
    assert sel.best == "deg 3", dict(sel.scores)
    assert set(sel.scores) == set(cands)


def test_selection_between_friction_models(friction_points):
    w, m = friction_points(seed=9)
    sel = select_model(
        w,
        m,
        {
            "coulomb-viscous": lambda x, y: fit_friction(x, y, model="coulomb-viscous"),
            "stribeck": lambda x, y: fit_friction(x, y),
        },
        criterion="cv",
    )
    assert sel.best == "stribeck"


P10 = np.linspace(-1e7, 1e7, 10)


@pytest.mark.parametrize(
    "args, kwargs, exc, match",
    [
        ((P10[:3], P10[:3] * 1e-12), {"degree": 5}, IdentificationError, "3 points are too few"),
        (
            (np.repeat([-1e7, 1e7], 5), np.zeros(10)),
            {"degree": 3},
            IdentificationError,
            "1 distinct non-zero",
        ),
        ((P10, P10[:-1]), {}, DimensionError, "10 points but flow has 9"),
        ((P10, P10), {"degree": 4}, OptionError, "odd degree"),
        ((P10, P10), {"degree": 9, "odd": False}, OptionError, "from 1 to 7"),
        ((P10, P10), {"model": "turbulent"}, OptionError, "unknown leakage model"),
        ((P10, P10), {"model": "laminar", "degree": 5}, OptionError, "polynomial law only"),
        ((P10, P10), {"bounds": {"q2": (0, 1)}}, OptionError, "not a coefficient"),
        ((P10, P10), {"bounds": {"q1": (1, 0)}}, OptionError, "above upper"),
        ((P10, P10), {"n_grid": 1}, OptionError, "n_grid=1"),
        # a bare string was split into two one-letter units ('P', 'a'); truthy strings switched options on
        ((P10, P10), {"units": "Pa"}, OptionError, "pair of strings"),
        ((P10, P10), {"odd": "no"}, OptionError, "odd='no' must be True or False"),
        ((P10, P10), {"monotone": "yes"}, OptionError, "monotone='yes'"),
        ((P10, P10), {"ci": "bootstrap", "seed": -1}, OptionError, "seed=-1"),
        ((P10, P10), {"bounds": {"q1": 0.0}}, OptionError, r"\(lo, hi\) pairs"),
        ((P10, P10), {"model": "turbulent", "degree": 5}, OptionError, "unknown leakage model"),
        ((P10 + 0j, P10), {}, DataError, "pressure is complex"),
    ],
)
def test_bad_input(args, kwargs, exc, match):
    with pytest.raises(exc, match=match):
        fit_leakage(*args, **kwargs)


def test_selection_bad_input(leakage_points):
    p, q = leakage_points(seed=0)
    with pytest.raises(OptionError, match="at least one candidate"):
        select_model(p, q, {})
    with pytest.raises(OptionError, match="criterion"):
        select_model(p, q, {"a": lambda x, y: fit_leakage(x, y)}, criterion="r2")
    with pytest.raises(OptionError, match="folds=1"):
        select_model(p, q, {"a": lambda x, y: fit_leakage(x, y)}, criterion="cv", folds=1)
    with pytest.raises(IdentificationError, match="fewer folds"):
        select_model(p[:5], q[:5], {"a": lambda x, y: fit_leakage(x, y)}, criterion="cv", folds=2)


def test_confidence_band_refuses_a_level_outside_0_1(leakage_points):
    p, q = leakage_points(seed=0)
    fit = fit_leakage(p, q)
    for level in (2.0, 0.0, True):
        with pytest.raises(OptionError, match="confidence level in"):
            fit.confidence_band(p, level=level)
    with pytest.raises(DataError, match="non-finite"):
        fit.confidence_band([np.nan])
