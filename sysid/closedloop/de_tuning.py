"""PID tuned by differential evolution on the step response (Aly & Al-Marakeby; PLANTS.md sec. 3).

The paper tunes the swashplate's PID with a genetic algorithm on the rise time and overshoot of
the 10 deg swashplate step, and stresses that the plate's gain changes with the pump pressure
(the pressure torques ``K1 P + K2 P theta`` add about 72 N m/rad of stiffness at 7 MPa). Here
:func:`scipy.optimize.differential_evolution` (Storn & Price, *J. Global Optim.* 11, 1997) tunes
``Kp, Ti, Td`` (searched on log scales; ``Tf = Td / 10``) of :func:`sysid.closedloop.pid` on the
*nonlinear plant*, each candidate's step run in the compiled loop
(:func:`sysid.closedloop.simulate_plant`), at every pressure level at once: the cost of a
candidate is the worst over the levels of

    J = t_r + w_os OS + w_e E,

with ``t_r`` the 10-90 % rise time [s] (the run's length when 90 % is never reached), ``OS`` the
overshoot [% of the step] and ``E`` the mean absolute error over the last fifth of the run [% of
the step] (a slow integral creep that would overshoot after the run is caught here), ``w_os =
w_e = 0.1 s`` per %: one per cent of overshoot costs as much as 100 ms of rise time. A run that
stops (a state out of range) costs :data:`FAILED`.

The pressure levels are orifice areas ``A_o`` (:func:`pressure_levels`: the areas that give the
wanted pressures at the step's target angle, from the quasi-steady pressure of PLANTS.md). The
tuned PID is checked (:func:`step_check`) on longer runs through the rig's sensors.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any, Literal

import numpy as np
import scipy.optimize
from numpy.typing import ArrayLike, NDArray

from plants.base import Plant
from plants.rig import Sensor
from sysid.closedloop import _checks as chk
from sysid.closedloop.controllers import Controller, Model, design_model
from sysid.closedloop.pid import PIDGains, pid
from sysid.closedloop.runner import LoopRun, simulate_plant
from sysid.closedloop.scores import step_metrics
from sysid.data import _freeze
from sysid.errors import OptionError, SysIdError

__all__ = [
    "FAILED",
    "pressure_levels",
    "StepFigures",
    "step_check",
    "DETuning",
    "tune_pid_de",
]

Array = NDArray[np.float64]

#: the cost of a candidate whose run stopped
FAILED = 10.0
#: weights of the cost [s per %]
W_OVERSHOOT = 0.1
W_ERROR = 0.1


def pressure_levels(plant: Plant, pressures: Sequence[float], *, theta: float) -> tuple[float, ...]:
    """Orifice areas ``A_o`` [m^2] that give ``pressures`` [Pa] at the swashplate angle ``theta`` [rad].

    From the quasi-steady flow balance ``K_D omega_p tan(theta) = Ct P + Cd A_o sqrt(2/rho) sqrt(P)``
    (PLANTS.md sec. 3): ``A_o = (K_D omega_p tan(theta) - Ct P) / (Cd sqrt(2 P / rho))``.
    """
    if getattr(plant, "name", None) != "swashplate_pump":
        raise OptionError(f"pressure levels are the swashplate pump's; got {getattr(plant, 'name', plant)!r}")
    th = chk.number("theta", theta, lo=0.0, lo_open=True)
    chk.items("pressures", pressures, "a non-empty sequence of pressures [Pa]", min_len=1)
    pp = plant.params
    q = plant.derived()["K_D"] * pp.omega_p * math.tan(th)  # type: ignore[attr-defined]
    lo, hi = plant.inputs[plant.index("input", "A_o")].limits
    out = []
    for P in pressures:
        P = chk.number("pressure", P, lo=0.0, lo_open=True)
        Ao = (q - pp.Ct * P) / (pp.Cd * math.sqrt(2.0 * P / pp.rho))
        if not lo <= Ao <= hi:
            raise OptionError(
                f"{P:g} Pa at {math.degrees(th):g} deg needs A_o = {Ao:.4g} m^2, outside [{lo:g}, {hi:g}]; choose "
                "another pressure"
            )
        out.append(float(Ao))
    return tuple(out)


@dataclass(frozen=True, slots=True)
class StepFigures:
    """One step run's figures: ``overshoot`` and ``final_error`` [% of the step], ``rise_time`` and
    ``settling_time`` [s] (inf: never), and the run."""

    overshoot: float
    rise_time: float
    settling_time: float
    final_error: float
    run: LoopRun


def _start(plant: Plant, name: str, value: float, inp: str, hold: Mapping[str, float]) -> Array:
    u = plant.nominal_input.copy()
    for k, v in hold.items():
        u[plant.index("input", k)] = v
    return plant.operating_point(u, fix_states={name: value}, free_inputs=(inp,)).x


def step_check(
    plant: Plant,
    controller: Controller,
    *,
    start: float,
    target: float,
    duration: float,
    hold: Mapping[str, float] | None = None,
    sensors: Mapping[str, Sensor] | Sensor | None = None,
    seed: int = 0,
    engine: Literal["auto", "compiled", "python"] = "auto",
) -> StepFigures:
    """Step the controlled output from rest at ``start`` to ``target`` and measure the response.

    The plant starts in the steady state that holds the controlled state at ``start`` (its
    driven input solved, the other inputs at ``hold`` or nominal); the reference is ``target``
    from the second sample on. Overshoot is ``max(y) - target`` (``min`` for a downward step),
    over the whole run, in % of the step. ``engine`` as :func:`~sysid.closedloop.runner.simulate_plant`.
    """
    if not isinstance(controller, Controller):
        raise OptionError(f"controller must be a Controller, got {type(controller).__name__}")
    name = controller.controlled[0]
    if name not in plant.state_names:
        raise OptionError(f"the controlled output {name!r} is not a state of {plant.name}; step_check needs one")
    a, b = chk.number("start", start), chk.number("target", target)
    if a == b:
        raise OptionError("start and target are equal: no step")
    N = int(round(chk.number("duration", duration, lo=0.0, lo_open=True) / controller.dt))
    if N < 10:
        raise OptionError(f"duration {duration:g} s is under 10 samples")
    held = dict(hold or {})
    x0 = _start(plant, name, a, controller.inputs[0], held)
    r = np.full((N, 1), b)
    r[0] = a
    run = simulate_plant(plant, controller, r, x0=x0, hold=held or None, sensors=sensors, seed=seed, engine=engine)
    if not run.completed:
        return StepFigures(math.inf, math.inf, math.inf, math.inf, run)
    y = run.output(name)
    step = b - a
    m = step_metrics(run.t, run.r, y[:, None])[0]
    over = 100.0 * max(0.0, float(np.max((y - b) / step)))
    tail = y[-max(1, N // 5) :]
    err = 100.0 * float(np.mean(np.abs(tail - b))) / abs(step)
    rise = float(m.rise_time[0]) if m.n else math.inf
    settle = float(m.settling_time[0]) if m.n else math.inf
    return StepFigures(over, rise, settle, err, run)


@dataclass(frozen=True, eq=False)
class DETuning:
    """Result of :func:`tune_pid_de`.

    Attributes
    ----------
    gains : PIDGains
    controller : Controller
    cost : float
        Worst-level cost of the tuned gains [s].
    nfev : int
        Cost evaluations (each one run per level).
    levels : tuple of mapping
        The held inputs of each level (``{"A_o": ...}``).
    figures : tuple of StepFigures
        The tuned gains' tuning runs, one per level.
    bounds : tuple of (float, float)
        The search box, log10 of ``Kp`` [input/output unit], ``Ti`` [s], ``Td`` [s].
    settings : mapping
        Step, duration, DE options: JSON-ready.
    """

    gains: PIDGains
    controller: Controller
    cost: float
    nfev: int
    levels: tuple[Mapping[str, float], ...]
    figures: tuple[StepFigures, ...]
    bounds: tuple[tuple[float, float], ...]
    settings: Mapping[str, Any]

    def __post_init__(self) -> None:
        object.__setattr__(self, "levels", tuple(MappingProxyType(dict(l)) for l in self.levels))
        object.__setattr__(self, "settings", _freeze(dict(self.settings)))


def _gains(z: Array) -> PIDGains:
    Kp, Ti, Td = (10.0 ** float(v) for v in z)
    return PIDGains(Kp, Kp / Ti, Kp * Td, Td / 10.0)


def tune_pid_de(
    model: Model,
    plant: Plant,
    *,
    start: float,
    target: float,
    levels: Sequence[Mapping[str, float]],
    duration: float = 0.3,
    bounds: Sequence[tuple[float, float]] | None = None,
    popsize: int = 5,
    maxiter: int = 6,
    seed: int = 0,
    inputs: str | None = None,
    controlled: str | None = None,
    u_limits: ArrayLike | None = None,
) -> DETuning:
    """Tune a PID by differential evolution on the worst step cost over ``levels`` (module docstring).

    Parameters
    ----------
    model : IdentifiedModel or control.StateSpace
        Gives the channels, operating point, sample time and the gain scale of the default bounds.
    plant : Plant
        The plant the candidates run on (the compiled loop when it is a compiled RK4 plant).
    start, target : float
        The step of the controlled state [output unit].
    levels : sequence of mapping
        Held inputs per level (e.g. ``[{"A_o": a} for a in pressure_levels(...)]``).
    duration : float
        Length of each tuning run [s].
    bounds : sequence of 3 (float, float), optional
        Box of ``log10 Kp, log10 Ti, log10 Td``. Default ``Kp`` within 0.3 to 30 times the model's
        inverse static gain, ``Ti`` from 2 ``dt`` to 1 s, ``Td`` from ``dt / 10`` to 0.1 s.
    popsize, maxiter, seed : int
        Of :func:`scipy.optimize.differential_evolution` (population ``popsize x 3``; no polishing).
    u_limits : array_like, shape (1, 2), optional
        Default the plant's limits of the driven input.
    """
    dm = design_model(model, inputs=inputs, controlled=controlled)
    if dm.nu != 1 or dm.nr != 1:
        raise OptionError("tune_pid_de is single-input single-output; choose inputs= and controlled=")
    if not levels:
        raise OptionError("levels is empty; give at least one set of held inputs")
    if chk.number("start", start) == chk.number("target", target):
        raise OptionError("start and target are equal: no step to tune on")
    if dm.controlled[0] not in plant.state_names:
        raise OptionError(f"the controlled output {dm.controlled[0]!r} is not a state of {plant.name}; the step starts "
                          "from a steady state that holds it")  # fmt: skip
    if isinstance(levels, Mapping) or not isinstance(levels, Sequence):
        raise OptionError("levels must be a sequence of mappings input name -> held value, e.g. [{'A_o': 2.7e-6}]")
    for l in levels:
        if not isinstance(l, Mapping):
            raise OptionError(f"each level must be a mapping input name -> held value, got {type(l).__name__}")
    lv = tuple({k: chk.number(f"level {k}", v) for k, v in l.items()} for l in levels)
    for l in lv:
        for k in l:
            plant.index("input", k)
    for n, v, lo in (("popsize", popsize, 2), ("maxiter", maxiter, 1), ("seed", seed, 0)):
        if isinstance(v, bool) or not isinstance(v, int) or v < lo:
            raise OptionError(f"{n}={v!r} must be an integer >= {lo}")
    dur = chk.number("duration", duration, lo=0.0, lo_open=True)
    if int(round(dur / dm.dt)) < 10:
        raise OptionError(f"duration {dur:g} s is under 10 samples of {dm.dt:g} s")
    lim = plant.input_limits[[plant.index("input", dm.inputs[0])]] if u_limits is None else u_limits
    lim = chk.limits("u_limits", lim, 1)
    if bounds is None:
        K0 = 1.0 / max(abs(float(dm.gain()[0, 0])), 1e-300)
        h = dm.dt
        box = ((math.log10(0.3 * K0), math.log10(30.0 * K0)), (math.log10(2 * h), 0.0), (math.log10(h / 10), -1.0))
    else:
        what = "three (low, high) pairs with low < high: log10 of Kp, Ti, Td"
        pairs = [chk.items(f"bounds[{k}]", b, f"a (low, high) pair (bounds are {what})", n=2)
                 for k, b in enumerate(chk.items("bounds", bounds, what, n=3))]  # fmt: skip
        box = tuple((chk.number("bound", a), chk.number("bound", b)) for a, b in pairs)
        if any(a >= b for a, b in box):
            raise OptionError("bounds must be three (low, high) pairs with low < high: log10 of Kp, Ti, Td")
    # the step's start states, before the search (an infeasible start would surface from inside it)
    for l in lv:
        _start(plant, dm.controlled[0], chk.number("start", start), dm.inputs[0], l)

    def controller(z: Array) -> Controller:
        return pid(model, _gains(z), inputs=dm.inputs, controlled=dm.controlled, u_limits=lim)

    def level_cost(f: StepFigures) -> float:
        if not f.run.completed:
            return FAILED
        rise = f.rise_time if math.isfinite(f.rise_time) else dur
        return rise + W_OVERSHOOT * f.overshoot + W_ERROR * f.final_error

    def cost(z: Array) -> float:
        c = controller(z)
        worst = 0.0
        for l in lv:
            worst = max(worst, level_cost(step_check(plant, c, start=start, target=target, duration=dur, hold=l)))
            if worst >= FAILED:
                break
        return worst

    try:
        res = scipy.optimize.differential_evolution(
            cost, box, popsize=popsize, maxiter=maxiter, seed=seed, polish=False, tol=0.0, init="latinhypercube"
        )
    except RuntimeError as e:  # scipy wraps the cost's errors in its generic map-like RuntimeError
        inner = e.__cause__ or e.__context__
        if isinstance(inner, SysIdError):
            raise inner from None
        raise
    c = controller(res.x)
    figs = tuple(step_check(plant, c, start=start, target=target, duration=dur, hold=l) for l in lv)
    return DETuning(
        gains=_gains(res.x), controller=c, cost=float(res.fun), nfev=int(res.nfev), levels=lv, figures=figs,
        bounds=box,
        settings={"start": start, "target": target, "duration": dur, "popsize": popsize, "maxiter": maxiter,
                  "seed": seed, "w_overshoot": W_OVERSHOOT, "w_error": W_ERROR, "levels": [dict(l) for l in lv]},
    )  # fmt: skip
