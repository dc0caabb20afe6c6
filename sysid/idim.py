"""Physical parameters from dynamic data: inverse-dynamics identification by least squares (IDIM-LS).

Model of a single axis driven by a force (or torque) ``tau``, with position ``q``::

    tau = M qdd + Fv qd + Fc sign(qd) + offset                                   (symmetric)
    tau = M qdd + [qd>0](Fv_pos qd + Fc_pos) + [qd<0](Fv_neg qd - Fc_neg)          (asymmetric)

(Janot, Gautier & Brunot, "Data set and reference models of EMPS", Workshop on Nonlinear System
Identification Benchmarks, 2019, eqs. 3-5; the asymmetric levels are magnitudes.)

The processing follows the EMPS reference script ``Main_EMPS.m`` step by step, and reproduces its
published estimates to the printed digits:

1. ``q`` is low-pass filtered by a Butterworth filter (order 4, 100 Hz at 1 kHz) run forward and
   backward (:func:`filtfilt_matlab`);
2. velocity and acceleration are central differences of the filtered position (:func:`diffcent`,
   one-sided at the two ends);
3. the first ``border = 49`` samples are dropped from every signal (``n_border = 50`` there is the
   first sample kept, 1-based), which removes the start-up transients of the filter and the
   differences; the end is kept;
4. every column of the observation matrix ``X = [qdd, qd, sign(qd), 1]`` and the force are
   decimated by 10 (:func:`decimate_matlab`: a Chebyshev-I anti-alias filter run forward and
   backward, then every 10th sample);
5. ``theta = X \\ tau`` by ordinary least squares; the relative error is ``100 ||tau - X theta|| / ||tau||``.

Standard deviations: ``sigma^2 (X^T X)^-1`` with ``sigma^2 = ||r||^2 / (N - p)`` (``std_method=
"residual"``, the unbiased estimate), or with ``sigma`` = MATLAB's ``std(r)`` (``sum((r - mean r)^2) /
(N - 1)``), which is what ``Main_EMPS.m`` uses (``std_method="matlab"``) and what its published
standard deviations need: the two differ by ``sqrt((N-1)/(N-p))``, 0.06 % for EMPS (Fv: 1.1460 vs 1.1467).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
import scipy.signal
from numpy.typing import ArrayLike, NDArray

from sysid.curves.friction import AsymmetricCoulombViscous, CoulombViscous
from sysid.curves.result import CurveFit, build_fit, covariance_from_jacobian
from sysid.data import _freeze
from sysid.errors import DataError, IdentificationError, OptionError

__all__ = [
    "filtfilt_matlab",
    "decimation_filter",
    "decimate_matlab",
    "diffcent",
    "IDIMData",
    "idim_regressors",
    "IDIMResult",
    "idim_ls",
    "IDIMValidation",
    "idim_validate",
    "IDIM_PARAMS",
]

IDIMModel = Literal["symmetric", "asymmetric"]
StdMethod = Literal["residual", "matlab"]

IDIM_PARAMS: dict[str, tuple[str, ...]] = {
    "symmetric": ("M", "Fv", "Fc", "offset"),
    "asymmetric": ("M", "Fv_pos", "Fc_pos", "Fv_neg", "Fc_neg"),
}
#: MATLAB decimate's IIR anti-alias filter: order 8, 0.05 dB pass-band ripple, edge 0.8/r of Nyquist
DECIMATE_ORDER, DECIMATE_RIPPLE_DB, DECIMATE_EDGE = 8, 0.05, 0.8


# --------------------------------------------------------------------------------------------------
# MATLAB-compatible signal processing
# --------------------------------------------------------------------------------------------------
def filtfilt_matlab(b: ArrayLike, a: ArrayLike, x: ArrayLike) -> NDArray[np.float64]:
    """Zero-phase forward-backward IIR filtering exactly as MATLAB's ``filtfilt(b, a, x)``.

    MATLAB (Signal Processing Toolbox, ``filtfilt.m``) extends ``x`` at both ends by an odd
    reflection of ``nfact = 3 (nfilt - 1)`` samples (``nfilt = max(len(a), len(b))``), starts each
    pass from the steady-state filter state for a step (``zi`` solving ``(I - A) zi = B``, Gustafsson,
    IEEE Trans. SP 44, 1996) scaled by the first sample of the pass, and drops the extension. This
    is :func:`scipy.signal.filtfilt` with ``padtype="odd"`` and ``padlen = 3 (nfilt - 1)``; scipy's
    default ``padlen = 3 nfilt`` changes the EMPS estimates in the fourth digit.

    Parameters
    ----------
    b, a : array_like
        Filter numerator and denominator.
    x : array_like, shape (N,)
        Signal, ``N > 3 (nfilt - 1)``.
    """
    b = np.atleast_1d(np.asarray(b, dtype=np.float64))
    a = np.atleast_1d(np.asarray(a, dtype=np.float64))
    x = np.asarray(x, dtype=np.float64)
    nfact = 3 * (max(a.size, b.size) - 1)
    if x.ndim != 1 or x.size <= nfact:
        raise DataError(
            f"filtfilt needs a 1-D signal longer than {nfact} samples (3 x filter order), got shape {x.shape}"
        )
    return scipy.signal.filtfilt(b, a, x, padtype="odd", padlen=nfact)


def decimation_filter(r: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """MATLAB ``decimate``'s default anti-alias filter for factor ``r``: ``cheby1(8, 0.05, 0.8/r)``.

    As in MATLAB, the order is lowered while the designed filter misses its 0.05 dB ripple at the
    band edge by more than 1e-6 dB (numerically bad designs at large ``r``).
    """
    order = DECIMATE_ORDER
    edge = DECIMATE_EDGE / r
    while order > 0:
        b, a = scipy.signal.cheby1(order, DECIMATE_RIPPLE_DB, edge)
        _, h = scipy.signal.freqz(b, a, worN=[math.pi * edge])
        if np.any(b != 0) and abs(20.0 * math.log10(abs(h[0])) + DECIMATE_RIPPLE_DB) <= 1e-6:
            return b, a
        order -= 1
    raise OptionError(f"decimation factor {r} is too large for one stage; decimate in several stages")


def decimate_matlab(x: ArrayLike, r: int) -> NDArray[np.float64]:
    """MATLAB's ``decimate(x, r)`` (IIR default): anti-alias filter both ways, then every ``r``-th sample.

    MATLAB keeps the samples ``nbeg:r:nd`` (1-based) with ``nout = ceil(nd/r)`` and
    ``nbeg = r - (r nout - nd)``, so that the *last* sample is always kept; ``x[::r]``
    (scipy.signal.decimate) keeps the first one instead and differs unless ``r`` divides ``nd - 1``.

    Parameters
    ----------
    x : array_like, shape (N,)
        Signal.
    r : int
        Decimation factor, >= 1 (1 returns a copy).

    Returns
    -------
    ndarray, shape (ceil(N / r),)
    """
    if isinstance(r, bool) or not isinstance(r, int | np.integer) or r < 1:
        raise OptionError(f"decimation factor {r!r} must be a positive integer")
    x = np.asarray(x, dtype=np.float64)
    if r == 1:
        return x.copy()
    b, a = decimation_filter(int(r))
    y = filtfilt_matlab(b, a, x)
    nd = x.size
    nout = -(-nd // r)
    nbeg = r - (r * nout - nd)  # 1-based index of the first kept sample
    return y[nbeg - 1 :: r]


def diffcent(x: ArrayLike, dt: float) -> NDArray[np.float64]:
    """Central differences ``(x[k+1] - x[k-1]) / (2 dt)``, one-sided at both ends (Gautier's ``diffcent.m``).

    Parameters
    ----------
    x : array_like, shape (N,), N >= 2
    dt : float
        Sample time [s].
    """
    x = np.asarray(x, dtype=np.float64)
    if x.ndim != 1 or x.size < 2:
        raise DataError(f"diffcent needs a 1-D signal of at least 2 samples, got shape {x.shape}")
    if not (isinstance(dt, int | float) and math.isfinite(dt) and dt > 0):
        raise DataError(f"dt={dt!r} must be a positive sample time in seconds")
    return np.concatenate([[x[1] - x[0]], (x[2:] - x[:-2]) / 2.0, [x[-1] - x[-2]]]) / dt


# --------------------------------------------------------------------------------------------------
# the IDIM observation matrix
# --------------------------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True, eq=False)
class IDIMData:
    """Decimated observation matrix and force of an IDIM problem.

    Attributes
    ----------
    X : ndarray, shape (n, p)
        Decimated regressor columns, in the order of ``names``.
    tau : ndarray, shape (n,)
        Decimated force (or torque).
    names : tuple of str
        Parameter names (:data:`IDIM_PARAMS`).
    dt : float
        Sample time after decimation [s].
    processing : mapping
        The settings used (filter, cut-off, decimation, border, sample time).
    """

    X: NDArray[np.float64]
    tau: NDArray[np.float64]
    names: tuple[str, ...]
    dt: float
    processing: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name in ("X", "tau"):
            arr = np.array(getattr(self, name), dtype=np.float64, copy=True)
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        object.__setattr__(self, "processing", _freeze(dict(self.processing)))


def _vector(name: str, a: ArrayLike) -> NDArray[np.float64]:
    try:
        arr = np.asarray(a, dtype=np.float64)
    except (TypeError, ValueError):
        raise DataError(f"{name} is not numeric; pass a float array of shape (N,)") from None
    if arr.ndim == 2 and 1 in arr.shape:
        arr = arr.ravel()
    if arr.ndim != 1:
        raise DataError(f"{name} has shape {arr.shape} but should be (N,): one axis, one record")
    if not np.all(np.isfinite(arr)):
        raise DataError(
            f"{name} has {int(np.sum(~np.isfinite(arr)))} non-finite values; remove or interpolate them"
        )
    return arr


def idim_regressors(
    q: ArrayLike,
    tau: ArrayLike,
    dt: float,
    *,
    model: IDIMModel = "symmetric",
    cutoff: float = 100.0,
    filter_order: int = 4,
    decimation: int = 10,
    border: int = 49,
) -> IDIMData:
    """The decimated IDIM observation matrix of one record (steps 1-4 of the module docstring).

    Parameters
    ----------
    q : array_like, shape (N,)
        Measured position [m or rad].
    tau : array_like, shape (N,)
        Measured force or torque [N or N m] (e.g. ``gtau * vir`` for EMPS).
    dt : float
        Sample time [s].
    model : {"symmetric", "asymmetric"}
        Friction model (module docstring).
    cutoff : float
        Butterworth cut-off [Hz], below Nyquist ``0.5/dt``.
    filter_order : int
        Butterworth order, >= 1.
    decimation : int
        Decimation factor, >= 1.
    border : int
        Samples dropped at the start after filtering and differentiation, >= 0.

    Returns
    -------
    IDIMData
    """
    if model not in IDIM_PARAMS:
        raise OptionError(f"unknown IDIM model {model!r}; use 'symmetric' or 'asymmetric'")
    q = _vector("position", q)
    tau = _vector("force", tau)
    if q.size != tau.size:
        raise DataError(f"position has {q.size} samples but force has {tau.size}; they must be equally long")
    try:
        dt = float(dt)
    except (TypeError, ValueError):
        raise DataError(f"dt={dt!r} is not a number") from None
    if not (math.isfinite(dt) and dt > 0):
        raise DataError(f"dt={dt!r} must be a positive sample time in seconds")
    nyq = 0.5 / dt
    if not (isinstance(cutoff, int | float) and 0 < cutoff < nyq):
        raise OptionError(f"cutoff={cutoff!r} Hz must lie between 0 and the Nyquist frequency {nyq:g} Hz")
    for name, v, lo in (
        ("filter_order", filter_order, 1),
        ("decimation", decimation, 1),
        ("border", border, 0),
    ):
        if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < lo:
            raise OptionError(f"{name}={v!r} must be an integer >= {lo}")
    b, a = scipy.signal.butter(filter_order, cutoff / nyq)  # MATLAB: butter(nfilt, freq_fil/fnyq)
    q_f = filtfilt_matlab(b, a, q)
    dq = diffcent(q_f, dt)
    ddq = diffcent(dq, dt)
    keep = slice(border, None)
    dq, ddq, f = dq[keep], ddq[keep], tau[keep]
    n_keep = f.size
    need = 3 * DECIMATE_ORDER + 1 if decimation > 1 else 2
    if n_keep < need:
        raise DataError(
            f"{q.size} samples leave {n_keep} after the border of {border}; at least {need} are needed"
        )
    if model == "symmetric":
        cols = [ddq, dq, np.sign(dq), np.ones_like(dq)]
    else:
        pos, neg = (dq > 0).astype(float), (dq < 0).astype(float)
        if not pos.any() or not neg.any():
            raise IdentificationError(
                "the asymmetric friction model needs motion in both directions but the velocity has one sign "
                "only; use the symmetric model or a record that moves both ways"
            )
        cols = [ddq, dq * pos, pos, dq * neg, -neg]
    X = np.column_stack([decimate_matlab(c, decimation) for c in cols])
    y = decimate_matlab(f, decimation)
    processing = {
        "filter": "butterworth",
        "filter_order": int(filter_order),
        "cutoff_hz": float(cutoff),
        "filtfilt": "odd padding of 3*(nfilt-1) samples (MATLAB)",
        "differentiation": "central differences, one-sided at the ends",
        "border": int(border),
        "decimation": int(decimation),
        "decimation_filter": "cheby1(8, 0.05 dB, 0.8/r), filtfilt, MATLAB sample offset",
        "dt": dt,
        "model": model,
    }
    return IDIMData(X=X, tau=y, names=IDIM_PARAMS[model], dt=dt * decimation, processing=processing)


# --------------------------------------------------------------------------------------------------
# estimation and cross-validation
# --------------------------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True, eq=False)
class IDIMResult:
    """IDIM-LS estimate.

    Attributes
    ----------
    fit : CurveFit
        ``kind="idim"``: ``params`` are ``M, Fv, Fc, offset`` (or ``M, Fv_pos, Fc_pos, Fv_neg,
        Fc_neg``) with ``std``, ``ci95`` (t, ``N - p`` dof) and ``covariance``; ``model`` is the
        identified friction curve (:class:`~sysid.curves.CoulombViscous` or
        :class:`~sysid.curves.AsymmetricCoulombViscous`).
    relative_error : float
        ``100 ||tau - X theta|| / ||tau||`` on the decimated estimation data [%].
    tau, tau_hat : ndarray, shape (n,)
        Decimated measured force and its reconstruction ``X theta``.
    condition : float
        Condition number of the decimated observation matrix.
    std_method : str
        ``"residual"`` or ``"matlab"`` (module docstring).
    processing : mapping
        The processing settings (:func:`idim_regressors`).
    """

    fit: CurveFit
    relative_error: float
    tau: NDArray[np.float64]
    tau_hat: NDArray[np.float64]
    condition: float
    std_method: str
    processing: Mapping[str, Any]

    @property
    def params(self) -> Mapping[str, float]:
        """Estimates by name."""
        return self.fit.params

    @property
    def std(self) -> Mapping[str, float]:
        """Standard deviations by name."""
        return self.fit.std

    @property
    def ci95(self) -> Mapping[str, tuple[float, float]]:
        """95 % intervals by name."""
        return self.fit.ci95

    @property
    def theta(self) -> NDArray[np.float64]:
        """Estimates in the order of :data:`IDIM_PARAMS`."""
        return np.array([self.fit.params[n] for n in self.fit.free])


def _friction_model(theta: dict[str, float], model: str, units: tuple[str, str]):  # noqa: ANN202
    if model == "symmetric":
        return CoulombViscous(M_off=theta["offset"], f_V=theta["Fv"], M_C=theta["Fc"], units=units)
    return AsymmetricCoulombViscous(
        f_V_pos=theta["Fv_pos"],
        M_C_pos=theta["Fc_pos"],
        f_V_neg=theta["Fv_neg"],
        M_C_neg=theta["Fc_neg"],
        units=units,
    )


def idim_ls(
    q: ArrayLike,
    tau: ArrayLike,
    dt: float,
    *,
    model: IDIMModel = "symmetric",
    std_method: StdMethod = "residual",
    cutoff: float = 100.0,
    filter_order: int = 4,
    decimation: int = 10,
    border: int = 49,
    units: tuple[str, str] = ("m", "N"),
) -> IDIMResult:
    """Inverse-dynamics least-squares identification of inertia and friction (module docstring).

    Parameters
    ----------
    q, tau, dt, model, cutoff, filter_order, decimation, border
        As for :func:`idim_regressors`.
    std_method : {"residual", "matlab"}
        Residual standard deviation: ``||r|| / sqrt(N - p)`` or MATLAB's ``std(r)`` (EMPS script).
    units : (str, str)
        Position and force units (``("m", "N")``, or ``("rad", "N m")`` for a rotary axis); the
        friction curve's velocity unit is ``units[0] + "/s"``.

    Returns
    -------
    IDIMResult

    Raises
    ------
    DataError
        Non-finite or mismatched signals, a record too short for the filters.
    IdentificationError
        A rank-deficient observation matrix (no motion, one velocity sign only).
    OptionError
        Unknown model or std method, a cut-off above Nyquist, bad integers.

    Examples
    --------
    EMPS (``datasets/real/emps``): ``idim_ls(qm, gtau * vir, 1e-3, std_method="matlab")`` gives
    M = 95.1089 (0.1085) kg, Fv = 203.5034 (1.1460) N s/m, Fc = 20.3935 (0.1012) N and
    offset = -3.1648 (0.0444) N with a relative error of 4.0834 %.
    """
    if std_method not in ("residual", "matlab"):
        raise OptionError(f"std_method={std_method!r} must be 'residual' or 'matlab'")
    if len(units) != 2 or not all(isinstance(u, str) and u for u in units):
        raise OptionError(f"units={units!r} must be (position unit, force unit), e.g. ('m', 'N')")
    data = idim_regressors(
        q,
        tau,
        dt,
        model=model,
        cutoff=cutoff,
        filter_order=filter_order,
        decimation=decimation,
        border=border,
    )
    X, y = data.X, data.tau
    n, p = X.shape
    if n <= p:
        raise DataError(f"{n} decimated samples are too few for {p} parameters; use a longer record")
    norms = np.linalg.norm(X, axis=0)
    # columns scaled to unit norm; a column of zeros (a term the record never excites) stays zero
    # and makes the matrix rank deficient below
    sv = np.linalg.svd(X / np.where(norms > 0.0, norms, 1.0), compute_uv=False)
    if sv[-1] <= 1e-10 * sv[0]:
        raise IdentificationError(
            f"the IDIM observation matrix is rank deficient (condition {sv[0] / max(sv[-1], 1e-300):.3g}): "
            "the record does not excite every term (no motion, or velocity of one sign only for the "
            "offset and Coulomb terms); use a record that moves both ways"
        )
    theta, *_ = np.linalg.lstsq(X, y, rcond=None)  # MATLAB: Beta_LS = X_IDM_0 \ y_IDM_0
    tau_hat = X @ theta
    r = y - tau_hat
    if std_method == "residual":
        sigma2 = float(r @ r) / (n - p)
    else:
        sigma2 = float(np.var(r, ddof=1))  # MATLAB std(error_LS)^2, as in Main_EMPS.m
    names = data.names
    cov = covariance_from_jacobian(X, sigma2, names, what="IDIM-LS")
    rel = 100.0 * float(np.linalg.norm(r) / np.linalg.norm(y))
    params = dict(zip(names, map(float, theta), strict=True))
    friction = _friction_model(params, model, (f"{units[0]}/s", units[1]))
    fit = build_fit(
        friction,
        params,
        names,
        cov,
        -r,
        n - p,
        method="idim-ls",
        kind="idim",
        info={
            "relative_error_percent": rel,
            "std_method": std_method,
            "param_units": _param_units(names, units),
            "processing": dict(data.processing),
        },
        sigma=math.sqrt(sigma2),
    )
    return IDIMResult(
        fit=fit,
        relative_error=rel,
        tau=y,
        tau_hat=tau_hat,
        condition=float(np.linalg.cond(X)),
        std_method=std_method,
        processing=_freeze(dict(data.processing)),
    )


def _param_units(names: tuple[str, ...], units: tuple[str, str]) -> dict[str, str]:
    qu, fu = units
    mass = {("m", "N"): "kg", ("rad", "N m"): "kg m^2"}.get((qu, fu), f"{fu} s^2/{qu}")
    out = {}
    for n in names:
        if n == "M":
            out[n] = mass
        elif n.startswith("Fv"):
            out[n] = f"{fu} s/{qu}"
        else:
            out[n] = fu
    return out


@dataclass(frozen=True, slots=True, eq=False)
class IDIMValidation:
    """Cross-validation of an IDIM estimate on another record.

    Attributes
    ----------
    relative_error : float
        ``100 ||tau - X theta|| / ||tau||`` on the other record's decimated data [%].
    tau, tau_hat : ndarray, shape (n,)
        Decimated measured force and the inverse model's prediction.
    """

    relative_error: float
    tau: NDArray[np.float64]
    tau_hat: NDArray[np.float64]


def idim_validate(result: IDIMResult, q: ArrayLike, tau: ArrayLike, dt: float) -> IDIMValidation:
    """Evaluate an IDIM estimate on another record, processed with the same settings.

    Parameters
    ----------
    result : IDIMResult
        From :func:`idim_ls`.
    q, tau : array_like, shape (N,)
        Position and force of the validation record.
    dt : float
        Its sample time [s].
    """
    if not isinstance(result, IDIMResult):
        raise OptionError(f"idim_validate needs an IDIMResult, got {type(result).__name__}")
    pr = result.processing
    data = idim_regressors(
        q,
        tau,
        dt,
        model=pr["model"],
        cutoff=pr["cutoff_hz"],
        filter_order=pr["filter_order"],
        decimation=pr["decimation"],
        border=pr["border"],
    )
    tau_hat = data.X @ result.theta
    rel = 100.0 * float(np.linalg.norm(data.tau - tau_hat) / np.linalg.norm(data.tau))
    return IDIMValidation(relative_error=rel, tau=data.tau, tau_hat=tau_hat)
