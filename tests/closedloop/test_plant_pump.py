"""Swashplate pump (PLANTS.md sec. 3): angle loops that validate, and the PID tuned by differential evolution.

The paper's lesson: the plate's gain changes with the pump pressure, so a PID tuned at one
pressure overshoots at another; tuned on the worst of three pressures it steps 10 deg without
overshoot at all three.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from plants import get_plant
from sysid.closedloop import cases
from sysid.closedloop.de_tuning import pressure_levels, step_check, tune_pid_de
from sysid.closedloop.plant_designs import PUMP_PRESSURES, PUMP_STEP
from sysid.errors import OptionError

START, TARGET = PUMP_STEP
#: "no overshoot": below 0.5 % of the 10 deg step. The plate's Coulomb friction (0.36 N m against
#: about 70 N m/rad of stiffness, a band of 2.9 % of the step) makes an integral loop finish by
#: stick-slip creep, which settles a few encoder counts (0.055 % each) past the target
NO_OVERSHOOT = 0.5


@pytest.fixture(scope="module")
def pump():
    return get_plant("swashplate_pump")


@pytest.fixture(scope="module")
def identified(pump):
    return cases.identify(pump)


@pytest.fixture(scope="module")
def levels(pump):
    return [{"A_o": a} for a in pressure_levels(pump, PUMP_PRESSURES, theta=TARGET)]


@pytest.fixture(scope="module")
def tuned(pump, identified, levels):
    return tune_pid_de(identified, pump, start=START, target=TARGET, levels=levels, seed=0)


@pytest.mark.parametrize("which", ["identified", "reduced"])
def test_angle_loop_validates_on_the_plant(pump, identified, which):
    case = cases.loop_case(pump)
    model = identified if which == "identified" else cases.reduced_model(pump, case.dt)
    res = cases.validate_case(pump, model)
    # pole placement at 40 rad/s, 2 deg steps at 7 MPa; measured 94.8 % and 94.6 %
    assert res.validated, res.reasons


def test_pressure_levels_give_the_pressures(pump, levels):
    P = [float(pump.pressure_qss(TARGET, l["A_o"])) for l in levels]
    # the closed-form quasi-steady pressure of PLANTS.md inverts the area formula to rounding
    np.testing.assert_allclose(P, PUMP_PRESSURES, rtol=1e-10)


def test_de_pid_steps_without_overshoot_at_three_pressures(pump, tuned, levels):
    # the DE itself: 15 candidates a generation, 7 generations, every candidate run at three levels
    assert tuned.nfev == 105
    assert tuned.cost < 0.1  # seconds of rise-time equivalent; measured 0.079
    for lv in levels:
        f = step_check(pump, tuned.controller, start=START, target=TARGET, duration=1.0, hold=lv,
                       sensors=dict(pump.rig_defaults.sensors))  # fmt: skip
        # checked on runs three times the tuning's, through the rig's sensors: measured overshoot
        # 0.17 / 0.15 / 0.14 %, rise 23 / 24 / 39 ms, final error 0.03-0.13 %
        assert f.run.completed
        assert f.overshoot < NO_OVERSHOOT, (lv, f.overshoot)
        assert f.rise_time < 0.05
        assert f.final_error < 0.5
    # the pressure the plate delivers at the end is the level's (the step is at the three pressures)
    P_end = [float(step_check(pump, tuned.controller, start=START, target=TARGET, duration=0.3, hold=lv)
                   .run.output("P")[-1]) for lv in levels]  # fmt: skip
    np.testing.assert_allclose(P_end, PUMP_PRESSURES, rtol=0.05)  # within the 0.5 % angle error, squared


def test_tuning_at_one_pressure_overshoots_at_another(pump, identified, levels):
    """The paper's warning: the nominal-pressure optimum is not robust across pressures."""
    nominal = tune_pid_de(identified, pump, start=START, target=TARGET, levels=[levels[1]], seed=0)
    sens = dict(pump.rig_defaults.sensors)
    low, mid = (step_check(pump, nominal.controller, start=START, target=TARGET, duration=1.0, hold=levels[k],
                           sensors=sens) for k in (0, 1))  # fmt: skip
    # measured 1.98 % at 3.5 MPa against 0.12 % at the 7 MPa it was tuned at (model identified on the
    # rig's +/-6 V record; 10.3 % against 0.19 % on PLANTS.md's +/-2 V record): the low-pressure step
    # leaves the 0.5 % no-overshoot band (by a factor 3.96) and overshoots more than ten times the
    # nominal one (16x)
    assert low.overshoot > 3 * NO_OVERSHOOT and low.overshoot > 10 * mid.overshoot


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"levels": []}, "levels is empty"),
        ({"popsize": 1}, "popsize"),
        ({"bounds": [(0.0, 1.0)]}, "three"),
        ({"levels": [{"Q": 1.0}]}, "no input 'Q'"),
        ({"start": TARGET}, "equal"),
    ],
)
def test_tune_rejects(pump, identified, levels, kwargs, match):
    spec = {"start": START, "target": TARGET, "levels": levels, "maxiter": 1, **kwargs}
    with pytest.raises(OptionError, match=match):
        tune_pid_de(identified, pump, **spec)


def test_pressure_levels_reject(pump):
    with pytest.raises(OptionError, match="outside"):
        pressure_levels(pump, (0.1e6,), theta=TARGET)
    with pytest.raises(OptionError, match="swashplate pump"):
        pressure_levels(get_plant("servo_cylinder"), (7e6,), theta=math.radians(10))
