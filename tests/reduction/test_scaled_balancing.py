"""Balanced reduction and comparison in the channels' typical scales (``input_scales``, ``output_scales``).

Hankel singular values depend on the units of the inputs and outputs. Balanced in physical units, the
vapour-compression cycle's pressures (Pa) outweigh its temperatures (K) by ten orders of magnitude,
and a 6-state balanced truncation errs 70 % of the range on the evaporator air temperature after a
condenser-fan step (43 % after a compressor step). Balanced in the plant's typical scales, its worst
step error over every input and output is 14.5 % (1.4 % after a compressor step).
"""

from __future__ import annotations

import control
import numpy as np
import pytest
import scipy.linalg

from plants import get_plant
from reduction import balanced_reduction, compare
from reduction.plants import reduce_plant
from sysid.cli import main
from sysid.errors import DimensionError, OptionError


def scaled(sys, us, ys):
    """``diag(1/ys) G diag(us)`` by hand (not the library's own scaling, which is under test)."""
    A, B, C, D = (np.asarray(m, dtype=float) for m in (sys.A, sys.B, sys.C, sys.D))
    return control.ss(A, B * us[None, :], C / ys[:, None], D * us[None, :] / ys[:, None], sys.dt)


def gramian_hsv(sys):
    """Hankel singular values from scipy's Lyapunov solvers: ``sqrt(eig(P Q))``."""
    A, B, C = (np.asarray(m, dtype=float) for m in (sys.A, sys.B, sys.C))
    if sys.dt:
        lyap = scipy.linalg.solve_discrete_lyapunov
        P, Q = lyap(A, B @ B.T), lyap(A.T, C.T @ C)
    else:
        lyap = scipy.linalg.solve_continuous_lyapunov
        P, Q = lyap(A, -B @ B.T), lyap(A.T, -C.T @ C)
    return np.sort(np.sqrt(np.abs(np.linalg.eigvals(P @ Q))))[::-1]


@pytest.mark.parametrize("discrete", [False, True])
@pytest.mark.parametrize("method", ["truncate", "residualize"])
def test_scaled_balancing_is_balancing_of_the_weighted_model(mk, discrete, method):
    sys = mk.random_stable(3, 7, m=2, p=3, discrete=discrete)
    us, ys = np.array([1e-3, 20.0]), np.array([5.0, 1e4, 0.2])
    red = balanced_reduction(sys, 3, method=method, input_scales=us, output_scales=ys)
    ref = balanced_reduction(scaled(sys, us, ys), 3, method=method)
    # the Hankel singular values and the bound are the weighted model's (gramians by scipy)
    hsv = gramian_hsv(scaled(sys, us, ys))
    np.testing.assert_allclose(red.hsv, hsv, rtol=1e-7)
    assert red.error_bound == pytest.approx(2.0 * hsv[3:].sum(), rel=1e-7)
    # the reduced model is the weighted one's, back in the physical units
    back = scaled(ref.sys, 1 / us, 1 / ys)
    for a, b in zip((red.sys.A, red.sys.B, red.sys.C, red.sys.D), (back.A, back.B, back.C, back.D), strict=True):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-12, atol=1e-14 * np.max(np.abs(b)))
    assert red.sys.dt == sys.dt and list(red.sys.output_labels) == list(sys.output_labels)
    # the bound holds for the weighted error, which is what it bounds
    cmp = compare(sys, red.sys, input_scales=us, output_scales=ys)
    assert cmp.hinf_error <= red.error_bound * (1 + 1e-8)
    # the lift maps (xi, u) to the full state in physical units: at steady state (residualize) it is exact
    if method == "residualize":
        A, B = np.asarray(sys.A), np.asarray(sys.B)
        Ar, Br = np.asarray(red.sys.A), np.asarray(red.sys.B)
        u = np.array([0.7, -0.3])
        M = np.eye(A.shape[0]) - A if discrete else -A
        Mr = np.eye(Ar.shape[0]) - Ar if discrete else -Ar
        x_full = np.linalg.solve(M, B @ u)
        xi = np.linalg.solve(Mr, Br @ u)
        np.testing.assert_allclose(np.asarray(red.lift) @ xi + np.asarray(red.lift_u) @ u, x_full,
                                   rtol=1e-8, atol=1e-10 * np.max(np.abs(x_full)))  # fmt: skip


def test_unit_scales_change_nothing(mk):
    sys = mk.random_stable(5, 6, m=2, p=2)
    a = balanced_reduction(sys, 3)
    b = balanced_reduction(sys, 3, input_scales=[1.0, 1.0], output_scales=[1.0, 1.0])
    np.testing.assert_allclose(np.asarray(b.sys.A), np.asarray(a.sys.A), rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(b.hsv, a.hsv, rtol=1e-13)


def test_compare_in_scales_is_the_comparison_of_the_weighted_models(mk):
    sys = mk.random_stable(8, 6, m=2, p=2)
    red = balanced_reduction(sys, 3)
    us, ys = np.array([0.1, 3.0]), np.array([2e3, 0.5])
    c = compare(sys, red.sys, input_scales=us, output_scales=ys)
    ref = compare(scaled(sys, us, ys), scaled(red.sys, us, ys))
    plain = compare(sys, red.sys)
    assert c.hinf_error == pytest.approx(ref.hinf_error, rel=1e-9) and c.bandwidth == pytest.approx(ref.bandwidth)
    np.testing.assert_allclose(c.rel_error, ref.rel_error, rtol=1e-9)
    # per-channel errors in % of the range and NRMSE do not depend on the scales (the PRBS mixes
    # the inputs in their scales, so only the steps are the same response)
    np.testing.assert_allclose(c.step_max_error_pct, plain.step_max_error_pct, rtol=1e-9)
    ins, outs = list(sys.input_labels), list(sys.output_labels)
    assert c.summary()["scales"] == {"inputs": dict(zip(ins, [0.1, 3.0], strict=True)),
                                     "outputs": dict(zip(outs, [2e3, 0.5], strict=True))}  # fmt: skip
    assert np.all(plain.input_scales == 1.0) and np.all(plain.output_scales == 1.0)


@pytest.mark.parametrize(
    "kw, err, match",
    [
        ({"input_scales": [1.0]}, DimensionError, "input_scales has 1 entries but the model has 2"),
        ({"output_scales": [1.0, 0.0]}, OptionError, "positive and finite"),
        ({"output_scales": [1.0, float("nan")]}, OptionError, "positive and finite"),
        ({"input_scales": "big"}, OptionError, "input_scales must be 2 positive numbers"),
    ],
)
def test_bad_scales_are_refused(mk, kw, err, match):
    sys = mk.random_stable(1, 4, m=2, p=2)
    with pytest.raises(err, match=match):
        balanced_reduction(sys, 2, **kw)
    red = balanced_reduction(sys, 2)
    with pytest.raises(err, match=match):
        compare(sys, red.sys, **kw)


def test_vcc_balanced_truncation_in_the_plants_scales():
    """The workbench's default for plants: 70 % worst step error balanced in physical units, 14.5 % scaled."""
    p = get_plant("vapor_compression")
    op = p.operating_point()
    j = p.input_names.index("N")
    k = p.output_names.index("T_air_e")
    errs = {}
    for scaled in (True, False):
        r = reduce_plant(p, method="bt", order=6, op=op, scaled=scaled)
        c = compare(r.full, r.sys, t_final=300.0, n_samples=301)
        errs[scaled] = 100.0 * np.abs(c.y_step[1:] - c.yr_step[1:]).max(axis=0) / np.ptp(c.y_step, axis=0)
    # measured (output x input, % of range): scaled, worst 14.5 % (T_air_e, condenser fan) and at
    # most 1.4 % after a compressor step; in physical units T_air_e errs 70 % (condenser fan) and
    # 43 % (compressor): the temperatures' few K weigh nothing beside the pressures' 1e5 Pa
    assert np.max(errs[True]) < 16.0 and np.all(errs[True][:, j] < 2.0), errs[True]
    assert np.max(errs[False]) > 60.0 and errs[False][k, j] > 40.0, errs[False]
    with pytest.raises(OptionError, match="scaled=False applies to bt and bt-dc"):
        reduce_plant(p, method="spa", split="SP6", op=op, scaled=False)


def test_reduce_cli_balances_and_compares_a_plant_in_its_scales(capsys, tmp_path):
    code = main(["reduce", "vapor_compression", "--method", "bt", "--order", "6", "-o", str(tmp_path / "bt.json")])
    out = capsys.readouterr().out
    assert code == 0
    assert "hankel singular values (inputs and outputs in the plant's typical scales)" in out
    assert "frequency domain with inputs and outputs in the plant's typical scales" in out
    row = next(ln for ln in out.splitlines() if ln.startswith("T_air_e"))
    assert float(row.split()[2]) < 16.0  # step max %, worst input (measured 14.5 %; 70 % unscaled)
