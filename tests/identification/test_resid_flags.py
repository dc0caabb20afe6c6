"""The pass/fail flags of ``metrics.resid`` at the documented 1 % level.

``ResidResult.white`` is ``whiteness_p >= 0.01`` and ``independent`` is ``independence_p >= 0.01``
(the 99 % confidence of MATLAB's ``resid`` plot). The other resid tests use records whose p-values
are far from any usual level (a true model: p > 0.1; a wrong one: p ~ 0), so a flag computed at 5 %
would pass them too. The records here are short white-noise residuals (a static model with D = 0,
so the prediction errors are the measured outputs), with seeds chosen so that one p-value lies
between 0.01 and 0.05: at the 1 % level the test passes, at 5 % it would fail.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.stats

from sysid import metrics
from sysid.data import Experiment
from sysid.models import IdentifiedModel, statespace

N, MAX_LAG = 100, 5


def _static_model():
    return IdentifiedModel(
        sys=statespace(
            np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), [[0.0]], 1.0, input_names=["u"], output_names=["y"]
        )
    )


def _resid(seed: int):
    rng = np.random.default_rng(seed)
    u, e = rng.standard_normal(N), rng.standard_normal(N)
    exp = Experiment(u=u, y=e, dt=1.0, input_names=["u"], output_names=["y"])
    return e, metrics.resid(_static_model(), exp, max_lag=MAX_LAG)


def test_white_flag_at_the_1_percent_level():
    e, res = _resid(52)
    # Ljung's portmanteau statistic, by numpy: N sum_{k=1..M} r_ee(k)^2 with biased, non-centred
    # covariances, chi-square with M degrees of freedom
    c = np.array([e[k:] @ e[: N - k] for k in range(MAX_LAG + 1)]) / N
    p = scipy.stats.chi2.sf(N * np.sum((c[1:] / c[0]) ** 2), MAX_LAG)
    # measured p = 0.0205: white at 1 %, not at 5 %
    assert res.whiteness_p[0] == pytest.approx(p, rel=1e-10)
    assert 0.01 < p < 0.05
    assert bool(res.white[0]) is True
    np.testing.assert_array_equal(res.white, res.whiteness_p >= 0.01)
    # the other test of this record is far from both levels (measured p = 0.85)
    assert res.independence_p[0, 0] > 0.5 and bool(res.independent[0, 0]) is True


def test_independent_flag_at_the_1_percent_level():
    _, res = _resid(70)
    p = float(res.independence_p[0, 0])
    # measured p = 0.0196 (chi-square with M + 1 = 6 dof): independent at 1 %, not at 5 %
    assert 0.01 < p < 0.05 and res.independence_dof[0, 0] == MAX_LAG + 1
    assert bool(res.independent[0, 0]) is True
    np.testing.assert_array_equal(res.independent, res.independence_p >= 0.01)
    # measured whiteness p = 0.81
    assert res.whiteness_p[0] > 0.5 and bool(res.white[0]) is True
