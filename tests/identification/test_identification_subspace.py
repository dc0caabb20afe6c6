"""sysid.subspace: exact recovery on noise-free data (property test), order selection and accuracy on
the noisy 2x2 benchmark, the noise model, experiments, stability enforcement, horizons, errors."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sysid import _lti, metrics, subspace
from sysid.data import Experiment, concat
from sysid.errors import DataError, IdentifiabilityWarning, IdentificationError, OptionError, StabilityWarning
from sysid.models import statespace


@settings(max_examples=15, deadline=None, derandomize=True)
@given(
    seed=st.integers(0, 2**31 - 1),
    n=st.integers(1, 6),
    nu=st.integers(1, 2),
    ny=st.integers(1, 2),
    weighting=st.sampled_from(subspace.WEIGHTINGS),
    feedthrough=st.booleans(),
)
def test_noise_free_systems_are_recovered(gen, seed, n, nu, ny, weighting, feedthrough):
    rng = np.random.default_rng(seed)
    A, B, C, D, poles = gen.random_system(n, nu, ny, rng, feedthrough=feedthrough)
    u = rng.standard_normal((1500, nu))
    y = gen.ref_simulate(A, B, C, D, u, rng.standard_normal(n))
    # offset="none": data around zero; sample means of a finite record with a transient are not
    # an operating point of the system and would add a spurious constant
    m = subspace.n4sid(Experiment(u=u, y=y, dt=0.1), n, weighting=weighting, feedthrough=feedthrough, offset="none")
    # acceptance: poles to 1e-8 and 100 % fit to 1e-6 (poles well separated and the similarity
    # well conditioned by construction, so rounding stays far below these)
    assert gen.pole_error(poles, m.poles) < 1e-8
    fit = np.array(list(m.fit["estimation"].values()))
    assert np.all(np.abs(fit - 100.0) < 1e-6)
    if feedthrough:
        np.testing.assert_allclose(m.D, D, atol=1e-8)


@pytest.mark.parametrize("weighting", subspace.WEIGHTINGS)
def test_noise_free_order_selection(gen, weighting):
    rng = np.random.default_rng(42)
    A, B, C, D, poles = gen.random_system(4, 1, 2, rng)
    u = rng.standard_normal((2000, 1))
    y = gen.ref_simulate(A, B, C, D, u)
    sel = subspace.select_order(Experiment(u=u, y=y, dt=1.0), weighting=weighting, offset="none")
    # the floor on the prediction-error variance (1e-16 of the output variance) makes every
    # order >= 4 equally exact, and BIC's penalty then picks the smallest
    assert sel.chosen == 4
    sv = sel.singular_values
    assert sv[3] / sv[4] > 1e6  # exact data: singular values beyond the order are rounding


def test_noisy_benchmark_order_and_fit(gen):
    """Acceptance: 2x2, n = 6, SNR 20 dB, N = 20000: the true order in >= 9 of 10 seeds and a
    validation fit within 0.5 % of the noise ceiling (the true model's simulation fit on the same
    validation data). The systems are those of ``noisy_case`` (every mode above the detection
    limit at this SNR and N; see its docstring). Measured: the true order in 10 of 10 seeds (and
    in 20 of 20 for all three weightings), fits 0.001-0.008 points below the ceiling."""
    right = 0
    for seed in range(10):
        case = gen.noisy_case(seed)
        m = subspace.n4sid(case.est, "auto")
        right += m.nx == 6
        true = statespace(case.A, case.B, case.C, case.D, 0.01)
        ceiling = metrics.compare(true, case.val).fit[0]
        got = metrics.compare(m, case.val).fit[0]
        # the ceiling is about 90 % (noise at 10 % RMS); a consistent estimate at N = 20000
        # loses less than 0.5 points on each output
        assert np.all(got > ceiling - 0.5), (seed, got, ceiling)
        sel = m.provenance["order_selection"]
        assert sel["chosen"] == m.nx and len(sel["bic"]) == len(sel["orders"])
    assert right >= 9


def test_noise_model_of_an_innovations_system(gen):
    rng = np.random.default_rng(7)
    A, B, C, D, _ = gen.random_system(3, 1, 2, rng)
    K = 0.3 * rng.standard_normal((3, 2))
    while np.max(np.abs(np.linalg.eigvals(A - K @ C))) > 0.9:
        K *= 0.7
    lam = np.array([[0.04, 0.01], [0.01, 0.02]])
    L = np.linalg.cholesky(lam)
    data = []
    for _ in range(2):
        u = rng.standard_normal((20000, 1))
        e = rng.standard_normal((20000, 2)) @ L.T
        data.append(Experiment(u=u, y=gen.ref_simulate(A, B, C, D, u, K=K, e=e), dt=1.0))
    m = subspace.n4sid(data[0], 3)
    # innovations covariance: a sample covariance over 20000 samples (~1 % error) and the model's
    # estimation error; 10 %
    np.testing.assert_allclose(m.noise_cov, lam, rtol=0.1, atol=0.002)
    # the predictor is as good as the true one on fresh data: one-step errors within 2 % in variance
    from sysid.models import IdentifiedModel

    true = IdentifiedModel(sys=statespace(A, B, C, D, 1.0, input_names=["u1"], output_names=["y1", "y2"]), K=K)
    ev = [metrics.resid(mm, data[1]).e[0] for mm in (m, true)]
    ratio = ev[0].var(axis=0) / ev[1].var(axis=0)
    assert np.all(ratio < 1.02)


def test_several_experiments_are_stacked_not_joined(gen):
    rng = np.random.default_rng(8)
    A, B, C, D, poles = gen.random_system(3, 1, 1, rng)
    parts = []
    for _ in range(3):
        u = rng.standard_normal((400, 1))
        parts.append(Experiment(u=u, y=gen.ref_simulate(A, B, C, D, u, rng.standard_normal(3)), dt=1.0))
    m = subspace.n4sid(parts, 3, offset="none")
    assert gen.pole_error(poles, m.poles) < 1e-8
    assert len(m.provenance["x0_per_experiment"]) == 3
    assert m.provenance["subspace"]["hankel_rows"] == 3 * (400 - m.provenance["subspace"]["window"] + 1)
    # the joined record has jumps at the seams that no order-3 model explains
    joined = subspace.n4sid(concat(parts), 3, offset="none")
    assert gen.pole_error(poles, joined.poles) > 1e-6


def test_stability_enforcement(gen):
    rng = np.random.default_rng(9)
    A = np.array([[1.03, 0.2], [0.0, 0.6]])
    B = np.array([[1.0], [1.0]])
    C = np.array([[1.0, 0.5]])
    D = np.zeros((1, 1))
    u = rng.standard_normal((150, 1))
    exp = Experiment(u=u, y=gen.ref_simulate(A, B, C, D, u), dt=1.0)
    with pytest.warns(StabilityWarning, match="unstable"):
        m = subspace.n4sid(exp, 2, offset="none")
    # unstable data: the unconstrained estimate finds the unstable pole
    assert gen.pole_error(np.linalg.eigvals(A), m.poles) < 1e-6
    assert m.provenance["stable"] is False
    with warnings.catch_warnings():
        warnings.simplefilter("error", StabilityWarning)
        ms = subspace.n4sid(exp, 2, offset="none", stable=True)
    assert ms.is_stable() and ms.provenance["stable"] is True
    # ARX has no stable=True: its warning names what an ARX user can do instead
    from sysid import arx

    with pytest.warns(StabilityWarning) as rec:
        arx.arx(exp, 2, 2, 0, offset="none")
    msg = str(rec[0].message)
    assert "method='iv4'" in msg and "stable=True" not in msg, msg


def test_stability_enforcement_mirrors_an_integrator_just_outside(gen):
    # an integrating mode identified with a pole a hair outside the unit circle (a quarter car's
    # creep mode came out at 1.000002): stable=True mirrors it inside and leaves the others
    rng = np.random.default_rng(10)
    A = np.diag([1.0 + 2e-6, 0.6]) + np.array([[0.0, 0.0], [0.3, 0.0]])
    B = np.array([[0.01], [1.0]])
    C = np.array([[1.0, 0.0], [0.2, 1.0]])
    u = rng.standard_normal((2000, 1))
    exp = Experiment(u=u, y=gen.ref_simulate(A, B, C, np.zeros((2, 1)), u), dt=1.0)
    with pytest.warns(StabilityWarning):
        free = subspace.n4sid(exp, 2, offset="none")
    ms = subspace.n4sid(exp, 2, offset="none", stable=True)
    p_free, p_st = np.sort(np.abs(free.poles)), np.sort(np.abs(ms.poles))
    # z -> 1 / conj(z): 1.000002 -> 0.999998 (inside MIRROR_RADIUS = 1 - 1e-6, so not clipped)
    assert p_free[-1] > 1.0 and p_st[-1] == pytest.approx(1.0 / p_free[-1], abs=1e-12)
    assert p_st[0] == pytest.approx(p_free[0], abs=1e-9)  # the 0.6 pole is not touched
    # the mirrored integrator still explains the data (B, D re-estimated for the new A): over the
    # 2000 samples the mode's growth 1.000002^t against the decay 0.999998^t differs by at most
    # (1.000002 / 0.999998)^2000 - 1 = 0.8 %, so the fit stays above 99 %
    assert min(ms.fit["estimation"].values()) > 99.0


def test_horizons_and_order_selection_record(gen):
    case = gen.noisy_case(0, N=3000)
    m = subspace.n4sid(case.est, 6, horizon=(8, 7), weighting="cva")
    assert m.provenance["subspace"]["horizon"] == (8, 7) and m.method == "cva"
    m2 = subspace.cva(case.est, 6, horizon=9)
    assert m2.provenance["subspace"]["horizon"] == (9, 9)
    sel = subspace.select_order(case.est, orders=[2, 4, 6, 8], val=case.val, criterion="val")
    assert sel.orders == (2, 4, 6, 8) and sel.val_fit.shape == (4, 2)
    assert sel.chosen == sel.orders[int(np.argmax(sel.val_fit.mean(axis=1)))]
    assert sel.gap.shape == (4,) and sel.gap_order in sel.orders
    d = sel.to_dict()
    assert d["criterion"] == "val" and d["weighting"] == "moesp"
    # CVA singular values are canonical correlations, in [0, 1]
    cv = subspace.select_order(case.est, orders=[2, 4], weighting="cva")
    assert np.all(cv.singular_values <= 1 + 1e-9) and np.all(cv.singular_values >= 0)
    mg = subspace.moesp(case.est, criterion="gap", orders=range(1, 9))
    assert mg.nx == mg.provenance["order_selection"]["gap_order"]


def test_validation_fit_is_stored_and_matches_compare(gen):
    case = gen.noisy_case(1, N=4000)
    raw_est = case.est.replace(u=case.est.u + 1.0, y=case.est.y - 3.0)
    raw_val = case.val.replace(u=case.val.u + 1.0, y=case.val.y - 3.0)
    m = subspace.n4sid(raw_est, 6, val=raw_val)
    c = metrics.compare(m, raw_val)
    np.testing.assert_allclose(list(m.fit["validation"].values()), c.fit[0], rtol=1e-12)
    # the operating point is stored: the raw validation data need no centring
    assert np.all(c.fit[0] > 85)


@pytest.mark.parametrize(
    "kwargs, exc, match",
    [
        ({"order": 40}, IdentificationError, "too large"),
        ({"order": 0}, OptionError, "order"),
        ({"order": "best"}, OptionError, "order"),
        ({"weighting": "pca"}, OptionError, "weighting"),
        ({"criterion": "val"}, OptionError, "validation"),
        ({"criterion": "mdl"}, OptionError, "criterion"),
        ({"order": 4, "horizon": (3, 2)}, OptionError, "future horizon"),
        ({"order": 2, "horizon": "x"}, OptionError, "horizon"),
        ({"feedthrough": 1}, OptionError, "feedthrough"),
        ({"orders": []}, OptionError, "orders"),
        ({"orders": [1, -2]}, OptionError, r"orders\[1\]=-2"),
        ({"order": 2, "orders": [1, 2, 3]}, OptionError, "candidates for order='auto'; with order=2 leave it out"),
    ],
)
def test_n4sid_option_errors(kwargs, exc, match):
    rng = np.random.default_rng(0)
    exp = Experiment(u=rng.standard_normal((120, 1)), y=rng.standard_normal((120, 1)), dt=1.0)
    order = kwargs.pop("order", "auto")
    with pytest.raises(exc, match=match):
        subspace.n4sid(exp, order, **kwargs)


@pytest.mark.parametrize(
    "data, exc, match",
    [
        (Experiment(u=np.ones(200), y=np.sin(np.arange(200.0)), dt=1.0), IdentificationError, "constant"),
        (
            [
                Experiment(u=np.sin(np.arange(200.0)), y=np.cos(np.arange(200.0)), dt=1.0),
                Experiment(u=np.sin(np.arange(200.0)), y=np.cos(np.arange(200.0)), dt=1.0, input_names=["v"]),
            ],
            DataError,
            "channels",
        ),
        (np.zeros((10, 2)), DataError, "Experiment"),
    ],
)
def test_n4sid_data_errors(data, exc, match):
    with pytest.raises(exc, match=match):
        subspace.n4sid(data, 2)


def test_estimation_fit_is_the_compare_fit(gen):
    case = gen.noisy_case(2, N=3000)
    m = subspace.n4sid(case.est, 6)
    c = metrics.compare(m, case.est)
    np.testing.assert_allclose(list(m.fit["estimation"].values()), c.fit[0], rtol=1e-10)
    np.testing.assert_allclose(m.x0, c.x0[0], rtol=1e-8, atol=1e-10)
    # the engine's simulation against the reference loop, through the stored model
    y = gen.ref_simulate(m.A, m.B, m.C, m.D, case.est.u - m.u0, m.x0) + m.y0
    np.testing.assert_allclose(c.yhat[0], y, atol=1e-10 * np.abs(y).max())
    assert _lti.spectral_radius(m.A) < 1


def test_results_are_deterministic(gen):
    case = gen.noisy_case(4, N=3000)
    a = subspace.n4sid(case.est, "auto")
    b = subspace.n4sid(case.est, "auto")
    assert np.array_equal(a.A, b.A) and np.array_equal(a.K, b.K) and np.array_equal(a.x0, b.x0)
    assert a.fit == b.fit


def test_validation_data_with_other_channels_are_refused(gen):
    case = gen.noisy_case(5, N=1000)
    other = case.val.replace(output_names=["a", "b"])
    for kwargs in ({"criterion": "val"}, {"criterion": "bic"}):
        with pytest.raises(DataError, match="validation record 0 has channels"):
            subspace.n4sid(case.est, "auto", val=other, **kwargs)
    from sysid import arx

    with pytest.raises(DataError, match="validation record 0 has channels"):
        arx.arxstruc(case.est, other, na=[1], nb=[1])


def test_an_order_search_that_picks_its_largest_candidate_warns(gen):
    """A sixth-order system searched over 1..3 picks 3, the edge: the criterion is still falling there."""
    rng = np.random.default_rng(4)
    A, B, C, D, _ = gen.random_system(6, 1, 1, rng)
    u = rng.standard_normal((2000, 1))
    y = gen.ref_simulate(A, B, C, D, u) + 1e-3 * rng.standard_normal((2000, 1))
    exp = Experiment(u=u, y=y, dt=1.0)
    with pytest.warns(IdentifiabilityWarning, match="picked its largest candidate, nx=3 \\(orders 1..3, by bic\\)"):
        m = subspace.n4sid(exp, "auto", orders=[1, 2, 3])
    assert m.nx == 3 and "largest candidate" in m.provenance["subspace"]["note"]
    with warnings.catch_warnings():
        warnings.simplefilter("error", IdentifiabilityWarning)
        m = subspace.n4sid(exp, "auto", orders=list(range(1, 11)))  # an inner choice: no warning
    assert m.nx < 10
