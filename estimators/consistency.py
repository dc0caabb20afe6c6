"""Consistency tests of state estimators: NEES, NIS, innovation whiteness, chi-square bands.

A filter is *consistent* when its errors agree with the covariances it reports (Bar-Shalom, Li &
Kirubarajan, *Estimation with Applications to Tracking and Navigation*, Wiley 2001, sec. 5.4):

- the normalised estimation error squared (NEES) ``eps_k = (x_k - xhat_k)^T P_k^-1 (x_k - xhat_k)``
  is chi-square with ``nx`` degrees of freedom, where the truth ``x_k`` is known (simulation);
- the normalised innovation squared (NIS) ``nu_k^T S_k^-1 nu_k`` is chi-square with ``ny`` degrees
  of freedom, on any data;
- the innovations are white (zero autocorrelation at every non-zero lag).

Two acceptance regions are reported for a statistic with ``n`` degrees of freedom, both two-sided
at ``level`` (95 % by default):

- the *per-sample* band ``[chi2_n((1 - level)/2), chi2_n((1 + level)/2)]``, with the fraction of
  samples inside it (about ``level`` for a consistent filter);
- the *time-averaged* band: ``N * mean(eps)`` is chi-square with ``N n`` degrees of freedom when
  the ``N`` terms are independent (BLK 2001 sec. 5.4.2, the single-run time-average test), so the
  mean must lie in ``[chi2_{Nn}((1 - level)/2) / N, chi2_{Nn}((1 + level)/2) / N]``. Innovations
  of a consistent filter are independent, so the NIS band is exact. Successive estimation errors
  are correlated, so for NEES ``N`` is replaced by the effective number of independent samples
  ``N / tau``, with ``tau`` the integrated autocorrelation time of the NEES sequence
  (:func:`autocorrelation_time`): the band then has the variance of a correlated mean, where the
  plain one would be too narrow by ``sqrt(tau)`` and reject consistent filters.

A filter whose time-averaged NIS (or NEES) is far outside its band -- outside the band at
:data:`WARN_LEVEL` -- is reported with a :class:`~sysid.errors.ConsistencyWarning`
(:func:`warn_if_inconsistent`).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.stats
from numpy.typing import ArrayLike, NDArray

from sysid.errors import DataError, DimensionError, OptionError

__all__ = [
    "WARN_LEVEL",
    "chi2_band",
    "autocorrelation_time",
    "nees",
    "nis",
    "ConsistencyTest",
    "nees_test",
    "nis_test",
    "from_statistic",
    "WhitenessTest",
    "whiteness_test",
    "warn_if_inconsistent",
]

#: two-sided level of the time-averaged band outside of which a filter is called inconsistent and
#: a :class:`~sysid.errors.ConsistencyWarning` is raised ("far outside": a 1-in-1000 event for a
#: consistent filter, so a warning is almost never a false alarm)
WARN_LEVEL = 0.999

Array = NDArray[np.float64]


def _level(level: float) -> float:
    if not (isinstance(level, int | float) and 0.0 < float(level) < 1.0):
        raise OptionError(f"level={level!r} must be a probability in (0, 1), e.g. 0.95")
    return float(level)


def chi2_band(dof: int, *, level: float = 0.95, n_samples: int = 1) -> tuple[float, float]:
    """Two-sided acceptance interval of a chi-square statistic, or of the mean of several.

    Parameters
    ----------
    dof : int
        Degrees of freedom of one statistic (``nx`` for NEES, ``ny`` for NIS), >= 1.
    level : float
        Probability mass inside the interval (two-sided: ``(1 - level)/2`` in each tail).
    n_samples : int
        Number ``N`` of independent statistics averaged; 1 gives the per-sample band.

    Returns
    -------
    (float, float)
        ``(lo, hi)`` for the mean: ``chi2_{N dof}`` quantiles divided by ``N`` (BLK 2001 sec. 5.4.2).
    """
    if not (isinstance(dof, int | np.integer) and dof >= 1):
        raise OptionError(f"dof={dof!r} must be a positive integer")
    if not (isinstance(n_samples, int | np.integer) and n_samples >= 1):
        raise OptionError(f"n_samples={n_samples!r} must be a positive integer")
    tail = (1.0 - _level(level)) / 2.0
    k = int(dof) * int(n_samples)
    lo = scipy.stats.chi2.ppf(tail, k) / n_samples
    hi = scipy.stats.chi2.isf(tail, k) / n_samples
    return float(lo), float(hi)


def _band(dof: int, level: float, n_eff: float) -> tuple[float, float]:
    """Band of the mean of ``n_eff`` (possibly non-integer) independent chi2_dof statistics."""
    tail = (1.0 - level) / 2.0
    k = dof * n_eff
    return float(scipy.stats.chi2.ppf(tail, k) / n_eff), float(scipy.stats.chi2.isf(tail, k) / n_eff)


def autocorrelation_time(x: ArrayLike) -> float:
    """Integrated autocorrelation time ``tau = 1 + 2 sum_{k>=1} rho_k`` of a stationary sequence.

    Geyer's initial positive sequence estimator (Geyer, "Practical Markov chain Monte Carlo",
    Statistical Science 7(4), 1992, sec. 3.3): the sums ``rho_{2m} + rho_{2m+1}`` are added while
    they are positive. ``N / tau`` is the number of independent samples with the same variance of
    the mean. At least 1.

    Parameters
    ----------
    x : array_like, shape (N,)
    """
    a = np.asarray(x, dtype=np.float64).ravel()
    N = a.size
    d = a - a.mean()
    if N < 4 or not np.any(d != 0):
        return 1.0
    f = np.fft.rfft(d, 2 * N)
    acov = np.fft.irfft(f * np.conj(f), 2 * N)[:N]
    rho = acov / acov[0]
    tau = -1.0
    for m in range(N // 2):
        g = rho[2 * m] + rho[2 * m + 1]
        if g <= 0:
            break
        tau += 2.0 * g
    return max(1.0, float(tau))


def _stack(name: str, a: ArrayLike, n: int | None = None) -> Array:
    arr = np.asarray(a, dtype=np.float64)
    if arr.ndim == 1:
        arr = arr[:, None]
    if arr.ndim != 2:
        raise DimensionError(f"{name} has shape {arr.shape} but should be (N, n)")
    if n is not None and arr.shape[1] != n:
        raise DimensionError(f"{name} has shape {arr.shape} but should be (N, {n})")
    if not np.all(np.isfinite(arr)):
        raise DataError(f"{name} has non-finite entries; a diverged filter cannot be tested, check its model")
    return arr


def _covariances(name: str, P: ArrayLike, N: int, n: int) -> Array:
    """``(N, n, n)`` (a stack) or ``(n, n)`` (one for all samples), checked."""
    arr = np.asarray(P, dtype=np.float64)
    if arr.shape == (n, n):
        arr = arr[None]
    elif arr.shape == (N, n, n) and N > 1 and arr.strides[0] == 0:
        arr = arr[:1]  # a broadcast view of one matrix (the steady-state filter's): factorise it once
    elif arr.shape != (N, n, n):
        raise DimensionError(f"{name} has shape {arr.shape} but should be ({N}, {n}, {n}) or ({n}, {n})")
    if not np.all(np.isfinite(arr)):
        raise DataError(f"{name} has non-finite entries; a diverged filter cannot be tested, check its model")
    return arr


def _quadratic_forms(name: str, r: Array, P: Array) -> Array:
    """``r_k^T P_k^-1 r_k`` for every k, through a Cholesky factorisation of each ``P_k``.

    ``P`` is ``(M, n, n)`` with ``M`` equal to ``N`` or 1 (one matrix for every sample).
    """
    try:
        L = np.linalg.cholesky(P)
    except np.linalg.LinAlgError:
        lam = np.linalg.eigvalsh(P)[:, 0]
        k = int(np.argmax(lam <= 0.0)) if np.any(lam <= 0.0) else int(np.argmin(lam))
        raise DataError(
            f"{name} at sample {k} is not positive definite (smallest eigenvalue {lam[k]:.3g}); "
            "a normalised error needs an invertible covariance"
        ) from None
    # solve L w = r; the statistic is |w|^2
    if L.shape[0] == 1:
        w = np.linalg.solve(L[0], r.T).T
    else:
        w = np.linalg.solve(L, r[:, :, None])[:, :, 0]
    return np.einsum("ij,ij->i", w, w)


def nees(x_true: ArrayLike, x_est: ArrayLike, P: ArrayLike) -> Array:
    """Normalised estimation error squared per sample.

    ``eps_k = (x_k - xhat_k)^T P_k^-1 (x_k - xhat_k)`` (BLK 2001 sec. 5.4.2).

    Parameters
    ----------
    x_true, x_est : array_like, shape (N, nx)
        True and estimated states.
    P : array_like, shape (N, nx, nx) or (nx, nx)
        Error covariance the estimator reports (positive definite).

    Returns
    -------
    ndarray, shape (N,)
    """
    xe = _stack("x_est", x_est)
    xt = _stack("x_true", x_true, xe.shape[1])
    if xt.shape[0] != xe.shape[0]:
        raise DimensionError(f"x_true has {xt.shape[0]} samples but x_est has {xe.shape[0]}")
    Pc = _covariances("P", P, xe.shape[0], xe.shape[1])
    return _quadratic_forms("P", xt - xe, Pc)


def nis(innovations: ArrayLike, S: ArrayLike) -> Array:
    """Normalised innovation squared per sample, ``nu_k^T S_k^-1 nu_k`` (BLK 2001 sec. 5.4.2).

    Parameters
    ----------
    innovations : array_like, shape (N, ny)
    S : array_like, shape (N, ny, ny) or (ny, ny)
        Innovation covariances (positive definite).

    Returns
    -------
    ndarray, shape (N,)
    """
    e = _stack("innovations", innovations)
    Sc = _covariances("S", S, e.shape[0], e.shape[1])
    return _quadratic_forms("S", e, Sc)


@dataclass(frozen=True, slots=True, eq=False)
class ConsistencyTest:
    """A chi-square consistency test of one normalised statistic (NEES or NIS).

    Attributes
    ----------
    name : str
        ``"NEES"`` or ``"NIS"``.
    statistic : ndarray, shape (N,)
        The per-sample statistic.
    dof : int
        Degrees of freedom of one sample.
    level : float
        Two-sided level of both bands.
    mean : float
        Time average of the statistic.
    band : (float, float)
        Acceptance band of the time average.
    effective_samples : float
        Number of independent samples the band is computed for: ``N`` for NIS, ``N / tau`` for
        NEES (module docstring).
    sample_band : (float, float)
        Per-sample acceptance band.
    fraction_inside : float
        Fraction of samples inside ``sample_band`` (about ``level`` when consistent).
    passed : bool
        ``mean`` inside ``band``.
    """

    name: str
    statistic: Array
    dof: int
    level: float
    mean: float
    band: tuple[float, float]
    effective_samples: float
    sample_band: tuple[float, float]
    fraction_inside: float
    passed: bool

    @property
    def N(self) -> int:
        """Number of samples."""
        return int(self.statistic.shape[0])

    def summary(self) -> dict[str, Any]:
        """JSON-ready figures (without the per-sample statistic)."""
        return {
            "name": self.name,
            "dof": self.dof,
            "N": self.N,
            "level": self.level,
            "mean": self.mean,
            "band": list(self.band),
            "effective_samples": self.effective_samples,
            "sample_band": list(self.sample_band),
            "fraction_inside": self.fraction_inside,
            "passed": self.passed,
        }


def _test(name: str, stat: Array, dof: int, level: float, *, correlated: bool) -> ConsistencyTest:
    stat = np.array(stat, dtype=np.float64)
    stat.setflags(write=False)
    N = stat.shape[0]
    if N == 0:
        raise DataError(f"no samples to test {name} on")
    n_eff = N / autocorrelation_time(stat) if correlated else float(N)
    band = _band(int(dof), level, n_eff)
    sample_band = chi2_band(dof, level=level)
    mean = float(stat.mean())
    inside = float(np.mean((stat >= sample_band[0]) & (stat <= sample_band[1])))
    return ConsistencyTest(
        name=name,
        statistic=stat,
        dof=int(dof),
        level=level,
        mean=mean,
        band=band,
        effective_samples=n_eff,
        sample_band=sample_band,
        fraction_inside=inside,
        passed=bool(band[0] <= mean <= band[1]),
    )


def nees_test(x_true: ArrayLike, x_est: ArrayLike, P: ArrayLike, *, level: float = 0.95) -> ConsistencyTest:
    """NEES with its chi-square bands (see :func:`nees` for shapes; the time-averaged band uses the
    effective number of samples, module docstring)."""
    lv = _level(level)
    stat = nees(x_true, x_est, P)
    return _test("NEES", stat, np.asarray(x_est).reshape(stat.shape[0], -1).shape[1], lv, correlated=True)


def nis_test(innovations: ArrayLike, S: ArrayLike, *, level: float = 0.95) -> ConsistencyTest:
    """NIS with its chi-square bands (see :func:`nis` for shapes)."""
    lv = _level(level)
    stat = nis(innovations, S)
    return _test(
        "NIS", stat, np.asarray(innovations).reshape(stat.shape[0], -1).shape[1], lv, correlated=False
    )


def from_statistic(
    name: str, statistic: ArrayLike, dof: int, *, level: float = 0.95, correlated: bool = False
) -> ConsistencyTest:
    """A :class:`ConsistencyTest` of an already computed per-sample statistic (used by the filters).

    ``correlated=True`` computes the time-averaged band for the effective number of samples.
    """
    s = np.asarray(statistic, dtype=np.float64)
    if s.ndim != 1:
        raise DimensionError(f"the {name} statistic has shape {s.shape} but should be (N,)")
    return _test(name, s, dof, _level(level), correlated=correlated)


def warn_if_inconsistent(
    test: ConsistencyTest, *, what: str = "the filter", level: float = WARN_LEVEL
) -> bool:
    """Raise a :class:`~sysid.errors.ConsistencyWarning` when the time average is far outside its band.

    "Far" means outside the time-averaged band at ``level`` (default :data:`WARN_LEVEL`).

    Returns
    -------
    bool
        True when a warning was raised.
    """
    from sysid.errors import ConsistencyWarning

    lo, hi = _band(test.dof, _level(level), test.effective_samples)
    if lo <= test.mean <= hi:
        return False
    ratio = test.mean / test.dof
    if ratio > 1:
        hint = (
            f"the errors are {math.sqrt(ratio):.3g}x larger than the covariance says: the filter is "
            "overconfident or diverging; increase Q (model error) or R, or fix the model"
        )
    else:
        hint = (
            f"the errors are {math.sqrt(ratio):.3g}x the size the covariance says: the filter is "
            "pessimistic; decrease Q or R"
        )
    indep = (
        "" if abs(test.effective_samples - test.N) < 0.5 else f" ({test.effective_samples:.4g} independent)"
    )
    warnings.warn(
        f"{what}: time-averaged {test.name} {test.mean:.4g} is outside its {100 * level:g} % band "
        f"[{lo:.4g}, {hi:.4g}] ({test.dof} degrees of freedom, {test.N} samples"
        f"{indep}, {100 * test.fraction_inside:.3g} % of samples inside the {100 * test.level:g} % "
        f"per-sample band); {hint}",
        ConsistencyWarning,
        stacklevel=3,
    )
    return True


@dataclass(frozen=True, slots=True, eq=False)
class WhitenessTest:
    """Autocorrelation test of (normalised) innovations.

    Attributes
    ----------
    lags : ndarray of int, shape (L,)
        ``1 .. L``.
    acf : ndarray, shape (L, ny)
        Normalised autocorrelation of each channel at each lag.
    bound : float
        ``z_{(1 + level)/2} / sqrt(N)``: the two-sided band of one autocorrelation under whiteness
        (BLK 2001 sec. 5.4.2: the normalised autocorrelation is approximately ``N(0, 1/N)``).
    fraction_outside : ndarray, shape (ny,)
        Fraction of lags whose autocorrelation is outside ``[-bound, bound]`` (about
        ``1 - level`` for white innovations).
    ljung_box : ndarray, shape (ny,)
        Portmanteau statistic ``Q = N (N + 2) sum_j acf_j^2 / (N - j)``, chi-square with ``L``
        degrees of freedom under whiteness (Ljung & Box, Biometrika 65, 1978, eq. 2.1).
    p_value : ndarray, shape (ny,)
        ``P(chi2_L > Q)`` per channel.
    level : float
    whitened : bool
        Whether the innovations were normalised by ``S_k^{-1/2}`` first.
    passed : bool
        Every channel's p-value at least ``(1 - level) / ny`` (a Bonferroni correction over
        the channels).
    """

    lags: NDArray[np.int64]
    acf: Array
    bound: float
    fraction_outside: Array
    ljung_box: Array
    p_value: Array
    level: float
    whitened: bool
    passed: bool

    def summary(self) -> dict[str, Any]:
        """JSON-ready figures."""
        return {
            "lags": int(self.lags.size),
            "bound": self.bound,
            "fraction_outside": self.fraction_outside.tolist(),
            "ljung_box": self.ljung_box.tolist(),
            "p_value": self.p_value.tolist(),
            "level": self.level,
            "whitened": self.whitened,
            "passed": self.passed,
        }


def whiteness_test(
    innovations: ArrayLike,
    S: ArrayLike | None = None,
    *,
    lags: int | None = None,
    level: float = 0.95,
) -> WhitenessTest:
    """Test innovations for whiteness.

    With ``S`` the innovations are first normalised, ``w_k = L_k^-1 nu_k`` with ``S_k = L_k L_k^T``,
    so that under the hypothesis every channel is a zero-mean, unit-variance white sequence
    independent of the others. The autocorrelation of channel ``i`` at lag ``j`` is the sample
    autocorrelation of Box and Jenkins, normalised by the whole record's power (the mean is not
    removed: the hypothesis includes a zero mean, so a biased filter fails the test):

    ``rho_i(j) = sum_{k=0}^{N-1-j} w_i(k) w_i(k+j) / sum_{k=0}^{N-1} w_i(k)^2``

    It has variance ``(N - j) / N^2`` under the hypothesis, which the Ljung-Box statistic
    ``Q = N (N + 2) sum_{j=1}^{L} rho(j)^2 / (N - j) ~ chi2(L)`` corrects for (Ljung & Box,
    Biometrika 65(2), 1978, eq. 2.1). Normalising each lag by its own overlapping samples, the
    time-average autocorrelation of BLK 2001 sec. 5.4.2, has variance ``1 / (N - j)`` instead; fed
    to the same ``Q`` it counts the small-sample correction twice, and rejected white noise at a
    nominal 5 % in 20 % of records of 50 samples.

    Parameters
    ----------
    innovations : array_like, shape (N, ny)
    S : array_like, shape (N, ny, ny) or (ny, ny), optional
    lags : int, optional
        Largest lag ``L`` (default ``min(25, N // 4)``), ``1 <= L < N``.
    level : float
        Two-sided level of the per-lag bound and the portmanteau test.

    Returns
    -------
    WhitenessTest
    """
    lv = _level(level)
    e = _stack("innovations", innovations)
    N, ny = e.shape
    if N < 8:
        hint = f"; innovations of shape {e.shape} look channel-first, transpose them" if ny >= 8 else ""
        raise DataError(f"a whiteness test needs at least 8 samples, got {N}{hint}")
    L = min(25, N // 4) if lags is None else lags
    if not (isinstance(L, int | np.integer) and 1 <= L < N):
        raise OptionError(f"lags={lags!r} must be an integer in [1, {N - 1}]")
    L = int(L)
    if S is not None:
        Sc = _covariances("S", S, N, ny)
        try:
            C = np.linalg.cholesky(Sc)
        except np.linalg.LinAlgError:
            raise DataError(
                "S is not positive definite at every sample; cannot normalise the innovations"
            ) from None
        w = np.linalg.solve(C[0], e.T).T if C.shape[0] == 1 else np.linalg.solve(C, e[:, :, None])[:, :, 0]
    else:
        w = e
    acf = np.empty((L, ny))
    power = np.sum(w * w, axis=0)
    for j in range(1, L + 1):
        with np.errstate(invalid="ignore", divide="ignore"):
            acf[j - 1] = np.where(power > 0, np.sum(w[:-j] * w[j:], axis=0) / power, 0.0)
    z = float(scipy.stats.norm.isf((1.0 - lv) / 2.0))
    bound = z / math.sqrt(N)
    outside = np.mean(np.abs(acf) > bound, axis=0)
    jj = np.arange(1, L + 1)
    # Ljung & Box (1978) eq. (2.1): Q = N (N + 2) sum_{j=1}^{L} r_j^2 / (N - j) ~ chi2(L)
    q = N * (N + 2.0) * np.sum(acf**2 / (N - jj)[:, None], axis=0)
    p = scipy.stats.chi2.sf(q, L)
    for arr in (acf, outside, q, p):
        arr.setflags(write=False)
    lags_arr = jj.astype(np.int64)
    lags_arr.setflags(write=False)
    return WhitenessTest(
        lags=lags_arr,
        acf=acf,
        bound=bound,
        fraction_outside=outside,
        ljung_box=q,
        p_value=p,
        level=lv,
        whitened=S is not None,
        passed=bool(np.all(p >= (1.0 - lv) / ny)),
    )
