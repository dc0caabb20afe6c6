"""Skyhook emulation to 15 Hz: a predictive inner loop on the quarter car's identified physics.

:mod:`sysid.closedloop.skyhook` designs the inner loop on an identified *linear* model and emulates
the inertial damper to 1 Hz. Above that, the ideal body barely moves (0.65 % of the wheel at
15 Hz), so the actuator force must be right to about 1.8 %. Feedback alone cannot do that behind
the 154 rad/s spool. Feedforward can, if it knows the valve's flow to about 0.3 % (one sample of
delay leaves a force error ``delta alpha A^2 dt omega`` for a flow-gain error ``delta``), which a
linear model's 2.8 % does not give. This module gets there in two steps:

1. :func:`fit_car`: grey-box identification. The structure is the plant's own (PLANTS.md sec. 5,
   :mod:`plants.quarter_car`), and its physical parameters are fitted by output error
   (:func:`scipy.optimize.least_squares`) to the measured outputs of the rig's identification
   records (:func:`sysid.closedloop.skyhook.skyhook_records`), each output weighted by its
   sensor's noise. The piston area ``A``, supply pressure ``Ps`` and the spool's static gain
   ``Kxi`` are rig specifications: ``Kxi`` and ``gamma`` enter the flow only as their product, so
   one of them has to be given. On the workbench's records every parameter the law is sensitive to
   comes out within 0.1 % (standard errors 0.005-0.06 %).
2. :class:`PredictiveSkyhookLaw`: the inner loop, a :class:`~sysid.closedloop.runner.ControlLaw`.
   Its state comes from an extended Kalman filter on the identified equations: the filter state
   is ``[d, vs, tyre, vu, pL, xv, vr]`` (relative positions, the road velocity a Gauss-Markov
   state with all of its variance per sample), the measurement noise the rig's sensors', and the
   spool position the law's own exact model of the current it applied. (The alternative,
   ``estimator="algebraic"``, rebuilds the state from this sample's outputs alone: the load
   pressure ``F / A``, the deflection rate from the body equation ``d' = (-ks d + F - ms a_s) /
   bs``, the wheel's velocity relative to the road from the wheel equation.) The law then
   predicts two sample intervals with the identified equations (RK4 at the plant's step) and takes
   the current that minimises the predicted skyhook force error ``F - (bs d' - b vs)`` (``b = 2
   zeta sqrt(ms ks)``) at three points per interval: one Gauss-Newton step over two current moves,
   of which the first is applied. With two moves the hold between samples is compensated; one
   move leaves 12 % at 15 Hz, and a one-interval (deadbeat) horizon saturates.

**Measured** (``tests/closedloop/test_skyhook_mpc.py``, the acceptance road of 6 periods):

- with ideal sensors in the loop, the emulated damper is within 0.64 % of the ideal to 15 Hz, and
  the 10 % band reaches the road's last line, 20 Hz (the algebraic state: 0.88 %);
- with the rig's noisy sensors, it is within 0.3, 2.1 and 0.6 % at 1, 5 and 10 Hz, and the 10 %
  band reaches 12.5 Hz; the valve never saturates. At 15 Hz the sensors' noise really moves the
  body, by about 60 % of the ideal damper's road response per period of a +/- 2 cm/s road, and
  the estimate averages that away only slowly (17 % over 6 periods, 2.7 % over 81). The
  algebraic state passes the noise straight to the current: the valve saturates in 17.6 % of
  the samples and the damper is 434 % off.

The linear design of :mod:`~sysid.closedloop.skyhook`, with the same sensors, holds 10-20 % to
1 Hz.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import numpy as np
import scipy.optimize
from filterpy.kalman import update as kf_update
from numba import njit
from numpy.typing import ArrayLike, NDArray

from plants.base import Plant
from plants.quarter_car import _FIELDS, QuarterCar, QuarterCarParams, _rhs
from sysid.closedloop import _checks as chk
from sysid.data import Experiment
from sysid.errors import IdentificationError, OptionError

__all__ = ["FITTED", "CarFit", "fit_car", "PredictiveSkyhookLaw"]

Array = NDArray[np.float64]

#: the parameters :func:`fit_car` fits by default (the rest are rig specifications)
FITTED = ("gamma", "a", "alpha", "beta", "ms", "mu", "ks", "kt", "bs", "bt")
#: what the law measures, in this order
MEASURED = ("d", "a_s", "a_u", "tyre", "F")
_IA, _IMS, _IMU, _IKS, _IKT, _IBS, _IBT = (_FIELDS[n] for n in ("A", "ms", "mu", "ks", "kt", "bs", "bt"))


# ---------------------------------------------------------------------------------------------
# grey-box identification
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class CarFit:
    """:func:`fit_car`'s result.

    Attributes
    ----------
    params : QuarterCarParams
        The identified parameters (the fitted ones; the rest as given in ``start``).
    fitted : tuple of str
    rel_std : mapping str -> float
        Standard error of each fitted parameter relative to its value, ``s^2 (J^T J)^-1`` of the
        log-scale fit (``s^2`` the residual variance in units of the sensors' noise).
    s2 : float
        Residual variance per output sample in units of the sensors' noise variances (1 when the
        model explains the records to their noise).
    nfev : int
    """

    params: QuarterCarParams
    fitted: tuple[str, ...]
    rel_std: Mapping[str, float]
    s2: float
    nfev: int

    def __post_init__(self) -> None:
        object.__setattr__(self, "rel_std", MappingProxyType({k: float(v) for k, v in dict(self.rel_std).items()}))

    def summary(self) -> dict[str, Any]:
        return {"params": {n: getattr(self.params, n) for n in self.fitted}, "rel_std": dict(self.rel_std),
                "s2": self.s2, "nfev": self.nfev}  # fmt: skip


def _simulate(params: QuarterCarParams, e: Experiment) -> Array:
    """The outputs of a record (:func:`~sysid.closedloop.skyhook.skyhook_records`) under ``params``:
    integrated under the interval-mean road heights ``zr + vr dt / 2``, measured with the
    instantaneous ones (as the rig takes them), from rest at the operating point of the first
    road height."""
    m = QuarterCar(params)
    U = np.array(e.u, dtype=float)
    iz, iv = m.index("input", "zr"), m.index("input", "vr")
    Uh = U.copy()
    Uh[:, iz] = U[:, iz] + 0.5 * e.dt * U[:, iv]
    u0 = Uh[0].copy()
    u0[m.index("input", "i")] = 0.0
    X = m.simulate(m.operating_point(u0).x, Uh, e.dt)[:-1]
    return np.asarray(m.outputs_of(X, U), dtype=float)


def fit_car(
    plant: Plant,
    records: Sequence[Experiment],
    start: QuarterCarParams,
    *,
    names: Sequence[str] = FITTED,
) -> CarFit:
    """Fit the quarter car's physical parameters to records by output error (module docstring).

    Parameters
    ----------
    plant : Plant
        The quarter car: its equations, and its rig's sensors (their noise weighs the outputs).
    records : sequence of Experiment
        Records with the plant's inputs ``i, zr, vr`` (``zr`` instantaneous) and measured outputs,
        starting at rest at the operating point (:func:`~sysid.closedloop.skyhook.skyhook_records`).
    start : QuarterCarParams
        The starting guess (a datasheet); parameters not in ``names`` are taken from it as known.
    names : sequence of str
        The parameters to fit (default :data:`FITTED`).

    Raises
    ------
    OptionError
        Not the quarter car, unknown names, or ``Kxi`` and ``gamma`` both fitted (only their
        product is identifiable from the valve current).
    IdentificationError
        The fit did not converge.
    """
    if not isinstance(plant, QuarterCar):
        raise OptionError(f"fit_car fits the quarter car, not {getattr(plant, 'name', type(plant).__name__)}")
    if not isinstance(start, QuarterCarParams):
        raise OptionError(f"start must be QuarterCarParams, got {type(start).__name__}")
    fitted = tuple(chk.items("names", names, "a sequence of parameter names", min_len=1))
    unknown = [n for n in fitted if n not in _FIELDS]
    if unknown or len(set(fitted)) != len(fitted):
        raise OptionError(f"unknown or repeated parameter names {unknown or list(fitted)}; choose from {list(_FIELDS)}")
    if {"Kxi", "gamma"} <= set(fitted):
        raise OptionError("Kxi and gamma enter the valve flow only as their product; fit one of them, give the other")
    recs = list(records)
    if not recs or not all(isinstance(e, Experiment) for e in recs):
        raise OptionError("records must be a non-empty sequence of Experiments (skyhook_records)")
    for e in recs:
        if tuple(e.input_names) != plant.input_names or tuple(e.output_names) != plant.output_names:
            raise OptionError(f"a record has channels {e.input_names} -> {e.output_names}, not the quarter car's")
    sens = plant.rig_defaults.sensors if plant.rig_defaults is not None else {}
    sigma = np.array([max(sens[n].noise_std, 1e-12 * s) if n in sens else s
                      for n, s in zip(plant.output_names, plant.output_scale, strict=True)])  # fmt: skip
    base = {n: float(getattr(start, n)) for n in fitted}

    def params_of(th: Array) -> QuarterCarParams:
        return dataclasses.replace(start, **{n: base[n] * math.exp(t) for n, t in zip(fitted, th, strict=True)})

    n_res = sum(e.y.size for e in recs)

    def residuals(th: Array) -> Array:
        try:
            p = params_of(th)
            r = np.concatenate([((e.y - _simulate(p, e)) / sigma).ravel() for e in recs])
        except (ValueError, ArithmeticError, OptionError):  # a trial outside the model's domain
            return np.full(n_res, 1e3)
        return np.where(np.isfinite(r), r, 1e3)

    sol = scipy.optimize.least_squares(residuals, np.zeros(len(fitted)), diff_step=1e-7, xtol=1e-12, ftol=1e-12,
                                       gtol=1e-12, max_nfev=400)  # fmt: skip
    if not sol.success:
        raise IdentificationError(f"the grey-box fit of the quarter car did not converge ({sol.message})")
    dof = max(sol.fun.size - len(fitted), 1)
    s2 = float(sol.fun @ sol.fun / dof)
    se = np.sqrt(np.diag(s2 * np.linalg.pinv(sol.jac.T @ sol.jac)))  # on the log scale: relative
    return CarFit(params_of(sol.x), fitted, dict(zip(fitted, se.tolist(), strict=True)), s2, int(sol.nfev))


# ---------------------------------------------------------------------------------------------
# the predictive law
# ---------------------------------------------------------------------------------------------
@njit(cache=True)
def _rk4_step(x, u, p, hs, k1, k2, k3, k4, xt):  # pragma: no cover - compiled
    """One classical RK4 step of the car's equations, ``x`` in place (scratch ``k1..k4``, ``xt``)."""
    _rhs(x, u, p, k1)
    for q in range(6):
        xt[q] = x[q] + 0.5 * hs * k1[q]
    _rhs(xt, u, p, k2)
    for q in range(6):
        xt[q] = x[q] + 0.5 * hs * k2[q]
    _rhs(xt, u, p, k3)
    for q in range(6):
        xt[q] = x[q] + hs * k3[q]
    _rhs(xt, u, p, k4)
    for q in range(6):
        x[q] += hs / 6.0 * (k1[q] + 2.0 * k2[q] + 2.0 * k3[q] + k4[q])


@njit(cache=True)
def _predict(x0, ivals, vr, p, h, m, b, e_out, x1_out):  # pragma: no cover - compiled
    """RK4 over ``len(ivals)`` held intervals from ``x0`` (road from height 0 rising at ``vr``, held
    at interval means): the skyhook force error at each of the ``m`` substeps of every interval into
    ``e_out``, the state after the first interval into ``x1_out``."""
    x = x0.copy()
    k1, k2, k3, k4, xt = np.empty(6), np.empty(6), np.empty(6), np.empty(6), np.empty(6)
    u = np.empty(3)
    hs = h / m
    for j in range(ivals.size):
        u[0] = ivals[j]
        u[1] = vr * h * (j + 0.5)
        u[2] = vr
        for s in range(m):
            _rk4_step(x, u, p, hs, k1, k2, k3, k4, xt)
            e_out[j * m + s] = p[_IA] * x[4] - p[_IBS] * (x[1] - x[3]) + b * x[1]
        if j == 0:
            for q in range(6):
                x1_out[q] = x[q]


#: typical scales of the filter state [d, vs, tyre, vu, pL, xv, vr] (its Jacobian's difference steps)
_ZSCALE = np.array([1e-3, 0.01, 1e-3, 0.05, 1e6, 5e-5, 0.02])
_ZSCALE.setflags(write=False)


@njit(cache=True)
def _filter_step(z, i, p, h, m, rho, out):  # pragma: no cover - compiled
    """One sample interval of the filter state ``z = [d, vs, tyre, vu, pL, xv, vr]`` under the held
    current ``i`` (RK4 at ``m`` substeps, the road rising at ``vr`` from height 0, held at its
    interval mean; the road velocity a Gauss-Markov state with pole ``rho``)."""
    x = np.empty(6)
    x[0] = z[0] + z[2]
    for q in range(1, 6):
        x[q] = z[q]
    vr = z[6]
    u = np.empty(3)
    u[0] = i
    u[1] = 0.5 * vr * h
    u[2] = vr
    k1, k2, k3, k4, xt = np.empty(6), np.empty(6), np.empty(6), np.empty(6), np.empty(6)
    hs = h / m
    for _ in range(m):
        _rk4_step(x, u, p, hs, k1, k2, k3, k4, xt)
    out[0] = x[0] - x[2]
    for q in range(1, 6):
        out[q] = x[q]
    out[2] = x[2] - vr * h  # the tyre deflection against the road's new height
    out[6] = rho * vr


@njit(cache=True)
def _filter_jacobian(z, i, p, h, m, rho, scale, F, zn):  # pragma: no cover - compiled
    """The step into ``zn`` and its Jacobian ``F`` (central differences at 1e-5 of the states' scales)."""
    _filter_step(z, i, p, h, m, rho, zn)
    zp, zm, op, om = z.copy(), z.copy(), np.empty(7), np.empty(7)
    for j in range(7):
        e = 1e-5 * scale[j]
        zp[:] = z
        zm[:] = z
        zp[j] += e
        zm[j] -= e
        _filter_step(zp, i, p, h, m, rho, op)
        _filter_step(zm, i, p, h, m, rho, om)
        for q in range(7):
            F[q, j] = (op[q] - om[q]) / (2.0 * e)


def _measurement_matrix(p: QuarterCarParams) -> Array:
    """The five outputs as linear functions of the filter state (the car's output equations)."""
    H = np.zeros((5, 7))
    H[0, 0] = 1.0
    H[1, [0, 1, 3, 4]] = [-p.ks / p.ms, -p.bs / p.ms, p.bs / p.ms, p.A / p.ms]  # body: a_s
    H[2, [0, 1, 3, 4, 2, 6]] = [p.ks / p.mu, p.bs / p.mu, -(p.bs + p.bt) / p.mu, -p.A / p.mu, -p.kt / p.mu,
                                p.bt / p.mu]  # wheel: a_u  # fmt: skip
    H[3, 2] = 1.0
    H[4, 4] = p.A
    return H


@dataclass(frozen=True, eq=False)
class PredictiveSkyhookLaw:
    """The predictive skyhook inner loop (module docstring), a :class:`~sysid.closedloop.runner.ControlLaw`.

    Parameters
    ----------
    params : QuarterCarParams
        The car's parameters the law predicts with (:func:`fit_car`).
    dt : float
        Sample time [s].
    substeps : int
        RK4 steps per interval of the prediction (default: the plant's integrator step).
    zeta : float
        Skyhook damping ratio.
    u_limits : array_like, shape (1, 2), optional
        Current limits [A] (default the valve's +/- 20 mA).
    fit : mapping, optional
        How ``params`` were identified (:meth:`CarFit.summary`), for reports.
    estimator : {"ekf", "algebraic"}
        Where the state comes from: an extended Kalman filter on the identified equations (module
        docstring), or the algebraic rebuild from this sample's outputs alone, which passes the
        sensors' noise straight to the current.
    sensors : mapping output name -> plants.rig.Sensor, optional
        The sensors the filter assumes (``R = diag(sigma^2 + q^2/12)``); default: noise-free,
        with small floors that keep ``R`` positive definite.
    road_velocity : float
        Standard deviation of the road velocity [m/s]: the filter's process noise on it, all of
        it per sample (the road is unknown beyond what the wheel's sensors say).
    road_corner : float
        Corner of the road velocity's Gauss-Markov model [Hz]: it pins the velocity's mean, which
        no sensor sees.
    """

    params: QuarterCarParams
    dt: float
    substeps: int = 3
    zeta: float = 0.7
    u_limits: Array = field(default_factory=lambda: np.array([[-0.02, 0.02]]))
    fit: Mapping[str, Any] = field(default_factory=dict)
    estimator: str = "ekf"
    sensors: Mapping[str, Any] | None = None
    road_velocity: float = 0.02
    road_corner: float = 0.05
    inputs: tuple[str, ...] = ("i",)
    measured: tuple[str, ...] = MEASURED
    controlled: tuple[str, ...] = ("d",)
    kind: str = "skyhook-mpc"

    def __post_init__(self) -> None:
        if not isinstance(self.params, QuarterCarParams):
            raise OptionError(f"params must be QuarterCarParams (fit_car), got {type(self.params).__name__}")
        set_ = object.__setattr__
        set_(self, "dt", chk.number("dt", self.dt, lo=0.0, lo_open=True))
        if isinstance(self.substeps, bool) or not isinstance(self.substeps, int | np.integer) or self.substeps < 1:
            raise OptionError(f"substeps={self.substeps!r} must be a positive integer")
        set_(self, "zeta", chk.number("zeta", self.zeta, lo=0.0, lo_open=True))
        lim = chk.limits("u_limits", self.u_limits, 1)
        lim.setflags(write=False)
        set_(self, "u_limits", lim)
        set_(self, "fit", MappingProxyType(dict(self.fit)))
        if self.estimator not in ("ekf", "algebraic"):
            raise OptionError(f"unknown estimator={self.estimator!r}; use 'ekf' or 'algebraic'")
        set_(self, "sensors", MappingProxyType(dict(self.sensors or {})))
        unknown = [n for n in self.sensors if n not in MEASURED]
        if unknown:
            raise OptionError(f"sensors for {unknown}: the law measures {', '.join(MEASURED)}")
        set_(self, "road_velocity", chk.number("road_velocity", self.road_velocity, lo=0.0, lo_open=True))
        set_(self, "road_corner", chk.number("road_corner", self.road_corner, lo=0.0))

    @property
    def u0(self) -> Array:
        return np.zeros(1)

    @property
    def y0(self) -> Array:
        return np.zeros(len(MEASURED))

    @property
    def r0(self) -> Array:
        return np.zeros(1)

    @property
    def strictly_proper(self) -> bool:
        return False

    @property
    def design(self) -> dict[str, Any]:
        return self.describe()

    def start(self) -> _LawState:
        return _FilteredState(self) if self.estimator == "ekf" else _LawState(self)

    def describe(self) -> dict[str, Any]:
        return {"kind": self.kind, "dt": self.dt, "substeps": self.substeps, "zeta": self.zeta, "horizon": 2,
                "moves": 2, "estimator": self.estimator, "road_velocity": self.road_velocity,
                "road_corner": self.road_corner,
                "sensors": {n: {"noise_std": v.noise_std, "resolution": v.resolution} for n, v in self.sensors.items()},
                "params": dataclasses.asdict(self.params), "fit": dict(self.fit)}  # fmt: skip


class _LawState:
    """One run of :class:`PredictiveSkyhookLaw`: the spool and body-velocity memory, the last state."""

    def __init__(self, law: PredictiveSkyhookLaw) -> None:
        self.law = law
        self.p = np.ascontiguousarray(law.params.vector(), dtype=float)
        idx = (_IA, _IMS, _IMU, _IKS, _IKT, _IBS, _IBT)
        self.A, self.ms, self.mu, self.ks, self.kt, self.bs, self.bt = (float(self.p[j]) for j in idx)
        self.b = 2.0 * law.zeta * math.sqrt(self.ms * self.ks)
        self.vs = self.xv = self.i_prev = self.vr = 0.0
        self.as_pred: float | None = None
        self.x = np.zeros(6)
        self.e = np.empty(2 * law.substeps)
        self.x1 = np.empty(6)

    def _state(self, y: Array) -> None:
        """The full state from the outputs, the body and wheel equations, and the law's memory."""
        d, a_s, a_u, tyre, F = (float(v) for v in y)
        if self.as_pred is not None:  # trapezoidal correction of the predicted body-velocity increment
            self.vs += 0.5 * self.law.dt * (a_s - self.as_pred)
        d_dot = (-self.ks * d + F - self.ms * a_s) / self.bs  # body equation
        w = (self.ks * d + self.bs * d_dot - F - self.kt * tyre - self.mu * a_u) / self.bt  # wheel: vu - vr
        vu = self.vs - d_dot
        self.x = np.array([d + tyre, self.vs, tyre, vu, F / self.A, self.xv])  # zr(t_k) = 0 as the origin
        self.vr = vu - w

    def _errors(self, z: Array) -> Array:
        _predict(self.x, z, self.vr, self.p, self.law.dt, self.law.substeps, self.b, self.e, self.x1)
        return self.e.copy()

    def command(self, t: float, r: Array, y: Array) -> Array:
        self._state(y)  # the law is not strictly proper, so the runner always passes this sample's y
        z0 = np.full(2, self.i_prev)
        e0 = self._errors(z0)
        G = np.column_stack([(self._errors(z0 + 1e-4 * np.eye(2)[j]) - e0) / 1e-4 for j in range(2)])
        return np.array([self.i_prev + np.linalg.lstsq(G, -e0, rcond=None)[0][0]])

    def update(self, t: float, r: Array, y: Array, u_applied: ArrayLike) -> None:
        i = float(np.asarray(u_applied, dtype=float)[0])
        law = self.law
        _predict(self.x, np.array([i]), self.vr, self.p, law.dt, law.substeps, self.b, self.e[: law.substeps],
                 self.x1)  # fmt: skip
        x1 = self.x1
        self.as_pred = (-self.ks * (x1[0] - x1[2]) - self.bs * (x1[1] - x1[3]) + self.A * x1[4]) / self.ms
        self.vs, self.xv, self.i_prev = float(x1[1]), float(x1[5]), i


#: floors of the filter's measurement noise std (d [m], a_s, a_u [m/s^2], tyre [m], F [N]) for ideal sensors
_R_FLOOR = np.array([1e-9, 1e-5, 1e-4, 1e-8, 1e-3])


class _FilteredState(_LawState):
    """The law with its state from an extended Kalman filter (module docstring).

    Filter state ``z = [d, vs, tyre, vu, pL, xv, vr]`` (relative positions: the absolute ones are
    unobservable); prediction by the identified equations over the held interval with the Jacobian
    by central differences; the five outputs are linear in ``z``, so the update is the exact linear
    one (Joseph form). The spool position has no process noise (the law's own exact model of the
    applied current), the road velocity all its variance per sample.
    """

    def __init__(self, law: PredictiveSkyhookLaw) -> None:
        super().__init__(law)
        self.H = _measurement_matrix(law.params)
        var = [law.sensors[n].noise_std ** 2 + law.sensors[n].resolution ** 2 / 12.0 if n in law.sensors else 0.0
               for n in MEASURED]  # fmt: skip
        self.R = np.diag(np.maximum(var, _R_FLOOR**2))
        self.rho = math.exp(-2.0 * math.pi * law.road_corner * law.dt)
        self.Q = np.zeros((7, 7))
        self.Q[6, 6] = law.road_velocity**2
        self.z = np.zeros(7)
        # the car starts at rest at its operating point; the road velocity is unknown
        self.P = np.diag((1e-3 * _ZSCALE) ** 2)
        self.P[5, 5] = 0.0
        self.P[6, 6] = law.road_velocity**2
        self.F = np.empty((7, 7))
        self.zn = np.empty(7)

    def _state(self, y: Array) -> None:
        # the linear measurement update in Joseph form (filterpy's)
        self.z, self.P = kf_update(self.z, self.P, np.asarray(y, dtype=float), self.R, self.H)
        z = self.z
        self.x = np.array([z[0] + z[2], z[1], z[2], z[3], z[4], z[5]])  # zr(t_k) = 0 as the origin
        self.vr = float(z[6])

    def update(self, t: float, r: Array, y: Array, u_applied: ArrayLike) -> None:
        i = float(np.asarray(u_applied, dtype=float)[0])
        law = self.law
        _filter_jacobian(self.z, i, self.p, law.dt, law.substeps, self.rho, _ZSCALE, self.F, self.zn)
        self.z = self.zn.copy()
        P = self.F @ self.P @ self.F.T + self.Q
        self.P = 0.5 * (P + P.T)
        self.i_prev = i
