"""The source papers' designs in the command line's table (:data:`sysid.closedloop.designs.DESIGNS`).

========== ================= ==================================================================
name       plant             design
========== ================= ==================================================================
flatness   rotary_vane       flatness-based feedforward with the fitted friction and leakage
                             curves plus a proportional correction (:mod:`.flatness`); params
                             ``friction``, ``leakage`` (curve-fit JSON files; default: run the
                             rig tests and fit), ``crossover`` [rad/s], ``w_eps`` [rad/s]
skyhook    quarter_car       skyhook emulation, ``d_ref = G_ref(s) a_u`` tracked by an inner
                             loop designed on the identified actuator model (:mod:`.skyhook`);
                             the model needs inputs ``i, vr`` and outputs ``d, a_s, a_u, F``;
                             params ``zeta``
skyhook-   quarter_car       the same emulation to 15 Hz: the car's physics identified grey-box
mpc                          from the rig's records (:func:`.skyhook_mpc.fit_car`, from the plant's
                             datasheet) and a predictive inner loop on it (:mod:`.skyhook_mpc`);
                             its state from a Kalman filter told the rig's sensors; the model
                             gives the sample time; params ``zeta``, ``seed`` (of the records)
pid-de     swashplate_pump   PID tuned by differential evolution on the 10 deg step at three
                             pump pressures (:mod:`.de_tuning`); params ``pressures`` (MPa,
                             comma-separated), ``popsize``, ``maxiter``, ``seed``
========== ================= ==================================================================

Importing this module registers them (:mod:`sysid.closedloop` does).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from plants.base import Plant
from sysid.closedloop import _checks as chk
from sysid.closedloop import skyhook_mpc as mpc
from sysid.closedloop.controllers import Model, _sys_of
from sysid.closedloop.de_tuning import pressure_levels, tune_pid_de
from sysid.closedloop.designs import DESIGNS, Design, DesignRequest, register_design
from sysid.closedloop.flatness import CROSSOVER, W_EPS, Trajectory, fitted_curves, flatness_control
from sysid.closedloop.skyhook import MEASURED, design_skyhook, skyhook_records
from sysid.errors import OptionError

__all__ = ["PUMP_STEP", "PUMP_PRESSURES"]

#: the pump's tuning step [rad]: from 0.5 deg (clear of the zero-stroke stop) to 10.5 deg
PUMP_STEP = (math.radians(0.5), math.radians(10.5))
#: the pump pressures of the tuning and the check [Pa], at the step's end
PUMP_PRESSURES = (3.5e6, 7.0e6, 10.5e6)


def _number(params: Mapping[str, str], key: str, default: float) -> float:
    if key not in params:
        return default
    try:
        v = float(params[key])
    except ValueError:
        raise OptionError(f"--set {key}={params[key]!r} must be a number") from None
    if not (math.isfinite(v) and v > 0):
        raise OptionError(f"--set {key}={params[key]!r} must be a positive number")
    return v


def _integer(params: Mapping[str, str], key: str, default: int, lo: int) -> int:
    if key not in params:
        return default
    try:
        v = int(params[key])
    except ValueError:
        raise OptionError(f"--set {key}={params[key]!r} must be an integer") from None
    if v < lo:
        raise OptionError(f"--set {key}={params[key]!r} must be >= {lo}")
    return v


def _siso(q: DesignRequest, what: str) -> None:
    if len(q.inputs) != 1 or len(q.controlled) != 1:
        raise OptionError(
            f"the {what} design drives one input and controls one output; got inputs {list(q.inputs)}, controlled "
            f"{list(q.controlled)}"
        )


def _flatness(model: Model, plant: Plant, q: DesignRequest) -> Any:
    from sysid.curves import load_curvefit

    _siso(q, "flatness")
    if q.measured != q.controlled:
        raise OptionError("the flatness law measures only the angle it controls; drop the extra measured outputs")
    p = dict(q.params)
    if ("friction" in p) != ("leakage" in p):
        raise OptionError("give both --set friction=FILE and --set leakage=FILE (curve fits), or neither")
    if "friction" in p:
        fr, lk = load_curvefit(p["friction"]), load_curvefit(p["leakage"])
    else:
        fr, lk = fitted_curves(plant)
    wc = _number(p, "crossover", q.crossover if q.crossover is not None else CROSSOVER)
    # a placeholder trajectory (rest at the operating angle): the command line binds the reference
    placeholder = Trajectory(0.0, (), (), 1.0, 1.0)
    law = flatness_control(model, plant, placeholder, friction=fr, leakage=lk, crossover=wc,
                           w_eps=_number(p, "w_eps", W_EPS), inputs=q.inputs[0], controlled=q.controlled[0],
                           u_limits=q.u_limits)  # fmt: skip
    return law.with_trajectory(Trajectory(float(law.r0[0]), (), (), 1.0, 1.0))


def _skyhook(model: Model, plant: Plant, q: DesignRequest) -> Any:
    if tuple(q.inputs) != ("i",) or tuple(q.controlled) != ("d",) or not set(q.measured) <= set(MEASURED):
        raise OptionError(
            f"the skyhook emulation drives i, controls d and measures {', '.join(MEASURED)}; got inputs "
            f"{list(q.inputs)}, measured {list(q.measured)}, controlled {list(q.controlled)}"
        )
    zeta = _number(dict(q.params), "zeta", 0.7)
    return design_skyhook(model, plant, zeta=zeta, u_limits=q.u_limits).controller


def _skyhook_mpc(model: Model, plant: Plant, q: DesignRequest) -> Any:
    if tuple(q.inputs) != ("i",) or tuple(q.controlled) != ("d",) or set(q.measured) not in ({"d"}, set(mpc.MEASURED)):
        raise OptionError(
            f"the predictive skyhook drives i, controls d and measures {', '.join(mpc.MEASURED)}; got inputs "
            f"{list(q.inputs)}, measured {list(q.measured)}, controlled {list(q.controlled)}"
        )
    p = dict(q.params)
    zeta = _number(p, "zeta", 0.7)
    seed = _integer(p, "seed", 0, 0)
    dt = chk.sample_time(_sys_of(model)[0])
    # the car's physics, identified from the rig's records, starting from the plant's datasheet
    fit = mpc.fit_car(plant, skyhook_records(plant, seed=seed), plant.params)  # type: ignore[arg-type]
    sub = max(1, math.ceil(dt / plant.integrator.max_step - 1e-9))
    sensors = dict(plant.rig_defaults.sensors) if plant.rig_defaults is not None else {}
    return mpc.PredictiveSkyhookLaw(fit.params, dt, substeps=sub, zeta=zeta, u_limits=q.u_limits, fit=fit.summary(),
                                    sensors={n: sn for n, sn in sensors.items() if n in mpc.MEASURED})  # fmt: skip


def _pid_de(model: Model, plant: Plant, q: DesignRequest) -> Any:
    p = dict(q.params)
    _siso(q, "pid-de")
    if q.measured != q.controlled:
        raise OptionError("a PID measures only the output it controls; drop the extra measured outputs")
    pressures = PUMP_PRESSURES
    if "pressures" in p:
        try:
            pressures = tuple(1e6 * float(v) for v in p["pressures"].split(",") if v.strip())
        except ValueError:
            raise OptionError(f"--set pressures={p['pressures']!r} must be comma-separated numbers (MPa)") from None
        if not pressures:
            raise OptionError("--set pressures= is empty; give pressures in MPa, e.g. 3.5,7,10.5")
    start, target = PUMP_STEP
    levels = [{"A_o": a} for a in pressure_levels(plant, pressures, theta=target)]
    tun = tune_pid_de(
        model, plant, start=start, target=target, levels=levels, popsize=_integer(p, "popsize", 5, 2),
        maxiter=_integer(p, "maxiter", 6, 1), seed=_integer(p, "seed", 0, 0), inputs=q.inputs[0],
        controlled=q.controlled[0], u_limits=q.u_limits,
    )  # fmt: skip
    c = tun.controller
    design = {
        **dict(c.design),
        "tuning": dict(tun.settings),
        "cost": tun.cost,
        "nfev": tun.nfev,
        "pressures": list(pressures),
        "overshoot": [f.overshoot for f in tun.figures],
        "rise_time": [f.rise_time for f in tun.figures],
    }
    return c.replace(design=design)


for _d in (
    Design("flatness", "flatness-based feedforward (fitted friction and leakage) + P correction", _flatness,
           plants=("rotary_vane",), params=("friction", "leakage", "crossover", "w_eps")),
    Design("skyhook", "skyhook emulation: G_ref(s) reference from a_u, inner loop on the identified actuator model",
           _skyhook, plants=("quarter_car",), params=("zeta",)),
    Design("skyhook-mpc", "skyhook emulation to 15 Hz: a predictive inner loop with a Kalman filter on the car's "
           "physics identified grey-box from the rig's records", _skyhook_mpc,
           plants=("quarter_car",), params=("zeta", "seed")),
    Design("pid-de", "PID tuned by differential evolution on the 10 deg step at three pump pressures", _pid_de,
           plants=("swashplate_pump",), params=("pressures", "popsize", "maxiter", "seed")),
):  # fmt: skip
    if _d.name not in DESIGNS:
        register_design(_d)
