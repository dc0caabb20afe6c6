"""Flatness-based feedforward for the rotary vane actuator (Broecker & Heidtmann; PLANTS.md sec. 2).

The single-axis vane (states ``psi, omega, p``; valve command ``U``) is differentially flat
with the flat output ``psi``: every state and the input follow from ``psi`` and its first three
derivatives. Along a reference trajectory ``psi_r(t)`` (paper eq. 2 solved backwards)::

    omega_r = dpsi_r/dt
    p_r     = (J d2psi_r/dt2 + M_F(omega_r) + M_L) / D                       (torque balance)
    dp_r/dt = (J d3psi_r/dt3 + M_F'(omega_r) d2psi_r/dt2) / D
    Q_r     = (V0 / 2E) dp_r/dt + D omega_r + Q_LI(p_r)                       (continuity)
    U_ff    = Q_r / (K_V sqrt(p_s - p_T - sgn(Q_r) p_r))                     (valve law inverted)

``M_F`` and ``Q_LI`` are the *fitted* friction and leakage curves (:mod:`sysid.curves` fits of the
plant's :meth:`~plants.rotary_vane.RotaryVane.friction_test` and
:meth:`~plants.rotary_vane.RotaryVane.leakage_test`, :func:`fitted_curves`); ``J, D, V0, E, K_V,
p_s, p_T`` are the actuator's data (geometry, oil, valve rating). The sign of the valve command
is the sign of the flow because the square root is positive. The friction sign is smoothed as
``tanh(omega / w_eps)`` (:class:`sysid.curves.Smoothed`) so that ``M_F'`` exists; ``w_eps`` is a
design choice (default 5e-3 rad/s): the pressure step that breaks the vane away is then spread
over the few milliseconds in which a 7th-order transition accelerates through ``w_eps``.

The command is the feedforward plus a proportional correction, ``U = U_ff + Kp (psi_r - psi)``
(the paper's "plus a proportional controller"), ``Kp = crossover / K_psi`` with ``K_psi`` the
model's integrator gain from ``U`` to ``psi``. :func:`feedforward_share` reports how much of the
command the feedforward supplies.

Reference trajectories (:class:`Trajectory`) are staircases whose steps are 7th-order polynomial
transitions, ``s(tau) = 35 tau^4 - 84 tau^5 + 70 tau^6 - 20 tau^7`` (zero first, second and
third derivative at both ends, so the third derivative that ``U_ff`` needs is continuous), or a
sine.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from plants.base import Plant
from sysid.closedloop import _checks as chk
from sysid.closedloop.controllers import Model, design_model
from sysid.closedloop.reference import Reference
from sysid.closedloop.runner import LoopRun
from sysid.curves import CurveFit, CurveModel, Smoothed
from sysid.data import _freeze, thaw
from sysid.errors import DataError, OptionError

__all__ = [
    "Trajectory",
    "VaneActuator",
    "fitted_curves",
    "flat_inputs",
    "FlatnessLaw",
    "flatness_control",
    "feedforward_share",
    "integrator_gain",
]

Array = NDArray[np.float64]

#: default smoothing velocity of the feedforward's friction sign [rad/s] (module docstring)
W_EPS = 5e-3
#: default crossover of the proportional correction [rad/s]: a fifteenth of the 145 rad/s
#: hydraulic mode the flat model's inverse neglects in its correction loop
CROSSOVER = 10.0


# ---------------------------------------------------------------------------------------------
# trajectories
# ---------------------------------------------------------------------------------------------
def _smoothstep(tau: Array) -> Array:
    """``s, s', s'', s'''`` of ``35 t^4 - 84 t^5 + 70 t^6 - 20 t^7`` on ``[0, 1]`` (clipped outside), (4, n)."""
    t = np.clip(tau, 0.0, 1.0)
    inside = (tau > 0.0) & (tau < 1.0)
    s = t**4 * (35.0 - 84.0 * t + 70.0 * t**2 - 20.0 * t**3)
    d1 = 140.0 * t**3 * (1.0 - t) ** 3
    d2 = 420.0 * t**2 * (1.0 - t) ** 2 * (1.0 - 2.0 * t)
    d3 = 840.0 * t * (1.0 - t) * (1.0 - 5.0 * t + 5.0 * t**2)
    return np.vstack([s, np.where(inside, d1, 0.0), np.where(inside, d2, 0.0), np.where(inside, d3, 0.0)])


@dataclass(frozen=True)
class Trajectory:
    """A smooth reference ``r(t)`` with its first three derivatives.

    Parameters
    ----------
    start : float
        Level before the first transition [output unit].
    times : sequence of float
        Start times of the transitions [s], increasing.
    levels : sequence of float
        The level each transition ends at [output unit].
    transition : float
        Duration of every transition [s] (no longer than the gap between two transitions).
    duration : float
        Length of the trajectory [s].
    sine : (float, float), optional
        ``(amplitude, frequency [Hz])``: a sine about ``start`` instead of transitions.
    """

    start: float
    times: tuple[float, ...]
    levels: tuple[float, ...]
    transition: float
    duration: float
    sine: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        chk.number("start", self.start)
        dur = chk.number("duration", self.duration, lo=0.0, lo_open=True)
        times = tuple(chk.number("transition time", t, lo=0.0) for t in self.times)
        levels = tuple(chk.number("level", v) for v in self.levels)
        if len(times) != len(levels):
            raise OptionError(f"{len(times)} transition times for {len(levels)} levels; give one level per time")
        T = chk.number("transition", self.transition, lo=0.0, lo_open=True)
        gaps = np.diff(times)
        if np.any(gaps < T * (1.0 - 1e-12)):
            raise OptionError(
                f"transitions of {T:g} s overlap (the shortest gap between them is {float(np.min(gaps)):g} s); "
                "shorten the transition or hold each level longer"
            )
        if self.sine is not None:
            amp, freq = chk.items("sine", self.sine, "a pair (amplitude, frequency [Hz])", n=2)
            a, f = (chk.number("sine amplitude", amp, lo=0.0), chk.number("sine frequency", freq))
            if f <= 0:
                raise OptionError(f"sine frequency {f!r} must be > 0 Hz")
            object.__setattr__(self, "sine", (a, f))
        object.__setattr__(self, "times", times)
        object.__setattr__(self, "levels", levels)
        object.__setattr__(self, "transition", T)
        object.__setattr__(self, "duration", dur)

    @classmethod
    def staircase(
        cls, start: float, levels: Sequence[float], hold: float, *, transition: float, duration: float | None = None
    ) -> Trajectory:
        """Hold ``start`` for ``hold`` seconds, then move to each of ``levels`` in turn, ``hold`` apart."""
        hold = chk.number("hold", hold, lo=0.0, lo_open=True)
        lv = tuple(chk.number("level", v) for v in chk.items("levels", levels, "a sequence of levels [output unit]"))
        times = tuple(hold * (k + 1) for k in range(len(lv)))
        return cls(start, times, lv, transition, hold * (len(lv) + 1) if duration is None else duration)

    @classmethod
    def from_reference(
        cls, reference: Reference, dt: float, name: str, r0: float, *, transition: float | None = None
    ) -> Trajectory:
        """The smooth version of a :class:`~sysid.closedloop.reference.Reference` about ``r0``.

        ``steps`` and ``prbs``: every change of the piecewise-constant reference becomes a
        transition of ``transition`` seconds (default half the shortest hold) starting at the
        change; ``sine``: the sine itself (smooth already).
        """
        if not isinstance(reference, Reference):
            raise OptionError(f"reference must be a Reference, got {type(reference).__name__}")
        h = chk.number("dt", dt, lo=0.0, lo_open=True)
        r = reference.signal(h, (name,), [r0])[:, 0]
        duration = r.size * h
        if reference.kind == "sine":
            f = reference.frequency if reference.frequency is not None else 4.0 / reference.duration
            return cls(float(r0), (), (), h, duration, sine=(float(reference.amplitudes((name,))[0]), float(f)))
        change = np.flatnonzero(np.diff(r) != 0.0) + 1
        if change.size == 0:
            return cls(float(r[0]), (), (), h, duration)
        gaps = np.diff(np.concatenate([change, [r.size]])) * h
        T = 0.5 * float(np.min(gaps)) if transition is None else chk.number("transition", transition, lo=0.0)
        return cls(float(r[0]), tuple(float(k * h) for k in change), tuple(float(r[k]) for k in change), T, duration)

    def derivatives(self, t: ArrayLike) -> Array:
        """``[r, r', r'', r''']`` at times ``t`` [s], shape (n, 4)."""
        try:
            tt = np.atleast_1d(np.asarray(t, dtype=float))
        except (TypeError, ValueError):
            raise OptionError(f"t={t!r} must be times [s]") from None
        if tt.ndim != 1:
            raise OptionError(f"t must be a 1-D array of times [s]; got shape {tt.shape}")
        if not np.all(np.isfinite(tt)):
            raise OptionError("t has non-finite entries (NaN or inf); give finite times [s]")
        if self.sine is not None:
            a, f = self.sine
            w = 2.0 * math.pi * f
            ph = w * tt
            return np.column_stack(
                [self.start + a * np.sin(ph), a * w * np.cos(ph), -a * w * w * np.sin(ph), -a * w**3 * np.cos(ph)]
            )
        out = np.zeros((tt.size, 4))
        out[:, 0] = self.start
        prev = self.start
        for t0, lv in zip(self.times, self.levels, strict=True):
            S = _smoothstep((tt - t0) / self.transition)
            step = lv - prev
            scale = step / self.transition ** np.arange(4)
            out += (S * scale[:, None]).T
            prev = lv
        return out

    def sample(self, dt: float) -> Array:
        """``r(k dt)`` for the trajectory's ``round(duration / dt)`` samples, shape (N, 1)."""
        h = chk.number("dt", dt, lo=0.0, lo_open=True)
        N = int(round(self.duration / h))
        if N < 2:
            raise OptionError(f"duration {self.duration:g} s at dt={h:g} s gives fewer than 2 samples")
        return self.derivatives(h * np.arange(N))[:, :1]

    def describe(self) -> dict[str, Any]:
        return {
            "start": self.start,
            "times": list(self.times),
            "levels": list(self.levels),
            "transition": self.transition,
            "duration": self.duration,
            "sine": None if self.sine is None else list(self.sine),
            "shape": "35 tau^4 - 84 tau^5 + 70 tau^6 - 20 tau^7",
        }


# ---------------------------------------------------------------------------------------------
# the flat inverse
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class VaneActuator:
    """What the flat inverse needs of the actuator: its data and the fitted curves.

    Attributes
    ----------
    J : float
        Inertia [kg m^2].
    D : float
        Displacement [m^3/rad].
    V0 : float
        Mean oil volume per side [m^3].
    E : float
        Effective bulk modulus [Pa].
    K_V : float
        Valve coefficient [m^3/(s sqrt(Pa))].
    dp_supply : float
        ``p_s - p_T`` [Pa].
    friction : CurveModel
        ``M_F(omega)`` [N m], with a derivative (a :class:`~sysid.curves.Smoothed` curve).
    leakage : CurveModel
        ``Q_LI(p)`` [m^3/s].
    load_torque : float
        ``M_L`` [N m].
    """

    J: float
    D: float
    V0: float
    E: float
    K_V: float
    dp_supply: float
    friction: CurveModel
    leakage: CurveModel
    load_torque: float = 0.0

    def __post_init__(self) -> None:
        for n in ("J", "D", "V0", "E", "K_V", "dp_supply"):
            chk.number(n, getattr(self, n), lo=0.0, lo_open=True)
        chk.number("load_torque", self.load_torque)
        for n, kind in (("friction", "friction"), ("leakage", "leakage")):
            m = getattr(self, n)
            if not isinstance(m, CurveModel) or m.kind != kind:
                raise OptionError(f"{n} must be a {kind} curve model (sysid.curves), got {type(m).__name__}")

    @classmethod
    def of_plant(
        cls,
        plant: Plant,
        friction: CurveFit | CurveModel,
        leakage: CurveFit | CurveModel,
        *,
        w_eps: float = W_EPS,
        load_torque: float = 0.0,
    ) -> VaneActuator:
        """The actuator data of a ``rotary_vane`` plant with fitted curves (friction smoothed by ``w_eps``)."""
        if getattr(plant, "name", None) != "rotary_vane":
            raise OptionError(f"the flat inverse is the rotary vane's; got {getattr(plant, 'name', plant)!r}")
        fr = friction.model if isinstance(friction, CurveFit) else friction
        lk = leakage.model if isinstance(leakage, CurveFit) else leakage
        if isinstance(fr, Smoothed):
            fr = fr.base
        w = chk.number("w_eps", w_eps, lo=0.0, lo_open=True)
        d = plant.derived()  # type: ignore[attr-defined]
        p = plant.params
        return cls(
            J=p.J, D=d["D"], V0=d["V0"], E=p.E, K_V=d["K_V"], dp_supply=p.p_s - p.p_T,  # type: ignore[attr-defined]
            friction=Smoothed(fr, w), leakage=lk, load_torque=load_torque,
        )  # fmt: skip

    def describe(self) -> dict[str, Any]:
        return {
            "J": self.J, "D": self.D, "V0": self.V0, "E": self.E, "K_V": self.K_V, "dp_supply": self.dp_supply,
            "friction": self.friction.to_dict(), "leakage": self.leakage.to_dict(), "load_torque": self.load_torque,
        }  # fmt: skip


def flat_inputs(derivs: ArrayLike, act: VaneActuator) -> dict[str, Array]:
    """The flat inverse (module docstring) along ``derivs = [psi, psi', psi'', psi''']`` (n, 4).

    Returns ``{"U", "omega", "p", "p_dot", "Q"}``, each shape (n,): the feedforward command and
    the states and flow it implies.
    """
    if not isinstance(act, VaneActuator):
        raise OptionError(f"act must be a VaneActuator, got {type(act).__name__}")
    try:
        X = np.asarray(derivs, dtype=float)
    except (TypeError, ValueError):
        raise DataError("derivs must be numbers, shape (n, 4): [psi, psi', psi'', psi''']") from None
    if X.ndim != 2 or X.shape[1] != 4:
        raise OptionError(f"derivs has shape {X.shape} but should be (n, 4) finite [psi, psi', psi'', psi''']")
    if not np.all(np.isfinite(X)):
        raise DataError("derivs has non-finite entries (NaN or inf); give finite [psi, psi', psi'', psi''']")
    w, a, j = X[:, 1], X[:, 2], X[:, 3]
    MF = act.friction.evaluate(w)
    dMF = act.friction.derivative(w)
    p = (act.J * a + MF + act.load_torque) / act.D  # J omega' = D p - M_F - M_L
    p_dot = (act.J * j + dMF * a) / act.D
    Q = act.V0 / (2.0 * act.E) * p_dot + act.D * w + act.leakage.evaluate(p)  # dp/dt = (2E/V0)(Q - D w - Q_LI)
    head = act.dp_supply - np.sign(Q) * p
    if np.any(head <= 0.0):
        k = int(np.argmax(head <= 0.0))
        raise OptionError(
            f"the trajectory needs p = {p[k]:.4g} Pa against the valve's supply p_s - p_T = {act.dp_supply:.4g} Pa "
            "(no flow can drive it); slow the trajectory down"
        )
    U = Q / (act.K_V * np.sqrt(head))  # Q_V = K_V U sqrt(p_s - p_T - sgn(U) p)
    return {"U": U, "omega": w, "p": p, "p_dot": p_dot, "Q": Q}


def fitted_curves(plant: Plant, *, seed: int = 0) -> tuple[CurveFit, CurveFit]:
    """The friction and leakage curves of ``plant``'s rig tests, fitted (a few seconds).

    :meth:`~plants.rotary_vane.RotaryVane.friction_test` (default velocity grid) and
    :meth:`~plants.rotary_vane.RotaryVane.leakage_test`, their steady holds
    (:func:`sysid.curves.protocol_points`), a Stribeck fit (paper eq. 10) and an odd cubic leakage
    (``q1 p + q3 p^3``), both by :mod:`sysid.curves`.
    """
    from sysid.curves import fit_friction, fit_leakage, protocol_points

    if getattr(plant, "name", None) != "rotary_vane":
        raise OptionError(f"fitted_curves runs the rotary vane's rig tests; got {getattr(plant, 'name', plant)!r}")
    fr = protocol_points(plant.friction_test(seed=seed))  # type: ignore[attr-defined]
    lk = protocol_points(plant.leakage_test(seed=seed))  # type: ignore[attr-defined]
    return (
        fit_friction(fr.x, fr.y, model="stribeck", units=fr.units),
        fit_leakage(lk.x, lk.y, model="poly", degree=3, units=lk.units),
    )


# ---------------------------------------------------------------------------------------------
# the control law
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class FlatnessLaw:
    """``U = U_ff(t) + Kp (psi_r - psi)`` along a :class:`Trajectory` (a :class:`~sysid.closedloop.ControlLaw`).

    The runner's reference must be the trajectory sampled at ``dt`` (:meth:`reference`); the
    feedforward is computed for it once per run (:func:`flat_inputs`).

    Attributes
    ----------
    dt : float
    inputs, measured, controlled : tuple of str
        ``("U",)``, ``("psi",)``, ``("psi",)`` (the model's names).
    u0, y0 : ndarray, shape (1,)
        The design model's operating point (``r0`` is ``y0``).
    u_limits : ndarray, shape (1, 2)
    kp : float
        Proportional gain [1/rad].
    trajectory : Trajectory
    actuator : VaneActuator
    """

    dt: float
    inputs: tuple[str, ...]
    measured: tuple[str, ...]
    controlled: tuple[str, ...]
    u0: Array
    y0: Array
    u_limits: Array
    kp: float
    trajectory: Trajectory
    actuator: VaneActuator
    kind: str = "flatness"
    design: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        chk.number("dt", self.dt, lo=0.0, lo_open=True)
        chk.number("kp", self.kp, lo=0.0)
        if not isinstance(self.trajectory, Trajectory):
            raise OptionError(f"trajectory must be a Trajectory, got {type(self.trajectory).__name__}")
        if not isinstance(self.actuator, VaneActuator):
            raise OptionError(f"actuator must be a VaneActuator, got {type(self.actuator).__name__}")
        for n in ("inputs", "measured", "controlled"):
            v = tuple(getattr(self, n))
            if len(v) != 1:
                raise OptionError(f"the flatness law is single-input single-output; {n}={list(v)}")
            object.__setattr__(self, n, v)
        if self.measured != self.controlled:
            raise OptionError("the flatness law measures the output it controls")
        object.__setattr__(self, "u0", chk.vector("u0", self.u0, 1))
        object.__setattr__(self, "y0", chk.vector("y0", self.y0, 1))
        object.__setattr__(self, "u_limits", chk.limits("u_limits", self.u_limits, 1))
        if not isinstance(self.design, Mapping):
            raise OptionError(f"design must be a mapping, got {type(self.design).__name__}")
        object.__setattr__(self, "design", _freeze(dict(self.design)))

    @property
    def r0(self) -> Array:
        """The reference's operating value: ``y0``."""
        return self.y0

    @property
    def strictly_proper(self) -> bool:
        """False: the correction uses the current measurement."""
        return False

    def with_trajectory(self, trajectory: Trajectory) -> FlatnessLaw:
        """The same law along another trajectory."""
        return FlatnessLaw(**{**self.__dict__, "trajectory": trajectory})

    def reference(self) -> Array:
        """The trajectory sampled at ``dt``, shape (N, 1): the reference to run this law with."""
        return self.trajectory.sample(self.dt)

    def for_reference(self, reference: Reference, *, transition: float | None = None) -> tuple[FlatnessLaw, Array]:
        """The law along the smooth version of ``reference`` (:meth:`Trajectory.from_reference`)
        about ``r0``, and the samples to run it with."""
        traj = Trajectory.from_reference(
            reference, self.dt, self.controlled[0], float(self.r0[0]), transition=transition
        )
        law = self.with_trajectory(traj)
        return law, law.reference()

    def figures(self, run: LoopRun) -> dict[str, float]:
        """Figures of a plant run of this law: ``{"feedforward_share": percent}`` (:func:`feedforward_share`)."""
        return {"feedforward_share": feedforward_share(run, self)}

    def feedforward(self, n: int | None = None) -> Array:
        """``U_ff`` at the first ``n`` samples (default the trajectory's), shape (n,)."""
        if n is not None and (isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 0):
            raise OptionError(f"n={n!r} must be a non-negative number of samples")
        N = int(round(self.trajectory.duration / self.dt)) if n is None else int(n)
        return flat_inputs(self.trajectory.derivatives(self.dt * np.arange(N)), self.actuator)["U"]

    def start(self) -> _FlatState:
        return _FlatState(self)

    def describe(self) -> dict[str, Any]:
        return {
            "kind": self.kind,
            "dt": self.dt,
            "inputs": list(self.inputs),
            "measured": list(self.measured),
            "controlled": list(self.controlled),
            "u0": self.u0.tolist(),
            "y0": self.y0.tolist(),
            "u_limits": self.u_limits.tolist(),
            "kp": self.kp,
            "trajectory": self.trajectory.describe(),
            "actuator": self.actuator.describe(),
            "design": thaw(self.design),
        }


class _FlatState:
    """Runtime of a :class:`FlatnessLaw` (the feedforward precomputed for the trajectory)."""

    __slots__ = ("ff", "kp", "dt", "ref", "tol")

    def __init__(self, law: FlatnessLaw) -> None:
        self.ff = law.feedforward()
        self.ref = law.reference()[:, 0]
        self.kp, self.dt = law.kp, law.dt
        self.tol = 1e-9 * max(1.0, float(np.max(np.abs(self.ref))))

    def command(self, t: float, r: Array, y: Array | None) -> Array:
        k = int(round(t / self.dt))
        if k >= self.ff.size:
            raise OptionError(
                f"the run is longer than the law's trajectory ({self.ff.size} samples); run it with law.reference()"
            )
        if abs(float(r[0]) - self.ref[k]) > self.tol:
            raise OptionError(
                f"the reference at t={t:.6g} s is {float(r[0]):.6g}, not the law's trajectory ({self.ref[k]:.6g}); run "
                "the law with law.reference()"
            )
        return np.array([self.ff[k] + self.kp * (float(r[0]) - float(y[0]))])  # type: ignore[index]

    def update(self, t: float, r: Array, y: Array, u_applied: Array) -> None:
        pass


def integrator_gain(model: Model, *, inputs: str, controlled: str, omega: float) -> float:
    """``K`` of ``dpsi/dt ~ K U``: ``omega |G(e^{j omega dt})|`` of the model at ``omega`` [rad/s per unit U].

    Evaluated where the vane is an integrator: above its creep (the identified model's slowest pole,
    near ``z = 1``) and far below its 145 rad/s hydraulic mode.
    """
    dm = design_model(model, inputs=inputs, controlled=controlled)
    w = chk.number("omega", omega, lo=0.0, lo_open=True)
    if dm.nx == 0:
        raise OptionError(
            f"the model's {dm.inputs[0]} -> {dm.controlled[0]} channel has no dynamics (pure feedthrough), so no "
            "integrator gain; choose the integrating output (the vane angle)"
        )
    return float(w * np.abs(dm.freqresp([w])[0, 0, 0]))


def flatness_control(
    model: Model,
    plant: Plant,
    trajectory: Trajectory,
    *,
    friction: CurveFit | CurveModel,
    leakage: CurveFit | CurveModel,
    crossover: float = CROSSOVER,
    w_eps: float = W_EPS,
    inputs: str = "U",
    controlled: str = "psi",
    u_limits: ArrayLike | None = None,
) -> FlatnessLaw:
    """The flatness-based feedforward with a proportional correction, on ``model``'s channels.

    Parameters
    ----------
    model : IdentifiedModel or control.StateSpace
        Discrete, from ``U`` to ``psi`` (it sets ``dt``, the operating point and, through its
        integrator gain ``K`` at a tenth of the crossover (:func:`integrator_gain`),
        ``Kp = crossover / K``).
    plant : Plant
        The ``rotary_vane`` whose actuator data the inverse uses (:meth:`VaneActuator.of_plant`).
    trajectory : Trajectory
    friction, leakage : CurveFit or CurveModel
        The fitted curves (:func:`fitted_curves`).
    crossover : float
        Crossover of the proportional correction [rad/s].
    w_eps : float
        Smoothing of the feedforward's friction sign [rad/s].
    u_limits : array_like, shape (1, 2), optional
    """
    dm = design_model(model, inputs=inputs, controlled=controlled)
    wc = chk.number("crossover", crossover, lo=0.0, lo_open=True)
    K = integrator_gain(model, inputs=inputs, controlled=controlled, omega=0.1 * wc)
    act = VaneActuator.of_plant(plant, friction, leakage, w_eps=w_eps)
    lim = plant.input_limits[[plant.index("input", inputs)]] if u_limits is None else u_limits
    return FlatnessLaw(
        dt=dm.dt, inputs=dm.inputs, measured=dm.measured, controlled=dm.controlled, u0=dm.u0, y0=dm.y0,
        u_limits=chk.limits("u_limits", lim, 1), kp=wc / K, trajectory=trajectory, actuator=act,
        design={"crossover": wc, "integrator_gain": K, "w_eps": w_eps},
    )  # fmt: skip


def feedforward_share(run: LoopRun, law: FlatnessLaw) -> float:
    """The feedforward's share of the command [%]: ``100 sum|U_ff| / (sum|U_ff| + sum|U - U_ff|)``.

    ``U`` is the applied command of the run; the shares of the feedforward and of the correction
    add up to 100 %.
    """
    if not isinstance(run, LoopRun) or not isinstance(law, FlatnessLaw):
        raise OptionError("feedforward_share takes a LoopRun and the FlatnessLaw it ran")
    ff = law.feedforward(run.n)
    fb = run.u_applied[:, 0] - ff
    a, b = float(np.sum(np.abs(ff))), float(np.sum(np.abs(fb)))
    if a + b == 0:
        raise OptionError("the run applied no command; no share to report")
    return 100.0 * a / (a + b)
