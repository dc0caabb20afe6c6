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
   At every sample it rebuilds the full state from the measured outputs (``d, a_s, a_u``, tyre
   deflection, ``F``): the load pressure is ``F / A``; the deflection rate comes from the body
   equation, ``d' = (-ks d + F - ms a_s) / bs``; the wheel's velocity relative to the road from
   the wheel equation. Its own memory holds the spool position (the current it applied, through the
   spool model) and the body's absolute velocity (its one-step prediction, corrected by the
   measured ``a_s``). It then predicts two sample intervals with the identified equations (RK4 at
   the plant's step), and takes the current that minimises the predicted skyhook force error
   ``F - (bs d' - b vs)`` (``b = 2 zeta sqrt(ms ks)``) at three points per interval: one
   Gauss-Newton step over two current moves, of which the first is applied. With two moves the
   hold between samples is compensated; one move leaves 12 % at 15 Hz, and a one-interval
   (deadbeat) horizon saturates.

**Measured** (``tests/closedloop/test_skyhook_mpc.py``): with ideal sensors in the loop, the
emulated damper is within 0.9 % of the ideal to 15 Hz (the 10 % band reaches the road's last line,
20 Hz). **Its limit is sensor noise.** The law rebuilds ``d'`` from ``a_s`` and ``F`` and passes
their noise straight to the current. With the rig's sensors in the loop the valve saturates and the
emulation is far off (errors of several hundred per cent); it needs sensors 30-100 times quieter
than the rig's. The linear design of :mod:`~sysid.closedloop.skyhook` keeps working with them, to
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
            e_out[j * m + s] = p[_IA] * x[4] - p[_IBS] * (x[1] - x[3]) + b * x[1]
        if j == 0:
            for q in range(6):
                x1_out[q] = x[q]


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
    """

    params: QuarterCarParams
    dt: float
    substeps: int = 3
    zeta: float = 0.7
    u_limits: Array = field(default_factory=lambda: np.array([[-0.02, 0.02]]))
    fit: Mapping[str, Any] = field(default_factory=dict)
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
        return _LawState(self)

    def describe(self) -> dict[str, Any]:
        return {"kind": self.kind, "dt": self.dt, "substeps": self.substeps, "zeta": self.zeta, "horizon": 2,
                "moves": 2, "params": dataclasses.asdict(self.params), "fit": dict(self.fit)}  # fmt: skip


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

    def command(self, t: float, r: Array, y: Array | None) -> Array:
        if y is None:  # pragma: no cover - the law is not strictly proper: the runner always measures
            raise OptionError("the predictive skyhook law needs this sample's measurement")
        self._state(y)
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
