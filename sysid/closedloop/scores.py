"""Closed-loop scores and the validation verdict.

A model is validated for control when a controller designed on it does on the nonlinear plant what
it does on the model: :func:`validate` runs both loops (:mod:`sysid.closedloop.runner`) with the
same reference, disturbances and sensor-noise realisation and scores them (:func:`score`).

Figures (per controlled output unless said otherwise; the plant loop's true, noise-free outputs):

======================  ======================================================================
``closed_loop_fit``     MATLAB's fit ``100 (1 - ||y_p - y_m|| / ||y_p - mean(y_p)||)`` [%] of
                        the model loop's output ``y_m`` against the plant loop's ``y_p``
                        (:func:`sysid.metrics.fit`); the common sensor noise cancels, so it
                        measures the model error the loop sees
``command_fit``         the same for the applied commands, per driven input
``tracking_rms``        ``sqrt(mean((r - y_p)^2))`` [output unit]
``overshoot``           largest overshoot over the reference steps [% of the step]
``rise_time``           longest 10-90 % rise time over the steps [s] (inf: a step never reached 90 %)
``settling_time``       longest time to stay within 2 % of the step about the new level [s]
                        (inf: a step that does not settle before the next one)
``control_effort``      ``sqrt(mean((u - u0)^2))`` of the applied command, per driven input
``saturation``          fraction of samples at which the command was clipped, per driven input
======================  ======================================================================

Step figures follow MATLAB's ``stepinfo`` (``SettlingTimeThreshold`` 0.02, ``RiseTimeLimits``
[0.1 0.9]) with the step's target level as the final value, each step measured until the next
reference change. They are NaN for references without steps (a sine).

Verdict: ``validated`` when every controlled output's closed-loop fit reaches the threshold
(default 90 %), the nonlinear loop is stable (it ran to the end, no state left its physical range,
nothing non-finite, every controlled output stayed within ``bound`` times the larger of the
reference's and the model loop's peak deviation from the operating point, and no command sat at
its limit over the last 10 % of the run while the model loop's did not -- a loop latched on an
actuator limit), and the controller stabilises its own design model. :attr:`ClosedLoopResult.reasons` lists what failed.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from plants.base import Plant
from plants.rig import Sensor
from sysid import metrics
from sysid.closedloop import _checks as chk
from sysid.closedloop.controllers import Controller, Model, _sys_of, closed_loop
from sysid.closedloop.reference import Reference
from sysid.closedloop.runner import ControlLaw, LoopRun, simulate_model, simulate_plant
from sysid.data import _freeze
from sysid.errors import DataError, OptionError

__all__ = ["StepMetrics", "step_metrics", "ClosedLoopResult", "score", "validate", "check_channels"]

Array = NDArray[np.float64]

#: the final fraction of a run over which a command pinned at its limit marks a latched loop
LATCH_FRACTION = 0.1

#: MATLAB stepinfo defaults
SETTLING_BAND = 0.02
RISE_LIMITS = (0.1, 0.9)


@dataclass(frozen=True, slots=True, eq=False)
class StepMetrics:
    """Step-response figures of one output, one entry per reference step.

    Attributes
    ----------
    times : ndarray, shape (ns,)
        Instants of the steps [s].
    sizes : ndarray, shape (ns,)
        Step sizes [output unit].
    overshoot : ndarray, shape (ns,)
        [% of the step size], >= 0.
    rise_time : ndarray, shape (ns,)
        10-90 % rise time [s]; inf if 90 % was never reached.
    settling_time : ndarray, shape (ns,)
        Time after the step from which the output stays within the band [s]; inf if it does not
        settle before the next step.
    """

    times: Array
    sizes: Array
    overshoot: Array
    rise_time: Array
    settling_time: Array

    @property
    def n(self) -> int:
        return int(self.times.size)

    def worst(self) -> tuple[float, float, float]:
        """``(max overshoot, max rise time, max settling time)``; NaN without steps."""
        if self.n == 0:
            return math.nan, math.nan, math.nan
        return float(np.max(self.overshoot)), float(np.max(self.rise_time)), float(np.max(self.settling_time))

    def summary(self) -> dict[str, Any]:
        return {
            "times": self.times.tolist(),
            "sizes": self.sizes.tolist(),
            "overshoot": self.overshoot.tolist(),
            "rise_time": self.rise_time.tolist(),
            "settling_time": self.settling_time.tolist(),
        }


def _crossing(t: Array, f: Array, level: float) -> float:
    """First time ``f`` reaches ``level`` (linear interpolation between samples); inf if never."""
    idx = np.flatnonzero(f >= level)
    if idx.size == 0:
        return math.inf
    i = int(idx[0])
    if i == 0 or f[i] == f[i - 1]:
        return float(t[i])
    return float(t[i - 1] + (level - f[i - 1]) / (f[i] - f[i - 1]) * (t[i] - t[i - 1]))


def step_metrics(
    t: ArrayLike,
    r: ArrayLike,
    y: ArrayLike,
    *,
    band: float = SETTLING_BAND,
    rise: tuple[float, float] = RISE_LIMITS,
) -> tuple[StepMetrics, ...]:
    """Overshoot, rise and settling time of ``y`` at every step of a piecewise-constant ``r``.

    Parameters
    ----------
    t : array_like, shape (N,)
        Sample times [s].
    r, y : array_like, shape (N, n)
        Reference and response, time-first.
    band : float
        Settling band as a fraction of the step size.
    rise : (float, float)
        Rise-time limits as fractions of the step.

    Returns
    -------
    tuple of StepMetrics
        One per channel. A step is every sample where ``r`` changes by more than ``1e-9`` of its
        range (a run of changes at consecutive samples, a smooth transition, is one step to the
        level it ends at); its window runs to the next step, and it counts only if the
        reference then holds for at least two samples.
    """
    t = np.asarray(t, dtype=float)
    r = np.asarray(r, dtype=float)
    y = np.asarray(y, dtype=float)
    if r.ndim == 1:
        r = r[:, None]
    if y.ndim == 1:
        y = y[:, None]
    if t.ndim != 1 or r.shape != y.shape or r.shape[0] != t.size:
        raise DataError(f"t {t.shape}, r {r.shape} and y {y.shape} must be (N,), (N, n) and (N, n)")
    band = chk.number("band", band, lo=0.0, lo_open=True)
    lo_f, hi_f = (chk.number("rise limit", v, lo=0.0) for v in rise)
    if not lo_f < hi_f <= 1.0:
        raise OptionError(f"rise limits {rise!r} must satisfy 0 <= low < high <= 1")
    out = []
    for j in range(r.shape[1]):
        rj, yj = r[:, j], y[:, j]
        span = float(np.ptp(rj)) if rj.size else 0.0
        change = np.flatnonzero(np.abs(np.diff(rj)) > 1e-9 * span) + 1 if span > 0 else np.zeros(0, dtype=int)
        # a run of consecutive changes (a smooth transition) is one step, from the level before the
        # run to the level after it; a step is measured only once the reference holds (a sine never does)
        first = change[np.concatenate([[True], np.diff(change) > 1])] if change.size else change
        last = change[np.concatenate([np.diff(change) > 1, [True]])] if change.size else change
        ends = np.append(first[1:], rj.size) if first.size else np.zeros(0, dtype=int)
        rows = []
        for k0, kl, k1 in zip(first, last, ends, strict=True):
            if k1 - kl < 2:
                continue
            old, new = rj[k0 - 1], rj[kl]
            size = new - old
            seg_t = t[k0:k1] - t[k0]
            f = (yj[k0:k1] - old) / size  # normalised response: 0 before, 1 at the target
            over = 100.0 * max(0.0, float(np.max(f)) - 1.0)
            t_lo, t_hi = _crossing(seg_t, f, lo_f), _crossing(seg_t, f, hi_f)
            rise_t = t_hi - t_lo if math.isfinite(t_hi) else math.inf
            outside = np.flatnonzero(np.abs(f - 1.0) > band)
            if outside.size == 0:
                settle = 0.0
            elif outside[-1] == f.size - 1:
                settle = math.inf
            else:
                settle = float(seg_t[outside[-1] + 1])
            rows.append((t[k0], size, over, rise_t, settle))
        arr = np.array(rows, dtype=float).reshape(-1, 5)
        cols = [np.ascontiguousarray(arr[:, i]) for i in range(5)]
        for c in cols:
            c.setflags(write=False)
        out.append(StepMetrics(*cols))
    return tuple(out)


@dataclass(frozen=True, slots=True, eq=False)
class ClosedLoopResult:
    """Scores of a controller on the nonlinear plant against its design model, and the verdict.

    Mappings are keyed by controlled output (fits, tracking, step figures) or driven input
    (command fit, effort, saturation). See the module docstring for the definitions.
    """

    validated: bool
    stable: bool
    design_stable: bool | None
    threshold: float
    closed_loop_fit: Mapping[str, float]
    command_fit: Mapping[str, float]
    tracking_rms: Mapping[str, float]
    model_tracking_rms: Mapping[str, float]
    overshoot: Mapping[str, float]
    rise_time: Mapping[str, float]
    settling_time: Mapping[str, float]
    model_overshoot: Mapping[str, float]
    model_settling_time: Mapping[str, float]
    control_effort: Mapping[str, float]
    saturation: Mapping[str, float]
    reasons: tuple[str, ...]
    steps: Mapping[str, StepMetrics]
    model_steps: Mapping[str, StepMetrics]
    design_poles: NDArray[np.complex128] | None
    plant: LoopRun
    model: LoopRun
    controller: Any

    def summary(self) -> dict[str, Any]:
        """JSON-ready figures (no time series)."""
        poles = None if self.design_poles is None else [complex(p) for p in self.design_poles]
        return {
            "validated": self.validated,
            "stable": self.stable,
            "design_stable": self.design_stable,
            "threshold": self.threshold,
            "closed_loop_fit": dict(self.closed_loop_fit),
            "command_fit": dict(self.command_fit),
            "tracking_rms": dict(self.tracking_rms),
            "model_tracking_rms": dict(self.model_tracking_rms),
            "overshoot": dict(self.overshoot),
            "rise_time": dict(self.rise_time),
            "settling_time": dict(self.settling_time),
            "model_overshoot": dict(self.model_overshoot),
            "model_settling_time": dict(self.model_settling_time),
            "control_effort": dict(self.control_effort),
            "saturation": dict(self.saturation),
            "reasons": list(self.reasons),
            "completed": self.plant.completed,
            "failure": self.plant.failure,
            "samples": self.plant.N,
            "dt": self.plant.dt,
            "design_poles": poles,
            "steps": {k: v.summary() for k, v in self.steps.items()},
        }


def _fit_or_nan(y: Array, yhat: Array) -> Array:
    try:
        return metrics.fit(y, yhat)
    except DataError:
        # a constant plant response (nothing excited): the fit has no normaliser
        out = np.full(y.shape[1], math.nan)
        for j in range(y.shape[1]):
            if np.ptp(y[:, j]) > 0:
                out[j] = float(metrics.fit(y[:, j], yhat[:, j])[0])
        return out


def score(
    plant_run: LoopRun,
    model_run: LoopRun,
    *,
    threshold: float = 90.0,
    bound: float = 10.0,
    design_poles: ArrayLike | None = None,
    controller: Any = None,
) -> ClosedLoopResult:
    """Score a plant loop against the model loop of the same controller and reference.

    Parameters
    ----------
    plant_run, model_run : LoopRun
        From :func:`~sysid.closedloop.runner.simulate_plant` and
        :func:`~sysid.closedloop.runner.simulate_model` with the same controller and reference.
    threshold : float
        Closed-loop fit [%] every controlled output must reach.
    bound : float
        Largest accepted ratio of the plant loop's peak output deviation to the larger of the
        reference's and the model loop's (module docstring), > 1.
    design_poles : array_like of complex, optional
        Poles of the controller with its design model (:func:`closed_loop`); their stability is
        part of the verdict.
    controller : optional
        Kept in the result for reports.
    """
    if not (isinstance(plant_run, LoopRun) and isinstance(model_run, LoopRun)):
        raise OptionError("score takes two LoopRun objects (the plant loop and the model loop)")
    if plant_run.system != "plant" or model_run.system != "model":
        raise OptionError("score(plant_run, model_run): pass the plant loop first and the model loop second")
    if (plant_run.controlled, plant_run.driven, plant_run.N) != (model_run.controlled, model_run.driven, model_run.N):
        raise OptionError(
            "the plant and model runs are not of the same controller and reference (channels or length differ)"
        )
    threshold = chk.number("threshold", threshold)
    if threshold > 100.0:
        raise OptionError(f"threshold={threshold:g} % can never be reached (a fit is at most 100 %); give one <= 100")
    bound = chk.number("bound", bound, lo=1.0, lo_open=True)
    ctl, drv = plant_run.controlled, plant_run.driven
    reasons: list[str] = []
    if not plant_run.completed:
        reasons.append(f"the nonlinear loop stopped: {plant_run.failure}")
    if not model_run.completed:
        reasons.append(f"the model loop stopped: {model_run.failure}")
    n = min(plant_run.n, model_run.n)
    yp = plant_run.controlled_outputs()
    ym = model_run.controlled_outputs()
    r = plant_run.r
    u0, r0 = plant_run.u0, plant_run.r0
    # stability of the nonlinear loop: ran to the end, finite, bounded
    stable = plant_run.completed and bool(np.all(np.isfinite(plant_run.y))) and bool(np.all(np.isfinite(plant_run.x)))
    for j, name in enumerate(ctl):
        dev_p = float(np.max(np.abs(yp[:, j] - r0[j]))) if plant_run.n else 0.0
        ref_scale = max(
            float(np.max(np.abs(r[:, j] - r0[j]))) if r.shape[0] else 0.0,
            float(np.max(np.abs(ym[:, j] - r0[j]))) if model_run.n and np.all(np.isfinite(ym[:, j])) else 0.0,
        )
        if ref_scale > 0 and not dev_p <= bound * ref_scale:
            stable = False
            reasons.append(
                f"{name}: the nonlinear loop is unbounded (peak deviation {dev_p:.4g} > {bound:g} x {ref_scale:.4g})"
            )
    # a loop held at an actuator limit while the model loop is not (positive feedback latched on
    # the limit, the typical end of a wrong-sign or unstable design with a stiff plant)
    tail = max(1, int(LATCH_FRACTION * plant_run.n))
    if plant_run.completed and model_run.completed and plant_run.n >= 10:
        for j, name in enumerate(drv):
            if np.all(plant_run.saturated[-tail:, j]) and not np.any(model_run.saturated[-tail:, j]):
                stable = False
                reasons.append(
                    f"{name}: the nonlinear loop is latched at the actuator limit over the last "
                    f"{100 * LATCH_FRACTION:g} % of the run (the model loop is not)"
                )
    if not stable and not reasons:
        reasons.append("the nonlinear loop produced non-finite values")
    # closed-loop fit on the common samples (only meaningful for complete runs)
    if plant_run.completed and model_run.completed and n >= 2:
        fits = _fit_or_nan(yp[:n], ym[:n])
        cfits = _fit_or_nan(plant_run.u_applied[:n], model_run.u_applied[:n])
    else:
        fits = np.full(len(ctl), math.nan)
        cfits = np.full(len(drv), math.nan)
    for j, name in enumerate(ctl):
        if not np.isfinite(fits[j]) or fits[j] < threshold:
            why = (
                "undefined (the run did not complete or the output did not move)"
                if not np.isfinite(fits[j])
                else f"{fits[j]:.2f} %"
            )
            reasons.append(f"{name}: closed-loop fit {why} < {threshold:g} %")
    poles = None
    design_stable = None
    if design_poles is not None:
        poles = np.asarray(design_poles, dtype=complex).ravel()
        poles.setflags(write=False)
        design_stable = bool(poles.size == 0 or np.max(np.abs(poles)) < 1.0)
        if not design_stable:
            reasons.append(
                f"the controller does not stabilise its design model (largest closed-loop pole "
                f"|z| = {np.max(np.abs(poles)):.6g})"
            )
    t = plant_run.t
    steps = step_metrics(t, r[: plant_run.n], yp) if plant_run.n >= 2 else ()
    msteps = step_metrics(model_run.t, model_run.r, ym) if model_run.n >= 2 else ()

    def per(names: tuple[str, ...], vals: Any) -> Mapping[str, float]:
        return _freeze({k: float(v) for k, v in zip(names, vals, strict=True)})

    def rms(a: Array) -> Array:
        return np.sqrt(np.mean(a**2, axis=0)) if a.shape[0] else np.full(a.shape[1], math.nan)

    worst = [s.worst() for s in steps] or [(math.nan,) * 3] * len(ctl)
    mworst = [s.worst() for s in msteps] or [(math.nan,) * 3] * len(ctl)
    return ClosedLoopResult(
        validated=not reasons,
        stable=stable,
        design_stable=design_stable,
        threshold=threshold,
        closed_loop_fit=per(ctl, fits),
        command_fit=per(drv, cfits),
        tracking_rms=per(ctl, rms(r[: plant_run.n] - yp)),
        model_tracking_rms=per(ctl, rms(model_run.r - ym)),
        overshoot=per(ctl, [w[0] for w in worst]),
        rise_time=per(ctl, [w[1] for w in worst]),
        settling_time=per(ctl, [w[2] for w in worst]),
        model_overshoot=per(ctl, [w[0] for w in mworst]),
        model_settling_time=per(ctl, [w[2] for w in mworst]),
        control_effort=per(drv, rms(plant_run.u_applied - u0)),
        saturation=per(drv, np.mean(plant_run.saturated, axis=0) if plant_run.n else np.full(len(drv), math.nan)),
        reasons=tuple(reasons),
        steps=_freeze_steps(ctl, steps),
        model_steps=_freeze_steps(ctl, msteps),
        design_poles=poles,
        plant=plant_run,
        model=model_run,
        controller=controller,
    )


def _freeze_steps(names: tuple[str, ...], steps: tuple[StepMetrics, ...]) -> Mapping[str, StepMetrics]:
    return MappingProxyType(dict(zip(names, steps, strict=False)))


def check_channels(model: Model, plant: Plant) -> None:
    """Refuse a model whose channels are not the plant's (names, and units where both have them).

    Raises
    ------
    OptionError
        ``model/plant channel mismatch: ...`` naming the offending channels.
    """
    if not isinstance(plant, Plant):
        raise OptionError(f"plant must be a plants.base.Plant, got {type(plant).__name__}")
    sys, _, _, ident = _sys_of(model)
    for kind, mnames, pnames, punits, munits in (
        ("inputs", tuple(sys.input_labels), plant.input_names, plant.input_units, ident.input_units if ident else ()),
        (
            "outputs",
            tuple(sys.output_labels),
            plant.output_names,
            plant.output_units,
            ident.output_units if ident else (),
        ),
    ):
        missing = [n for n in mnames if n not in pnames]
        if missing:
            raise OptionError(
                f"model/plant channel mismatch: the model's {kind} {missing} are not {kind} of {plant.name} "
                f"({', '.join(pnames)}); validate a model identified on this plant's channels"
            )
        for n, u in zip(mnames, munits or ("",) * len(mnames), strict=True):
            pu = punits[pnames.index(n)]
            if u and pu and u != pu:
                raise OptionError(
                    f"model/plant channel mismatch: {n!r} is in {u!r} in the model but in {pu!r} in {plant.name}"
                )


def validate(
    model: Model,
    plant: Plant,
    controller: ControlLaw,
    reference: Reference | ArrayLike,
    *,
    sensors: Mapping[str, Sensor] | Sensor | None = None,
    disturbance: Mapping[str, ArrayLike] | None = None,
    disturbance_at_samples: Mapping[str, ArrayLike] | None = None,
    seed: int = 0,
    threshold: float = 90.0,
    bound: float = 10.0,
    x0: ArrayLike | None = None,
    hold: Mapping[str, float] | None = None,
    integrator: Any = None,
) -> ClosedLoopResult:
    """Run ``controller`` on the nonlinear ``plant`` and on ``model``; score and judge.

    Both loops get the same reference, disturbance, sensor models and noise realisation
    (``seed``) and the same command limits (the controller's and the plant's). Inputs of the
    model the controller does not drive are held at the model's operating values in both loops
    (unless ``hold`` says otherwise); other plant inputs at the plant's nominal values.

    Parameters
    ----------
    model : IdentifiedModel or control.StateSpace
        The model the controller was designed on (channels named as the plant's).
    plant : Plant
    controller : Controller or ControlLaw
    reference : Reference or array_like, shape (N, nr)
    sensors, disturbance, disturbance_at_samples, seed, x0, integrator
        As :func:`~sysid.closedloop.runner.simulate_plant`.
    threshold, bound
        As :func:`score`.
    hold : mapping input name -> float, optional

    Returns
    -------
    ClosedLoopResult
    """
    check_channels(model, plant)
    sys, u0, _, _ = _sys_of(model)
    ins = tuple(sys.input_labels)
    hold_all = {n: float(u0[i]) for i, n in enumerate(ins) if n not in controller.inputs}
    hold_all.update(dict(hold or {}))
    hold_model = {k: v for k, v in hold_all.items() if k in ins}
    idrive = [plant.input_names.index(n) for n in controller.inputs if n in plant.input_names]
    plim = plant.input_limits[idrive] if len(idrive) == len(controller.inputs) else None
    prun = simulate_plant(
        plant,
        controller,
        reference,
        x0=x0,
        hold=hold_all,
        sensors=sensors,
        disturbance=disturbance,
        disturbance_at_samples=disturbance_at_samples,
        seed=seed,
        integrator=integrator,
    )
    mrun = simulate_model(
        model,
        controller,
        reference,
        hold=hold_model,
        sensors=sensors,
        disturbance=disturbance,
        disturbance_at_samples=disturbance_at_samples,
        seed=seed,
        input_limits=plim,
    )
    poles = None
    if isinstance(controller, Controller):
        cl = closed_loop(model, controller)
        poles = np.linalg.eigvals(np.asarray(cl.A)) if cl.nstates else np.zeros(0, dtype=complex)
    return score(prun, mrun, threshold=threshold, bound=bound, design_poles=poles, controller=controller)
