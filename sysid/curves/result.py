"""The result of a curve fit (:class:`CurveFit`) and the statistics every fitter shares.

Statistics (for ``n`` points, ``k`` estimated parameters, residuals ``r``):

- ``sigma^2 = ||r||^2 / (n - k)``, the unbiased residual variance (``dof = n - k``);
- ``cov = sigma^2 (J^T J)^-1`` with ``J`` the Jacobian of the model at the estimate (Seber & Wild,
  *Nonlinear Regression*, 1989, sec. 2.1.2, eq. 2.13; exact for a linear model);
- 95 % intervals ``theta_j +- t_{0.975, n-k} sqrt(cov_jj)`` (Seber & Wild eq. 5.3);
- ``AIC = -2 ln L + 2k`` and ``BIC = -2 ln L + k ln n`` with the Gaussian log-likelihood at the ML
  variance, ``ln L = -n/2 (ln(2 pi ||r||^2 / n) + 1)`` (as statsmodels' OLS; the noise variance,
  common to every candidate, is not counted in ``k``).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.stats
from numpy.typing import ArrayLike, NDArray

from sysid.curves._base import CurveModel, as_abscissa
from sysid.data import _freeze
from sysid.errors import IdentifiabilityWarning, OptionError

__all__ = ["CurveFit", "information_criteria", "t_intervals", "covariance_from_jacobian"]

#: singular-value ratio of the column-scaled Jacobian below which a parameter counts as undetermined
RANK_RTOL = 1e-10


@dataclass(frozen=True, slots=True, eq=False)
class CurveFit:
    """A fitted curve with its uncertainty (DESIGN.md section 4).

    Attributes
    ----------
    model : CurveModel
        The fitted curve (evaluate it with ``fit.model(x)`` or :meth:`predict`).
    params : mapping str -> float
        Estimated quantities by name. For friction and leakage fits these are ``model.params``
        (fixed ones included); for an IDIM fit they are ``M, Fv, Fc, offset`` (or the asymmetric set).
    std : mapping str -> float
        Standard deviation of each *estimated* parameter (fixed parameters are absent).
    ci95 : mapping str -> (float, float)
        95 % interval of each estimated parameter.
    covariance : ndarray, shape (k, k)
        Covariance of the estimated parameters in the order of ``free``.
    free : tuple of str
        Names of the estimated parameters.
    residual_rms : float
        ``sqrt(mean(r^2))`` [y units].
    sigma : float
        ``sqrt(||r||^2 / dof)``, the residual standard deviation used for the covariance.
    n, dof : int
        Number of points and ``n - k`` (``k`` counts estimated parameters less active equality constraints).
    aic, bic : float
        Information criteria (see the module docstring).
    method : str
        How it was solved: ``"ls"``, ``"nls"``, ``"nls/soft_l1"``, ``"cvxpy/CLARABEL"``, ``"idim-ls"``.
    ci_method : str
        ``"jacobian"`` (t intervals) or ``"bootstrap"`` (residual bootstrap, percentile intervals).
    kind : str
        ``"friction"``, ``"leakage"`` or ``"idim"``.
    info : mapping
        Solver details: starts tried, cost, active constraints, bootstrap size and seed, ...
    provenance : mapping
        Where the data came from (file, columns, hash), filled in by the caller.
    """

    model: CurveModel
    params: Mapping[str, float]
    std: Mapping[str, float]
    ci95: Mapping[str, tuple[float, float]]
    covariance: NDArray[np.float64]
    free: tuple[str, ...]
    residual_rms: float
    sigma: float
    n: int
    dof: int
    aic: float
    bic: float
    method: str
    ci_method: str
    kind: str
    info: Mapping[str, Any] = field(default_factory=dict)
    provenance: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        cov = np.array(self.covariance, dtype=np.float64, copy=True)
        cov.setflags(write=False)
        object.__setattr__(self, "covariance", cov)
        for name in ("params", "std", "ci95", "info", "provenance"):
            object.__setattr__(self, name, _freeze(dict(getattr(self, name))))

    def predict(self, x: ArrayLike) -> NDArray[np.float64]:
        """The fitted curve at ``x``."""
        return self.model.evaluate(x)

    def confidence_band(self, x: ArrayLike, level: float = 0.95) -> NDArray[np.float64]:
        """Half-width of the pointwise confidence interval of the fitted curve at ``x``.

        Delta method: ``t_{(1+level)/2, dof} sqrt(diag(J cov J^T))`` with ``J`` the derivative of
        the curve with respect to the free parameters (central differences, steps ``1e-6`` of each
        parameter's magnitude); Seber & Wild, *Nonlinear Regression*, 1989, sec. 5.1, eq. 5.6.
        """
        if isinstance(level, bool) or not isinstance(level, int | float) or not 0.0 < level < 1.0:
            raise OptionError(f"level={level!r} must be a confidence level in (0, 1), e.g. 0.95")
        x = as_abscissa(x)
        if not self.free or self.covariance.size == 0:
            return np.zeros_like(x)
        J = np.empty((x.size, len(self.free)))
        for j, name in enumerate(self.free):
            v = float(self.params[name])
            h = 1e-6 * max(abs(v), 1e-12)
            up = self.model.with_params(**{name: v + h})
            dn = self.model.with_params(**{name: v - h})
            J[:, j] = (up.evaluate(x) - dn.evaluate(x)).ravel() / (2 * h)
        var = np.einsum("ij,jk,ik->i", J, self.covariance, J)
        t = scipy.stats.t.ppf(0.5 + level / 2.0, max(self.dof, 1))
        return (t * np.sqrt(np.clip(var, 0.0, None))).reshape(x.shape)

    def correlation(self) -> NDArray[np.float64]:
        """Correlation matrix of the estimated parameters (order of ``free``)."""
        d = np.sqrt(np.diag(self.covariance))
        with np.errstate(divide="ignore", invalid="ignore"):
            return self.covariance / np.outer(d, d)

    def __repr__(self) -> str:
        est = ", ".join(f"{k}={self.params[k]:.6g}±{self.std[k]:.2g}" for k in self.free)
        return f"CurveFit({self.model.name}: {est}; rms={self.residual_rms:.3g}, n={self.n}, {self.method})"


def information_criteria(rss: float, n: int, k: int) -> tuple[float, float]:
    """``(AIC, BIC)`` of a Gaussian least-squares fit with residual sum of squares ``rss``."""
    # ln L = -n/2 (ln(2 pi rss/n) + 1) at the ML variance rss/n (statsmodels RegressionResults.llf)
    llf = -0.5 * n * (math.log(2.0 * math.pi * max(rss, 1e-300) / n) + 1.0)
    return -2.0 * llf + 2.0 * k, -2.0 * llf + k * math.log(n)


def t_intervals(theta: ArrayLike, std: ArrayLike, dof: int, level: float = 0.95) -> NDArray[np.float64]:
    """``theta +- t_{(1+level)/2, dof} std`` as an ``(k, 2)`` array."""
    t = scipy.stats.t.ppf(0.5 + level / 2.0, dof)
    theta, std = np.asarray(theta, dtype=float), np.asarray(std, dtype=float)
    return np.column_stack([theta - t * std, theta + t * std])


def covariance_from_jacobian(
    J: NDArray[np.float64],
    sigma2: float,
    names: Sequence[str],
    *,
    meat: NDArray[np.float64] | None = None,
    what: str = "fit",
) -> NDArray[np.float64]:
    """``sigma2 (J^T J)^-1``, or the sandwich ``(J^T J)^-1 meat (J^T J)^-1`` when ``meat`` is given.

    Computed from the SVD of the column-scaled Jacobian (so that parameters of very different size
    do not spoil the inverse). A numerically rank-deficient Jacobian gives an
    :class:`IdentifiabilityWarning` naming the worst-determined parameter and a pseudo-inverse.
    """
    scale = np.linalg.norm(J, axis=0)
    scale = np.where(scale > 0, scale, 1.0)
    U, s, Vt = np.linalg.svd(J / scale, full_matrices=False)
    keep = s > RANK_RTOL * s[0] if s.size and s[0] > 0 else np.zeros_like(s, dtype=bool)
    if not keep.all():
        worst = names[int(np.argmax(np.abs(Vt[-1])))]
        warnings.warn(
            f"{what}: the data barely determine {worst} (Jacobian rank {int(keep.sum())} of {len(names)}); "
            "its interval is meaningless: widen the measured range or fix that parameter",
            IdentifiabilityWarning,
            stacklevel=3,
        )
    inv_s = np.where(keep, 1.0 / np.where(keep, s, 1.0), 0.0)
    # (J^T J)^+ in scaled coordinates = V diag(1/s^2) V^T
    jtj_inv = (Vt.T * inv_s**2) @ Vt
    if meat is None:
        cov = sigma2 * jtj_inv
    else:
        m = meat / np.outer(scale, scale)
        cov = jtj_inv @ m @ jtj_inv
    cov = cov / np.outer(scale, scale)
    return 0.5 * (cov + cov.T)


def build_fit(
    model: CurveModel,
    params: Mapping[str, float],
    free: Sequence[str],
    covariance: NDArray[np.float64],
    residuals: NDArray[np.float64],
    dof: int,
    *,
    method: str,
    kind: str,
    ci: NDArray[np.float64] | None = None,
    ci_method: str = "jacobian",
    info: Mapping[str, Any] | None = None,
    sigma: float | None = None,
) -> CurveFit:
    """Assemble a :class:`CurveFit`: standard deviations, t intervals (unless ``ci`` is given), AIC/BIC.

    ``sigma`` overrides the reported residual standard deviation (default ``||r|| / sqrt(dof)``)
    when the covariance was scaled by another estimate.
    """
    free = tuple(free)
    n = int(residuals.size)
    rss = float(residuals @ residuals)
    std = np.sqrt(np.clip(np.diag(covariance), 0.0, None))
    theta = np.array([params[k] for k in free])
    if ci is None:
        ci = t_intervals(theta, std, dof)
    aic, bic = information_criteria(rss, n, n - dof)
    return CurveFit(
        model=model,
        params=dict(params),
        std=dict(zip(free, map(float, std), strict=True)),
        ci95={k: (float(lo), float(hi)) for k, (lo, hi) in zip(free, ci, strict=True)},
        covariance=covariance,
        free=free,
        residual_rms=math.sqrt(rss / n),
        sigma=float(sigma) if sigma is not None else (math.sqrt(rss / dof) if dof > 0 else math.nan),
        n=n,
        dof=int(dof),
        aic=aic,
        bic=bic,
        method=method,
        ci_method=ci_method,
        kind=kind,
        info=dict(info or {}),
    )


def bootstrap_summary(
    draws: NDArray[np.float64], level: float = 0.95
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Covariance and percentile intervals ``(k, 2)`` of bootstrap estimates ``draws (B, k)``
    (Efron & Tibshirani, *An Introduction to the Bootstrap*, 1993, sec. 13.3)."""
    cov = np.atleast_2d(np.cov(draws, rowvar=False, ddof=1))
    lo, hi = np.percentile(draws, [50.0 * (1.0 - level), 50.0 * (1.0 + level)], axis=0)
    return cov, np.column_stack([lo, hi])
