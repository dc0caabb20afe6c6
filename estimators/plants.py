"""Filters built from the rig plants: the nonlinear model for the EKF/UKF and the linearised one for the KF.

A plant (:class:`plants.base.Plant`) is ``dx/dt = f(x, u)``, ``y = h(x, u)`` under a zero-order-hold
input. The estimators need its one-sample map ``F`` and the noise of the rig that produced the data:

- :func:`plant_model`: a :class:`~estimators.nonlinear.NonlinearModel` whose ``F`` is one accurate
  integration step per sample. A compiled plant (:class:`plants.base.CompiledPlant` with the ``rk4``
  integrator) hands over its numba right-hand side and output map as they are, integrated by
  ``nsub = ceil(dt / max_step)`` classical RK4 steps (the plant's own step bound); the EKF kernel is
  compiled once for every such plant. Any other plant (the vapour-compression cycle) is a discrete
  model: ``F`` is one call of the plant's own integrator (``plant.simulate`` over one interval,
  LSODA for that plant), and ``dF/dx``, ``dF/du`` are central differences of that map
  (:mod:`estimators.nonlinear`, its Python path). Not the sample-and-hold Jacobian
  ``expm(A(x_k) dt)`` of the plant linearised at the start of the interval: over the VCC's 1 s
  sample the state crosses its fast refrigerant modes (up to 26 1/s), and on the rig's PRBS that
  linearisation had an unstable pair (|lambda| 1.81 against the map's 0.96), so the EKF's NEES
  was 546 for 11 states (central differences: 7.6) over 100 samples. The output Jacobian is
  the plant's own: ``h`` is instantaneous.
- :func:`plant_linear_model`: a :class:`~estimators.kalman.LinearGaussianModel` of the plant
  linearised at an operating point and discretised with the zero-order hold
  (``control.sample_system(sys, dt, "zoh")``), mapping ``u - u0`` to ``y - y0``. Its states are
  deviations ``x - x0``: compare them with ``x_true - op.x``.

Process noise
-------------
The rig's process disturbance (``plants.rig.run_experiment(disturbance={input: std})``) is white
noise ``d[k]`` added to an input and held over sample ``k``. It is modelled as what it is, an input
noise ``Qu = diag(std^2)``:

- in the nonlinear model, ``Q_k = Q + G_k Qu G_k^T`` with ``G_k = dF/du`` at the filtered estimate
  (:mod:`estimators.nonlinear`, "Input noise"): the input matrix over the sample, re-evaluated at
  every sample, because it varies with the state (the valve gain of a hydraulic plant changes with
  the load pressure as ``sqrt(p_s - p_T -/+ p)``: by 1.7 over the rotary vane's PRBS, its noise
  variance by 3);
- in the linear model, exactly ``Q = Gamma Qu Gamma^T`` with ``Gamma`` the zero-order-hold input
  matrix: a held input noise enters the sampled system through the same matrix as the input.

With the disturbance the filter is told is the one the rig applied, NEES and NIS test the filter
and nothing else. ``Q`` adds noise on the states directly (model error); it is zero by default.

Measurement noise
-----------------
:func:`rig_noise` reads a record's provenance (the rig's sensors and disturbance, ``meta``): a
sensor ``y = Q(y_true + n)`` with white noise of standard deviation ``sigma`` and quantisation step
``q`` has the error variance ``sigma^2 + q^2 / 12``, the quantisation error being uniform on
``[-q/2, q/2]`` and white (the PQN model; Widrow & Kollar, *Quantization Noise*, Cambridge
University Press, 2008). That model holds while the noise ahead of the quantiser spans a step or
more (``sigma >~ q``); a noise-free quantised signal that rests on one level has an error that is
constant, not white, and a filter told ``q^2/12`` is then overconfident. A sensor given by its SNR
has ``sigma^2 = (var(y) - q^2/12) / (1 + 10^(SNR/10))`` (the rig sets ``sigma = std(y_true)
10^(-SNR/20)``, and ``var(y) = var(y_true) + sigma^2 + q^2/12``).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any

import control
import numpy as np
import scipy.linalg
import scipy.optimize
from numpy.typing import ArrayLike, NDArray

from estimators.kalman import LinearGaussianModel, _covariance, kalman_filter
from estimators.nonlinear import NonlinearModel
from plants.base import CompiledPlant, OperatingPoint, Plant
from sysid.data import Experiment
from sysid.errors import ConsistencyWarning, DataError, DimensionError, OptionError, SolverError

__all__ = [
    "RigNoise",
    "rig_noise",
    "plant_model",
    "plant_linear_model",
    "plant_initial_state",
    "sample_and_hold",
    "TunedNoise",
    "tune_process_noise",
    "StateMap",
    "fit_state_map",
]

Array = NDArray[np.float64]


# ---------------------------------------------------------------------------------------------
# the rig's noise, from a record's provenance
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True)
class RigNoise:
    """The noise of a rig record, read from its provenance (:func:`rig_noise`).

    Attributes
    ----------
    measurement : mapping output name -> float
        Error variance of each output's sensor [output unit^2]: ``sigma^2 + q^2 / 12``.
    disturbance : mapping input name -> float
        Standard deviation of the white disturbance held on each input [input unit].
    notes : tuple of str
        What the variances leave out (a sensor bias or drift, a sensor whose noise is below its
        quantisation step).
    """

    measurement: Mapping[str, float]
    disturbance: Mapping[str, float]
    notes: tuple[str, ...] = ()

    def R(self, outputs: Sequence[str]) -> Array:
        """``diag`` of the measurement variances of ``outputs``, shape (ny, ny).

        Raises
        ------
        DataError
            An output without a sensor record, or one whose variance is zero (an ideal sensor
            cannot be filtered: give ``R``).
        """
        missing = [o for o in outputs if o not in self.measurement]
        if missing:
            raise DataError(f"the record has no sensor model for output(s) {missing}; give the measurement noise R")
        v = np.array([self.measurement[o] for o in outputs], dtype=np.float64)
        if np.any(v <= 0):
            zero = [o for o, x in zip(outputs, v, strict=True) if x <= 0]
            raise DataError(
                f"the record's sensors on {zero} are ideal (no noise, no quantisation), so R would be "
                "singular; give the measurement noise R"
            )
        return np.diag(v)


def rig_noise(data: Experiment) -> RigNoise:
    """The sensor variances and input disturbances a simulated rig record was made with.

    Parameters
    ----------
    data : Experiment
        A record of :func:`plants.rig.run_experiment` (``meta["sensors"]``, ``meta["disturbance"]``).

    Returns
    -------
    RigNoise
        Empty mappings where the record says nothing (a measured record).
    """
    if not isinstance(data, Experiment):
        raise DataError(f"data is a {type(data).__name__}; pass a sysid.data.Experiment")
    meta = data.meta or {}
    sensors = meta.get("sensors") or {}
    if not isinstance(sensors, Mapping):
        raise DataError("the record's meta['sensors'] is not a mapping output -> sensor settings")
    meas: dict[str, float] = {}
    notes: list[str] = []
    for name, s in sensors.items():
        if name not in data.output_names or not isinstance(s, Mapping):
            continue
        try:
            sigma = float(s.get("noise_std", 0.0) or 0.0)
            q = float(s.get("resolution", 0.0) or 0.0)
            snr = s.get("snr_db")
            bias, drift = float(s.get("bias", 0.0) or 0.0), float(s.get("drift", 0.0) or 0.0)
        except (TypeError, ValueError):
            raise DataError(f"the record's sensor settings of {name!r} are not numbers") from None
        var = sigma**2
        if snr is not None:
            # the rig sets sigma = std(y_true) 10^(-SNR/20), and var(y) = var(y_true) + sigma^2
            # + q^2/12 (signal, noise and quantisation error uncorrelated)
            y = data.y[:, data.output_names.index(name)]
            var = max(float(np.var(y)) - q**2 / 12.0, 0.0) / (1.0 + 10.0 ** (float(snr) / 10.0))
        # quantisation error uniform on [-q/2, q/2]: variance q^2 / 12 (PQN model)
        meas[name] = var + q**2 / 12.0
        if q > 0 and math.sqrt(var) < 0.5 * q:
            notes.append(
                f"{name}: noise std {math.sqrt(var):.3g} below half the quantisation step {q:.3g}; the "
                "quantisation error is not white where the signal rests"
            )
        if bias or drift:
            notes.append(f"{name}: bias {bias:g} and drift {drift:g}/s are not noise; the filter sees them as error")
    dist = meta.get("disturbance") or {}
    if not isinstance(dist, Mapping):
        raise DataError("the record's meta['disturbance'] is not a mapping input -> standard deviation")
    disturbance = {str(k): float(v) for k, v in dist.items() if k in data.input_names}
    return RigNoise(measurement=MappingProxyType(meas), disturbance=MappingProxyType(disturbance), notes=tuple(notes))


# ---------------------------------------------------------------------------------------------
# shared validation
# ---------------------------------------------------------------------------------------------
def _check_plant(plant: Plant) -> None:
    if not isinstance(plant, Plant):
        raise DataError(f"plant is a {type(plant).__name__}; pass a plants.base.Plant (plants.get_plant(name))")


def _check_dt(dt: float) -> float:
    try:
        v = float(dt)
    except (TypeError, ValueError):
        raise DataError(f"dt={dt!r} is not a number; give the sample time in seconds") from None
    if not (math.isfinite(v) and v > 0):
        raise DataError(f"dt={dt!r} is not a positive sample time in seconds")
    return v


def _measured(plant: Plant, outputs: Sequence[str] | None) -> tuple[int, ...]:
    if outputs is None:
        return tuple(range(plant.ny))
    if isinstance(outputs, str):
        outputs = [outputs]
    names = list(outputs)
    if not names:
        raise DimensionError("outputs is empty; name at least one measured output")
    unknown = [o for o in names if o not in plant.output_names]
    if unknown:
        raise DataError(f"{plant.name} has no output(s) {unknown}; its outputs are {list(plant.output_names)}")
    if len(set(names)) != len(names):
        raise DataError(f"outputs {names} are not unique")
    return tuple(plant.output_names.index(o) for o in names)


def _input_noise(plant: Plant, disturbance: Mapping[str, float] | None) -> Array | None:
    """``Qu = diag(std^2)`` from ``{input: std}``; None when there is none."""
    if not disturbance:
        return None
    if not isinstance(disturbance, Mapping):
        raise OptionError("disturbance must be a mapping input name -> standard deviation")
    var = np.zeros(plant.nu)
    for name, std in disturbance.items():
        if name not in plant.input_names:
            raise DataError(f"{plant.name} has no input {name!r}; its inputs are {list(plant.input_names)}")
        try:
            s = float(std)
        except (TypeError, ValueError):
            raise DataError(f"disturbance std of {name!r} is not a number") from None
        if not (math.isfinite(s) and s >= 0):
            raise DataError(f"disturbance std of {name!r} is {std!r}; it must be finite and >= 0")
        var[plant.index("input", name)] = s * s
    return np.diag(var) if np.any(var > 0) else None


def sample_and_hold(A: ArrayLike, B: ArrayLike, dt: float) -> tuple[Array, Array]:
    """``(Phi, Gamma)`` of ``dx/dt = A x + B u`` under a zero-order-hold input over ``dt``.

    ``Phi = expm(A dt)``, ``Gamma = int_0^dt expm(A s) ds B``, from one exponential of the block
    matrix ``[[A, B], [0, 0]] dt`` (Van Loan, IEEE TAC 23(3), 1978, eq. 1.14).

    Parameters
    ----------
    A : array_like, shape (n, n)
    B : array_like, shape (n, m)
    dt : float
        Sample time [s].
    """
    A = np.asarray(A, dtype=np.float64)
    B = np.asarray(B, dtype=np.float64)
    n = A.shape[0]
    if A.shape != (n, n) or B.ndim != 2 or B.shape[0] != n:
        raise DimensionError(f"A has shape {A.shape} and B {B.shape}; they should be (n, n) and (n, m)")
    if not (np.all(np.isfinite(A)) and np.all(np.isfinite(B))):
        raise DataError("A or B has non-finite entries; linearise the plant at a valid operating point")
    m = B.shape[1]
    M = np.zeros((n + m, n + m))
    M[:n, :n] = A
    M[:n, n:] = B
    E = scipy.linalg.expm(M * _check_dt(dt))
    return E[:n, :n], E[:n, n:]


# ---------------------------------------------------------------------------------------------
# the nonlinear model of a plant
# ---------------------------------------------------------------------------------------------
def _discrete_maps(plant: Plant, dt: float) -> dict[str, Callable[..., None]]:
    """``F`` (one interval of the plant's own integrator), ``h`` and ``dh/dx``; the map's Jacobians
    are left to central differences of ``F`` (module docstring)."""
    exact = type(plant).jacobians is not Plant.jacobians

    def f(x: Array, u: Array, p: Array, out: Array) -> None:
        out[:] = plant.simulate(x, u.reshape(1, -1), dt)[1]

    def h(x: Array, u: Array, p: Array, out: Array) -> None:
        out[:] = plant.output(x, u)

    def h_jacobian(x: Array, u: Array, p: Array, H: Array) -> None:
        J = plant.jacobians(x, u) if exact else None
        H[:, :] = np.asarray(J[2], dtype=np.float64) if J is not None else plant.numerical_jacobians(x, u)[2]

    return {"f": f, "h": h, "h_jacobian": h_jacobian}


def plant_model(
    plant: Plant,
    dt: float,
    *,
    R: ArrayLike,
    Q: ArrayLike | None = None,
    disturbance: Mapping[str, float] | None = None,
    outputs: Sequence[str] | None = None,
    nsub: int | None = None,
) -> NonlinearModel:
    """The nonlinear filter model of a plant sampled at ``dt`` (module docstring).

    Parameters
    ----------
    plant : Plant
    dt : float
        Sample time of the data [s].
    R : array_like, shape (ny, ny)
        Measurement noise covariance of the measured outputs [output units^2] (positive
        definite); :meth:`RigNoise.R` gives the rig's.
    Q : array_like, shape (nx, nx), optional
        Process noise added to the states over one sample [state units^2]; zero by default.
    disturbance : mapping input name -> float, optional
        Standard deviation of a white disturbance held on each named input [input unit], as
        ``plants.rig.run_experiment(disturbance=...)`` applies it: the model's input noise.
    outputs : sequence of str, optional
        The measured outputs, in the data's order (default all of the plant's).
    nsub : int, optional
        RK4 steps per sample of a compiled plant; default ``ceil(dt / integrator.max_step)``.

    Returns
    -------
    NonlinearModel
        Names from the plant; ``params`` the plant's parameter vector (compiled plants).

    Raises
    ------
    DataError, DimensionError, OptionError
        An unknown output or input, a covariance that is not positive (semi)definite or of the
        wrong size, a bad ``dt`` or ``nsub``.
    """
    _check_plant(plant)
    dt = _check_dt(dt)
    meas = _measured(plant, outputs)
    Qx = np.zeros((plant.nx, plant.nx)) if Q is None else Q
    common: dict[str, Any] = {
        "nx": plant.nx,
        "nu": plant.nu,
        "ny": len(meas),
        "Q": Qx,
        "R": R,
        "dt": dt,
        "state_scale": plant.state_scale,
        "input_scale": plant.input_scale,
        "state_names": plant.state_names,
        "input_names": plant.input_names,
        "output_names": tuple(plant.output_names[i] for i in meas),
        "input_noise": _input_noise(plant, disturbance),
        "h_outputs": plant.ny,
        "measured": meas,
    }
    integ = plant.integrator
    if isinstance(plant, CompiledPlant) and integ.method == "rk4":
        if nsub is None:
            nsub = max(1, math.ceil(dt / integ.max_step - 1e-9))  # the plant's own step bound
        f, h = plant._kernels()
        return NonlinearModel(f=f, h=h, params=plant.params.vector(), time="continuous", nsub=nsub, **common)
    if nsub is not None:
        raise OptionError(
            f"nsub applies to compiled plants integrated by RK4; {plant.name} is integrated by its own "
            f"{integ.method} solver over each sample"
        )
    return NonlinearModel(time="discrete", **_discrete_maps(plant, dt), **common)


def plant_initial_state(plant: Plant, u: ArrayLike) -> Array:
    """A prior mean for a record that starts at rest: the plant's steady state (or trim) for the
    first input ``u`` (cyclic states at their guess), shape (nx,)."""
    _check_plant(plant)
    try:
        ua = np.asarray(u, dtype=np.float64)
    except (TypeError, ValueError):
        raise DataError(f"u={u!r} is not numeric; give the first input sample, shape ({plant.nu},)") from None
    return plant.operating_point(ua).x.copy()


# ---------------------------------------------------------------------------------------------
# the linearised model
# ---------------------------------------------------------------------------------------------
def plant_linear_model(
    plant: Plant,
    dt: float,
    *,
    R: ArrayLike,
    Q: ArrayLike | None = None,
    disturbance: Mapping[str, float] | None = None,
    outputs: Sequence[str] | None = None,
    op: OperatingPoint | None = None,
) -> LinearGaussianModel:
    """The Kalman-filter model of a plant linearised at ``op`` and sampled with the zero-order hold.

    ``Q_total = Q + Gamma Qu Gamma^T`` with ``Gamma`` the sampled input matrix and ``Qu =
    diag(std^2)`` of ``disturbance`` (module docstring, "Process noise"). The model maps ``u - op.u``
    to ``y - op.y``; its states are ``x - op.x``.

    Parameters
    ----------
    plant : Plant
    dt : float
        Sample time [s].
    R, Q, disturbance, outputs
        As in :func:`plant_model`.
    op : OperatingPoint, optional
        Linearisation point (default ``plant.operating_point()``).

    Returns
    -------
    LinearGaussianModel
        With ``u0 = op.u``, ``y0`` the measured entries of ``op.y`` and the plant's names.
    """
    _check_plant(plant)
    dt = _check_dt(dt)
    meas = _measured(plant, outputs)
    if op is None:
        op = plant.operating_point()
    if not isinstance(op, OperatingPoint):
        raise OptionError(f"op must be an OperatingPoint of the plant, got {type(op).__name__}")
    sysd = control.sample_system(plant.linearize(op), dt, "zoh")
    Gam = np.asarray(sysd.B, dtype=np.float64)
    Qx = np.zeros((plant.nx, plant.nx)) if Q is None else _covariance("Q", Q, plant.nx)
    Qu = _input_noise(plant, disturbance)
    if Qu is not None:
        Qx = Qx + Gam @ Qu @ Gam.T  # the held input noise enters as the input does
    C = np.asarray(sysd.C, dtype=np.float64)[list(meas)]
    D = np.asarray(sysd.D, dtype=np.float64)[list(meas)]
    sel = control.ss(
        sysd.A,
        sysd.B,
        C,
        D,
        dt,
        inputs=list(plant.input_names),
        outputs=[plant.output_names[i] for i in meas],
        states=list(plant.state_names),
    )
    return LinearGaussianModel.from_statespace(sel, Q=0.5 * (Qx + Qx.T), R=R, u0=op.u, y0=np.asarray(op.y)[list(meas)])


# ---------------------------------------------------------------------------------------------
# process noise from the data: the NIS equation
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True, eq=False)
class TunedNoise:
    """A process-noise level chosen so that the filter's mean NIS is its expectation (:func:`tune_process_noise`).

    Attributes
    ----------
    scale : float
        The factor ``s`` of the noise shape.
    model : LinearGaussianModel
        The model with ``Q = Q_model + s * shape``.
    nis_mean : float
        The mean NIS the filter reaches on the tuning record (``ny`` to the solver's tolerance).
    """

    scale: float
    model: LinearGaussianModel
    nis_mean: float


def tune_process_noise(
    data: Experiment,
    model: LinearGaussianModel,
    shape: ArrayLike,
    *,
    P0: ArrayLike | None = None,
    skip: int = 0,
    bracket: tuple[float, float] = (1e-12, 1e6),
) -> TunedNoise:
    """Scale a process-noise shape so that the Kalman filter's mean NIS equals ``ny`` on a record.

    A consistent filter's normalised innovations squared have mean ``ny`` (chi-square with ``ny``
    degrees of freedom; Bar-Shalom, Li & Kirubarajan 2001, sec. 5.4). Where the process noise is
    model error of unknown size (a linearised plant on a nonlinear record), the equation ``mean
    NIS(s) = ny`` fixes its level ``s`` from the measured outputs alone. The mean NIS falls as
    ``s`` grows (a larger ``Q`` widens ``S``), so the root is bracketed and solved by Brent's
    method on ``log s``. Tune on an estimation record and judge on another.

    Parameters
    ----------
    data : Experiment
        The tuning record.
    model : LinearGaussianModel
        The model; its ``Q`` is kept and ``s * shape`` added.
    shape : array_like, shape (nx, nx)
        Positive semidefinite shape of the added noise (e.g. ``diag(state_scale^2)``).
    P0 : array_like, optional
        Initial covariance (default: the stationary covariance, when it exists).
    skip : int
        Samples left out of the mean at the start (the initial transient), ``0 <= skip < N``.
    bracket : (float, float)
        Search interval of ``s``.

    Raises
    ------
    SolverError
        The mean NIS does not cross ``ny`` inside the bracket (the model's error is not of the
        kind a process noise can describe, or the bracket is too narrow).
    """
    if not isinstance(data, Experiment):
        raise DataError(f"data is a {type(data).__name__}; pass one sysid.data.Experiment (the tuning record)")
    if not isinstance(model, LinearGaussianModel):
        raise DataError(f"model is a {type(model).__name__}; pass an estimators.kalman.LinearGaussianModel")
    S = _covariance("shape", shape, model.nx)
    if not np.any(S != 0):
        raise DataError("shape is zero; give the shape of the process noise (e.g. diag(state_scale**2))")
    if not (isinstance(skip, int | np.integer) and 0 <= skip < data.N):
        raise OptionError(f"skip={skip!r} must be an integer in [0, {data.N - 1}]")
    try:
        lo, hi = (float(b) for b in bracket)
    except (TypeError, ValueError):
        raise OptionError(f"bracket={bracket!r} must be two numbers (lo, hi) with 0 < lo < hi") from None
    if not (0 < lo < hi and math.isfinite(hi)):
        raise OptionError(f"bracket={bracket!r} must be (lo, hi) with 0 < lo < hi")
    P0a = None if P0 is None else _covariance("P0", P0, model.nx)

    def excess(logs: float) -> float:
        m = model.with_noise(Q=model.Q + math.exp(logs) * S, R=model.R, S_cross=model.S_cross)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ConsistencyWarning)  # the search visits mistuned filters
            res = kalman_filter(data, m, P0=P0a)
        return float(np.mean(res.nis[skip:])) - model.ny

    a, b = math.log(lo), math.log(hi)
    fa, fb = excess(a), excess(b)
    if not (fa > 0 > fb):
        raise SolverError(
            f"the mean NIS is {fa + model.ny:.4g} at s={lo:g} and {fb + model.ny:.4g} at s={hi:g}, so it does not "
            f"cross ny={model.ny} in the bracket; widen it, or the model's error is not a process noise"
        )
    # a relative tolerance of 1e-3 on s: the NIS mean itself scatters by sqrt(2 ny / N) of ny
    logs = scipy.optimize.brentq(excess, a, b, xtol=1e-3)
    s = math.exp(logs)
    tuned = model.with_noise(Q=model.Q + s * S, R=model.R, S_cross=model.S_cross)
    return TunedNoise(scale=s, model=tuned, nis_mean=excess(logs) + model.ny)


# ---------------------------------------------------------------------------------------------
# naming an identified model's states: a linear map onto physical states
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True, eq=False)
class StateMap:
    """An affine map ``z = T x + c`` from a model's states ``x`` onto named physical states ``z``.

    Attributes
    ----------
    T : ndarray, shape (m, n)
    c : ndarray, shape (m,)
    residual_cov : ndarray, shape (m, m)
        Covariance of the fit's residuals (the part of ``z`` the states ``x`` do not explain).
    r2 : ndarray, shape (m,)
        Fraction of each target's variance over the fitting record that the map explains.
    names : tuple of str
        Names of the targets.
    """

    T: Array
    c: Array
    residual_cov: Array
    r2: Array
    names: tuple[str, ...]

    def apply(self, x: ArrayLike, P: ArrayLike | None = None) -> tuple[Array, Array | None]:
        """``z = T x + c`` (N, m) and, with ``P`` (N, n, n), ``T P T^T + residual_cov`` (N, m, m)."""
        xa = np.asarray(x, dtype=np.float64)
        if xa.ndim != 2 or xa.shape[1] != self.T.shape[1]:
            raise DimensionError(f"x has shape {xa.shape} but should be (N, {self.T.shape[1]})")
        if not np.all(np.isfinite(xa)):
            raise DataError("x has non-finite entries")
        z = xa @ self.T.T + self.c
        if P is None:
            return z, None
        Pa = np.asarray(P, dtype=np.float64)
        if not np.all(np.isfinite(Pa)):
            raise DataError("P has non-finite entries")
        if Pa.shape != (xa.shape[0], self.T.shape[1], self.T.shape[1]):
            raise DimensionError(
                f"P has shape {Pa.shape} but should be ({xa.shape[0]}, {self.T.shape[1]}, {self.T.shape[1]})"
            )
        Pz = np.einsum("ij,kjl,ml->kim", self.T, Pa, self.T) + self.residual_cov
        return z, Pz


def fit_state_map(x: ArrayLike, z: ArrayLike, *, names: Sequence[str] | None = None, skip: int = 0) -> StateMap:
    """The least-squares affine map from one state sequence onto another of the same record.

    An identified model's states are a basis of its own choosing; to read them as physical
    quantities, fit ``z_k ~ T x_k + c`` where ``x`` are the identified filter's estimates and ``z``
    physical states of the same record that do not use the truth: the estimates of a filter on
    the plant's (linearised or reduced) model driven by the same data, or a physical model's
    simulation under the same inputs. The map is only as physical as ``z``: it names the
    identified states, it does not add information. Fit on an estimation record; apply to others.

    Parameters
    ----------
    x : array_like, shape (N, n)
        The source states.
    z : array_like, shape (N, m)
        The targets.
    names : sequence of str, optional
        Target names (default ``z1, z2, ...``).
    skip : int
        Initial samples left out (filter transients).

    Returns
    -------
    StateMap

    Raises
    ------
    DimensionError
        Shapes that disagree, or fewer samples than ``n + 2`` after ``skip`` (``n + 1``
        coefficients per target and one degree of freedom for the residual covariance).
    """
    try:
        xa = np.asarray(x, dtype=np.float64)
        za = np.asarray(z, dtype=np.float64)
    except (TypeError, ValueError):
        raise DataError("x and z must be numeric arrays of shapes (N, n) and (N, m)") from None
    if xa.ndim != 2 or za.ndim != 2 or xa.shape[0] != za.shape[0]:
        raise DimensionError(f"x has shape {xa.shape} and z {za.shape}; they should be (N, n) and (N, m)")
    if not (np.all(np.isfinite(xa)) and np.all(np.isfinite(za))):
        raise DataError("x or z has non-finite entries")
    N, n = xa.shape
    m = za.shape[1]
    if not (isinstance(skip, int | np.integer) and 0 <= skip):
        raise OptionError(f"skip={skip!r} must be a non-negative integer")
    if N - skip < n + 2:
        raise DimensionError(f"{N - skip} samples after skip={skip} cannot fit a map from {n} states; give more")
    if isinstance(names, str):
        raise OptionError(f"names={names!r} must be a sequence of names, one per target, not a string")
    nm = tuple(f"z{i + 1}" for i in range(m)) if names is None else tuple(str(s) for s in names)
    if len(nm) != m:
        raise DimensionError(f"{len(nm)} names for {m} targets")
    if len(set(nm)) != len(nm):
        raise OptionError(f"names {list(nm)} repeat a name; give each target its own")
    X1 = np.column_stack([xa[skip:], np.ones(N - skip)])
    coef, *_ = np.linalg.lstsq(X1, za[skip:], rcond=None)
    T, c = coef[:-1].T.copy(), coef[-1].copy()
    res = za[skip:] - X1 @ coef
    rc = res.T @ res / max(N - skip - n - 1, 1)  # unbiased: n + 1 coefficients per target
    var = np.var(za[skip:], axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        r2 = np.where(var > 0, 1.0 - np.mean(res**2, axis=0) / np.where(var > 0, var, 1.0), 1.0)
    rc = 0.5 * (rc + rc.T)
    for a in (T, c, rc, r2):
        a.setflags(write=False)
    return StateMap(T=T, c=c, residual_cov=rc, r2=r2, names=nm)
