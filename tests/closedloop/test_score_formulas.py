"""The closed-loop score formulas one at a time, on hand-made runs.

The acceptance tests in ``test_scores.py`` judge whole loops on the toy plant; a single-point change
of one formula (settling read one sample early, the latch test satisfied by one saturated sample,
the peak deviation measured from 0 instead of the operating point, a smooth transition measured to
its first sample, tracking measured on the sensor signal) can pass them. Here the inputs are small
:class:`LoopRun` objects and step responses built by hand, so each figure has an exact reference:
``control.step_info`` for the settling time (the same "first sample after the last one outside the
band" rule as MATLAB's ``stepinfo``) and numpy for everything else.
"""

from __future__ import annotations

import math

import control
import numpy as np
import pytest

from sysid.closedloop import score, step_metrics
from sysid.closedloop.runner import LoopRun

DT = 0.1


def _ro(a) -> np.ndarray:
    a = np.array(a, dtype=float)
    if a.ndim == 1:
        a = a[:, None]
    a.setflags(write=False)
    return a


def _run(system, r, y, *, y_measured=None, u_command=None, u_applied=None, r0=0.0, u0=0.0) -> LoopRun:
    """A completed one-input loop run: outputs ``("Fs", "x")`` with ``x`` controlled, input ``F``."""
    r, y = _ro(r), _ro(y)
    n = r.shape[0]
    y2 = _ro(np.column_stack([50.0 * y[:, 0], y[:, 0]]))  # Fs = 50 x first, so the controlled output is column 1
    uc = _ro(np.zeros(n) if u_command is None else u_command)
    ua = _ro(uc if u_applied is None else u_applied)
    return LoopRun(
        system=system,
        dt=DT,
        t=np.round(DT * np.arange(n), 12),
        r=r,
        y=y2,
        y_measured=_ro(y if y_measured is None else y_measured),
        u_command=uc,
        u_applied=ua,
        u=ua,
        x=_ro(np.column_stack([y[:, 0], np.zeros(n)])),
        output_names=("Fs", "x"),
        input_names=("F",),
        state_names=("x", "v"),
        controlled=("x",),
        measured=("x",),
        driven=("F",),
        completed=True,
        failure="",
        N=n,
        u0=np.array([u0]),
        r0=np.array([r0]),
    )


def _second_order(tt, zeta=0.3, wn=4.0):
    wd = wn * math.sqrt(1 - zeta**2)
    return 1 - np.exp(-zeta * wn * tt) * np.sin(wd * tt + math.acos(zeta)) / math.sqrt(1 - zeta**2)


# ---------------------------------------------------------------------------------------------
# settling time on a coarse grid
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "response",
    [
        lambda tt: _second_order(tt),  # underdamped: leaves the band several times before settling
        lambda tt: 1 - np.exp(-tt / 0.7),  # first order: tau ln 50 = 2.74 s
    ],
    ids=["second-order", "first-order"],
)
def test_settling_time_matches_control_step_info_on_a_coarse_grid(response):
    # dt = 0.1 s: reading the last sample outside the band instead of the next one is 0.1 s early
    n, k0, size = 120, 5, 2.0
    t = np.round(DT * np.arange(n), 12)
    r = np.where(np.arange(n) >= k0, size, 0.0)
    y = np.where(np.arange(n) >= k0, size * response(np.maximum(t - t[k0], 0.0)), 0.0)
    seg, T = y[k0:], t[k0:] - t[k0]
    # no sample within 1e-4 of the 2 % band (measured: 8e-4, 1.1e-3), where ">" and ">=" would differ
    assert np.min(np.abs(np.abs(seg / size - 1.0) - 0.02)) > 1e-4
    want = control.step_info(seg, T, yfinal=size)["SettlingTime"]
    (m,) = step_metrics(t, r, y)
    # measured: 2.9 s (second order), 2.8 s (first order), equal to step_info's to the last bit
    assert m.settling_time[0] == pytest.approx(want, abs=1e-12)
    assert 2.0 < want < 5.0


# ---------------------------------------------------------------------------------------------
# the latched-actuator check
# ---------------------------------------------------------------------------------------------
def _tracking_pair(saturated_samples):
    """A plant loop and a model loop that track a unit step well; the plant's command is clipped at
    ``saturated_samples`` (the model's never)."""
    n = 100
    r = np.where(np.arange(n) >= 10, 1.0, 0.0)
    y = np.where(np.arange(n) >= 10, 1.0 - np.exp(-(np.arange(n) - 10) / 3.0), 0.0)
    ym = y + 0.002 * np.sin(np.arange(n))
    uc = 2.0 * r
    ua = uc.copy()
    ua[saturated_samples] = 1.5  # clipped at a 1.5 N limit
    plant = _run("plant", r, y, u_command=uc, u_applied=ua)
    model = _run("model", r, ym, u_command=uc)
    return plant, model


def test_brief_saturation_in_the_tail_is_not_a_latch():
    # the last 10 % is samples 90..99; the command is clipped at 3 of them
    res = score(*_tracking_pair([92, 93, 94]))
    # measured: fit 99.6 %, no reason at all; the saturation figure counts the 3 samples
    assert res.stable and res.validated, res.reasons
    assert not any("latched" in why for why in res.reasons)
    assert res.saturation["F"] == pytest.approx(0.03)


def test_saturation_over_the_whole_tail_is_a_latch():
    res = score(*_tracking_pair(list(range(90, 100))))
    assert not res.stable and not res.validated
    # the only reason: the loop sat at its limit for all 10 tail samples
    assert res.reasons == (
        "F: the nonlinear loop is latched at the actuator limit over the last 10 % of the run (the model loop is not)",
    )
    # one sample short of the whole tail is no latch
    assert score(*_tracking_pair(list(range(91, 100)))).stable


# ---------------------------------------------------------------------------------------------
# peak deviation about the operating point
# ---------------------------------------------------------------------------------------------
def _offset_pair(peak):
    """Operating point r0 = 100 (u0 = 3): the reference steps 100 -> 101; the model follows it,
    the plant's output swings to ``r0 + peak`` once."""
    n = 60
    r = np.where(np.arange(n) >= 10, 101.0, 100.0)
    ym = r.copy()
    yp = r.copy()
    yp[30] = 100.0 + peak
    return _run("plant", r, yp, r0=100.0, u0=3.0), _run("model", r, ym, r0=100.0, u0=3.0)


def test_peak_deviation_is_measured_from_r0():
    # deviations about r0 = 100: reference and model 1, plant 9.5 -> 9.5 <= 10 x 1: bounded
    # (measured from 0 it would be 109.5, from u0 106.5: both "unbounded")
    ok = score(*_offset_pair(9.5))
    assert ok.stable and not any("unbounded" in why for why in ok.reasons)
    # plant peak 12 about r0: 12 > 10 x 1
    bad = score(*_offset_pair(12.0))
    assert not bad.stable
    assert "x: the nonlinear loop is unbounded (peak deviation 12 > 10 x 1)" in bad.reasons
    # a larger bound accepts it: the ratio is exactly 12
    assert score(*_offset_pair(12.0), bound=12.5).stable


# ---------------------------------------------------------------------------------------------
# smooth transitions and tracking
# ---------------------------------------------------------------------------------------------
def test_smooth_transition_is_one_step_to_its_final_level():
    # the reference ramps 0 -> 1 over samples 10..14 (0.2, 0.4, ..., 1.0), then holds
    n = 80
    k = np.arange(n)
    r = np.clip((k - 9) / 5.0, 0.0, 1.0)
    # the response overshoots the final level by ~9 % and settles to 1
    y = np.where(k >= 10, 1.0 + 0.1 * np.exp(-(((k - 20) / 4.0) ** 2)) - np.exp(-(k - 10) / 2.0), 0.0)
    (m,) = step_metrics(DT * k, r, y)
    # one step, at the first changed sample, of the full size 1 (not the 0.2 of its first sample)
    assert m.n == 1 and m.times[0] == pytest.approx(1.0) and m.sizes[0] == pytest.approx(1.0)
    # overshoot against the final level: 100 (max y - 1) (measured 9.3 %; against 0.2 it would be ~450 %)
    assert m.overshoot[0] == pytest.approx(100.0 * (y.max() - 1.0), rel=1e-12)
    assert 9.0 < m.overshoot[0] < 10.0


def test_tracking_rms_is_of_the_plants_true_output():
    rng = np.random.default_rng(4)
    n = 200
    r = np.where(np.arange(n) >= 20, 0.05, 0.0)
    yp = np.where(np.arange(n) >= 20, 0.05 * (1 - np.exp(-(np.arange(n) - 20) / 8.0)), 0.0)
    ym = yp + 0.001 * rng.standard_normal(n)
    noisy = yp + 0.01 * rng.standard_normal(n)  # what the sensor reported: 10x the model error
    res = score(
        _run("plant", r, yp, y_measured=noisy),
        _run("model", r, ym, y_measured=noisy),
    )
    want = float(np.sqrt(np.mean((r - yp) ** 2)))
    # measured: 0.00752 m for the true output; the sensor signal would give 0.0121 m, the model loop 0.00765 m
    assert res.tracking_rms["x"] == pytest.approx(want, rel=1e-12)
    assert res.model_tracking_rms["x"] == pytest.approx(float(np.sqrt(np.mean((r - ym) ** 2))), rel=1e-12)
    assert res.tracking_rms["x"] != pytest.approx(float(np.sqrt(np.mean((r - noisy) ** 2))), rel=1e-3)
    assert res.tracking_rms["x"] != pytest.approx(res.model_tracking_rms["x"], rel=1e-6)
