"""The quarter-car skyhook emulation to 15 Hz (issue 8's acceptance): grey-box identification of the
car's physics from the rig's records, and a predictive inner loop on the identified model.

Measured (``sysid.closedloop.skyhook_mpc``): from the two identification records with the rig's
sensor noise, started 15 % away from the datasheet values, the fit recovers every parameter the law
is sensitive to within 0.1 %. The law on that model, run on the nonlinear plant over the
acceptance test's road, emulates the ideal inertial damper within 0.9 % to 15 Hz. With the rig's
noisy sensors in the loop it does not work (see the module docstring), and a test pins that limit.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from plants import get_plant
from sysid.closedloop import skyhook as sk
from sysid.closedloop.skyhook_mpc import FITTED, PredictiveSkyhookLaw, fit_car
from sysid.errors import OptionError


@pytest.fixture(scope="module")
def car():
    return get_plant("quarter_car")


@pytest.fixture(scope="module")
def fitted(car):
    """The grey-box fit, started from a datasheet 15 % off (alternately up and down) in every fitted parameter."""
    start = dataclasses.replace(car.params, **{n: getattr(car.params, n) * (1.15 if k % 2 else 0.87)
                                               for k, n in enumerate(FITTED)})  # fmt: skip
    return fit_car(car, sk.skyhook_records(car, seed=0), start)


@pytest.fixture(scope="module")
def road():
    return sk.road_multisine(periods=6, seed=0)  # the acceptance test's road: 0.25-20 Hz, 1 ms


def _law(car, params, road):
    return PredictiveSkyhookLaw(params, road.dt, substeps=max(1, math.ceil(road.dt / car.integrator.max_step - 1e-9)))


def test_the_grey_box_fit_recovers_the_cars_physics(car, fitted):
    rel = {n: getattr(fitted.params, n) / getattr(car.params, n) - 1.0 for n in FITTED}
    # measured: gamma +0.005 %, a -0.004 %, alpha +0.002 %, bs +0.025 %, ks +0.04 %, beta -0.4 %
    # (the leakage, to which the law is insensitive); the residuals are the sensors' noise (s2 ~ 1)
    for n in ("gamma", "a", "alpha", "ms", "mu", "ks", "kt", "bs"):
        assert abs(rel[n]) < 1e-3, (n, rel[n])
        assert abs(rel[n]) < 4.0 * fitted.rel_std[n] + 1e-5, (n, rel[n], fitted.rel_std[n])
    assert abs(rel["beta"]) < 0.03 and fitted.s2 == pytest.approx(1.0, abs=0.05)


def test_acceptance_emulation_within_10_percent_to_15_hz(car, fitted, road):
    """Issue 8: the emulated damper within 10 % of the ideal inertial damper over 0-15 Hz."""
    run = sk.emulation_run(car, _law(car, fitted.params, road), road)
    assert run.completed, run.failure
    tr = sk.transmissibility(run, road, car)
    # measured: 0.91 % at most to 15 Hz, 0.89 % at 15 Hz, the 10 % band to the road's last line
    # (20 Hz); peak current 7.3 mA of the valve's 20, never saturated
    assert tr.max_error(15.0) <= 0.10
    assert tr.max_error(15.0) < 0.03 and tr.band(0.1) == pytest.approx(20.0)
    assert np.max(np.abs(run.u_applied[:, 0])) < 0.015 and not np.any(run.saturated)


def test_with_the_rigs_noisy_sensors_the_law_does_not_work(car, fitted):
    """The limit: the law rebuilds d' from a_s and F, and passes their noise to the valve current."""
    road = sk.road_multisine(periods=3, seed=1)
    run = sk.emulation_run(car, _law(car, fitted.params, road), road, sensors=dict(car.rig_defaults.sensors))
    tr = sk.transmissibility(run, road, car) if run.completed else None
    # measured (6 periods): errors of 330-430 % and the valve saturated in a sixth of the samples
    assert tr is None or tr.max_error(15.0) > 1.0
    assert np.mean(run.saturated) > 0.05


def test_bad_input(car, fitted):
    recs = sk.skyhook_records(car, seed=0)
    with pytest.raises(OptionError, match="only as their product"):
        fit_car(car, recs, car.params, names=("gamma", "Kxi"))
    with pytest.raises(OptionError, match="unknown or repeated parameter names"):
        fit_car(car, recs, car.params, names=("gamma", "bogus"))
    with pytest.raises(OptionError, match="fits the quarter car"):
        fit_car(get_plant("servo_cylinder"), recs, car.params)
    with pytest.raises(OptionError, match="params must be QuarterCarParams"):
        PredictiveSkyhookLaw({"ms": 290.0}, 1e-3)  # type: ignore[arg-type]
    with pytest.raises(OptionError, match="substeps"):
        PredictiveSkyhookLaw(fitted.params, 1e-3, substeps=0)


def test_the_law_needs_the_flow_gain_to_a_few_tenths_of_a_per_cent(car, road):
    """Why a linear model's accuracy is not enough: the same law with the valve flow gain 1 % off.

    One sample of delay leaves a force error ``delta alpha A^2 dt omega`` for a flow-gain error
    ``delta``, against a tolerance of ``0.1 ks`` per unit wheel motion: 28 % per 1 % of flow gain
    at 15 Hz. The identified linear model's velocity source is 2.8 % off.
    """
    exact = _law(car, car.params, road)
    off = _law(car, dataclasses.replace(car.params, gamma=1.01 * car.params.gamma), road)
    tr0, tr1 = (sk.transmissibility(sk.emulation_run(car, law, road), road, car) for law in (exact, off))
    # measured: exact 0.23 % at most (the transmissibility estimate's own floor: an ideal skyhook
    # car scores the same), 0.036 % at 15 Hz; 1 % off: 29.6 % at 15 Hz, the 10 % band 4.75 Hz
    assert tr0.max_error(15.0) < 0.005
    err15 = float(tr1.error[tr1.frequencies == 15.0][0])
    p = car.params
    assert err15 == pytest.approx(0.01 * p.alpha * p.A**2 * road.dt * 2 * math.pi * 15.0 / p.ks, rel=0.25)
    assert 3.0 <= tr1.band(0.1) <= 6.0
