"""Nonlinear least-squares friction fits: multi-start from data-driven guesses, bounds, robust losses,
Jacobian or residual-bootstrap confidence intervals.

Initial guesses (deterministic). Every friction curve here is linear in all of its parameters but
the Stribeck velocities ``c_H`` and the exponent ``delta``; for fixed values of those it is an
ordinary least-squares problem (variable projection, Golub & Pereyra, SIAM J. Numer. Anal. 10,
1973). The fitter solves that linear problem on a grid of ``c_H`` (log-spaced over the measured
``|w|``, per direction for the asymmetric curve) and of ``delta`` when it is free, and starts
:func:`scipy.optimize.least_squares` (trust-region reflective, analytic Jacobian) from the best
``n_starts`` grid points. The lowest final cost wins; ties keep the earlier start.

Robust losses (``soft_l1``, ``huber``, ``cauchy``, ``arctan`` with scale ``f_scale``) down-weight
outliers. Their covariance is the M-estimator sandwich ``A^-1 B A^-1 n/(n-k)`` with the
influence ``psi_i = w_i r_i`` (IRLS weights ``w_i = rho'(r_i^2/f^2)``), ``B = J^T diag(psi_i^2)
J`` and ``A = J^T diag(psi'_i) J`` (Huber & Ronchetti, *Robust Statistics*, 2nd ed., 2009, sec.
7.6). Where a redescending loss (cauchy, arctan) has points beyond its scale, ``psi'`` is negative
there and ``A`` may be indefinite; then ``A = mean(psi') J^T J``, Huber's scalar form.
"""

from __future__ import annotations

import itertools
import warnings
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Literal

import numpy as np
import scipy.optimize
from numpy.typing import ArrayLike, NDArray

from sysid.curves._base import as_abscissa, check_units
from sysid.curves.friction import (
    FRICTION_UNITS,
    AsymmetricCoulombViscous,
    AsymmetricStribeck,
    CoulombViscous,
    Stribeck,
    _Friction,
    hump,
)
from sysid.curves.result import CurveFit, bootstrap_summary, build_fit, covariance_from_jacobian
from sysid.errors import DimensionError, IdentifiabilityWarning, IdentificationError, OptionError, SolverError

__all__ = ["fit_friction", "FrictionModelName", "Loss"]

FrictionModelName = Literal["stribeck", "coulomb-viscous", "asymmetric", "asymmetric-coulomb-viscous"]
Loss = Literal["linear", "soft_l1", "huber", "cauchy", "arctan"]
_LOSSES = ("linear", "soft_l1", "huber", "cauchy", "arctan")
#: grid points per Stribeck velocity for the initial guesses
N_GRID = 12
#: candidate exponents when delta is free
DELTA_GRID = (0.5, 1.0, 2.0)
#: least_squares tolerances (ftol, xtol, gtol): tight enough that the optimiser's error is far below sigma
TOL = 1e-10


# --------------------------------------------------------------------------------------------------
# the model families: parameter names, Jacobian, which parameters enter nonlinearly, default bounds
# --------------------------------------------------------------------------------------------------
def _split(w: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    s = np.sign(w)
    return s, (1.0 + s) / 2.0, (1.0 - s) / 2.0


def _jac_cv(w, th):  # noqa: ANN001, ANN202
    s, _, _ = _split(w)
    return np.column_stack([np.ones_like(w), w, s])


def _jac_stribeck(w, th):  # noqa: ANN001, ANN202
    s, _, _ = _split(w)
    h = hump(np.abs(w), th[3], th[4], th[5])
    return np.column_stack([np.ones_like(w), w, s, s * h["dM_H"], s * h["dc_H"], s * h["ddelta"]])


def _jac_asym(w, th):  # noqa: ANN001, ANN202
    _, pos, neg = _split(w)
    a = np.abs(w)
    hp, hn = hump(a, th[2], th[3], th[8]), hump(a, th[6], th[7], th[8])
    return np.column_stack(
        [
            pos * w,
            pos,
            pos * hp["dM_H"],
            pos * hp["dc_H"],
            neg * w,
            -neg,
            -neg * hn["dM_H"],
            -neg * hn["dc_H"],
            pos * hp["ddelta"] - neg * hn["ddelta"],
        ]
    )


def _jac_asym_cv(w, th):  # noqa: ANN001, ANN202
    _, pos, neg = _split(w)
    return np.column_stack([pos * w, pos, neg * w, -neg])


@dataclass(frozen=True)
class _Family:
    cls: type[_Friction]
    jac: Callable[[NDArray[np.float64], NDArray[np.float64]], NDArray[np.float64]]
    nonlinear: tuple[str, ...]  # parameters that enter nonlinearly (gridded for the starts)
    nonneg: tuple[str, ...]  # parameters bounded below by 0
    side: Mapping[str, int]  # +1 / -1: the parameter only sees w > 0 / w < 0 data; absent: both

    @property
    def names(self) -> tuple[str, ...]:
        return self.cls.param_names

    def f(self, w: NDArray[np.float64], th: NDArray[np.float64]) -> NDArray[np.float64]:
        return self.cls(*th)._curve(w, None)[0]


_FAMILIES: dict[str, _Family] = {
    "coulomb-viscous": _Family(CoulombViscous, _jac_cv, (), (), {}),
    "stribeck": _Family(Stribeck, _jac_stribeck, ("c_H", "delta"), ("M_H",), {}),
    "asymmetric": _Family(
        AsymmetricStribeck,
        _jac_asym,
        ("c_H_pos", "c_H_neg", "delta"),
        ("M_H_pos", "M_H_neg"),
        {
            "f_V_pos": 1,
            "M_C_pos": 1,
            "M_H_pos": 1,
            "c_H_pos": 1,
            "f_V_neg": -1,
            "M_C_neg": -1,
            "M_H_neg": -1,
            "c_H_neg": -1,
        },
    ),
    "asymmetric-coulomb-viscous": _Family(
        AsymmetricCoulombViscous,
        _jac_asym_cv,
        (),
        (),
        {"f_V_pos": 1, "M_C_pos": 1, "f_V_neg": -1, "M_C_neg": -1},
    ),
}


# --------------------------------------------------------------------------------------------------
# input checks
# --------------------------------------------------------------------------------------------------
def _check_data(w: ArrayLike, y: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    w = as_abscissa(w, "velocity")
    y = as_abscissa(y, "friction torque")
    if w.ndim != 1 or y.ndim != 1:
        raise DimensionError(
            f"velocity and torque must be 1-D arrays, got shapes {w.shape} and {y.shape}"
        )
    if w.shape != y.shape:
        raise DimensionError(
            f"velocity has {w.size} points but torque has {y.size}; pass equally long arrays"
        )
    zero = int(np.sum(w == 0))
    if zero:
        raise IdentificationError(
            f"{zero} points have velocity exactly 0, where friction is static and undetermined; "
            "remove them (a friction curve is measured at constant non-zero velocities)"
        )
    return w, y


def _check_identifiable(
    fam: _Family, w: NDArray[np.float64], free: list[str], fixed: Mapping[str, float]
) -> None:
    k = len(free)
    if w.size < k + 1:
        raise IdentificationError(
            f"{w.size} points are too few for the {fam.cls.name} model with {k} free parameters; "
            f"measure at least {k + 1} velocity points"
        )
    levels = np.unique(w).size
    if levels < k:
        raise IdentificationError(
            f"{levels} distinct velocities cannot determine the {k} free parameters of the "
            f"{fam.cls.name} model; "
            f"measure at least {k} velocity levels"
        )
    npos, nneg = int(np.sum(w > 0)), int(np.sum(w < 0))
    if fam.side:
        for sgn, count, label in ((1, npos, "positive"), (-1, nneg, "negative")):
            side_free = [n for n in free if fam.side.get(n) == sgn]
            side_levels = np.unique(w[w > 0] if sgn > 0 else w[w < 0]).size
            if side_free and count == 0:
                raise IdentificationError(
                    f"the {fam.cls.name} model needs velocities of both signs but the data have no {label} "
                    "velocities; measure both directions or use a symmetric model"
                )
            if side_levels < len(side_free):
                raise IdentificationError(
                    f"{side_levels} distinct {label} velocities cannot determine the {len(side_free)} "
                    f"{label}-side parameters of the {fam.cls.name} model; "
                    "measure more levels in that direction"
                )
    elif "M_C" in free and "M_off" in free and (npos == 0 or nneg == 0):
        raise IdentificationError(
            f"velocities of one sign only cannot separate M_off from M_C in the {fam.cls.name} model; "
            "measure both directions or fix the offset (fixed={'M_off': 0.0})"
        )


def _bounds(
    fam: _Family, w: NDArray[np.float64], free: list[str], user: Mapping[str, tuple[float, float]] | None
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    a = np.abs(w)
    lo = {n: (0.0 if n in fam.nonneg else -np.inf) for n in fam.names}
    hi = dict.fromkeys(fam.names, np.inf)
    for n in fam.names:
        if n.startswith("c_H"):
            lo[n] = a.min() / 100.0  # below 1 % of the slowest point the hump is invisible in the data
        if n == "delta":
            lo[n], hi[n] = 0.2, 10.0
    for n, (b_lo, b_hi) in (user or {}).items():
        if n not in fam.names:
            raise OptionError(
                f"bound on unknown parameter {n!r}; the {fam.cls.name} parameters are {fam.names}"
            )
        if n not in free:
            raise OptionError(f"{n} is held fixed, so it cannot also be bounded; drop one of the two")
        b_lo = -np.inf if b_lo is None else float(b_lo)
        b_hi = np.inf if b_hi is None else float(b_hi)
        if not b_lo < b_hi:
            raise OptionError(
                f"bound on {n} is ({b_lo:g}, {b_hi:g}); the lower bound must be below the upper"
            )
        lo[n], hi[n] = b_lo, b_hi
    return np.array([lo[n] for n in free]), np.array([hi[n] for n in free])


# --------------------------------------------------------------------------------------------------
# the fitter
# --------------------------------------------------------------------------------------------------
def _full(free_idx: list[int], fixed_vec: NDArray[np.float64], x: NDArray[np.float64]) -> NDArray[np.float64]:
    th = fixed_vec.copy()
    th[free_idx] = x
    return th


def _starts(
    fam: _Family,
    w: NDArray[np.float64],
    y: NDArray[np.float64],
    free: list[str],
    fixed_vec: NDArray[np.float64],
    lb: NDArray[np.float64],
    ub: NDArray[np.float64],
    n_starts: int,
) -> list[NDArray[np.float64]]:
    """Best ``n_starts`` grid points of the variable-projection problem (see the module docstring)."""
    names = fam.names
    grids = []
    for n in fam.nonlinear:
        if n not in free:
            grids.append((fixed_vec[names.index(n)],))
        elif n == "delta":
            grids.append(DELTA_GRID)
        else:
            side = fam.side.get(n, 0)
            a = np.abs(w[w > 0] if side > 0 else w[w < 0] if side < 0 else w)
            grids.append(tuple(np.geomspace(a.min() / 3.0, a.max(), N_GRID)))
    lin_free = [names.index(n) for n in free if n not in fam.nonlinear]
    lin_fixed = [i for i, n in enumerate(names) if n not in free and n not in fam.nonlinear]
    nl_idx = [names.index(n) for n in fam.nonlinear]
    scored: list[tuple[float, int, NDArray[np.float64]]] = []
    for j, combo in enumerate(itertools.product(*grids)):
        th = fixed_vec.copy()
        th[nl_idx] = combo
        # the Jacobian columns of the linearly entering parameters are their basis functions
        B = fam.jac(w, th)
        target = y - B[:, lin_fixed] @ th[lin_fixed]
        coef, *_ = np.linalg.lstsq(B[:, lin_free], target, rcond=None)
        th[lin_free] = coef
        r = target - B[:, lin_free] @ coef
        x = th[[names.index(n) for n in free]]
        # a start must lie strictly inside the bounds
        span = np.where(np.isfinite(ub - lb), ub - lb, np.maximum(np.abs(x), 1.0))
        x = np.clip(x, lb + 1e-6 * span, ub - 1e-6 * span)
        scored.append((float(r @ r), j, x))
    scored.sort(key=lambda t: (t[0], t[1]))
    return [x for _, _, x in scored[:n_starts]]


def _solve(fun, jac, x0, lb, ub, loss, f_scale):  # noqa: ANN001, ANN202
    return scipy.optimize.least_squares(
        fun,
        x0,
        jac=jac,
        bounds=(lb, ub),
        method="trf",
        loss=loss,
        f_scale=f_scale,
        x_scale="jac",
        ftol=TOL,
        xtol=TOL,
        gtol=TOL,
        max_nfev=2000,
    )


def _irls_weights(r: NDArray[np.float64], loss: str, f_scale: float) -> NDArray[np.float64]:
    """``rho'(z)`` at ``z = (r/f_scale)^2`` for scipy's losses (scipy.optimize.least_squares docs)."""
    z = (r / f_scale) ** 2
    if loss == "soft_l1":
        return 1.0 / np.sqrt(1.0 + z)
    if loss == "huber":
        return np.where(z <= 1.0, 1.0, 1.0 / np.sqrt(np.maximum(z, 1.0)))
    if loss == "cauchy":
        return 1.0 / (1.0 + z)
    return 1.0 / (1.0 + z * z)  # arctan


def _psi_prime(r: NDArray[np.float64], loss: str, f_scale: float) -> NDArray[np.float64]:
    """``d psi / dr = rho'(z) + 2 z rho''(z)`` at ``z = (r/f_scale)^2``, with ``psi(r) = rho'(z) r``
    the influence function of scipy's loss ``f_scale^2 rho(z) / 2``: the bread of the M-estimator
    sandwich (Huber & Ronchetti 2009, sec. 7.6). It falls to 0 beyond the scale for huber and below
    0 there for the redescending cauchy and arctan."""
    z = (r / f_scale) ** 2
    if loss == "soft_l1":
        return (1.0 + z) ** -1.5
    if loss == "huber":
        return np.where(z <= 1.0, 1.0, 0.0)
    if loss == "cauchy":
        return (1.0 - z) / (1.0 + z) ** 2
    return (1.0 - 3.0 * z * z) / (1.0 + z * z) ** 2  # arctan


def fit_friction(
    velocity: ArrayLike,
    torque: ArrayLike,
    *,
    model: FrictionModelName = "stribeck",
    delta: float | Literal["free"] | None = None,
    fixed: Mapping[str, float] | None = None,
    bounds: Mapping[str, tuple[float | None, float | None]] | None = None,
    loss: Loss = "linear",
    f_scale: float | None = None,
    n_starts: int = 3,
    ci: Literal["jacobian", "bootstrap"] = "jacobian",
    n_boot: int = 500,
    seed: int = 0,
    units: tuple[str, str] = FRICTION_UNITS,
) -> CurveFit:
    """Fit a friction curve to constant-velocity friction measurements.

    Parameters
    ----------
    velocity : array_like, shape (N,)
        Velocities of the measured points [units[0]], none exactly 0.
    torque : array_like, shape (N,)
        Friction torque (or force) at each velocity [units[1]].
    model : {"stribeck", "coulomb-viscous", "asymmetric", "asymmetric-coulomb-viscous"}
        The curve (see :mod:`sysid.curves.friction`).
    delta : float or "free", optional
        Stribeck exponent: a fixed value (default 1, the paper's) or ``"free"`` to estimate it.
        Only for the Stribeck models.
    fixed : mapping, optional
        Parameters held at given values, e.g. ``{"M_off": 0.0}`` for one-directional data.
    bounds : mapping name -> (lo, hi), optional
        Replace the default bounds (``M_H >= 0``, ``c_H >= min|w|/100``, ``0.2 <= delta <= 10``,
        others free); ``None`` is unbounded.
    loss : {"linear", "soft_l1", "huber", "cauchy", "arctan"}
        Least squares or a robust loss (:func:`scipy.optimize.least_squares`).
    f_scale : float, optional
        Residual scale of a robust loss [units[1]]; default 1.4826 x the median absolute
        deviation of the residuals of the linear-loss fit.
    n_starts : int
        Number of starts (best grid points of the initial-guess search), >= 1.
    ci : {"jacobian", "bootstrap"}
        Jacobian-based t intervals, or a residual bootstrap with percentile intervals.
    n_boot : int
        Bootstrap replicates (``ci="bootstrap"``), >= 50.
    seed : int
        Seed of the bootstrap resampling.
    units : (str, str)
        Velocity and torque units.

    Returns
    -------
    CurveFit
        ``kind="friction"``; ``params`` holds every parameter of the model, ``std``/``ci95`` the
        estimated ones.

    Raises
    ------
    IdentificationError
        Too few points or velocity levels for the model, one velocity sign only where both are
        needed, velocities exactly 0.
    DimensionError
        Arrays that are not 1-D or not equally long.
    OptionError
        Unknown model, loss or parameter names; contradictory bounds.
    SolverError
        The optimiser failed from every start.

    Examples
    --------
    >>> import numpy as np
    >>> from sysid.curves import Stribeck, fit_friction
    >>> true = Stribeck(M_off=3, f_V=40, M_C=60, M_H=40, c_H=0.15)
    >>> w = np.concatenate([-np.geomspace(0.03, 3, 20), np.geomspace(0.03, 3, 20)])
    >>> fit = fit_friction(w, true(w) + np.random.default_rng(0).normal(0, 0.5, w.size))
    >>> round(fit.params["c_H"], 2)
    0.15
    """
    if model not in _FAMILIES:
        raise OptionError(f"unknown friction model {model!r}; use one of {', '.join(_FAMILIES)}")
    units = check_units(units)
    if loss not in _LOSSES:
        raise OptionError(f"unknown loss {loss!r}; use one of {', '.join(_LOSSES)}")
    if ci not in ("jacobian", "bootstrap"):
        raise OptionError(f"ci={ci!r} must be 'jacobian' or 'bootstrap'")
    if isinstance(n_starts, bool) or not isinstance(n_starts, int) or n_starts < 1:
        raise OptionError(f"n_starts={n_starts!r} must be a positive integer")
    if ci == "bootstrap" and (isinstance(n_boot, bool) or not isinstance(n_boot, int) or n_boot < 50):
        raise OptionError(f"n_boot={n_boot!r} must be an integer >= 50 for percentile intervals")
    fam = _FAMILIES[model]
    w, y = _check_data(velocity, torque)
    fixed = dict(fixed or {})
    for n in fixed:
        if n not in fam.names:
            raise OptionError(f"cannot fix unknown parameter {n!r}; the {model} parameters are {fam.names}")
    if "delta" in fam.names:
        if delta is None:
            fixed.setdefault("delta", 1.0)
        elif delta != "free":
            fixed["delta"] = float(delta)
    elif delta is not None:
        raise OptionError(f"delta applies to the Stribeck models only, not to {model!r}")
    fixed_vec = np.array([float(fixed.get(n, 0.0)) for n in fam.names])
    free = [n for n in fam.names if n not in fixed]
    _check_identifiable(fam, w, free, fixed)
    lb, ub = _bounds(fam, w, free, bounds)
    free_idx = [fam.names.index(n) for n in free]

    def fun(x, yy):  # noqa: ANN001, ANN202
        return fam.f(w, _full(free_idx, fixed_vec, x)) - yy

    def jac(x, yy):  # noqa: ANN001, ANN202
        return fam.jac(w, _full(free_idx, fixed_vec, x))[:, free_idx]

    starts = _starts(fam, w, y, free, fixed_vec, lb, ub, n_starts)
    if loss != "linear" and f_scale is None:
        lin = _solve(lambda x: fun(x, y), lambda x: jac(x, y), starts[0], lb, ub, "linear", 1.0)
        mad = float(np.median(np.abs(lin.fun - np.median(lin.fun))))
        f_scale = 1.4826 * mad if mad > 0 else 1.0
    f_scale = 1.0 if f_scale is None else float(f_scale)
    if not f_scale > 0:
        raise OptionError(f"f_scale={f_scale!r} must be positive")
    best = None
    for x0 in starts:
        res = _solve(lambda x: fun(x, y), lambda x: jac(x, y), x0, lb, ub, loss, f_scale)
        if res.status > 0 and (best is None or res.cost < best.cost):
            best = res
    if best is None:
        raise SolverError(
            f"friction fit ({model}): least_squares did not converge from any of {len(starts)} starts; "
            "check the data for outliers or give bounds"
        )
    theta = _full(free_idx, fixed_vec, best.x)
    r = fam.f(w, theta) - y
    J = fam.jac(w, theta)[:, free_idx]
    n, k = w.size, len(free)
    dof = n - k
    at_bound = [free[i] for i in range(k) if best.active_mask[i] != 0]
    if at_bound:
        warnings.warn(
            f"friction fit ({model}): {', '.join(at_bound)} ended on a bound; its interval is not valid "
            "(the data do not support that term: choose a simpler model or other bounds)",
            IdentifiabilityWarning,
            stacklevel=2,
        )
    if loss == "linear":
        cov = covariance_from_jacobian(J, float(r @ r) / dof, free, what=f"friction fit ({model})")
    else:
        # the M-estimator sandwich A^-1 B A^-1 (Huber & Ronchetti 2009, sec. 7.6): meat B = sum
        # psi_i^2 J_i J_i^T (dof-corrected), bread A = J^T diag(psi') J. (The IRLS weight psi/r in
        # place of psi' made every robust interval 20-50 % too narrow: psi' is below it everywhere.)
        Jr = J * (_irls_weights(r, loss, f_scale) * r)[:, None]
        meat = Jr.T @ Jr * n / dof
        dpsi = _psi_prime(r, loss, f_scale)
        what = f"friction fit ({model}, loss {loss})"
        if np.all(dpsi >= 0.0):
            cov = covariance_from_jacobian(J * np.sqrt(dpsi)[:, None], 1.0, free, meat=meat, what=what)
        else:
            # a redescending loss with points beyond its scale: the per-point bread can be indefinite,
            # so Huber's scalar form with the mean slope, A = mean(psi') J^T J (same reference)
            kappa = float(np.mean(dpsi))
            if not kappa > 0.0:
                raise IdentificationError(
                    f"{what}: most points lie beyond the loss's scale f_scale={f_scale:g} (mean psi' {kappa:.3g} "
                    "<= 0), so the fit has no covariance; give a larger f_scale"
                )
            cov = covariance_from_jacobian(J, 1.0, free, meat=meat, what=what) / kappa**2
    info = {
        "starts": len(starts),
        "cost": float(best.cost),
        "nfev": int(best.nfev),
        "loss": loss,
        "f_scale": f_scale if loss != "linear" else None,
        "fixed": fixed,
        "at_bound": at_bound,
    }
    ci_arr = None
    if ci == "bootstrap":
        draws, failed = _bootstrap(
            fun, jac, best.x, fam.f(w, theta), r, dof, lb, ub, loss, f_scale, n_boot, seed
        )
        cov, ci_arr = bootstrap_summary(draws)
        info.update(n_boot=n_boot, seed=seed, boot_failed=failed)
    params = dict(zip(fam.names, map(float, theta), strict=True))
    method = "nls" if loss == "linear" else f"nls/{loss}"
    return build_fit(
        fam.cls(*theta, units=check_units(units)),
        params,
        free,
        cov,
        r,
        dof,
        method=method,
        kind="friction",
        ci=ci_arr,
        ci_method=ci,
        info=info,
    )


def _bootstrap(fun, jac, x_hat, y_hat, r, dof, lb, ub, loss, f_scale, n_boot, seed):  # noqa: ANN001, ANN202
    """Residual bootstrap (Davison & Hinkley, *Bootstrap Methods*, 1997, alg. 6.1): resample the
    centred residuals, inflated by ``sqrt(n/dof)``, onto the fitted curve and refit from the estimate."""
    rng = np.random.default_rng(seed)
    n = r.size
    e = (r - r.mean()) * np.sqrt(n / dof)
    draws, failed = [], 0
    for _ in range(n_boot):
        yb = y_hat - e[rng.integers(0, n, n)]  # r = f - y, so y = f - r
        res = _solve(lambda x, yb=yb: fun(x, yb), lambda x, yb=yb: jac(x, yb), x_hat, lb, ub, loss, f_scale)
        if res.status > 0:
            draws.append(res.x)
        else:
            failed += 1
    if failed > n_boot // 10:
        raise SolverError(
            f"bootstrap: {failed} of {n_boot} refits failed to converge; the fit is too fragile"
        )
    return np.array(draws), failed
