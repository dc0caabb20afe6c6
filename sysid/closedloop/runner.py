"""Closing the loop: a controller around the nonlinear plant, and around its linear design model.

Both loops run the same per-sample sequence at the controller's sample time ``dt``:

1. *measure*: ``y[k]`` from the state at ``t_k`` plus the sensor model (noise, bias, drift,
   quantisation of :class:`plants.rig.Sensor`, the noise drawn from ``seed`` so that both loops
   see the same realisation);
2. *compute*: the controller's command, clipped to the actuator limits (the controller's, and
   for the plant its inputs' physical limits); the controller is told the applied command
   (anti-windup);
3. *apply*: the command, plus an optional input disturbance, held over ``[t_k, t_k+1)`` (zero
   order hold): the plant is integrated with :meth:`plants.base.Plant.step` (its own integrator),
   the model advances one step.

A strictly proper controller (no measurement feedthrough) computes first and the outputs are
measured with the new command applied, as a discrete model ``y[k] = C x[k] + D u[k]`` states;
otherwise ``y[k]`` is measured under the previous command (see :mod:`sysid.closedloop.controllers`).
Either way the exogenous inputs (held inputs and disturbances) enter the measurement with this
sample's values, as in :func:`plants.rig.run_experiment` (``y[k] = h(x[k], u[k])``): a disturbance
is not a command the controller has yet to compute, and an output with direct feedthrough from it
(a wheel accelerometer and the road height) sees it at ``t_k``. Where the held value of a
disturbance is not its value at the instant (a road height held at its interval mean), the
instantaneous values can be given separately (``disturbance_at_samples``).
Inputs the controller does not drive are held at their operating values. The plant run stops at
the first sample whose state leaves its physical range (:meth:`~plants.base.Plant.state_violations`)
or when the integration fails, and says so in :attr:`LoopRun.failure`.

Any object with the attributes and methods of :class:`ControlLaw` can be run (the linear
:class:`~sysid.closedloop.controllers.Controller`, or a nonlinear law such as a flatness-based
feedforward).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, Literal, Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from plants.base import CompiledPlant, Integrator, Plant
from plants.rig import Sensor
from sysid.closedloop import _checks as chk
from sysid.closedloop import _compiled
from sysid.closedloop.controllers import Controller, Model, _sys_of, design_model
from sysid.closedloop.reference import Reference
from sysid.errors import DimensionError, OptionError, PlantError, SolverError

__all__ = ["ControlLaw", "LawState", "LoopRun", "simulate_plant", "simulate_model"]

Array = NDArray[np.float64]


class LawState(Protocol):
    """The runtime of a control law during one run."""

    def command(self, t: float, r: Array, y: Array | None) -> Array:
        """Command [input units] before the limits, from the reference (nr,) and measurement (nm,);
        ``y`` is None for a strictly proper law."""
        ...

    def update(self, t: float, r: Array, y: Array, u_applied: Array) -> None:
        """Advance the law's state with the measurement and the command actually applied."""
        ...


@runtime_checkable
class ControlLaw(Protocol):
    """What the runner needs of a controller (a :class:`~sysid.closedloop.controllers.Controller` is one)."""

    dt: float
    inputs: tuple[str, ...]
    measured: tuple[str, ...]
    controlled: tuple[str, ...]
    u0: Array
    y0: Array
    u_limits: Array

    @property
    def r0(self) -> Array: ...

    @property
    def strictly_proper(self) -> bool: ...

    def start(self) -> LawState: ...

    def describe(self) -> dict[str, Any]: ...


@dataclass(frozen=True, slots=True, eq=False)
class LoopRun:
    """One closed-loop run (arrays read-only, time-first, ``n`` samples completed).

    Attributes
    ----------
    system : {"plant", "model"}
    dt : float
    t : ndarray, shape (n,)
    r : ndarray, shape (n, nr)
        Reference of the controlled outputs.
    y : ndarray, shape (n, ny)
        True (noise-free) outputs of the system, every output.
    y_measured : ndarray, shape (n, nm)
        What the controller received (sensor model applied).
    u_command : ndarray, shape (n, nu_c)
        Controller commands before the limits.
    u_applied : ndarray, shape (n, nu_c)
        Commands after the limits.
    u : ndarray, shape (n, nu)
        Every input of the system as applied (held inputs and disturbances included).
    x : ndarray, shape (n, nx)
        States at the sample instants.
    completed : bool
        Whether all ``N`` samples ran.
    failure : str
        Why the run stopped early ("" when it completed).
    N : int
        Samples asked for.
    u0, r0 : ndarray, shapes (nu_c,), (nr,)
        The controller's operating command and reference.
    """

    system: Literal["plant", "model"]
    dt: float
    t: Array
    r: Array
    y: Array
    y_measured: Array
    u_command: Array
    u_applied: Array
    u: Array
    x: Array
    output_names: tuple[str, ...]
    input_names: tuple[str, ...]
    state_names: tuple[str, ...]
    controlled: tuple[str, ...]
    measured: tuple[str, ...]
    driven: tuple[str, ...]
    completed: bool
    failure: str
    N: int
    u0: Array
    r0: Array

    @property
    def n(self) -> int:
        """Samples completed."""
        return int(self.t.size)

    def output(self, name: str) -> Array:
        """True output ``name``, shape (n,)."""
        if name not in self.output_names:
            raise OptionError(
                f"the {self.system} has no output {name!r}; its outputs are {', '.join(self.output_names)}"
            )
        return self.y[:, self.output_names.index(name)]

    def controlled_outputs(self) -> Array:
        """True values of the controlled outputs, shape (n, nr)."""
        return self.y[:, [self.output_names.index(c) for c in self.controlled]]

    @property
    def saturated(self) -> NDArray[np.bool_]:
        """Samples where a command was clipped, shape (n, nu_c)."""
        return self.u_command != self.u_applied


# ---------------------------------------------------------------------------------------------
# shared pieces
# ---------------------------------------------------------------------------------------------
def _check_law(law: Any) -> None:
    if not isinstance(law, ControlLaw):
        raise OptionError(
            f"controller is a {type(law).__name__}; pass a sysid.closedloop.Controller or an object with the "
            "ControlLaw attributes (dt, inputs, measured, controlled, u0, y0, u_limits, r0, strictly_proper, start)"
        )


def _reference(reference: Reference | ArrayLike, law: ControlLaw) -> Array:
    if isinstance(reference, Reference):
        return reference.signal(law.dt, law.controlled, law.r0)
    r = np.array(reference, dtype=float)
    nr = len(law.controlled)
    if r.ndim == 1 and nr == 1:
        r = r[:, None]
    if r.ndim != 2 or r.shape[1] != nr:
        if r.ndim == 2 and r.shape[0] == nr and r.shape[1] != nr:
            raise DimensionError(
                f"reference has shape {r.shape} but should be (N, {nr}); pass time-first arrays (transpose it)"
            )
        raise DimensionError(
            f"reference has shape {r.shape} but should be (N, {nr}) for outputs {list(law.controlled)}"
        )
    if r.shape[0] < 2 or not np.all(np.isfinite(r)):
        raise DimensionError("reference must have at least 2 finite samples")
    return r


def _sensor_offsets(
    law: ControlLaw, sensors: Mapping[str, Sensor] | Sensor | None, N: int, seed: int
) -> tuple[Array, Array]:
    """Per-sample additive sensor terms ``bias + drift t + noise`` (N, nm) and resolutions (nm,).

    :meth:`plants.rig.Sensor.apply` measures a whole record; a loop needs each sample when it
    happens, so the same model is applied here sample by sample. A noise level given as an SNR
    refers to the whole record's output variance, which a running loop does not know yet.
    """
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise OptionError(f"seed {seed!r} must be a non-negative integer")
    if sensors is None:
        sens = {n: Sensor() for n in law.measured}
    elif isinstance(sensors, Sensor):
        sens = {n: sensors for n in law.measured}
    elif isinstance(sensors, Mapping):
        bad = [k for k, v in sensors.items() if not isinstance(v, Sensor)]
        if bad:
            raise OptionError(f"sensors {bad} are not plants.rig.Sensor objects")
        sens = {n: sensors.get(n, Sensor()) for n in law.measured}
    else:
        raise OptionError(f"sensors must be a Sensor or a mapping output name -> Sensor, got {type(sensors).__name__}")
    rng = np.random.default_rng(int(seed))
    noise = rng.standard_normal((N, len(law.measured)))
    t = np.arange(N, dtype=float)
    off = np.empty((N, len(law.measured)))
    res = np.zeros(len(law.measured))
    for j, name in enumerate(law.measured):
        s = sens[name]
        if s.snr_db is not None:
            raise OptionError(
                f"the sensor of {name!r} gives its noise as an SNR, which refers to a whole record; closed-loop runs "
                "need noise_std"
            )
        off[:, j] = s.bias + s.drift * law.dt * t + s.noise_std * noise[:, j]
        res[j] = s.resolution
    return off, res


def _disturbance(
    disturbance: Mapping[str, ArrayLike] | None, names: tuple[str, ...], N: int, what: str
) -> Array | None:
    if not disturbance:
        return None
    if not isinstance(disturbance, Mapping):
        raise OptionError("disturbance must be a mapping input name -> (N,) array or number [input units]")
    d = np.zeros((N, len(names)))
    for k, v in disturbance.items():
        if k not in names:
            raise OptionError(f"disturbance on {k!r}, which is not an input of the {what} (inputs: {', '.join(names)})")
        a = np.asarray(v, dtype=float)
        if a.ndim == 0:
            a = np.full(N, float(a))
        if a.shape != (N,):
            raise DimensionError(
                f"disturbance on {k!r} has shape {a.shape} but should be ({N},) (one value per sample)"
            )
        if not np.all(np.isfinite(a)):
            raise DimensionError(f"disturbance on {k!r} has non-finite values")
        d[:, names.index(k)] = a
    return d


def _limits(law: ControlLaw, *extra: ArrayLike | None) -> tuple[Array, Array]:
    """The command limits: the controller's intersected with each of ``extra`` ((nu_c, 2) or None)."""
    lim = np.array(law.u_limits, dtype=float)
    for e in extra:
        if e is None:
            continue
        e = chk.limits("input_limits", e, len(law.inputs))
        lim = np.column_stack([np.maximum(lim[:, 0], e[:, 0]), np.minimum(lim[:, 1], e[:, 1])])
        if not np.all(lim[:, 0] < lim[:, 1]):
            raise OptionError(
                f"the controller's limits {np.asarray(law.u_limits).tolist()} and the input limits {e.tolist()} "
                "do not overlap"
            )
    return lim[:, 0].copy(), lim[:, 1].copy()


def _base_input(
    names: tuple[str, ...], default: Array, law: ControlLaw, hold: Mapping[str, float] | None, what: str
) -> tuple[Array, list[int]]:
    """Inputs at the start: held inputs at ``hold`` (or ``default``), driven ones at the law's ``u0``."""
    missing = [n for n in law.inputs if n not in names]
    if missing:
        raise OptionError(
            f"the controller drives {missing}, which are not inputs of the {what} (inputs: {', '.join(names)})"
        )
    u = np.array(default, dtype=float)
    for k, v in (hold or {}).items():
        if k not in names:
            raise OptionError(f"held input {k!r} is not an input of the {what} (inputs: {', '.join(names)})")
        if k in law.inputs:
            raise OptionError(f"input {k!r} is driven by the controller; it cannot also be held")
        u[names.index(k)] = chk.number(f"held value of {k!r}", v)
    idrive = [names.index(n) for n in law.inputs]
    u[idrive] = np.asarray(law.u0, dtype=float)
    return u, idrive


@dataclass(frozen=True, eq=False)
class _Setup:
    """What a loop needs besides the system: reference, sensor terms, inputs, limits, channels."""

    r: Array  # (N, nr) absolute reference
    off: Array  # (N, nm) sensor bias + drift + noise
    res: Array  # (nm,) sensor resolutions (0: none)
    dist: Array | None  # (N, nu) input disturbance (held over each interval)
    dist_meas: Array | None  # (N, nu) the disturbance at the sampling instants (what the sensors see)
    u_base: Array  # (nu,) inputs at the start (held values, driven ones at u0)
    idrive: list[int]  # positions of the driven inputs among the system's
    imeas: list[int]  # positions of the measured outputs among the system's
    lo: Array  # (nu_c,) command limits
    hi: Array

    def fields(self) -> tuple[Any, ...]:
        return (self.r, self.off, self.res, self.dist_meas, self.dist, self.u_base, self.idrive, self.imeas, self.lo,
                self.hi)  # fmt: skip


def _prepare(
    law: ControlLaw,
    reference: Reference | ArrayLike,
    *,
    inputs: tuple[str, ...],
    outputs: tuple[str, ...],
    default_u: Array,
    hold: Mapping[str, float] | None,
    sensors: Mapping[str, Sensor] | Sensor | None,
    disturbance: Mapping[str, ArrayLike] | None,
    disturbance_at_samples: Mapping[str, ArrayLike] | None,
    seed: int,
    limits: tuple[ArrayLike | None, ...],
    what: str,
) -> _Setup:
    """Check the channels and build the per-run arrays shared by the plant and model loops."""
    missing = [n for n in law.measured if n not in outputs]
    if missing:
        raise OptionError(
            f"the controller measures {missing}, which are not outputs of the {what} (outputs: {', '.join(outputs)})"
        )
    r = _reference(reference, law)
    N = r.shape[0]
    off, res = _sensor_offsets(law, sensors, N, seed)
    dist = _disturbance(disturbance, inputs, N, what)
    dist_meas = dist
    if disturbance_at_samples:
        extra = sorted(set(disturbance_at_samples) - set(disturbance or {}))
        if extra:
            raise OptionError(
                f"disturbance_at_samples names {extra}, which have no disturbance; give their held values in "
                "disturbance as well"
            )
        at = _disturbance(disturbance_at_samples, inputs, N, what)
        dist_meas = dist.copy()  # type: ignore[union-attr]
        for k in disturbance_at_samples:
            j = inputs.index(k)
            dist_meas[:, j] = at[:, j]  # type: ignore[index]
    u_base, idrive = _base_input(inputs, default_u, law, hold, what)
    lo, hi = _limits(law, *limits)
    imeas = [outputs.index(n) for n in law.measured]
    return _Setup(r, off, res, dist, dist_meas, u_base, idrive, imeas, lo, hi)


def _loop(
    law: ControlLaw,
    s: _Setup,
    x0: Array,
    ny: int,
    measure: Callable[[Array, Array], Array],
    advance: Callable[[Array, Array], Array],
    check: Callable[[Array, float], str],
) -> dict[str, Any]:
    """The per-sample loop (kept lean: a few small numpy operations per sample)."""
    r, off, res, dist_meas, dist, u_base, idrive, imeas, lo, hi = s.fields()
    N, dt = r.shape[0], float(law.dt)
    nu_c, nx = len(idrive), x0.size
    X = np.empty((N, nx))
    Y = np.empty((N, ny))
    YM = np.empty((N, len(imeas)))
    UC = np.empty((N, nu_c))
    US = np.empty((N, nu_c))
    U = np.empty((N, u_base.size))
    quant = bool(np.any(res > 0))
    rq = np.where(res > 0, res, 1.0)
    state = law.start()
    sp = bool(law.strictly_proper)
    x = np.array(x0, dtype=float)
    u_prev = u_base.copy()
    failure = ""
    n = N
    for k in range(N):
        t = k * dt
        rk = r[k]
        if sp:
            uc = np.asarray(state.command(t, rk, None), dtype=float)
        else:
            # sampled before the new command: the driven inputs at their previous values, the
            # exogenous ones (held values and disturbances) at this sample's
            u_meas = u_base.copy() if dist_meas is None else u_base + dist_meas[k]
            u_meas[idrive] = u_prev[idrive]
            yt = measure(x, u_meas)
            ym = yt[imeas] + off[k]
            if quant:
                ym = np.where(res > 0, rq * np.round(ym / rq), ym)
            uc = np.asarray(state.command(t, rk, ym), dtype=float)
        us = np.minimum(np.maximum(uc, lo), hi)
        uf = u_base.copy()
        uf[idrive] = us
        if dist is not None:
            uf += dist[k]
        if sp:
            if dist_meas is not dist:
                u_meas = u_base + dist_meas[k]  # type: ignore[index]
                u_meas[idrive] = us + dist_meas[k][idrive]  # type: ignore[index]
            else:
                u_meas = uf
            yt = measure(x, u_meas)
            ym = yt[imeas] + off[k]
            if quant:
                ym = np.where(res > 0, rq * np.round(ym / rq), ym)
        state.update(t, rk, ym, us)
        X[k], Y[k], YM[k], UC[k], US[k], U[k] = x, yt, ym, uc, us, uf
        try:
            x = advance(x, uf)
        except (SolverError, PlantError) as exc:
            failure = f"the integration failed at t={t:.6g} s ({exc})"
            n = k + 1
            break
        failure = check(x, t + dt)
        if failure:
            n = k + 1
            break
        u_prev = uf
    return _pack({"X": X, "Y": Y, "YM": YM, "UC": UC, "US": US, "U": U}, r, n, dt, failure)


def _pack(records: dict[str, Array], r: Array, n: int, dt: float, failure: str) -> dict[str, Any]:
    """The first ``n`` samples of the records, read-only, with the time and reference."""
    out: dict[str, Any] = {key: v[:n] for key, v in records.items()}
    out["t"], out["r"] = dt * np.arange(n), np.array(r[:n])
    for v in out.values():
        v.setflags(write=False)
    return {**out, "failure": failure, "completed": not failure, "N": r.shape[0]}


def _run(
    kind: str,
    out: dict[str, Any],
    law: ControlLaw,
    outs: tuple[str, ...],
    ins: tuple[str, ...],
    states: tuple[str, ...],
) -> LoopRun:
    return LoopRun(
        system=kind,  # type: ignore[arg-type]
        dt=float(law.dt),
        t=out["t"],
        r=out["r"],
        y=out["Y"],
        y_measured=out["YM"],
        u_command=out["UC"],
        u_applied=out["US"],
        u=out["U"],
        x=out["X"],
        output_names=outs,
        input_names=ins,
        state_names=states,
        controlled=tuple(law.controlled),
        measured=tuple(law.measured),
        driven=tuple(law.inputs),
        completed=bool(out["completed"]),
        failure=str(out["failure"]),
        N=int(out["N"]),
        u0=chk.vector("u0", law.u0, len(law.inputs)),
        r0=chk.vector("r0", law.r0, len(law.controlled)),
    )


# ---------------------------------------------------------------------------------------------
# the two loops
# ---------------------------------------------------------------------------------------------
def simulate_plant(
    plant: Plant,
    controller: ControlLaw,
    reference: Reference | ArrayLike,
    *,
    x0: ArrayLike | None = None,
    hold: Mapping[str, float] | None = None,
    sensors: Mapping[str, Sensor] | Sensor | None = None,
    disturbance: Mapping[str, ArrayLike] | None = None,
    disturbance_at_samples: Mapping[str, ArrayLike] | None = None,
    seed: int = 0,
    input_limits: ArrayLike | None = None,
    integrator: Integrator | None = None,
    engine: Literal["auto", "compiled", "python"] = "auto",
) -> LoopRun:
    """Close the loop around the nonlinear plant.

    Parameters
    ----------
    plant : Plant
    controller : Controller or ControlLaw
        Its inputs and measured outputs must be the plant's (by name).
    reference : Reference or array_like, shape (N, nr)
        A spec (sampled at the controller's ``dt`` about its ``r0``) or absolute samples.
    x0 : array_like, shape (nx,), optional
        Initial state; default the plant's steady state at the starting inputs.
    hold : mapping input name -> float, optional
        Values of the inputs the controller does not drive (default the plant's nominal inputs).
    sensors : Sensor or mapping output name -> Sensor, optional
        Measurement models of the measured outputs (default ideal).
    disturbance : mapping input name -> (N,) array or float, optional
        Added to the plant's inputs after the limits [input units], held over each interval.
    disturbance_at_samples : mapping input name -> (N,) array or float, optional
        The disturbance's values at the sampling instants, for inputs whose held value is not
        the one the sensors see: the outputs with direct feedthrough from such an input are
        measured with these. A road height held at its interval mean (which carries the exact
        tyre impulse, :func:`plants.quarter_car.road_height`) is measured at its instantaneous
        value ``zr(t_k)``; measuring the mean instead biases a wheel accelerometer by
        ``kt vr dt / (2 mu)``. Every key must also be in ``disturbance``.
    seed : int
        Seed of the sensor noise.
    input_limits : array_like, shape (nu_c, 2), optional
        Further command limits (intersected with the controller's and the plant's).
    integrator : plants.base.Integrator, optional
        Override the plant's integrator.
    engine : {"auto", "compiled", "python"}
        ``"compiled"``: the whole loop in one compiled kernel (:mod:`sysid.closedloop._compiled`;
        a compiled plant under RK4 and a linear Controller only), the same computation as the
        Python loop without its per-sample overhead. ``"auto"`` uses it when it applies.

    Returns
    -------
    LoopRun
        ``system="plant"``; ``y`` holds every plant output.

    Raises
    ------
    OptionError
        Channels the plant lacks, bad sensors or disturbances.
    PlantError
        No steady state at the starting inputs (give ``x0``).
    """
    if not isinstance(plant, Plant):
        raise OptionError(f"plant must be a plants.base.Plant, got {type(plant).__name__}")
    _check_law(controller)
    chk.choice("engine", engine, ("auto", "compiled", "python"))
    integ = integrator if integrator is not None else plant.integrator
    if not isinstance(integ, Integrator):
        raise OptionError(f"integrator must be a plants.base.Integrator, got {type(integ).__name__}")
    why = _why_not_compiled(plant, controller, integ)
    if engine == "compiled" and why:
        raise OptionError(f"the compiled loop does not apply: {why}; use engine='python'")
    idrive = [plant.input_names.index(n) for n in controller.inputs if n in plant.input_names]
    s = _prepare(
        controller, reference, inputs=plant.input_names, outputs=plant.output_names, default_u=plant.nominal_input,
        hold=hold, sensors=sensors, disturbance=disturbance, disturbance_at_samples=disturbance_at_samples, seed=seed,
        limits=(plant.input_limits[idrive] if len(idrive) == len(controller.inputs) else None, input_limits),
        what=f"plant {plant.name}",
    )  # fmt: skip
    u_base, idrive, lo, hi = s.u_base, s.idrive, s.lo, s.hi
    u_start = u_base.copy()
    u_start[idrive] = np.minimum(np.maximum(u_start[idrive], lo), hi)
    if x0 is None:
        x = plant.operating_point(u_start).x
    else:
        x = plant._vec(x0, plant.nx, "x0")
        bad = plant.state_violations(x)
        if bad:
            raise PlantError(f"x0 is outside {plant.name}'s physical range ({'; '.join(bad)})")
    xlo = np.array([c.limits[0] for c in plant.states])
    xhi = np.array([c.limits[1] for c in plant.states])
    dt = float(controller.dt)

    def advance(xx: Array, uu: Array) -> Array:
        return plant.step(xx, uu, dt, integrator=integrator)

    def check(xx: Array, t: float) -> str:
        if (xx >= xlo).all() and (xx <= xhi).all():
            return ""
        bad = plant.state_violations(xx)
        return f"the state left its physical range at t={t:.6g} s ({'; '.join(bad) or 'non-finite state'})"

    if engine != "python" and not why:
        out = _loop_compiled(plant, controller, integ, s, x, check)
    else:
        out = _loop(controller, s, x, plant.ny, plant.output, advance, check)
    return _run("plant", out, controller, plant.output_names, plant.input_names, plant.state_names)


def _why_not_compiled(plant: Plant, law: Any, integ: Integrator) -> str:
    """Why the compiled kernel cannot run this loop ("" when it can)."""
    if not isinstance(law, Controller):
        return f"the controller is a {type(law).__name__}, not a linear Controller"
    if not isinstance(plant, CompiledPlant):
        return f"{plant.name} is not a compiled plant"
    if integ.method != "rk4":
        return f"{plant.name} is integrated by {integ.method}, not the compiled RK4"
    t = type(plant)
    for name, base in (
        ("step", Plant),
        ("simulate", Plant),
        ("_simulate_rk4", CompiledPlant),
        ("output", CompiledPlant),
    ):
        if getattr(t, name) is not getattr(base, name):
            return f"{t.__name__} overrides {name}"
    return ""


def _loop_compiled(
    plant: CompiledPlant, c: Controller, integ: Integrator, s: _Setup, x0: Array, check: Callable[[Array, float], str]
) -> dict[str, Any]:
    """:func:`_loop` for a compiled plant and a linear controller, in :func:`_compiled.run_loop`."""
    r, off, res, dist_meas, dist, u_base, idrive, imeas, lo, hi = s.fields()
    N, dt, nr = r.shape[0], float(c.dt), c.nr
    f, h = plant._kernels()
    nsub = max(1, math.ceil(dt / integ.max_step - 1e-9))  # as CompiledPlant._simulate_rk4

    def mat(a: ArrayLike) -> Array:
        return np.array(a, dtype=np.float64, order="C")  # writable C-contiguous copies for numba

    X, Y = np.empty((N, plant.nx)), np.empty((N, plant.ny))
    YM, UC, US, U = np.empty((N, len(imeas))), np.empty((N, c.nu)), np.empty((N, c.nu)), np.empty((N, u_base.size))
    xlast = np.empty(plant.nx)
    xlo = np.array([ch.limits[0] for ch in plant.states])
    xhi = np.array([ch.limits[1] for ch in plant.states])
    n, status = _compiled.run_loop(
        f, h, mat(plant._p), int(nsub), dt, mat(x0), mat(u_base), np.array(idrive, dtype=np.int64),
        np.array(imeas, dtype=np.int64), mat(lo), mat(hi), mat(r), mat(off), mat(res),
        mat(dist) if dist is not None else np.zeros((N, u_base.size)),
        mat(dist_meas) if dist_meas is not None else np.zeros((N, u_base.size)),
        mat(c.Ac), mat(c.Bc[:, :nr]), mat(c.Bc[:, nr:]), mat(c.Cc), mat(c.Dc[:, :nr]), mat(c.Dc[:, nr:]), mat(c.Aw),
        mat(c.u0), mat(c.y0), mat(c.r0), bool(c.strictly_proper), xlo, xhi, X, Y, YM, UC, US, U, xlast,
    )  # fmt: skip
    failure = ""
    if status == _compiled.NON_FINITE:
        failure = f"the integration failed at t={(n - 1) * dt:.6g} s ({plant.name}: the state became non-finite)"
    elif status == _compiled.OUT_OF_RANGE:
        failure = check(xlast, n * dt)
    return _pack({"X": X, "Y": Y, "YM": YM, "UC": UC, "US": US, "U": U}, r, n, dt, failure)


#: a model loop whose state exceeds this (in any unit) is declared divergent
DIVERGED = 1e100


def simulate_model(
    model: Model,
    controller: ControlLaw,
    reference: Reference | ArrayLike,
    *,
    hold: Mapping[str, float] | None = None,
    sensors: Mapping[str, Sensor] | Sensor | None = None,
    disturbance: Mapping[str, ArrayLike] | None = None,
    disturbance_at_samples: Mapping[str, ArrayLike] | None = None,
    seed: int = 0,
    input_limits: ArrayLike | None = None,
) -> LoopRun:
    """Close the loop around the linear model, from its operating point (zero deviation state).

    ``x[k+1] = A x[k] + B (u[k] - u0)``, ``y[k] = C x[k] + D (u[k] - u0) + y0`` (a continuous model
    is discretised with a zero-order hold at the controller's ``dt``). Inputs the controller does
    not drive are held at ``hold`` (default their ``u0``). The sensor noise for a given ``seed``
    is the same realisation as :func:`simulate_plant`'s.

    Parameters
    ----------
    model : IdentifiedModel or control.StateSpace
        The whole model (every input and output, no reduction to a minimal realisation): discrete
        at the controller's ``dt``, or continuous. A StateSpace has the operating point 0.
    controller : Controller or ControlLaw
        Its inputs and measured outputs must be the model's (by name).
    reference : Reference or array_like, shape (N, nr)
        A spec (sampled at the controller's ``dt`` about its ``r0``) or absolute samples; ``N``
        is the length of the run.
    hold : mapping input name -> float, optional
        Values [input units] of the inputs the controller does not drive (default the model's
        ``u0``); the model's state still starts at zero.
    sensors : Sensor or mapping output name -> Sensor, optional
        Measurement models of the measured outputs (default ideal); the noise as ``noise_std``
        (an SNR refers to a whole record and is refused).
    disturbance : mapping input name -> (N,) array or float, optional
        Added to the model's inputs after the limits [input units], held over each interval.
    disturbance_at_samples : mapping input name -> (N,) array or float, optional
        The disturbance's values at the sampling instants, for the outputs with direct
        feedthrough ``D`` from it (as in :func:`simulate_plant`). Every key must also be in
        ``disturbance``.
    seed : int
        Seed of the sensor noise.
    input_limits : array_like, shape (nu_c, 2), optional
        Command limits to apply besides the controller's (the model has none of its own: give
        the plant's to compare with :func:`simulate_plant`).

    Returns
    -------
    LoopRun
        ``system="model"``; ``y`` holds every model output, ``x`` the model's (deviation) states.
        A run whose state exceeds :data:`DIVERGED` stops there (``failure``).

    Raises
    ------
    OptionError
        Channels the model lacks, bad sensors or disturbances, a discrete model whose sample time
        is not the controller's.
    DimensionError
        A reference or disturbance of the wrong shape.
    """
    _check_law(controller)
    sys, _, _, _ = _sys_of(model)
    ins, outs = tuple(sys.input_labels), tuple(sys.output_labels)
    dm = design_model(model, inputs=ins, measured=outs, controlled=outs, dt=float(controller.dt), minimal=False)
    s = _prepare(
        controller, reference, inputs=ins, outputs=outs, default_u=dm.u0, hold=hold, sensors=sensors,
        disturbance=disturbance, disturbance_at_samples=disturbance_at_samples, seed=seed, limits=(input_limits,),
        what="model",
    )  # fmt: skip
    A, B, C, D, u0, y0 = dm.A, dm.B, dm.C, dm.D, dm.u0, dm.y0

    def measure(xx: Array, uu: Array) -> Array:
        return C @ xx + D @ (uu - u0) + y0

    def advance(xx: Array, uu: Array) -> Array:
        return A @ xx + B @ (uu - u0)

    def check(xx: Array, t: float) -> str:
        if np.all(np.abs(xx) < DIVERGED):
            return ""
        return f"the model loop diverged at t={t:.6g} s (state beyond {DIVERGED:g})"

    out = _loop(controller, s, np.zeros(dm.nx), len(outs), measure, advance, check)
    names = tuple(sys.state_labels) if dm.nx else ()
    return _run("model", out, controller, outs, ins, names)
