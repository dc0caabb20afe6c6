"""The Plant type: a nonlinear continuous-time rig model ``dx/dt = f(x, u)``, ``y = h(x, u)``.

A plant module defines

- a frozen ``Parameters`` dataclass whose every field is made with :func:`param` (value, unit,
  source);
- a :class:`Plant` subclass naming its states, inputs and outputs (:class:`Channel`: name, unit,
  typical scale, physical range, nominal value), the states that are fast (for singular
  perturbation), its integrator settings, and the model itself.

The model is written once. A *compiled* plant (:class:`CompiledPlant`) writes it as numba
functions with the signatures of :mod:`plants._integrate` (``f(x, u, p, dxdt)``,
``h(x, u, p, y)``); :meth:`Plant.rhs` and :meth:`Plant.output` call them, and simulation runs in
compiled fixed-step RK4. Any other plant overrides :meth:`Plant.rhs` and :meth:`Plant.output` in
Python and is simulated with scipy's stiff solvers.

Conventions (PLANTS.md section 0): SI units, angles in rad; discontinuities smoothed (``tanh``
signs, signed square roots); inputs piecewise constant between samples (zero-order hold).
"""

from __future__ import annotations

import dataclasses
import math
from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar, Literal

import control
import numpy as np
import scipy.integrate
import scipy.optimize
from numpy.typing import ArrayLike, NDArray

from sysid.errors import DimensionError, OptionError, PlantError, SolverError
from sysid.models import statespace

__all__ = [
    "Split",
    "CoordinateChange",
    "coordinate_change",
    "param",
    "Parameters",
    "Channel",
    "Integrator",
    "OperatingPoint",
    "Plant",
    "CompiledPlant",
    "kernel_array",
    "ssqrt",
]

Array = NDArray[np.float64]


def ssqrt(x: ArrayLike) -> Array:
    """Signed square root ``sign(x) sqrt(|x|)`` (PLANTS.md section 0: orifice flow reverses with the drop)."""
    x = np.asarray(x, dtype=float)
    return np.sign(x) * np.sqrt(np.abs(x))


# ---------------------------------------------------------------------------------------------
# parameters
# ---------------------------------------------------------------------------------------------
def param(value: float, unit: str, source: str, description: str = "") -> Any:
    """A parameter field: default ``value`` [``unit``] with its ``source`` (paper, "chosen", "derived")."""
    return field(default=float(value), metadata={"unit": unit, "source": source, "description": description})


@dataclass(frozen=True)
class Parameters:
    """Base of the plants' frozen parameter dataclasses (every field made with :func:`param`)."""

    def vector(self) -> Array:
        """Parameter values in field order, as the float64 vector the compiled kernels take."""
        return np.array([getattr(self, f.name) for f in dataclasses.fields(self)], dtype=np.float64)

    def table(self) -> list[dict[str, Any]]:
        """``[{"name", "value", "unit", "source", "description"}]`` for every field."""
        return [
            {
                "name": f.name,
                "value": getattr(self, f.name),
                "unit": f.metadata.get("unit", ""),
                "source": f.metadata.get("source", ""),
                "description": f.metadata.get("description", ""),
            }
            for f in dataclasses.fields(self)
        ]

    def as_dict(self) -> dict[str, float]:
        """``{name: value}``."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}

    def replace(self, **changes: float) -> Parameters:
        """A copy with some values changed; unknown names raise :class:`OptionError`."""
        names = {f.name for f in dataclasses.fields(self)}
        unknown = set(changes) - names
        if unknown:
            raise OptionError(
                f"unknown parameter(s) {sorted(unknown)} for {type(self).__name__}; known: {sorted(names)}"
            )
        for k, v in changes.items():
            if not (isinstance(v, int | float) and math.isfinite(v)):
                raise OptionError(f"parameter {k}={v!r} must be a finite number")
        return dataclasses.replace(self, **{k: float(v) for k, v in changes.items()})

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            if "unit" not in f.metadata or "source" not in f.metadata:
                raise TypeError(
                    f"parameter {f.name} of {type(self).__name__} must be made with param(value, unit, source)"
                )


# ---------------------------------------------------------------------------------------------
# channels, integrator, operating point
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Channel:
    """A state, input or output of a plant.

    Parameters
    ----------
    name, unit, description : str
    scale : float
        Typical magnitude of variations (for finite-difference steps, solver tolerances and
        normalisation), > 0.
    limits : (float, float)
        Physical range: a state outside it is invalid (e.g. a pressure outside [tank, supply]); an
        input outside it cannot be applied (rated current, valve stroke).
    nominal : float
        Operating value (inputs) or initial guess for the operating point (states).
    """

    name: str
    unit: str
    description: str = ""
    scale: float = 1.0
    limits: tuple[float, float] = (-math.inf, math.inf)
    nominal: float = 0.0

    def __post_init__(self) -> None:
        if not (self.scale > 0 and math.isfinite(self.scale)):
            raise TypeError(f"channel {self.name}: scale must be positive and finite")
        if not self.limits[0] < self.limits[1]:
            raise TypeError(f"channel {self.name}: limits must satisfy low < high")


@dataclass(frozen=True)
class Integrator:
    """How a plant is integrated between samples.

    Parameters
    ----------
    method : {"rk4", "LSODA", "BDF", "Radau"}
        ``"rk4"``: compiled fixed-step RK4 (compiled plants only) with step ``<= max_step``.
        Otherwise :func:`scipy.integrate.solve_ivp` with that method, restarted at every input
        change, with ``rtol`` and per-state ``atol = atol_scale * scale``.
    max_step : float
        RK4 step bound [s] (the step is ``dt / ceil(dt / max_step)``).
    rtol, atol_scale : float
        Tolerances of the scipy path.
    """

    method: Literal["rk4", "LSODA", "BDF", "Radau"] = "LSODA"
    max_step: float = 1e-4
    rtol: float = 1e-6
    atol_scale: float = 1e-8

    def __post_init__(self) -> None:
        if self.method not in ("rk4", "LSODA", "BDF", "Radau"):
            raise OptionError(f"unknown integrator method {self.method!r}; use rk4, LSODA, BDF or Radau")
        if not (self.max_step > 0 and self.rtol > 0 and self.atol_scale > 0):
            raise OptionError("integrator max_step, rtol and atol_scale must be positive")

    def describe(self) -> dict[str, Any]:
        """JSON-ready description for provenance."""
        if self.method == "rk4":
            return {"method": "rk4 (fixed step, compiled)", "max_step": self.max_step}
        return {"method": f"scipy solve_ivp {self.method}", "rtol": self.rtol, "atol_scale": self.atol_scale}


@dataclass(frozen=True)
class OperatingPoint:
    """A steady state (or, with cyclic states, a constant-velocity trim).

    Attributes
    ----------
    x, u, y : ndarray, shapes (nx,), (nu,), (ny,)
    xdot : ndarray, shape (nx,)
        ``f(x, u)``: zero except for cyclic states.
    residual : float
        ``max_i |f_i| / s_i`` over the non-cyclic states, with ``s_i = sum_j |A_ij| scale_j +
        sum_j |B_ij| uscale_j`` the size of the derivative that a typical deviation causes: a
        dimensionless residual, relative to the dynamics of each equation.
    """

    x: Array
    u: Array
    y: Array
    xdot: Array
    residual: float
    state_names: tuple[str, ...]
    input_names: tuple[str, ...]
    output_names: tuple[str, ...]

    def as_dict(self) -> dict[str, Any]:
        """``{"x": {name: value}, "u": ..., "y": ..., "residual": ...}``."""
        return {
            "x": dict(zip(self.state_names, self.x.tolist(), strict=True)),
            "u": dict(zip(self.input_names, self.u.tolist(), strict=True)),
            "y": dict(zip(self.output_names, self.y.tolist(), strict=True)),
            "residual": self.residual,
        }


# ---------------------------------------------------------------------------------------------
# fast/slow splits (PLANTS.md), as data
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Split:
    """A fast/slow split of PLANTS.md: which coordinates are residualised.

    Attributes
    ----------
    slow : tuple of str
        The kept states (physical states, so that a reduced model keeps their names and meaning).
    fast : tuple of str
        The residualised coordinates: a state name means that state; any other name (``"eta"``)
        is a linear combination of states that the plant's ``coordinate_combos`` defines.
    recommended : bool
        False for the splits PLANTS.md keeps as negative cases (e.g. plant 1's R3).
    note : str
        What PLANTS.md says about it (reduced poles, errors).
    """

    slow: tuple[str, ...]
    fast: tuple[str, ...]
    recommended: bool = True
    note: str = ""


@dataclass(frozen=True)
class CoordinateChange:
    """Linear coordinates ``q = T (x - x0)`` for a split, slow coordinates first.

    Attributes
    ----------
    T : ndarray, shape (nx, nx)
        Invertible map from state deviations to coordinates.
    names : tuple of str
        Coordinate names, ``slow + fast``.
    n_slow : int
        Number of slow coordinates (the first ``n_slow`` rows of ``T``).
    split : str
        Name of the split.
    rows : mapping coordinate -> {state: coefficient}
        The nonzero entries of each row of ``T``, by name.
    """

    T: Array
    names: tuple[str, ...]
    n_slow: int
    split: str
    rows: Mapping[str, Mapping[str, float]]

    @property
    def slow(self) -> tuple[str, ...]:
        """Names of the slow coordinates."""
        return self.names[: self.n_slow]

    @property
    def fast(self) -> tuple[str, ...]:
        """Names of the fast coordinates."""
        return self.names[self.n_slow :]

    def transform(self, sys: control.StateSpace) -> control.StateSpace:
        """A linear model of the plant in these coordinates: ``(T A T^-1, T B, C T^-1, D)``.

        ``sys`` is the plant's linearisation (states in the plant's order, deviations from the
        operating point the coordinates were made at); the result keeps ``dt``, the input and
        output names, and names its states after the coordinates (slow first).
        """
        A = np.asarray(sys.A, dtype=float)
        if A.shape != self.T.shape:
            raise PlantError(f"sys has {A.shape[0]} states but the coordinates are for {self.T.shape[0]}")
        Ti = np.linalg.inv(self.T)
        return statespace(
            self.T @ A @ Ti,
            self.T @ np.asarray(sys.B, dtype=float),
            np.asarray(sys.C, dtype=float) @ Ti,
            sys.D,
            sys.dt,
            input_names=sys.input_labels,
            output_names=sys.output_labels,
            state_names=self.names,
            name=f"{sys.name}_{self.split}",
        )


def coordinate_change(
    state_names: Sequence[str],
    state_scale: Array,
    splits: Mapping[str, Split],
    split: str,
    combos: Mapping[str, Mapping[str, float]],
) -> CoordinateChange:
    """Build ``T`` for ``split`` from the state names and the definitions of the non-state coordinates.

    Parameters
    ----------
    state_names : sequence of str
        The plant's states, in order.
    state_scale : ndarray, shape (nx,)
        Typical state variations (to judge independence in comparable units).
    splits : mapping
        The plant's splits by name.
    split : str
        The split wanted.
    combos : mapping coordinate -> {state: coefficient}
        Definitions of the coordinates that are not states (e.g. ``{"eta": {"v": 1, "xv": -277}}``).

    Raises
    ------
    OptionError
        Unknown split or coordinate.
    PlantError
        The coordinates are not independent (``T`` singular).
    """
    if split not in splits:
        raise OptionError(f"unknown split {split!r}; this plant has {', '.join(splits)}")
    sp = splits[split]
    names = tuple(sp.slow) + tuple(sp.fast)
    states = list(state_names)
    nx = len(states)
    if len(names) != nx:
        raise PlantError(f"split {split!r} names {len(names)} coordinates for {nx} states")
    T = np.zeros((nx, nx))
    rows: dict[str, dict[str, float]] = {}
    not_states = [n for n in sp.slow if n not in states]
    if not_states:
        raise PlantError(f"split {split!r}: slow coordinates {not_states} are not states; keep physical states")
    for r, name in enumerate(names):
        row = {name: 1.0} if name in states else dict(combos.get(name, {}))
        if not row:
            raise OptionError(f"coordinate {name!r} of split {split!r} is neither a state nor defined")
        for state, c in row.items():
            if state not in states:
                raise OptionError(f"coordinate {name!r} refers to unknown state {state!r}")
            T[r, states.index(state)] = float(c)
        rows[name] = {k: float(v) for k, v in row.items() if v != 0.0}
    # independence judged in scaled units: rows of T diag(scale), each normalised to length 1
    Ts = T * np.asarray(state_scale, dtype=float)[None, :]
    Ts /= np.linalg.norm(Ts, axis=1, keepdims=True)
    if np.linalg.cond(Ts) > 1e10:
        raise PlantError(f"the coordinates of split {split!r} are not independent; check their definitions")
    return CoordinateChange(T=T, names=names, n_slow=len(sp.slow), split=split, rows=rows)


# ---------------------------------------------------------------------------------------------
# the Plant type
# ---------------------------------------------------------------------------------------------
class Plant(ABC):
    """A nonlinear rig model. Subclasses set the class attributes and implement the model.

    Class attributes
    ----------------
    name : str
        Registry name (``"servo_cylinder"``).
    title, reference : str
        One-line description and the source paper.
    Params : type[Parameters]
        The parameter dataclass (instantiated with its defaults unless given).
    states, inputs, outputs : tuple[Channel, ...]
    fast_states : tuple[str, ...]
        States PLANTS.md marks fast (residualised by singular perturbation).
    cyclic_states : tuple[str, ...]
        States with no equilibrium (an angle under constant rotation): excluded from the
        steady-state equations and held at their guess.
    splits : mapping name -> Split
        PLANTS.md's fast/slow splits (a tuple of fast state names is accepted for a split whose
        fast coordinates are all states: the slow ones are then the rest).
    default_split : str or None
        The recommended split (:meth:`split`, :meth:`coordinate_change` default).
    default_trim : (mapping, tuple) or None
        ``(fix_states, free_inputs)`` solved by :meth:`operating_point` when it is called without
        arguments: the PLANTS.md operating point of a plant specified by states rather than inputs
        (a constant-velocity trim, a swashplate angle and pressure).
    integrator : Integrator
    rig_defaults : plants.rig.RigDefaults
        The plant's standard experiment settings (sample time, amplitudes, clock, sensors).
    """

    name: ClassVar[str]
    title: ClassVar[str] = ""
    reference: ClassVar[str] = ""
    Params: ClassVar[type[Parameters]]
    states: ClassVar[tuple[Channel, ...]]
    inputs: ClassVar[tuple[Channel, ...]]
    outputs: ClassVar[tuple[Channel, ...]]
    fast_states: ClassVar[tuple[str, ...]] = ()
    cyclic_states: ClassVar[tuple[str, ...]] = ()
    default_trim: ClassVar[tuple[Mapping[str, float], tuple[str, ...]] | None] = None
    splits: ClassVar[Mapping[str, Split | tuple[str, ...]]] = {}
    default_split: ClassVar[str | None] = None
    integrator: ClassVar[Integrator] = Integrator()
    rig_defaults: ClassVar[Any] = None

    def __init__(self, params: Parameters | None = None) -> None:
        if params is None:
            params = self.Params()
        if not isinstance(params, self.Params):
            raise OptionError(f"{self.name} takes {self.Params.__name__}, got {type(params).__name__}")
        self.params = params
        self._p = params.vector()

    # -- names and sizes -------------------------------------------------------------------------
    @property
    def nx(self) -> int:
        return len(self.states)

    @property
    def nu(self) -> int:
        return len(self.inputs)

    @property
    def ny(self) -> int:
        return len(self.outputs)

    @property
    def state_names(self) -> tuple[str, ...]:
        return tuple(c.name for c in self.states)

    @property
    def input_names(self) -> tuple[str, ...]:
        return tuple(c.name for c in self.inputs)

    @property
    def output_names(self) -> tuple[str, ...]:
        return tuple(c.name for c in self.outputs)

    @property
    def state_units(self) -> tuple[str, ...]:
        return tuple(c.unit for c in self.states)

    @property
    def input_units(self) -> tuple[str, ...]:
        return tuple(c.unit for c in self.inputs)

    @property
    def output_units(self) -> tuple[str, ...]:
        return tuple(c.unit for c in self.outputs)

    @property
    def state_scale(self) -> Array:
        return np.array([c.scale for c in self.states])

    @property
    def input_scale(self) -> Array:
        return np.array([c.scale for c in self.inputs])

    @property
    def output_scale(self) -> Array:
        return np.array([c.scale for c in self.outputs])

    @property
    def input_limits(self) -> Array:
        """``(nu, 2)`` array of ``[low, high]`` per input."""
        return np.array([c.limits for c in self.inputs], dtype=float)

    @property
    def nominal_input(self) -> Array:
        """Operating values of the inputs, shape (nu,)."""
        return np.array([c.nominal for c in self.inputs], dtype=float)

    def index(self, kind: Literal["state", "input", "output"], name: str) -> int:
        """Index of a named channel; unknown names raise :class:`OptionError` listing the known ones."""
        names = {"state": self.state_names, "input": self.input_names, "output": self.output_names}[kind]
        if name not in names:
            raise OptionError(f"{self.name} has no {kind} {name!r}; its {kind}s are {', '.join(names)}")
        return names.index(name)

    def __repr__(self) -> str:
        return f"<{type(self).__name__} {self.name}: {self.nx} states, {self.nu} inputs, {self.ny} outputs>"

    # -- the model --------------------------------------------------------------------------------
    @abstractmethod
    def rhs(self, t: float, x: Array, u: Array) -> Array:
        """State derivative ``f(x, u)``, shape (nx,). ``t`` is unused by time-invariant plants."""

    @abstractmethod
    def output(self, x: Array, u: Array) -> Array:
        """Outputs ``h(x, u)``, shape (ny,)."""

    def jacobians(self, x: Array, u: Array) -> tuple[Array, Array, Array, Array] | None:
        """Analytic ``(A, B, C, D) = (df/dx, df/du, dh/dx, dh/du)`` at ``(x, u)``, or None (numerical)."""
        return None

    def compiled_model(self) -> tuple[Any, Any, Array] | None:
        """``(f, h, p)``: the model as numba functions ``f(x, u, p, dxdt)`` and ``h(x, u, p, y)`` of
        :data:`plants._integrate.RHS_SIG` with their parameter vector ``p``, for compiled drivers
        (the quasi-steady-state solver of :mod:`reduction.qss`); None when the plant has none. A
        state the model refuses gives NaN rates (:meth:`rhs` raises the plant's error there)."""
        return None

    def outputs_of(self, X: Array, U: Array) -> Array:
        """Outputs along a trajectory: ``Y[k] = h(X[k], U[k])``, shape (N, ny)."""
        return np.array([self.output(x, u) for x, u in zip(X, U, strict=True)]).reshape(len(X), self.ny)

    def state_violations(self, x: Array) -> list[str]:
        """Descriptions of the states outside their physical range (empty when valid)."""
        out = []
        for c, v in zip(self.states, np.asarray(x, dtype=float), strict=True):
            lo, hi = c.limits
            if not (lo <= v <= hi) or not math.isfinite(v):
                out.append(f"{c.name}={v:.6g} {c.unit} outside [{lo:.6g}, {hi:.6g}]")
        return out

    # -- linearisation ---------------------------------------------------------------------------
    def numerical_jacobians(
        self, x: ArrayLike, u: ArrayLike, *, rel: float = 1e-6
    ) -> tuple[Array, Array, Array, Array]:
        """Central-difference ``(A, B, C, D)`` with steps ``rel * scale`` per state and input (PLANTS.md section 0)."""
        x = np.asarray(x, dtype=float)
        u = np.asarray(u, dtype=float)
        A = np.empty((self.nx, self.nx))
        C = np.empty((self.ny, self.nx))
        B = np.empty((self.nx, self.nu))
        D = np.empty((self.ny, self.nu))
        for j, s in enumerate(self.state_scale):
            e = np.zeros(self.nx)
            e[j] = rel * s
            A[:, j] = (self.rhs(0.0, x + e, u) - self.rhs(0.0, x - e, u)) / (2 * e[j])
            C[:, j] = (self.output(x + e, u) - self.output(x - e, u)) / (2 * e[j])
        for j, s in enumerate(self.input_scale):
            e = np.zeros(self.nu)
            e[j] = rel * s
            B[:, j] = (self.rhs(0.0, x, u + e) - self.rhs(0.0, x, u - e)) / (2 * e[j])
            D[:, j] = (self.output(x, u + e) - self.output(x, u - e)) / (2 * e[j])
        return A, B, C, D

    def linearize(
        self,
        x0: ArrayLike | OperatingPoint | None = None,
        u0: ArrayLike | None = None,
        *,
        method: Literal["analytic", "numeric"] = "analytic",
    ) -> control.StateSpace:
        """Continuous-time linearisation at ``(x0, u0)`` (default: the operating point).

        Returns a :class:`control.StateSpace` with ``dt = 0`` and the plant's state, input and
        output names, mapping deviations ``u - u0`` to ``y - y0``. ``method="analytic"`` uses
        :meth:`jacobians` when the plant provides them, else central differences.
        """
        if isinstance(x0, OperatingPoint):
            x0, u0 = x0.x, x0.u
        if x0 is None:
            op = self.operating_point(u0)
            x0, u0 = op.x, op.u
        x0 = self._vec(x0, self.nx, "x0")
        u0 = self.nominal_input if u0 is None else self._vec(u0, self.nu, "u0")
        if method not in ("analytic", "numeric"):
            raise OptionError(f"unknown linearisation method {method!r}; use 'analytic' or 'numeric'")
        jac = self.jacobians(x0, u0) if method == "analytic" else None
        A, B, C, D = jac if jac is not None else self.numerical_jacobians(x0, u0)
        return statespace(
            A,
            B,
            C,
            D,
            0,
            input_names=self.input_names,
            output_names=self.output_names,
            state_names=self.state_names,
            name=self.name,
        )

    # -- operating point --------------------------------------------------------------------------
    def initial_guess(self, u0: Array) -> Array:
        """Starting point for the steady-state solve (default: the states' nominal values)."""
        return np.array([c.nominal for c in self.states], dtype=float)

    def operating_point(
        self,
        u0: ArrayLike | None = None,
        *,
        x_guess: ArrayLike | None = None,
        fix_states: Mapping[str, float] | None = None,
        free_inputs: Sequence[str] = (),
        tol: float = 1e-9,
    ) -> OperatingPoint:
        """Solve ``f(x, u) = 0`` for the steady state (cyclic states excluded).

        Parameters
        ----------
        u0 : array_like, shape (nu,), optional
            Inputs (default :attr:`nominal_input`); entries named in ``free_inputs`` are guesses.
            Called with no arguments, a plant with a :attr:`default_trim` solves that trim.
        x_guess : array_like, optional
            Starting point (default :meth:`initial_guess`).
        fix_states : mapping, optional
            States held at given values (a trim: e.g. a velocity), each freeing one input.
        free_inputs : sequence of str
            Inputs solved for, as many as ``fix_states``.
        tol : float
            Largest acceptable relative residual (see :class:`OperatingPoint`).

        Raises
        ------
        PlantError
            No steady state found (the message gives the residual and the states involved).
        """
        if u0 is None and fix_states is None and not free_inputs and self.default_trim is not None:
            fix_states, free_inputs = self.default_trim
        u = self.nominal_input.copy() if u0 is None else self._vec(u0, self.nu, "u0")
        x = self.initial_guess(u) if x_guess is None else self._vec(x_guess, self.nx, "x_guess")
        fix = dict(fix_states or {})
        if len(fix) != len(free_inputs):
            raise OptionError(f"{len(fix)} fixed states need as many free inputs, got {len(free_inputs)}")
        for name, v in fix.items():
            x[self.index("state", name)] = v
        iu = [self.index("input", n) for n in free_inputs]
        ix_fixed = {self.index("state", n) for n in fix} | {self.index("state", n) for n in self.cyclic_states}
        ix_free = [i for i in range(self.nx) if i not in ix_fixed]
        rows = [i for i in range(self.nx) if self.state_names[i] not in self.cyclic_states]
        xs, us = self.state_scale, self.input_scale

        def unpack(z: Array) -> tuple[Array, Array]:
            xx, uu = x.copy(), u.copy()
            xx[ix_free] = x[ix_free] + z[: len(ix_free)] * xs[ix_free]
            uu[iu] = u[iu] + z[len(ix_free) :] * us[iu]
            return xx, uu

        A, B, _, _ = self.numerical_jacobians(x, u)
        row_scale = np.abs(A) @ xs + np.abs(B) @ us
        row_scale = np.where(row_scale > 0, row_scale, 1.0)

        def resid(z: Array) -> Array:
            xx, uu = unpack(z)
            return self.rhs(0.0, xx, uu)[rows] / row_scale[rows]

        z0 = np.zeros(len(ix_free) + len(iu))
        if z0.size != len(rows):
            raise OptionError(
                f"{self.name}: {z0.size} unknowns for {len(rows)} steady-state equations; fix as many states "
                "as inputs are freed"
            )
        sol = scipy.optimize.root(resid, z0, method="hybr", options={"xtol": 1e-14, "maxfev": 2000 * (z0.size + 1)})
        z = sol.x
        r = float(np.max(np.abs(resid(z)))) if len(rows) else 0.0
        if not np.isfinite(r) or r > tol:
            # a Levenberg-Marquardt polish from the hybrid solver's best point
            sol2 = scipy.optimize.least_squares(resid, z, xtol=1e-15, ftol=1e-15, gtol=1e-15, method="lm")
            r2 = float(np.max(np.abs(resid(sol2.x))))
            if np.isfinite(r2) and r2 < r:
                z, r = sol2.x, r2
        xx, uu = unpack(z)
        if not np.isfinite(r) or r > tol:
            raise PlantError(
                f"{self.name} has no steady state near the guess for inputs "
                f"{dict(zip(self.input_names, uu.round(9).tolist(), strict=True))} (relative residual {r:.2e} > "
                f"{tol:.0e}); choose inputs inside the operating range or give x_guess"
            )
        bad = self.state_violations(xx)
        if bad:
            raise PlantError(f"{self.name}: the steady state lies outside the physical range ({'; '.join(bad)})")
        return OperatingPoint(
            x=xx,
            u=uu,
            y=self.output(xx, uu),
            xdot=self.rhs(0.0, xx, uu),
            residual=r,
            state_names=self.state_names,
            input_names=self.input_names,
            output_names=self.output_names,
        )

    # -- simulation -------------------------------------------------------------------------------
    def _vec(self, a: ArrayLike, n: int, what: str) -> Array:
        v = kernel_array(np.asarray(a, dtype=float).ravel())
        if v.shape != (n,):
            raise DimensionError(f"{what} has {v.size} entries but {self.name} has {n}")
        if not np.all(np.isfinite(v)):
            raise PlantError(f"{what} has non-finite entries")
        return v

    def _check_inputs(self, U: ArrayLike) -> Array:
        U = kernel_array(U)
        if U.ndim == 1 and self.nu == 1:
            U = U[:, None]
        if U.ndim != 2 or U.shape[1] != self.nu:
            if U.ndim == 2 and U.shape[0] == self.nu:
                raise DimensionError(
                    f"inputs have shape {U.shape} but should be (N, {self.nu}); pass time-first arrays (transpose it)"
                )
            raise DimensionError(f"inputs have shape {U.shape} but {self.name} needs (N, {self.nu})")
        if not np.all(np.isfinite(U)):
            raise PlantError("inputs have non-finite values")
        return U

    def simulate(
        self,
        x0: ArrayLike,
        U: ArrayLike,
        dt: float,
        *,
        integrator: Integrator | None = None,
    ) -> Array:
        """Integrate under a zero-order-hold input.

        Parameters
        ----------
        x0 : array_like, shape (nx,)
        U : array_like, shape (N, nu)
            ``U[k]`` is held over ``[k dt, (k+1) dt)``.
        dt : float
            Sample interval [s].
        integrator : Integrator, optional
            Default :attr:`integrator`.

        Returns
        -------
        ndarray, shape (N + 1, nx)
            ``X[k] = x(k dt)``.

        Raises
        ------
        SolverError
            The integration failed or the state became non-finite.
        PlantError
            A plant-specific breakdown (e.g. a vanishing heat-exchanger zone).
        """
        x0 = self._vec(x0, self.nx, "x0")
        U = self._check_inputs(U)
        if not (dt > 0 and math.isfinite(dt)):
            raise OptionError(f"dt={dt} must be a positive sample interval")
        integ = integrator or self.integrator
        if integ.method == "rk4":
            X = self._simulate_rk4(x0, U, dt, integ)
        else:
            X = self._simulate_scipy(x0, U, dt, integ)
        if not np.all(np.isfinite(X)):
            k = int(np.argmax(~np.all(np.isfinite(X), axis=1)))
            raise SolverError(
                f"{self.name}: the state became non-finite at t={k * dt:.6g} s; reduce the step "
                "(integrator max_step) or the excitation amplitude"
            )
        return X

    def _simulate_rk4(self, x0: Array, U: Array, dt: float, integ: Integrator) -> Array:
        raise OptionError(f"{self.name} is not a compiled plant; use a scipy integrator (LSODA, BDF, Radau)")

    def _simulate_scipy(self, x0: Array, U: Array, dt: float, integ: Integrator) -> Array:
        N = U.shape[0]
        X = np.empty((N + 1, self.nx))
        X[0] = x0
        atol = integ.atol_scale * self.state_scale
        jac = self._jac_fun()
        # restart at every input change: merge runs of identical rows into one segment
        change = np.flatnonzero(np.any(np.diff(U, axis=0) != 0, axis=1)) + 1
        starts = np.concatenate([[0], change])
        ends = np.concatenate([change, [N]])
        x = x0
        for a, b in zip(starts, ends, strict=True):
            u = U[a]
            t_eval = dt * np.arange(a + 1, b + 1)
            sol = scipy.integrate.solve_ivp(
                lambda t, xx, u=u: self.rhs(t, xx, u),
                (a * dt, b * dt),
                x,
                method=integ.method,
                t_eval=t_eval,
                rtol=integ.rtol,
                atol=atol,
                jac=None if jac is None else (lambda t, xx, u=u: jac(xx, u)),
            )
            if sol.status != 0 or sol.y.shape[1] != t_eval.size:
                raise SolverError(f"{self.name}: {integ.method} failed at t={a * dt:.6g} s ({sol.message})")
            X[a + 1 : b + 1] = sol.y.T
            x = sol.y[:, -1]
        return X

    def _jac_fun(self) -> Callable[[Array, Array], Array] | None:
        """State Jacobian for the stiff solvers, when the plant has an analytic one."""
        if type(self).jacobians is Plant.jacobians:
            return None

        def jac(x: Array, u: Array) -> Array:
            J = self.jacobians(x, u)
            return J[0] if J is not None else self.numerical_jacobians(x, u)[0]

        return jac

    def step(self, x: ArrayLike, u: ArrayLike, dt: float, *, integrator: Integrator | None = None) -> Array:
        """The state one zero-order-hold interval ``dt`` after ``x`` under constant ``u`` (closed loops)."""
        return self.simulate(x, np.asarray(u, dtype=float).reshape(1, self.nu), dt, integrator=integrator)[1]

    # -- fast/slow splits ------------------------------------------------------------------------
    def split(self, name: str | None = None) -> Split:
        """The split ``name`` (default :attr:`default_split`, else :attr:`fast_states`) as a :class:`Split`."""
        name = self.default_split if name is None else name
        if name is None:
            if not self.fast_states:
                raise OptionError(f"{self.name} has no fast states and no default split")
            fast = tuple(self.fast_states)
            return Split(slow=tuple(s for s in self.state_names if s not in fast), fast=fast, note="fast_states")
        if name not in self.splits:
            raise OptionError(f"unknown split {name!r}; {self.name} has {', '.join(self.splits) or '(none)'}")
        sp = self.splits[name]
        if isinstance(sp, Split):
            return sp
        fast = tuple(sp)
        return Split(slow=tuple(s for s in self.state_names if s not in fast), fast=fast)

    def coordinate_combos(self, op: OperatingPoint) -> dict[str, dict[str, float]]:
        """``{coordinate: {state: coefficient}}`` of the split coordinates that are not states, at ``op``.

        Plants whose splits use combinations of states (the flow-mismatch coordinate ``eta``)
        override this; the default has none.
        """
        return {}

    def coordinate_change(self, split: str | None = None, op: OperatingPoint | None = None) -> CoordinateChange:
        """Coordinates ``q = T (x - x0)`` of a split (default :attr:`default_split`) at ``op``.

        ``op`` defaults to the plant's :meth:`operating_point`. Residualising the last
        ``n - n_slow`` coordinates of ``T A T^-1``, ``T B``, ``C T^-1`` is PLANTS.md's singular
        perturbation for that split.
        """
        if op is None:
            op = self.operating_point()
        if not isinstance(op, OperatingPoint):
            raise OptionError(f"op must be an OperatingPoint, got {type(op).__name__}")
        name = (self.default_split or "fast_states") if split is None else split
        sp = self.split(split)
        return coordinate_change(self.state_names, self.state_scale, {name: sp}, name, self.coordinate_combos(op))

    def fast_coordinates(
        self, split: str | None = None, op: OperatingPoint | None = None
    ) -> dict[str, dict[str, float]]:
        """The fast coordinates of a split that are combinations of states, ``{name: {state: coefficient}}``.

        The split's other fast coordinates are states (``split(s).fast`` lists them all), so
        ``reduction.residualize(sys, plant.split(s).fast, coordinates=plant.fast_coordinates(s))``
        residualises the split. Each mapping lists first the state whose place the coordinate takes
        (``eta`` replaces ``v``). Default split :attr:`default_split`, at ``op`` (default the
        operating point).
        """
        cc = self.coordinate_change(split, op)
        return {n: dict(cc.rows[n]) for n in cc.fast if n not in self.state_names}

    # -- description ------------------------------------------------------------------------------
    def describe(self, *, linearize: bool = False) -> dict[str, Any]:
        """JSON-ready description: channels, parameters with sources, and optionally the linearisation."""

        def chans(cs: Sequence[Channel]) -> list[dict[str, Any]]:
            return [
                {
                    "name": c.name,
                    "unit": c.unit,
                    "description": c.description,
                    "scale": c.scale,
                    "limits": list(c.limits),
                    "nominal": c.nominal,
                }
                for c in cs
            ]

        d: dict[str, Any] = {
            "name": self.name,
            "title": self.title,
            "reference": self.reference,
            "states": chans(self.states),
            "inputs": chans(self.inputs),
            "outputs": chans(self.outputs),
            "fast_states": list(self.fast_states),
            "cyclic_states": list(self.cyclic_states),
            "splits": {n: {"slow": list(self.split(n).slow), "fast": list(self.split(n).fast),
                           "recommended": self.split(n).recommended, "note": self.split(n).note}
                       for n in self.splits},
            "default_split": self.default_split,
            "parameters": self.params.table(),
            "integrator": self.integrator.describe(),
        }
        rd = self.rig_defaults
        if rd is not None:  # what ``sysid generate`` uses where an option is not given
            d["rig"] = {
                "dt": rd.dt,
                "duration": rd.duration,
                "amplitude": dict(rd.amplitude),
                "clock": dict(rd.clock) if isinstance(rd.clock, Mapping) else rd.clock,
                "order": rd.order,
                "validation_duration": rd.validation_duration,
                "centering": {k: list(v) for k, v in rd.centering.items()},
            }
        if linearize:
            op = self.operating_point()
            sys = self.linearize(op)
            poles = np.linalg.eigvals(np.asarray(sys.A))
            poles = poles[np.lexsort((poles.imag, np.abs(poles)))]
            d["operating_point"] = op.as_dict()
            d["poles"] = [{"re": float(p.real), "im": float(p.imag), "abs": float(abs(p))} for p in poles]
        return d

    def provenance(self) -> dict[str, Any]:
        """What an experiment records about the plant: name, parameters, integrator."""
        return {
            "name": self.name,
            "class": f"{type(self).__module__}.{type(self).__qualname__}",
            "parameters": self.params.as_dict(),
            "integrator": self.integrator.describe(),
        }


def kernel_array(a: ArrayLike) -> Array:
    """``a`` as a C-contiguous, writable float64 array, copied only when it is not one: the one array
    type the numba kernels and drivers are compiled (and cached) for; their typed signatures refuse
    read-only and strided views."""
    return np.require(a, dtype=np.float64, requirements=["C", "W"])


class CompiledPlant(Plant):
    """A plant whose model is written as numba functions (see :mod:`plants._integrate`).

    Subclasses set ``kernels = (f, h)``: compiled functions with signature
    :data:`plants._integrate.RHS_SIG` (``f(x, u, p, dxdt)`` and ``h(x, u, p, y)``) that take the
    parameter vector in ``Params``' field order. :meth:`rhs` and :meth:`output` call them, and
    :meth:`simulate` runs the compiled RK4 of :func:`plants._integrate.rk4_zoh`.
    """

    kernels: ClassVar[tuple[Any, Any]]
    integrator: ClassVar[Integrator] = Integrator(method="rk4", max_step=1e-4)

    def _kernels(self) -> tuple[Any, Any]:
        return self.kernels

    def compiled_model(self) -> tuple[Any, Any, Array]:
        """``(f, h, p)``: the plant's kernels and parameter vector (see :meth:`Plant.compiled_model`)."""
        f, h = self._kernels()
        return f, h, self._p

    def rhs(self, t: float, x: Array, u: Array) -> Array:
        f, _ = self._kernels()
        out = np.empty(self.nx)
        f(kernel_array(x), kernel_array(u), self._p, out)
        return out

    def output(self, x: Array, u: Array) -> Array:
        _, h = self._kernels()
        out = np.empty(self.ny)
        h(kernel_array(x), kernel_array(u), self._p, out)
        return out

    def outputs_of(self, X: Array, U: Array) -> Array:
        from plants._integrate import outputs

        _, h = self._kernels()
        return outputs(h, kernel_array(X), kernel_array(U), self._p, self.ny)

    def _simulate_rk4(self, x0: Array, U: Array, dt: float, integ: Integrator) -> Array:
        from plants._integrate import rk4_zoh

        f, _ = self._kernels()
        nsub = max(1, math.ceil(dt / integ.max_step - 1e-9))
        return rk4_zoh(f, np.ascontiguousarray(x0), U, self._p, float(dt), nsub)
