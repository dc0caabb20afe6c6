"""Leakage fits: laminar, orifice and polynomial laws by (constrained) linear least squares.

Every leakage law here is linear in its coefficients, ``Q = X(p) theta``. The columns are scaled
(``s = p / max|p|``, ``Q / max|Q|``) before solving, because ``p^7`` spans some 49 decades at
10 MPa; coefficients and covariance are scaled back afterwards.

- Without inequality constraints: ordinary least squares (``numpy.linalg.lstsq``).
- ``zero at zero`` and ``odd symmetry`` are equality constraints on the coefficient vector
  (``q0 = 0``; ``q_k = 0`` for even ``k``); they are imposed exactly by leaving those powers out of
  the basis, which is the same problem with fewer unknowns and a better conditioned solve.
- ``monotone=True`` (``dQ/dp >= 0`` on the measured pressure range) and coefficient bounds are
  inequality constraints: the problem becomes the quadratic programme
  ``min ||X c - y||^2  s.t.  D c >= 0, lo <= c <= hi`` with ``D`` the derivative of the basis at
  ``n_grid`` sampled pressures, solved with cvxpy (Clarabel). The solver status is checked: an
  infeasible or failed solve raises :class:`~sysid.errors.SolverError`.

Covariance with inequality constraints: the constraints active at the solution are treated as
equalities (the usual local approximation, Liew, *JASA* 71, 1976): with ``Z`` a basis of the null
space of the active rows, ``cov = sigma^2 Z (Z^T X^T X Z)^-1 Z^T`` and ``dof = n - (k - rank)``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Literal

import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike, NDArray

from sysid._lti import check_int
from sysid.curves._base import as_abscissa, check_flag, check_units
from sysid.curves.leakage import LEAKAGE_UNITS, LaminarLeakage, OrificeLeakage, PolynomialLeakage, poly_powers
from sysid.curves.result import CurveFit, bootstrap_summary, build_fit, covariance_from_jacobian
from sysid.errors import DimensionError, IdentificationError, OptionError, SolverError

__all__ = ["fit_leakage", "LeakageModelName"]

LeakageModelName = Literal["poly", "laminar", "orifice"]
#: constraint value (relative to the largest term) below which an inequality counts as active
ACTIVE_RTOL = 1e-6


@dataclass(frozen=True)
class _Basis:
    """Scaled design: ``X[:, j] = b_j(s)`` with ``s = p/p_scale``, and its derivative ``db_j/ds``."""

    name: str
    powers: tuple[float, ...]  # the exponent of each column (0.5 for the orifice law)
    odd: bool  # every column odd in p (derivative even: constraints on p >= 0 suffice)

    @property
    def names(self) -> tuple[str, ...]:
        if self.name == "orifice":
            return ("K_or",)
        return tuple(f"q{int(k)}" for k in self.powers)

    def design(self, s: NDArray[np.float64]) -> NDArray[np.float64]:
        if self.name == "orifice":
            return (np.sign(s) * np.sqrt(np.abs(s)))[:, None]
        return np.column_stack([s**k for k in self.powers])

    def slope(self, s: NDArray[np.float64]) -> NDArray[np.float64]:
        if self.name == "orifice":
            return (0.5 / np.sqrt(np.abs(s)))[:, None]
        return np.column_stack([k * s ** (k - 1) if k else np.zeros_like(s) for k in self.powers])

    def model(self, theta: NDArray[np.float64], units: tuple[str, str]):  # noqa: ANN201
        if self.name == "orifice":
            return OrificeLeakage(float(theta[0]), units=units)
        if self.name == "laminar":
            return LaminarLeakage(float(theta[0]), units=units)
        return PolynomialLeakage(tuple(int(k) for k in self.powers), tuple(map(float, theta)), units)


def _basis(model: str, degree: int, odd: bool, zero_at_zero: bool) -> _Basis:
    if model == "laminar":
        return _Basis("laminar", (1.0,), True)
    if model == "orifice":
        return _Basis("orifice", (0.5,), True)
    if model == "poly":
        powers = poly_powers(degree, odd=odd, zero_at_zero=zero_at_zero)
        return _Basis("poly", tuple(float(k) for k in powers), all(k % 2 == 1 for k in powers))
    raise OptionError(f"unknown leakage model {model!r}; use poly, laminar or orifice")


def _check_data(p: ArrayLike, q: ArrayLike, basis: _Basis) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    p = as_abscissa(p, "pressure")
    q = as_abscissa(q, "flow")
    if p.ndim != 1 or q.ndim != 1:
        raise DimensionError(f"pressure and flow must be 1-D arrays, got shapes {p.shape} and {q.shape}")
    if p.shape != q.shape:
        raise DimensionError(
            f"pressure has {p.size} points but flow has {q.size}; pass equally long arrays"
        )
    k = len(basis.powers)
    if p.size < k + 1:
        raise IdentificationError(
            f"{p.size} points are too few for the {basis.name} leakage model with {k} coefficients; "
            f"measure at least {k + 1} pressure points"
        )
    levels = np.unique(np.abs(p[p != 0])).size if basis.odd else np.unique(p).size
    if levels < k:
        what = "non-zero pressure magnitudes" if basis.odd else "pressures"
        raise IdentificationError(
            f"{levels} distinct {what} cannot determine the {k} coefficients of the "
            f"{basis.name} leakage model; "
            f"measure at least {k} pressure levels or lower the degree"
        )
    return p, q


def _scaled_bounds(
    basis: _Basis, bounds: Mapping[str, tuple[float | None, float | None]] | None, factor: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    lo = np.full(len(basis.names), -np.inf)
    hi = np.full(len(basis.names), np.inf)
    for name, (b_lo, b_hi) in (bounds or {}).items():
        if name not in basis.names:
            raise OptionError(
                f"bound on {name!r}, which is not a coefficient of this model ({', '.join(basis.names)})"
            )
        j = basis.names.index(name)
        lo[j] = -np.inf if b_lo is None else float(b_lo) / factor[j]
        hi[j] = np.inf if b_hi is None else float(b_hi) / factor[j]
        if not lo[j] <= hi[j]:
            raise OptionError(f"bound on {name} has lower {b_lo!r} above upper {b_hi!r}; swap them")
    return lo, hi


def _solve_qp(
    X: NDArray[np.float64],
    y: NDArray[np.float64],
    D: NDArray[np.float64] | None,
    lo: NDArray[np.float64],
    hi: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.float64], str]:
    """``min ||X c - y||^2 s.t. D c >= 0, lo <= c <= hi`` with cvxpy; returns ``(c, active rows, solver)``."""
    import cvxpy as cp

    k = X.shape[1]
    c = cp.Variable(k)
    cons = []
    rows = []
    if D is not None:
        cons.append(D @ c >= 0)
        rows.append(D)
    for j in range(k):
        if np.isfinite(lo[j]):
            cons.append(c[j] >= lo[j])
        if np.isfinite(hi[j]):
            cons.append(c[j] <= hi[j])
    prob = cp.Problem(cp.Minimize(cp.sum_squares(X @ c - y)), cons)
    try:
        prob.solve(solver=cp.CLARABEL)
    except cp.error.SolverError as exc:
        raise SolverError(
            f"leakage fit: cvxpy/CLARABEL failed ({exc}); loosen the constraints or rescale the data"
        ) from None
    if prob.status != cp.OPTIMAL:
        why = {
            cp.INFEASIBLE: "the constraints cannot all hold (infeasible)",
            cp.INFEASIBLE_INACCURATE: "the constraints are probably infeasible",
            cp.UNBOUNDED: "the problem is unbounded",
        }.get(prob.status, "the solver did not reach an accurate optimum")
        raise SolverError(
            f"leakage fit: cvxpy/CLARABEL returned status {prob.status!r}: {why}; "
            "relax the coefficient bounds or drop the monotone constraint"
        )
    cv = np.asarray(c.value, dtype=float)
    # active inequalities, treated as equalities for the covariance (module docstring)
    active = []
    if D is not None:
        g = D @ cv
        tol = ACTIVE_RTOL * np.max(np.abs(D) @ np.abs(cv) + 1e-300)
        active.append(D[g <= tol])
    eye = np.eye(k)
    scale = np.maximum(np.abs(cv), 1.0)
    at = (np.isfinite(lo) & (cv - lo <= ACTIVE_RTOL * scale)) | (
        np.isfinite(hi) & (hi - cv <= ACTIVE_RTOL * scale)
    )
    active.append(eye[at])
    A = np.vstack(active) if active else np.zeros((0, k))
    return cv, A, "CLARABEL"


def _estimate(
    X: NDArray[np.float64],
    y: NDArray[np.float64],
    D: NDArray[np.float64] | None,
    lo: NDArray[np.float64],
    hi: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.float64], str]:
    if D is None and not (np.isfinite(lo).any() or np.isfinite(hi).any()):
        c, *_ = np.linalg.lstsq(X, y, rcond=None)
        return c, np.zeros((0, X.shape[1])), "ls"
    c, A, solver = _solve_qp(X, y, D, lo, hi)
    return c, A, f"cvxpy/{solver}"


def fit_leakage(
    pressure: ArrayLike,
    flow: ArrayLike,
    *,
    model: LeakageModelName = "poly",
    degree: int = 3,
    odd: bool = True,
    zero_at_zero: bool = True,
    monotone: bool = False,
    bounds: Mapping[str, tuple[float | None, float | None]] | None = None,
    n_grid: int = 101,
    ci: Literal["jacobian", "bootstrap"] = "jacobian",
    n_boot: int = 500,
    seed: int = 0,
    units: tuple[str, str] = LEAKAGE_UNITS,
) -> CurveFit:
    """Fit a leakage law ``Q(p)`` to locked-rotor (blocked-piston) leakage measurements.

    Parameters
    ----------
    pressure : array_like, shape (N,)
        Pressure differences [units[0]].
    flow : array_like, shape (N,)
        Leakage flows [units[1]].
    model : {"poly", "laminar", "orifice"}
        ``poly``: ``sum q_k p^k``; ``laminar``: ``q1 p``; ``orifice``: ``K_or sign(p) sqrt|p|``.
    degree : int
        Polynomial degree, 1..7 (``poly`` only).
    odd : bool
        Odd polynomial (``Q(-p) = -Q(p)``; odd powers only, so ``degree`` must be odd).
    zero_at_zero : bool
        ``Q(0) = 0`` (no constant term); implied by ``odd``.
    monotone : bool
        Constrain ``dQ/dp >= 0`` at ``n_grid`` pressures spanning the data (``[0, max|p|]`` for an
        odd law) - solved with cvxpy.
    bounds : mapping name -> (lo, hi), optional
        Coefficient bounds in physical units, e.g. ``{"q1": (0, None)}``; ``None`` is unbounded.
        Solved with cvxpy.
    n_grid : int
        Number of sampled pressures of the monotonicity constraint, >= 2.
    ci : {"jacobian", "bootstrap"}
        t intervals from the (constrained) least-squares covariance, or residual-bootstrap
        percentile intervals (each replicate solved the same way).
    n_boot, seed : int
        Bootstrap replicates (>= 50) and seed.
    units : (str, str)
        Pressure and flow units.

    Returns
    -------
    CurveFit
        ``kind="leakage"``; ``params`` are ``q1, q3, ...`` (``K_or`` for the orifice law).

    Raises
    ------
    IdentificationError
        Too few points or pressure levels for the number of coefficients.
    DimensionError
        Arrays that are not 1-D or not equally long.
    OptionError
        Unknown model, an even degree for an odd polynomial, bounds on unknown coefficients,
        options that do not apply (``degree`` for the laminar law).
    SolverError
        cvxpy reports an infeasible, unbounded or inaccurate problem.
    """
    odd, zero_at_zero, monotone = (check_flag(n, v) for n, v in
                                   (("odd", odd), ("zero_at_zero", zero_at_zero), ("monotone", monotone)))  # fmt: skip
    units = check_units(units)
    check_int("seed", seed, 0)
    if bounds is not None and (not isinstance(bounds, Mapping) or not all(
        isinstance(b, tuple | list) and len(b) == 2 for b in bounds.values()
    )):
        raise OptionError(
            f"bounds must map coefficient names to (lo, hi) pairs, e.g. {{'q1': (0, None)}}; got {bounds!r}"
        )
    if model not in ("poly", "laminar", "orifice"):
        raise OptionError(f"unknown leakage model {model!r}; use poly, laminar or orifice")
    if model != "poly" and (degree != 3 or not odd or not zero_at_zero):
        raise OptionError(f"degree/odd/zero_at_zero apply to the polynomial law only, not to {model!r}")
    if ci not in ("jacobian", "bootstrap"):
        raise OptionError(f"ci={ci!r} must be 'jacobian' or 'bootstrap'")
    if isinstance(n_grid, bool) or not isinstance(n_grid, int) or n_grid < 2:
        raise OptionError(f"n_grid={n_grid!r} must be an integer >= 2")
    if ci == "bootstrap" and (isinstance(n_boot, bool) or not isinstance(n_boot, int) or n_boot < 50):
        raise OptionError(f"n_boot={n_boot!r} must be an integer >= 50 for percentile intervals")
    basis = _basis(model, degree, odd, zero_at_zero)
    p, q = _check_data(pressure, flow, basis)
    p_scale = float(np.max(np.abs(p)))
    q_scale = float(np.max(np.abs(q))) or 1.0
    # theta_j = c_j q_scale / p_scale^k_j  (the scaled problem's coefficients c)
    factor = np.array([q_scale / p_scale**k for k in basis.powers])
    s, ys = p / p_scale, q / q_scale
    X = basis.design(s)
    lo, hi = _scaled_bounds(basis, bounds, factor)
    D = None
    if monotone:
        smin = 0.0 if basis.odd else float(s.min())
        grid = np.linspace(smin, float(s.max()) if not basis.odd else 1.0, n_grid)
        if basis.name == "orifice":
            grid = grid[grid > 0]
        D = basis.slope(grid)
    c, A, method = _estimate(X, ys, D, lo, hi)
    r_s = X @ c - ys
    k = X.shape[1]
    rank = int(np.linalg.matrix_rank(A)) if A.size else 0
    dof = p.size - (k - rank)
    if dof < 1:
        raise IdentificationError(
            f"{p.size} points leave no degrees of freedom for {k - rank} free coefficients"
        )
    sigma2 = float(r_s @ r_s) / dof
    Z = scipy.linalg.null_space(A) if rank else np.eye(k)
    red_names = (
        basis.names if not rank else tuple(f"constrained direction {i + 1}" for i in range(Z.shape[1]))
    )
    cov_red = covariance_from_jacobian(X @ Z, sigma2, red_names, what=f"leakage fit ({model})")
    cov = Z @ cov_red @ Z.T * np.outer(factor, factor)
    theta = c * factor
    info: dict = {"p_scale": p_scale, "q_scale": q_scale, "monotone": monotone, "active_constraints": rank}
    ci_arr = None
    if ci == "bootstrap":
        rng = np.random.default_rng(seed)
        e = (r_s - r_s.mean()) * np.sqrt(p.size / dof)
        y_hat = X @ c
        draws = (
            np.array(
                [
                    _estimate(X, y_hat - e[rng.integers(0, p.size, p.size)], D, lo, hi)[0]
                    for _ in range(n_boot)
                ]
            )
            * factor
        )
        cov, ci_arr = bootstrap_summary(draws)
        info.update(n_boot=n_boot, seed=seed)
    fitted = basis.model(theta, tuple(units))
    return build_fit(
        fitted,
        fitted.params,
        basis.names,
        cov,
        r_s * q_scale,
        dof,
        method=method,
        kind="leakage",
        ci=ci_arr,
        ci_method=ci,
        info=info,
    )
