"""Step 5: state estimation — the identified model's Kalman filter, and an EKF (and, for the rotary
vane, a UKF) on the nonlinear plant, with their consistency tests.

The plant filters run on a record of their own: the standard multisine validation excitation
with a small white process disturbance on the excited inputs (2 % of each rig amplitude), so that
the filters' process noise is the true one and NEES is a fair test; measurement noise is the rig
sensors' (:func:`estimators.plants.rig_noise`). The identified model's filter runs on the
validation record with the model's own innovations covariance (the identification-to-estimator
hand-off) and is judged by NIS and innovation whiteness.
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np

from estimators.kalman import LinearGaussianModel, steady_state_filter
from estimators.nonlinear import extended_kalman_filter, unscented_kalman_filter
from estimators.plants import plant_model, rig_noise
from plants.rig import experiment
from plants.standard import standard_excitation
from sysid.data import select
from sysid.errors import SysIdWarning
from sysid.pipeline.context import PlantRun
from sysid.pipeline.identify import excited_inputs

__all__ = ["run_estimation", "DISTURBANCE_FRACTION", "Q_FLOOR", "UKF_PLANTS"]

#: process disturbance std on each excited input, as a fraction of its rig amplitude
DISTURBANCE_FRACTION = 0.02
#: per-sample process-noise floor on every state, as a fraction of its typical variation: an
#: allowance for integration and linearisation error. Without it the filters are overconfident in
#: the directions the input disturbance does not reach (NEES means of 100-3000 on the servo, pump
#: and vapour-compression plants); 1e-4 is a random walk of 0.3 % of the scale over 1000 samples.
Q_FLOOR = 1e-4
#: plants that also get a UKF (it costs 2 nx + 1 plant steps per sample)
UKF_PLANTS = ("rotary_vane",)


def _test_summary(res: Any) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key in ("nis_test", "nees_test"):
        t = getattr(res, key, None)
        if t is not None:
            out[key.replace("_test", "")] = t.summary()
    return out


def _caught(fn, *args, **kw):  # noqa: ANN001, ANN002, ANN003
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always", SysIdWarning)
        out = fn(*args, **kw)
    return out, [f"{type(x.message).__name__}: {x.message}" for x in w if issubclass(x.category, SysIdWarning)]


def run_estimation(ctx: PlantRun) -> dict[str, Any]:
    """KF from the identified model; EKF/UKF on the plant against the true states."""
    plant = ctx.plant
    rd = plant.rig_defaults
    report: dict[str, Any] = {}
    ins = excited_inputs(ctx)

    # 1. the identified model's own Kalman filter on the validation record (NIS, whiteness)
    model = ctx.models.get("n4sid")
    if model is not None:
        val = select(ctx.data["multisine"], inputs=ins, states=[])
        # the steady-state filter with the model's own innovations gain K (an integrating model has no
        # stationary state covariance to start a time-varying filter from)
        kf, warn = _caught(steady_state_filter, val, LinearGaussianModel.from_identified(model))
        report["kf"] = {"model": "n4sid", "filter": "steady-state", "record": "multisine", **_test_summary(kf),
                        "warnings": warn}
        report["kf"]["consistent"] = bool(report["kf"].get("nis", {}).get("passed", False))

    # 2. EKF (and UKF) on the plant, on a record with a known process disturbance
    exc = standard_excitation(plant, "multisine", quick=ctx.quick, seed=ctx.seed + 101)
    dist = {n: DISTURBANCE_FRACTION * rd.amplitude[n] for n in ins}
    u0 = rd.operating_input(plant) if rd.u0 else None
    data = experiment(plant, exc, u0=u0, sensors=dict(rd.sensors), disturbance=dist,
                      centering=dict(rd.centering) or None, check_dt=False)
    noise = rig_noise(data)
    nm = plant_model(plant, data.dt, R=noise.R(plant.output_names), disturbance=dict(noise.disturbance),
                     Q=np.diag((Q_FLOOR * plant.state_scale) ** 2))
    # the rig starts at rest at its operating point; the prior is that point with 10 % of each
    # state's typical variation as its standard deviation
    x0 = plant.operating_point(u0).x if u0 is not None else plant.operating_point().x
    P0 = np.diag((0.1 * plant.state_scale) ** 2)
    x_true = data.x_true
    filters = [("ekf", extended_kalman_filter)]
    if ctx.name in UKF_PLANTS:
        filters.append(("ukf", unscented_kalman_filter))
    shown = None
    for name, fn in filters:
        res, warn = _caught(fn, data, nm, x0=x0, P0=P0, x_true=x_true)
        err = res.x_filt - x_true
        span = np.ptp(x_true, axis=0)
        rms_pct = 100 * np.sqrt(np.mean(err**2, axis=0)) / np.where(span > 0, span, 1.0)
        report[name] = {
            "record": "multisine + process disturbance",
            "disturbance": dist,
            "q_floor": Q_FLOOR,
            "rms_error_pct_of_range": dict(zip(plant.state_names, np.round(rms_pct, 4).tolist(), strict=True)),
            **_test_summary(res),
            "warnings": warn,
        }
        nees = report[name].get("nees", {})
        # one rule for every filter: the time-averaged test at its stated level (the KF's on NIS,
        # these on NEES); the share of samples inside the per-sample band is reported beside it
        report[name]["consistent"] = bool(nees.get("passed", False))
        ctx.note("INFO" if report[name]["consistent"] else "WARN",
                 f"{name}: mean NEES {nees.get('mean', float('nan')):.3g} for {nees.get('dof')} states, "
                 f"{'inside' if report[name]['consistent'] else 'outside'} its {100 * nees.get('level', 0.95):.0f} % "
                 f"band {nees.get('band')}; {100 * nees.get('fraction_inside', 0.0):.1f} % of samples inside the "
                 f"per-sample band; worst state RMS error {float(np.max(rms_pct)):.2f} % of its range")
        if shown is None:
            shown = (name, res)
    if shown is not None:
        name, res = shown
        var = np.stack([np.diag(P) for P in res.P_filt])
        ctx.signals["estimation"] = {"t": data.t, "x_est": res.x_filt, "var": var, "x_true": x_true,
                                     "states": plant.state_names, "units": plant.state_units,
                                     "filter": name.upper()}
    return report
