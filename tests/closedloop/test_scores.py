"""Scores and the verdict: step figures on analytic responses, the acceptance cases on the toy
(an accurate model validates, a poor one does not), the report, the channel checks."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from plants.rig import Sensor
from sysid.closedloop import (
    Reference,
    check_channels,
    lqg,
    pid,
    pid_tune,
    place,
    score,
    simulate_model,
    simulate_plant,
    step_metrics,
    validate,
)
from sysid.errors import DataError, OptionError
from sysid.io import dumps_json
from sysid.models import IdentifiedModel, statespace

DT = 0.02
STEPS = Reference("steps", 24.0, 0.06)
#: the toy's position sensor: 20 um of white noise (a cheap LVDT)
SENSORS = {"x": Sensor(noise_std=2e-5)}


# ---------------------------------------------------------------------------------------------
# step figures
# ---------------------------------------------------------------------------------------------
def test_step_metrics_first_order():
    """y = 1 - exp(-t/tau): rise 10-90 % = tau ln 9, settling (2 %) = tau ln 50, no overshoot."""
    tau, h = 0.5, 1e-4
    t = np.arange(0, 10.0, h)
    r = np.where(t >= 1.0, 2.0, 0.0)
    y = np.where(t >= 1.0, 2.0 * (1 - np.exp(-(t - 1.0 + h) / tau)), 0.0)
    (m,) = step_metrics(t, r, y)
    assert m.n == 1 and m.sizes[0] == 2.0 and m.times[0] == pytest.approx(1.0)
    assert m.overshoot[0] == 0.0
    # linear interpolation of the 10 % and 90 % crossings on a 1e-4 s grid: errors ~h^2/tau
    assert m.rise_time[0] == pytest.approx(tau * math.log(9.0), abs=1e-6)
    # settling is read at a sample: within one sample of tau ln 50
    assert m.settling_time[0] == pytest.approx(tau * math.log(50.0), abs=2 * h)


def test_step_metrics_second_order_and_unsettled():
    """Underdamped step: overshoot exp(-pi zeta / sqrt(1 - zeta^2)); a down-step too."""
    zeta, wn, h = 0.3, 4.0, 1e-4
    t = np.arange(0, 12.0, h)
    wd = wn * math.sqrt(1 - zeta**2)
    phi = math.acos(zeta)

    def s(tt):
        return 1 - np.exp(-zeta * wn * tt) * np.sin(wd * tt + phi) / math.sqrt(1 - zeta**2)

    r = np.where(t >= 6.0, -1.0, np.where(t >= 0.5, 1.0, 0.0))
    y = np.where(t >= 6.0, 1.0 - 2.0 * s(np.maximum(t - 6.0, 0)), np.where(t >= 0.5, s(np.maximum(t - 0.5, 0)), 0.0))
    (m,) = step_metrics(t, r, y)
    want = 100 * math.exp(-math.pi * zeta / math.sqrt(1 - zeta**2))
    # the peak is sampled within h of its time: relative error ~ (wd h)^2
    np.testing.assert_allclose(m.overshoot, [want, want], rtol=1e-5)
    # the second step of size -2 settles like the first (same normalised response)
    assert m.settling_time[1] == pytest.approx(m.settling_time[0], abs=2 * h)
    assert np.all(np.isfinite(m.settling_time))
    # cut the record so that the second step has not settled: inf; never reaching 90 %: inf rise
    (cut,) = step_metrics(t[:61000], r[:61000], y[:61000])
    assert math.isinf(cut.settling_time[1]) and math.isinf(cut.rise_time[1])
    # no steps: a sine changes at every sample (no window of 2 samples), a constant never
    (sine,) = step_metrics(t, np.sin(t), np.sin(t))
    (flat,) = step_metrics(t, np.zeros_like(t), y)
    assert sine.n == 0 and flat.n == 0 and all(math.isnan(v) for v in flat.worst())


def test_step_metrics_rejects():
    with pytest.raises(DataError, match="must be"):
        step_metrics(np.arange(3.0), np.zeros((3, 1)), np.zeros((4, 1)))
    with pytest.raises(OptionError, match="rise limits"):
        step_metrics(np.arange(3.0), np.zeros(3), np.zeros(3), rise=(0.9, 0.1))


# ---------------------------------------------------------------------------------------------
# acceptance on the toy
# ---------------------------------------------------------------------------------------------
def _designs(m):
    return {
        "pid": pid(m, pid_tune(m, controlled="x", crossover=8.0), controlled="x"),
        "pid-default": pid(m, pid_tune(m, controlled="x"), controlled="x"),
        "lqg": lqg(m, controlled="x"),
        "place": place(m, controlled="x"),
    }


@pytest.mark.parametrize("design", ["pid", "pid-default", "lqg", "place"])
def test_accurate_model_validates(toy, toy_model, design):
    res = validate(toy_model, toy, _designs(toy_model)[design], STEPS, sensors=SENSORS)
    # measured fits 98.1-99.4 %: the linearisation misses only the spring's ~10 % stiffening over
    # the +-6 cm steps and the friction's tanh (Fc = 0.05 N against 3 N of steps)
    assert res.validated, res.reasons
    assert res.stable and res.design_stable
    assert res.closed_loop_fit["x"] >= 90.0
    assert res.tracking_rms["x"] < 0.03  # below half the step size
    assert res.reasons == ()


@pytest.mark.parametrize("design", ["pid", "pid-default", "lqg", "place"])
def test_first_order_model_fails(toy, poor_model, design):
    """The same designs on a first-order fit of the lightly damped plant: fits 1-58 % (measured)."""
    res = validate(poor_model, toy, _designs(poor_model)[design], STEPS, sensors=SENSORS)
    assert not res.validated
    assert res.closed_loop_fit["x"] < 90.0
    assert any("closed-loop fit" in r for r in res.reasons)


def test_wrong_gain_sign_fails(toy, toy_model):
    neg = toy_model.replace(
        sys=statespace(
            toy_model.A, -toy_model.B, toy_model.C, toy_model.D, DT, input_names=["F"], output_names=["x", "Fs"]
        )
    )
    for ctrl in _designs(neg).values():
        res = validate(neg, toy, ctrl, STEPS, sensors=SENSORS)
        # positive feedback on the plant: it runs to the actuator's rail (fits below -90 %) and stays
        # there, bounded by the stiff spring but latched
        assert not res.validated and res.closed_loop_fit["x"] < 0.0
        assert res.saturation["F"] > 0.5
        assert not res.stable and any("latched at the actuator limit" in r for r in res.reasons)


def test_threshold_and_summary(toy, toy_model):
    ctrl = _designs(toy_model)["pid"]
    res = validate(toy_model, toy, ctrl, STEPS, sensors=SENSORS)
    strict = validate(toy_model, toy, ctrl, STEPS, sensors=SENSORS, threshold=99.99)
    assert res.validated and not strict.validated
    with pytest.raises(OptionError, match="can never be reached"):
        validate(toy_model, toy, ctrl, STEPS, sensors=SENSORS, threshold=100.5)
    assert strict.reasons == (f"x: closed-loop fit {res.closed_loop_fit['x']:.2f} % < 99.99 %",)
    s = json.loads(dumps_json(res.summary()))
    for key in (
        "validated",
        "stable",
        "closed_loop_fit",
        "tracking_rms",
        "overshoot",
        "settling_time",
        "rise_time",
        "control_effort",
        "saturation",
        "command_fit",
        "design_poles",
        "steps",
    ):
        assert key in s
    assert s["validated"] is True and set(s["closed_loop_fit"]) == {"x"} and set(s["saturation"]) == {"F"}
    assert len(s["steps"]["x"]["times"]) == 3
    # control effort is the RMS of u - u0 of the applied command
    u = res.plant.u_applied[:, 0]
    assert res.control_effort["F"] == pytest.approx(float(np.sqrt(np.mean((u - ctrl.u0[0]) ** 2))))


def test_sine_and_prbs_references(toy, toy_model):
    ctrl = _designs(toy_model)["place"]
    sine = validate(toy_model, toy, ctrl, Reference("sine", 8.0, 0.04, frequency=0.5), sensors=SENSORS)
    assert sine.validated and math.isnan(sine.overshoot["x"])
    prbs = validate(toy_model, toy, ctrl, Reference("prbs", 12.0, 0.04, hold=1.0, seed=3), sensors=SENSORS)
    assert prbs.validated and prbs.steps["x"].n >= 4 and math.isfinite(prbs.overshoot["x"])


def test_score_rejects(toy, toy_model):
    ctrl = _designs(toy_model)["place"]
    p = simulate_plant(toy, ctrl, STEPS)
    m = simulate_model(toy_model, ctrl, STEPS)
    with pytest.raises(OptionError, match="plant loop first"):
        score(m, p)
    with pytest.raises(OptionError, match="same controller and reference"):
        score(p, simulate_model(toy_model, ctrl, Reference("steps", 12.0, 0.06)))
    with pytest.raises(OptionError, match="bound"):
        score(p, m, bound=0.5)
    with pytest.raises(OptionError, match="two LoopRun"):
        score(p, "m")


@pytest.mark.parametrize(
    "change, match",
    [
        ({"input_names": ["Q"]}, r"model/plant channel mismatch: the model's inputs \['Q'\]"),
        ({"output_names": ["x", "p"]}, r"model/plant channel mismatch: the model's outputs \['p'\]"),
        ({"output_units": ("mm", "N")}, r"'x' is in 'mm' in the model but in 'm'"),
    ],
)
def test_check_channels(toy, toy_model, change, match):
    names = {"input_names": ["F"], "output_names": ["x", "Fs"]}
    names.update({k: v for k, v in change.items() if k != "output_units"})
    sys = statespace(toy_model.A, toy_model.B, toy_model.C, toy_model.D, DT, **names)
    m = IdentifiedModel(sys=sys, u0=toy_model.u0, y0=toy_model.y0, output_units=change.get("output_units", ("m", "N")))
    with pytest.raises(OptionError, match=match):
        check_channels(m, toy)
