"""Goodness-of-fit and residual analysis, with MATLAB's System Identification Toolbox definitions.

Fit figures (per output channel ``i``; ``y`` measured, ``yhat`` simulated or predicted):

- ``fit = 100 (1 - ||y_i - yhat_i|| / ||y_i - mean(y_i)||)`` [%], MATLAB ``compare``;
- ``nrmse = ||y_i - yhat_i|| / ||y_i - mean(y_i)||`` (0 is perfect), MATLAB
  ``goodnessOfFit(yhat, y, 'NRMSE')``;
- ``rmse = sqrt(mean((y_i - yhat_i)^2))`` [output units];
- ``vaf = 100 (1 - var(y_i - yhat_i) / var(y_i))`` [%], the variance accounted for (Verhaegen &
  Verdult, *Filtering and System Identification*, 2007, ch. 10).

``||.||`` is the Euclidean norm over the samples. MATLAB's ``compare`` documents
``fit = 100 (1 - norm(y - yhat) / norm(y - mean(y)))``; ``goodnessOfFit(yhat, y, 'NRMSE')``
returns ``norm(y - yhat) / norm(y - mean(y))`` (so ``fit = 100 (1 - nrmse)``).

:func:`compare` simulates a model (or predicts ``kstep`` samples ahead) on raw data, the operating
point ``u0, y0`` of an :class:`~sysid.models.IdentifiedModel` applied, with the initial state
estimated by least squares over the record as MATLAB's ``compare`` with
``'InitialCondition', 'estimate'`` (the default there too). In that least squares each output is
weighted by the inverse of its standard deviation over the record
(:func:`sysid._lti.output_weights`), so the initial state minimises ``sum_i nrmse_i^2`` and an
output in large raw units (a pressure in Pa) cannot buy its fit with the others' (a temperature
in K): MATLAB likewise weights multi-output initial-state and prediction-error criteria
(``findstatesOptions``/``compareOptions`` ``OutputWeight``) rather than summing raw squares.

:func:`resid` is MATLAB's ``resid``: the one-step prediction errors ``e`` and

- their normalised autocorrelation ``r_ee(tau) = R_ee(tau) / R_ee(0)``, with the 99 % bound
  ``2.58 / sqrt(N)`` of a white sequence;
- the normalised cross-correlation with the inputs
  ``r_eu(tau) = R_eu(tau) / sqrt(R_ee(0) R_uu(0))``, ``R_eu(tau) = 1/N sum_t e(t + tau) u(t)``
  (``tau > 0``: ``e`` after ``u``, which shows unmodelled dynamics; ``tau < 0`` shows feedback),
  with the 99 % bound ``2.58 sqrt(sum_{k=-M..M} r_ee(k) r_uu(k)) / sqrt(N)`` that accounts for a
  coloured input (Ljung, *System Identification*, 2nd ed., 1999, ch. 16, the asymptotic
  variance of ``sqrt(N) R_eu(tau)`` under independence being ``sum_k R_e(k) R_u(k)``; MATLAB's
  ``resid.m`` computes the same sum over its lags);
- the chi-square statistics of Ljung (1999, ch. 16, residual analysis): whiteness
  ``N sum_{tau=1..M} r_ee(tau)^2 ~ chi2(M)`` per output (also Söderström & Stoica, *System
  Identification*, 1989, ch. 11), and independence
  ``N r^T P^-1 r ~ chi2(M + 1)`` per input-output pair, ``r = (r_eu(0), ..., r_eu(M))`` and
  ``P_ab = sum_{k=-M..M} r_ee(k) r_uu(k + a - b)``.

Correlations are biased (divided by ``N``) and taken without removing means, as MATLAB's
``covf``; with several experiments the lagged products are summed within each experiment (no
product straddles two records) and ``N`` is the total length. The inputs are the deviations
``u - u0``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.stats
from numpy.typing import ArrayLike, NDArray

from sysid import _lti
from sysid._frozen import lock_fields
from sysid.data import Experiment
from sysid.errors import DataError, DimensionError, OptionError

__all__ = [
    "fit",
    "nrmse",
    "rmse",
    "vaf",
    "compare",
    "CompareResult",
    "resid",
    "ResidResult",
    "CONFIDENCE_99",
]

#: two-sided 99 % quantile of the standard normal distribution, as MATLAB's resid (2.58)
CONFIDENCE_99 = 2.58


def _pair(y: ArrayLike, yhat: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    y = np.asarray(y, dtype=float)
    yhat = np.asarray(yhat, dtype=float)
    if y.ndim == 1:
        y = y[:, None]
    if yhat.ndim == 1:
        yhat = yhat[:, None]
    if y.ndim != 2 or y.shape != yhat.shape:
        raise DimensionError(f"y has shape {y.shape} but yhat has shape {yhat.shape}; pass equal (N, ny) arrays")
    if y.shape[0] < 2:
        raise DataError(f"fit figures need at least 2 samples, got {y.shape[0]}")
    if y.shape[1] > y.shape[0]:
        raise DimensionError(
            f"y has shape {y.shape}: more channels than samples; pass time-first (N, ny) arrays (transpose them)"
        )
    if not np.all(np.isfinite(y)):
        raise DataError("y has non-finite values; remove or interpolate them first")
    return y, yhat


def nrmse(y: ArrayLike, yhat: ArrayLike) -> NDArray[np.float64]:
    """``||y - yhat|| / ||y - mean(y)||`` per channel (MATLAB ``goodnessOfFit`` ``'NRMSE'``).

    Parameters
    ----------
    y, yhat : array_like, shape (N, ny) or (N,)
        Measured and model outputs, time-first.

    Returns
    -------
    ndarray, shape (ny,)
        ``inf`` where ``yhat`` is not finite (a diverging simulation).

    Raises
    ------
    DataError
        A constant measured channel (the normalisation is zero), or non-finite ``y``.
    """
    y, yhat = _pair(y, yhat)
    yc = y - _lti.colwise(np.mean, y)
    den = np.sqrt(np.einsum("ij,ij->j", yc, yc))
    if np.any(den == 0.0):
        j = int(np.argmin(den))
        raise DataError(f"output channel {j} is constant; its fit is undefined (the normaliser is zero)")
    with np.errstate(over="ignore", invalid="ignore"):
        e = y - yhat
        num = np.sqrt(np.einsum("ij,ij->j", e, e))
    return np.where(np.isfinite(num), num / den, np.inf)


def fit(y: ArrayLike, yhat: ArrayLike) -> NDArray[np.float64]:
    """MATLAB's fit ``100 (1 - ||y - yhat|| / ||y - mean(y)||)`` [%] per channel, shape (ny,)."""
    return 100.0 * (1.0 - nrmse(y, yhat))


def rmse(y: ArrayLike, yhat: ArrayLike) -> NDArray[np.float64]:
    """``sqrt(mean((y - yhat)^2))`` per channel [output units], shape (ny,)."""
    y, yhat = _pair(y, yhat)
    with np.errstate(over="ignore", invalid="ignore"):
        e = y - yhat
        r = np.sqrt(np.einsum("ij,ij->j", e, e) / y.shape[0])
    return np.where(np.isfinite(r), r, np.inf)


def vaf(y: ArrayLike, yhat: ArrayLike) -> NDArray[np.float64]:
    """Variance accounted for, ``100 (1 - var(y - yhat) / var(y))`` [%] per channel, shape (ny,)."""
    y, yhat = _pair(y, yhat)
    vy = y.var(axis=0)
    if np.any(vy == 0.0):
        raise DataError(f"output channel {int(np.argmin(vy))} is constant; its VAF is undefined")
    with np.errstate(over="ignore", invalid="ignore"):
        v = 100.0 * (1.0 - (y - yhat).var(axis=0) / vy)
    return np.where(np.isfinite(v), v, -np.inf)


# ---------------------------------------------------------------------------------------------
# models
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True)
class _Mats:
    A: NDArray[np.float64]
    B: NDArray[np.float64]
    C: NDArray[np.float64]
    D: NDArray[np.float64]
    K: NDArray[np.float64]
    x0: NDArray[np.float64]
    u0: NDArray[np.float64]
    y0: NDArray[np.float64]
    dt: float
    input_names: tuple[str, ...] | None
    output_names: tuple[str, ...] | None


def _mats(model: Any) -> _Mats:
    """Matrices of an IdentifiedModel, or of a control.StateSpace (no noise model, no offset)."""
    from sysid.models import IdentifiedModel

    if isinstance(model, IdentifiedModel):
        return _Mats(
            model.A,
            model.B,
            model.C,
            model.D,
            np.asarray(model.K),
            np.asarray(model.x0),
            np.asarray(model.u0),
            np.asarray(model.y0),
            model.dt,
            model.input_names,
            model.output_names,
        )
    if all(hasattr(model, k) for k in ("A", "B", "C", "D", "dt")):
        A = np.atleast_2d(np.asarray(model.A, dtype=float))
        D = np.atleast_2d(np.asarray(model.D, dtype=float))
        n = A.shape[0] if A.size else 0
        ny, nu = D.shape
        A = A.reshape(n, n)
        B = np.asarray(model.B, dtype=float).reshape(n, nu)
        C = np.asarray(model.C, dtype=float).reshape(ny, n)
        dt = model.dt
        dt = 0.0 if dt is None or dt is True else float(dt)
        return _Mats(A, B, C, D, np.zeros((n, ny)), np.zeros(n), np.zeros(nu), np.zeros(ny), dt, None, None)
    hint = "; pass its .model (the IdentifiedModel)" if hasattr(model, "model") else ""
    raise OptionError(
        f"model must be an IdentifiedModel or a control.StateSpace, got {type(model).__name__}{hint}"
    )


def _kstep(kstep: int | None) -> int | None:
    if kstep is None:
        return None
    if isinstance(kstep, float) and np.isinf(kstep):
        return None
    return _lti.check_int("kstep", kstep, 1)


@dataclass(frozen=True, slots=True, eq=False)
class CompareResult:
    """Model output against measured data, per experiment and channel.

    Attributes
    ----------
    yhat : tuple of ndarray, each (N_e, ny)
        Model outputs (raw units, operating point included).
    fit, nrmse, rmse : ndarray, shape (n_exp, ny)
        Per experiment and channel, on the evaluated samples (see ``skip``).
    x0 : ndarray, shape (n_exp, nx)
        Initial states used.
    pooled_fit, pooled_rmse : ndarray, shape (ny,)
        Over all experiments: ``100 (1 - sqrt(sum_e ||e_e||^2) / sqrt(sum_e ||y_e - mean(y_e)||^2))``
        and the RMSE of all evaluated samples.
    kstep : int or None
        ``None`` for simulation.
    skip : int
        Samples at the start of each record left out of the figures (0: none).
    output_names : tuple of str
    """

    yhat: tuple[NDArray[np.float64], ...]
    fit: NDArray[np.float64]
    nrmse: NDArray[np.float64]
    rmse: NDArray[np.float64]
    x0: NDArray[np.float64]
    pooled_fit: NDArray[np.float64]
    pooled_rmse: NDArray[np.float64]
    kstep: int | None
    skip: int
    output_names: tuple[str, ...]

    def __post_init__(self) -> None:
        lock_fields(self)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary (no time series)."""
        return {
            "kstep": self.kstep,
            "skip": self.skip,
            "outputs": list(self.output_names),
            "fit": self.fit.tolist(),
            "nrmse": self.nrmse.tolist(),
            "rmse": self.rmse.tolist(),
            "pooled_fit": dict(zip(self.output_names, self.pooled_fit.tolist(), strict=True)),
            "pooled_rmse": dict(zip(self.output_names, self.pooled_rmse.tolist(), strict=True)),
            "x0": self.x0.tolist(),
        }


def _x0_option(x0: Any, n: int) -> str | NDArray[np.float64]:
    if isinstance(x0, str):
        if x0 not in ("estimate", "zero", "model"):
            raise OptionError(f"x0={x0!r} must be 'estimate', 'zero', 'model' or an array of {n} values")
        return x0
    arr = np.asarray(x0, dtype=float).ravel()
    if arr.shape != (n,):
        raise DimensionError(f"x0 has {arr.size} values but the model has {n} states")
    if not np.all(np.isfinite(arr)):
        raise DataError("x0 has non-finite values; pass a finite initial state or x0='estimate'")
    return arr


def _initial_state(
    x0opt: str | NDArray[np.float64], m: _Mats, u: NDArray[np.float64], y: NDArray[np.float64], kstep: int | None
) -> NDArray[np.float64]:
    """The initial state chosen by the ``x0`` option for one record (deviation signals)."""
    if isinstance(x0opt, np.ndarray):
        return x0opt
    if x0opt == "zero":
        return np.zeros(m.A.shape[0])
    if x0opt == "model":
        return m.x0
    return _lti.estimate_x0(m.A, m.B, m.C, m.D, m.K, u, y, kstep)


def compare(
    model: Any,
    data: Experiment | Sequence[Experiment],
    *,
    kstep: int | None = None,
    x0: str | ArrayLike = "estimate",
    skip: int = 0,
) -> CompareResult:
    """Simulate (or predict ``kstep`` ahead) a model on raw data and score it, as MATLAB's ``compare``.

    Parameters
    ----------
    model : IdentifiedModel or control.StateSpace
        A StateSpace is taken with no noise model and no operating point.
    data : Experiment or sequence of Experiment
        Raw records with the model's channels (names checked for an IdentifiedModel) and ``dt``.
    kstep : int, optional
        Prediction horizon ``k >= 1`` (needs the model's ``K``); ``None`` (default) simulates.
    x0 : {"estimate", "zero", "model"} or array_like
        ``"estimate"`` (default): least squares over the whole record, as MATLAB, each output
        weighted by ``1 / std(y_i)`` (module docstring);
        ``"model"``: the model's stored ``x0``; ``"zero"``; or given values (nx,).
    skip : int
        Samples at the start of each record left out of the figures (the transient that
        benchmark protocols reserve "for initialisation"); the simulation and the initial-state
        estimate still use the whole record. Default 0.

    Returns
    -------
    CompareResult
    """
    m = _mats(model)
    ks = _kstep(kstep)
    init = _lti.check_int("skip", skip, 0)
    n = m.A.shape[0]
    x0opt = _x0_option(x0, n)
    us, ys, exps = _lti.as_records(data, m)
    yhats, fits, nrm, rms, x0s, ev_y, ev_yh = [], [], [], [], [], [], []
    for u, y in zip(us, ys, strict=True):
        N = u.shape[0]
        if N - init < 2:
            raise DataError(f"skip={init} leaves fewer than 2 of the {N} samples to evaluate")
        xs = _initial_state(x0opt, m, u, y, ks)
        yh = _lti.predict(m.A, m.B, m.C, m.D, m.K, u, y, ks, xs)
        yv, yhv = y[init:], yh[init:]
        fits.append(fit(yv, yhv))
        nrm.append(nrmse(yv, yhv))
        rms.append(rmse(yv, yhv))
        yhats.append(yh + m.y0)
        x0s.append(xs)
        ev_y.append(yv)
        ev_yh.append(yhv)
    names = m.output_names or tuple(exps[0].output_names)
    pooled = _lti.pooled_fit_rmse(ev_y, ev_yh)
    return CompareResult(
        yhat=tuple(yhats),
        fit=np.array(fits),
        nrmse=np.array(nrm),
        rmse=np.array(rms),
        x0=np.array(x0s).reshape(len(us), n),
        pooled_fit=pooled[0],
        pooled_rmse=pooled[1],
        kstep=ks,
        skip=init,
        output_names=tuple(names),
    )


# ---------------------------------------------------------------------------------------------
# residual analysis
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True, eq=False)
class ResidResult:
    """Residual tests of a model on data (see the module docstring for the definitions).

    Attributes
    ----------
    e : tuple of ndarray, each (N_e, ny)
        One-step prediction errors (simulation errors for a model with ``K = 0``).
    lags : ndarray, shape (2M+1,)
        ``-M .. M``.
    ree : ndarray, shape (2M+1, ny, ny)
        ``ree[k, i, j] = R_{e_i e_j}(lag) / sqrt(R_ii(0) R_jj(0))``, ``R_ij(tau) = E e_i(t+tau) e_j(t)``.
    reu : ndarray, shape (2M+1, ny, nu)
        Normalised cross-correlation of ``e_i(t + lag)`` and ``u_j(t)``.
    bound_ee : float
        ``2.58 / sqrt(N)``.
    bound_eu : ndarray, shape (ny, nu)
        ``2.58 sqrt(sum_k r_ee(k) r_uu(k)) / sqrt(N)``.
    whiteness_chi2, whiteness_p : ndarray, shape (ny,)
        Statistic (``M`` degrees of freedom) and p-value.
    independence_chi2, independence_p : ndarray, shape (ny, nu)
        Statistic and p-value over lags ``0 .. M``; ``independence_dof`` (ny, nu) the degrees of
        freedom (the numerical rank of ``P``, ``M + 1`` unless the input is too narrow-band).
    white : ndarray of bool, shape (ny,)
        ``whiteness_p >= 0.01``.
    independent : ndarray of bool, shape (ny, nu)
        ``independence_p >= 0.01``.
    N : int
    max_lag : int
    output_names, input_names : tuple of str
    """

    e: tuple[NDArray[np.float64], ...]
    lags: NDArray[np.int64]
    ree: NDArray[np.float64]
    reu: NDArray[np.float64]
    bound_ee: float
    bound_eu: NDArray[np.float64]
    whiteness_chi2: NDArray[np.float64]
    whiteness_p: NDArray[np.float64]
    independence_chi2: NDArray[np.float64]
    independence_p: NDArray[np.float64]
    independence_dof: NDArray[np.int64]
    white: NDArray[np.bool_]
    independent: NDArray[np.bool_]
    N: int
    max_lag: int
    output_names: tuple[str, ...]
    input_names: tuple[str, ...]

    def __post_init__(self) -> None:
        lock_fields(self)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary (correlations included, residuals not)."""
        M = self.max_lag
        auto = {
            o: {
                "r": self.ree[:, i, i].tolist(),
                "bound": self.bound_ee,
                "outside": int(np.sum(np.abs(self.ree[M + 1 :, i, i]) > self.bound_ee)),
                "chi2": float(self.whiteness_chi2[i]),
                "dof": M,
                "p": float(self.whiteness_p[i]),
                "white": bool(self.white[i]),
            }
            for i, o in enumerate(self.output_names)
        }
        cross = {
            f"{o}~{u}": {
                "r": self.reu[:, i, j].tolist(),
                "bound": float(self.bound_eu[i, j]),
                "outside": int(np.sum(np.abs(self.reu[:, i, j]) > self.bound_eu[i, j])),
                "chi2": float(self.independence_chi2[i, j]),
                "dof": int(self.independence_dof[i, j]),
                "p": float(self.independence_p[i, j]),
                "independent": bool(self.independent[i, j]),
            }
            for i, o in enumerate(self.output_names)
            for j, u in enumerate(self.input_names)
        }
        return {
            "N": self.N,
            "max_lag": M,
            "lags": self.lags.tolist(),
            "autocorrelation": auto,
            "cross_correlation": cross,
        }


def _xcov(a: Sequence[NDArray[np.float64]], b: Sequence[NDArray[np.float64]], L: int) -> NDArray[np.float64]:
    """``R[k, i, j] = 1/N sum_t a_i(t + lag_k) b_j(t)`` for lags ``-L..L``, summed per experiment."""
    N = sum(x.shape[0] for x in a)
    R = np.zeros((2 * L + 1, a[0].shape[1], b[0].shape[1]))
    for x, z in zip(a, b, strict=True):
        n = x.shape[0]
        for k, lag in enumerate(range(-L, L + 1)):
            if abs(lag) >= n:
                continue
            if lag >= 0:
                R[k] += x[lag:].T @ z[: n - lag]
            else:
                R[k] += x[: n + lag].T @ z[-lag:]
    return R / N


def resid(
    model: Any,
    data: Experiment | Sequence[Experiment],
    *,
    max_lag: int = 25,
    x0: str | ArrayLike = "estimate",
) -> ResidResult:
    """Residual analysis of a model on raw data, as MATLAB's ``resid``.

    Parameters
    ----------
    model : IdentifiedModel or control.StateSpace
    data : Experiment or sequence of Experiment
    max_lag : int
        ``M``: correlations for lags ``-M .. M`` (default 25).
    x0 : {"estimate", "zero", "model"} or array_like
        Initial state of the predictor (default: least squares over each record).

    Returns
    -------
    ResidResult
    """
    M = _lti.check_int("max_lag", max_lag, 1)
    m = _mats(model)
    n = m.A.shape[0]
    x0opt = _x0_option(x0, n)
    us, ys, exps = _lti.as_records(data, m)
    N = sum(u.shape[0] for u in us)
    if N <= 2 * M + 1:
        raise DataError(f"residual analysis for max_lag={M} needs more than {2 * M + 1} samples, got {N}")
    const = _lti.constant_channels(us)
    if const:
        names_in = m.input_names or tuple(exps[0].input_names)
        raise DataError(
            f"input {names_in[const[0]]!r} is constant over the record; the residual-input correlation test needs "
            "an input that varies (use an estimation or validation record)"
        )
    es = []
    for u, y in zip(us, ys, strict=True):
        xs = _initial_state(x0opt, m, u, y, 1)
        e = y - _lti.predict(m.A, m.B, m.C, m.D, m.K, u, y, 1, xs)
        if not np.all(np.isfinite(e)):
            raise DataError("the model's prediction errors are not finite (an unstable predictor); check the model")
        es.append(e)
    ny, nu = es[0].shape[1], us[0].shape[1]
    Ree = _xcov(es, es, M)
    Reu = _xcov(es, us, M)
    Ruu = _xcov(us, us, 2 * M)
    e0 = np.diag(Ree[M]).copy()
    u0 = np.diag(Ruu[2 * M]).copy()
    if np.any(e0 == 0.0):
        raise DataError("a residual channel is identically zero; nothing to test")
    ree = Ree / np.sqrt(np.outer(e0, e0))[None]
    reu = Reu / np.sqrt(np.outer(e0, u0))[None]
    ruu_diag = np.stack([Ruu[:, j, j] / u0[j] for j in range(nu)], axis=1)  # (4M+1, nu), lags -2M..2M
    lags = np.arange(-M, M + 1)
    bound_ee = CONFIDENCE_99 / np.sqrt(N)
    bound_eu = np.zeros((ny, nu))
    chi_w = np.zeros(ny)
    chi_i = np.zeros((ny, nu))
    dof_i = np.zeros((ny, nu), dtype=np.int64)
    for i in range(ny):
        r_e = ree[:, i, i]  # lags -M..M
        chi_w[i] = N * float(np.sum(r_e[M + 1 :] ** 2))  # lags 1..M
        for j in range(nu):
            r_u = ruu_diag[M : 3 * M + 1, j]  # lags -M..M
            bound_eu[i, j] = CONFIDENCE_99 * np.sqrt(max(float(r_e @ r_u), 0.0)) / np.sqrt(N)
            # P_ab = sum_k r_ee(k) r_uu(k + a - b), a, b in 0..M
            P = np.empty((M + 1, M + 1))
            for a in range(M + 1):
                for b in range(M + 1):
                    P[a, b] = r_e @ ruu_diag[M + a - b : 3 * M + 1 + a - b, j]
            r = reu[M:, i, j]
            w, V = np.linalg.eigh(0.5 * (P + P.T))
            keep = w > 1e-10 * max(w.max(), np.finfo(float).tiny)
            z = V[:, keep].T @ r
            chi_i[i, j] = N * float(np.sum(z**2 / w[keep]))
            dof_i[i, j] = int(keep.sum())
    p_w = scipy.stats.chi2.sf(chi_w, M)
    p_i = scipy.stats.chi2.sf(chi_i, np.maximum(dof_i, 1))
    in_names = m.input_names or tuple(exps[0].input_names)
    out_names = m.output_names or tuple(exps[0].output_names)
    return ResidResult(
        e=tuple(es),
        lags=lags,
        ree=ree,
        reu=reu,
        bound_ee=float(bound_ee),
        bound_eu=bound_eu,
        whiteness_chi2=chi_w,
        whiteness_p=p_w,
        independence_chi2=chi_i,
        independence_p=p_i,
        independence_dof=dof_i,
        white=p_w >= 0.01,
        independent=p_i >= 0.01,
        N=int(N),
        max_lag=M,
        output_names=tuple(out_names),
        input_names=tuple(in_names),
    )
