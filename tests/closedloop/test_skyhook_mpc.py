"""The quarter-car skyhook emulation to 15 Hz (issue 8's acceptance): grey-box identification of the
car's physics from the rig's records, and a predictive inner loop on the identified model.

Measured (``sysid.closedloop.skyhook_mpc``): from the two identification records with the rig's
sensor noise, started 15 % away from the datasheet values, the fit recovers every parameter the law
is sensitive to within 0.1 %. The law on that model, its state from a Kalman filter on it, run on
the nonlinear plant over the acceptance test's road, emulates the ideal inertial damper within
0.64 % to 15 Hz with ideal sensors, and within 10 % to 12.5 Hz with the rig's noisy ones.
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


def _law(car, params, road, estimator="ekf"):
    """The law as a user builds it: the identified car, the plant's step, a filter told the rig's sensors."""
    return PredictiveSkyhookLaw(params, road.dt, substeps=max(1, math.ceil(road.dt / car.integrator.max_step - 1e-9)),
                                estimator=estimator, sensors=dict(car.rig_defaults.sensors))  # fmt: skip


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
    # measured: 0.64 % at most to 15 Hz, 0.25 % to 10 Hz, the 10 % band to the road's last line
    # (20 Hz); peak current 7.3 mA of the valve's 20, never saturated (the algebraic state: 0.88 %)
    assert tr.max_error(15.0) <= 0.10
    assert tr.max_error(15.0) < 0.03 and tr.band(0.1) == pytest.approx(20.0)
    assert np.max(np.abs(run.u_applied[:, 0])) < 0.015 and not np.any(run.saturated)
    alg = sk.transmissibility(sk.emulation_run(car, _law(car, fitted.params, road, "algebraic"), road), road, car)
    assert alg.max_error(15.0) < 0.03


def test_with_the_rigs_noisy_sensors(car, fitted, road):
    """With the rig's sensors in the loop the filter holds the emulation to 12.5 Hz; the algebraic state does not.

    Measured (6 periods): 0.3, 2.1, 0.6 % at 1, 5, 10 Hz and the 10 % band to 12.5 Hz, never
    saturated. The 15 Hz line reads 17 % (26 % over 11 periods): the sensors' noise really shakes
    the body there, by about 60 % of the ideal damper's road response per period of this +/- 2 cm/s
    road, and the estimate averages it away only slowly (9 % over 41 periods, 2.7 % over 81; a
    helper study). The algebraic rebuild passes the noise to the current: the valve saturates in
    17.6 % of the samples and the damper is 434 % off.
    """
    sens = dict(car.rig_defaults.sensors)
    run = sk.emulation_run(car, _law(car, fitted.params, road), road, sensors=sens)
    tr = sk.transmissibility(run, road, car)
    assert not np.any(run.saturated) and tr.band(0.1) >= 12.0 and tr.max_error(10.0) < 0.1
    alg = sk.emulation_run(car, _law(car, fitted.params, road, "algebraic"), road, sensors=sens)
    assert np.mean(alg.saturated) > 0.05
    assert not alg.completed or sk.transmissibility(alg, road, car).max_error(15.0) > 1.0


def test_bad_input(car):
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
        PredictiveSkyhookLaw(car.params, 1e-3, substeps=0)
    with pytest.raises(OptionError, match="unknown estimator"):
        PredictiveSkyhookLaw(car.params, 1e-3, estimator="ukf")
    with pytest.raises(OptionError, match="the law measures"):
        PredictiveSkyhookLaw(car.params, 1e-3, sensors={"v": car.rig_defaults.sensors["d"]})


def test_the_law_needs_the_flow_gain_to_a_few_tenths_of_a_per_cent(car, road):
    """Why a linear model's accuracy is not enough: the same law with the valve flow gain 1 % off.

    One sample of delay leaves a force error ``delta alpha A^2 dt omega`` for a flow-gain error
    ``delta``, against a tolerance of ``0.1 ks`` per unit wheel motion: 28 % per 1 % of flow gain
    at 15 Hz. The identified linear model's velocity source is 2.8 % off.
    """
    # the algebraic state, as the oracle study measured it (the filter adds its own 0.8 % at 15 Hz)
    exact = _law(car, car.params, road, "algebraic")
    off = _law(car, dataclasses.replace(car.params, gamma=1.01 * car.params.gamma), road, "algebraic")
    tr0, tr1 = (sk.transmissibility(sk.emulation_run(car, law, road), road, car) for law in (exact, off))
    # measured: exact 0.23 % at most (the transmissibility estimate's own floor: an ideal skyhook
    # car scores the same), 0.036 % at 15 Hz; 1 % off: 29.6 % at 15 Hz, the 10 % band 4.75 Hz
    assert tr0.max_error(15.0) < 0.005
    err15 = float(tr1.error[tr1.frequencies == 15.0][0])
    p = car.params
    assert err15 == pytest.approx(0.01 * p.alpha * p.A**2 * road.dt * 2 * math.pi * 15.0 / p.ks, rel=0.25)
    assert 3.0 <= tr1.band(0.1) <= 6.0
