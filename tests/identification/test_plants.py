"""The rig plants' shipped datasets identified by their recipes (sysid.recipes): orders and
validation fits.

The datasets are ``plants.standard.standard_experiment(plant, record)`` (what ``sysid datasets``
writes to ``datasets/``): the PRBS record for estimation, the multisine and steps records for
validation. Fits are MATLAB's (simulation, initial state estimated) on the measured outputs;
"noise-free" fits are against the same records' outputs without sensor noise (the datasets carry
the true states). Every threshold sits 2 points below the figure measured on this machine
(numpy 2.3, scipy 1.17, single-threaded OpenBLAS): the models come from least squares and a
Levenberg-Marquardt search whose results move in the second decimal with the BLAS build, never
by points; the comments give the measured figure and the bound that limits it (sensor noise, or
the best linear model fitted to the validation record itself when the plant's nonlinearity rules).
"""

from __future__ import annotations

import functools

import control
import numpy as np
import pytest

from plants import get_plant
from plants.rig import excited_inputs
from plants.standard import standard_experiment
from sysid import metrics, recipes
from sysid.data import Experiment, select
from sysid.models import IdentifiedModel, statespace

#: margin of every fit threshold below its measured value [points] (module docstring)
MARGIN = 2.0

#: per plant: ARX structure (na, nb, nk) picked by the BIC search, the N4SID and PEM model orders
#: (rate model + integrators + rate biases), and the measured validation fits [%] per record and
#: output of the N4SID and PEM models; thresholds are these minus MARGIN
EXPECTED = {
    "servo_cylinder": {
        # rate model of order 3 (v, pL, xv: the R4 reduction without x) + x integrator + x rate bias
        "arx": (5, 5, 1),
        "nx": 5,
        # Coulomb friction (120 N, reversing at every PRBS switch) bounds F, pL and v: the best
        # 4th-order linear model fitted to the multisine record itself reaches F 59 %, v 63 %, and
        # without friction this recipe gives F 85 %. The multisine x (18 %) is the flow-gain
        # asymmetry's drift, a nonlinear bias no linear model of the input has; on the steps
        # record x is 94 % (-24 % / 61 % when identified on x itself)
        "n4sid": {"multisine": [18.4, 32.4, 44.4, 32.4], "steps": [93.8, 52.6, 76.1, 52.6]},
        "pem": {"multisine": [18.4, 34.4, 43.9, 34.4], "steps": [94.2, 51.4, 75.9, 51.5]},
    },
    "rotary_vane": {
        # rate model of order 3 + psi integrator + psi rate bias
        "arx": (5, 5, 1),
        "nx": 5,
        # p is the Stribeck friction torque over D at every reversal of omega: the best linear
        # model fitted to the validation record itself reaches p 51 % / 41 %; psi was -143 %
        # identified on psi itself
        "n4sid": {"multisine": [99.3, 81.8, 48.4], "steps": [98.0, 87.6, 36.7]},
        "pem": {"multisine": [99.2, 81.8, 48.3], "steps": [98.2, 87.6, 36.7]},
    },
    "swashplate_pump": {
        # BIC over 1..10 picks 9 on the +/-6 V record (at PLANTS.md's +/-2 V it picked 3, but
        # every fit stayed below 65 %: the +/-4.9 mrad Coulomb dead band against theta's +/-21 mrad)
        "arx": (5, 4, 1),
        "nx": 9,
        # noise ceilings multisine [99.6, 97.9, 90.5], steps [99.8, 99.0, 95.4]; the rest is the
        # friction (noise-free the same fits, within 0.4 points, except Q_out)
        "n4sid": {"multisine": [88.2, 89.8, 84.9], "steps": [81.2, 81.7, 80.7]},
        "pem": {"multisine": [87.9, 89.8, 84.7], "steps": [81.1, 81.4, 80.7]},
    },
    "quarter_car": {
        # rate model of order 6 + d integrator + d rate bias
        "arx": (5, 5, 1),
        "nx": 8,
        # noise ceilings 97-99 %; PEM gains 2-10 points over N4SID on a_s, tyre and F
        "n4sid": {"multisine": [97.4, 91.5, 93.5, 85.5, 91.4], "steps": [97.3, 86.6, 89.5, 85.4, 87.5]},
        "pem": {"multisine": [97.9, 94.3, 93.8, 96.6, 94.1], "steps": [98.1, 96.3, 92.2, 97.0, 96.7]},
    },
    "bicycle": {
        # the seed system's single-track model (2 states) with the steering feedthrough to a_y;
        # every measured fit is at its noise ceiling (multisine [28.9, 90.7, 90.8], steps [11.7,
        # 94.3, 91.5]: v's 0.02 m/s sensor against 0.028 / 0.023 m/s deviations)
        "arx": (5, 5, 0),
        "nx": 2,
        "n4sid": {"multisine": [28.9, 90.7, 90.8], "steps": [11.7, 94.3, 91.5]},
        "pem": {"multisine": [28.9, 90.7, 90.8], "steps": [11.7, 94.3, 91.5]},
    },
    "vapor_compression": {
        # the issue's 5th-order model, with the air temperatures' direct feedthrough
        "arx": (3, 4, 0),
        "nx": 5,
        # noise ceilings multisine [99.0, 98.3, 95.4, 94.8, 93.4], steps [98.7, 98.3, 94.8, 96.6,
        # 91.8]; noise-free the fits are 89.1-96.4 %
        "n4sid": {"multisine": [91.4, 94.7, 93.3, 92.0, 91.9], "steps": [89.1, 95.0, 93.1, 93.8, 90.6]},
        "pem": {"multisine": [91.1, 95.3, 93.8, 92.1, 92.3], "steps": [91.7, 94.4, 92.7, 94.3, 90.2]},
    },
}


@functools.cache
def _records(name: str) -> dict[str, tuple[Experiment, Experiment]]:
    """The shipped datasets of a plant on its excited inputs: (measured, noise-free) per record."""
    plant = get_plant(name)
    ins = excited_inputs(plant, plant.rig_defaults.amplitude)
    out = {}
    for rec in ("prbs", "multisine", "steps"):
        e = standard_experiment(plant, rec)
        true = e.replace(y=plant.outputs_of(np.asarray(e.x_true), np.asarray(e.u)))
        out[rec] = (select(e, inputs=ins, states=[]), select(true, inputs=ins, states=[]))
    return out


@functools.cache
def _identified(name: str) -> recipes.RecipeModels:
    r = _records(name)
    return recipes.identify(r["prbs"][0], recipes.recipe_for(name), val=[r["multisine"][0], r["steps"][0]])


@pytest.mark.parametrize("name", list(EXPECTED))
def test_plant_recipe_orders_and_validation_fits(name):
    exp = EXPECTED[name]
    res = _identified(name)
    records = _records(name)
    assert res.arx_orders == exp["arx"]
    assert res.n4sid.nx == exp["nx"] and res.pem.nx == exp["nx"]
    for method in ("n4sid", "pem"):
        model = getattr(res, method)
        for rec, measured in exp[method].items():
            fit = metrics.compare(model, records[rec][0]).fit[0]
            floor = np.array(measured) - MARGIN
            assert np.all(fit >= floor), (
                method,
                rec,
                dict(zip(model.output_names, np.round(fit, 1).tolist(), strict=True)),
            )
    # the integrating outputs' poles at z = 1 are fixed, the rate model is stable
    for model in (res.n4sid, res.pem):
        info = model.provenance.get("integrating")
        if info:
            assert info["rate_model_stable"] is True
            assert np.sum(np.abs(model.poles) == 1.0) == len(info["outputs"]) * (2 if info["drift"] else 1)
        else:
            assert model.is_stable()


def test_vapour_compression_fifth_order_model_reaches_85_percent():
    # the bar: a 5th-order model, fit >= 85 % on each of the 5 outputs on the validation
    # records, on the measured outputs (measured minimum 89.1 %, SH on the steps record) and on the
    # noise-free ones. The rig's 1 Hz samples are means of a 1 kHz acquisition (plants/
    # vapor_compression.py, _SENSORS); with per-reading sensor noise (0.05 % FS, 0.05 K) the noise
    # alone caps Pc at 77 % and T_air_c at 61-69 % for any model
    res = _identified("vapor_compression")
    records = _records("vapor_compression")
    assert res.n4sid.nx == 5
    for model in (res.n4sid, res.pem):
        for rec in ("multisine", "steps"):
            meas, true = records[rec]
            for data in (meas, true):
                fit = metrics.compare(model, data).fit[0]
                assert np.all(fit >= 85.0), (model.method, rec, np.round(fit, 1).tolist())
            # and never above the noise ceiling (the noise-free output scored against the measured one)
            ceiling = metrics.fit(meas.y, true.y)
            assert np.all(metrics.compare(model, meas).fit[0] <= ceiling + 0.5)


def test_vapour_compression_linearisation_x0_weighting():
    # the exact ZOH linearisation started at the operating point: an estimated initial state must
    # not ruin an output's fit. Unweighted least squares let the pressures (Pa) pick x0 and took
    # the superheat from 84 % (x0 = 0) to -217 %; weighted by 1 / std per output, every output is
    # within 0.5 points of its x0 = 0 fit or better (measured: SH 84.3 -> 84.4, T_air_c 79.4 -> 79.5)
    plant = get_plant("vapor_compression")
    rd = plant.rig_defaults
    op = plant.operating_point()
    sysd = control.c2d(plant.linearize(op), rd.dt, "zoh")
    lin = IdentifiedModel(
        statespace(
            sysd.A, sysd.B, sysd.C, sysd.D, rd.dt, input_names=plant.input_names, output_names=plant.output_names
        ),
        u0=op.u,
        y0=op.y,
    )
    est = _records("vapor_compression")["prbs"][0]
    zero = metrics.compare(lin, est, x0="zero").fit[0]
    estimated = metrics.compare(lin, est).fit[0]
    assert np.all(estimated >= zero - 0.5), (zero.round(1).tolist(), estimated.round(1).tolist())
    assert zero[0] > 80.0  # the superheat fit from rest: the linearisation is a good model here
