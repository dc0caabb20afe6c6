"""Linear Kalman filtering: time-varying and steady-state filters, RTS smoother, log-likelihood.

The model (:class:`LinearGaussianModel`) is a discrete-time linear Gaussian state space around an
operating point ``(u0, y0)``::

    x[k+1] = A x[k] + B (u[k] - u0) + w[k]
    y[k]   = C x[k] + D (u[k] - u0) + y0 + v[k],    cov([w; v]) = [[Q, S_cross], [S_cross^T, R]]

Correlated noise (``S_cross != 0``, as in every innovations-form model) is handled exactly by
decorrelation (Simon, *Optimal State Estimation*, Wiley 2006, sec. 7.1): with ``z = y - y0 - D (u -
u0)`` the measurement, ``J = S_cross R^-1`` and ``w~ = w - J v`` (uncorrelated with ``v``),

    x[k+1] = (A - J C) x[k] + B (u[k] - u0) + J z[k] + w~[k],     cov(w~) = Q - S_cross R^-1 S_cross^T

so that the usual filter applies with the known input ``J z[k]``. An identified model
(:class:`sysid.models.IdentifiedModel`, innovations form ``w = K e``, ``v = e``, ``cov(e) =
noise_cov``) gives ``Q = K Sigma K^T``, ``R = Sigma``, ``S_cross = K Sigma``: then ``cov(w~) = 0``,
``A - J C = A - K C`` and the steady-state filter *is* the model's one-step predictor, whose gain is
``K`` (the identification-to-estimator hand-off; :meth:`LinearGaussianModel.from_identified`).

Filters (all return a :class:`FilterResult`):

- :func:`kalman_filter`: the time-varying filter with a Joseph-form measurement update. Two
  backends compute the same recursion: ``"filterpy"`` runs :class:`filterpy.kalman.KalmanFilter`
  (``update`` is the Joseph form ``P = (I - K H) P (I - K H)^T + K R K^T``, checked in filterpy
  2.0.0's ``kalman_filter.py``; its ``update_correlated`` is not, and is not used) and is the
  reference; ``"fast"`` (default) is a compiled loop of the same equations in the same order.
- :func:`steady_state_filter`: the constant-gain filter of the discrete algebraic Riccati equation
  (:func:`steady_state`), a compiled LTI recursion.
- :func:`rts_smoother`: the Rauch-Tung-Striebel smoother on a filter's result.

Sample ``k`` conventions: ``x_pred[k] = E[x_k | y_0..y_{k-1}]`` (``x_pred[0] = x0``), ``x_filt[k] =
E[x_k | y_0..y_k]``, ``innovations[k] = z_k - C x_pred[k]`` with covariance ``S[k]``,
``x_smooth[k] = E[x_k | y_0..y_{N-1}]``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import control
import numpy as np
import scipy.linalg
from numba import float64, int64, njit
from numpy.typing import ArrayLike, NDArray

from estimators.consistency import ConsistencyTest, from_statistic, nees_test, warn_if_inconsistent
from sysid._frozen import lock
from sysid.data import Experiment
from sysid.errors import DataError, DimensionError, OptionError, SolverError
from sysid.models import IdentifiedModel, balance

__all__ = [
    "LinearGaussianModel",
    "SteadyState",
    "FilterResult",
    "steady_state",
    "stationary_covariance",
    "kalman_filter",
    "steady_state_filter",
    "rts_smoother",
    "log_likelihood",
]

Array = NDArray[np.float64]

#: relative asymmetry ``max|M - M^T| / max|M|`` accepted (and removed) in a covariance matrix: a
#: covariance assembled from products such as ``K Sigma K^T`` is symmetric to a few ulp; 1e-10 is
#: far above that and far below any asymmetry that means something
SYMMETRY_RTOL = 1e-10
#: smallest eigenvalue accepted in a covariance's correlation matrix ``D^-1/2 M D^-1/2``
#: (``D = diag M``): eigenvalues of a symmetric matrix carry errors of about ``n eps`` relative to
#: its norm (1 for a correlation matrix), so -1e-10 is rounding and anything below is a wrong matrix
PSD_TOL = 1e-10
#: a positive definite covariance's correlation matrix must have its smallest eigenvalue above this:
#: below it the matrix is singular to within rounding and its inverse is meaningless
PD_TOL = 1e-12


# ---------------------------------------------------------------------------------------------
# validation
# ---------------------------------------------------------------------------------------------
def _matrix(name: str, a: ArrayLike | None, shape: tuple[int, int], *, default_zero: bool = False) -> Array:
    """A finite float64 matrix of exactly ``shape`` (a 1-D array fills a one-row/column shape)."""
    if a is None:
        if default_zero:
            return np.zeros(shape)
        raise DimensionError(f"{name} is missing; pass an array of shape {shape}")
    arr = _float_array(name, a)
    if arr.size == 0 and 0 in shape:
        arr = np.zeros(shape)
    if arr.ndim == 1 and 1 in shape and arr.size == max(shape):
        arr = arr.reshape(shape)
    if arr.ndim == 0 and shape == (1, 1):
        arr = arr.reshape(1, 1)
    if arr.shape != shape:
        raise DimensionError(f"{name} has shape {arr.shape} but should be {shape}")
    if not np.all(np.isfinite(arr)):
        raise DataError(f"{name} has non-finite entries")
    return arr


def _float_array(name: str, a: ArrayLike) -> Array:
    """``a`` as a float64 array, or a DataError that names it."""
    try:
        return np.array(a, dtype=np.float64, copy=True)
    except (TypeError, ValueError):
        raise DataError(f"{name} is not a numeric array; pass floats") from None


def _vector(name: str, a: ArrayLike | None, n: int) -> Array:
    if a is None:
        return np.zeros(n)
    arr = _float_array(name, a)
    if arr.ndim > 1 and arr.size == n and 1 in arr.shape:
        arr = arr.ravel()
    if arr.shape != (n,):
        raise DimensionError(f"{name} has shape {arr.shape} but should be ({n},)")
    if not np.all(np.isfinite(arr)):
        raise DataError(f"{name} has non-finite entries")
    return arr


def _psd_part(name: str, M: Array, scale: Array, *, definite: bool) -> Array:
    """Check a symmetric matrix for semi-definiteness in the metric of ``scale`` and clip rounding.

    ``scale`` (positive) normalises the matrix, ``M_ij / (s_i s_j)``, so that the test does not
    depend on the units of the states. Negative eigenvalues within :data:`PSD_TOL` are rounding and
    are set to zero (the nearest semidefinite matrix in the Frobenius norm: Higham, Linear Algebra
    Appl. 103, 1988).
    """
    Mn = M / np.outer(scale, scale)
    lam, V = np.linalg.eigh(Mn)
    if lam[0] < -PSD_TOL:
        raise DataError(
            f"{name} is not positive semidefinite (smallest eigenvalue of its normalised form "
            f"{lam[0]:.3g}); a covariance must be symmetric with non-negative eigenvalues"
        )
    if definite and lam[0] <= PD_TOL:
        raise DataError(
            f"{name} is singular (smallest eigenvalue of its correlation matrix {lam[0]:.3g}); it must be "
            "positive definite: give every measurement a noise variance > 0"
        )
    if lam[0] < 0:
        Mn = (V * np.maximum(lam, 0.0)) @ V.T
        M = Mn * np.outer(scale, scale)
    return 0.5 * (M + M.T)


def _covariance(name: str, a: ArrayLike | None, n: int, *, definite: bool = False) -> Array:
    """A validated covariance matrix ``(n, n)``: finite, symmetric, positive (semi)definite."""
    M = _matrix(name, a, (n, n))
    big = float(np.max(np.abs(M))) if M.size else 0.0
    asym = float(np.max(np.abs(M - M.T))) if M.size else 0.0
    if asym > SYMMETRY_RTOL * big:
        raise DataError(
            f"{name} is not symmetric (largest |{name} - {name}^T| entry {asym:.3g}, "
            f"largest entry {big:.3g}); "
            "a covariance is symmetric: pass (M + M.T) / 2 if the asymmetry is rounding"
        )
    M = 0.5 * (M + M.T)
    d = np.diag(M).copy()
    if np.any(d < 0):
        i = int(np.argmax(d < 0))
        raise DataError(
            f"{name} has a negative variance {d[i]:.3g} on its diagonal (entry {i}); variances are >= 0"
        )
    if definite and np.any(d == 0):
        i = int(np.argmax(d == 0))
        raise DataError(
            f"{name} has a zero variance on its diagonal (entry {i}) but must be positive definite; "
            "give every measurement a noise variance > 0"
        )
    zero = d == 0
    if np.any(zero) and np.any(M[zero] != 0):
        raise DataError(
            f"{name} has a zero variance with non-zero covariances, so it is not positive semidefinite"
        )
    scale = np.where(zero, 1.0, np.sqrt(np.where(zero, 1.0, d)))
    return _psd_part(name, M, scale, definite=definite)


def _names(kind: str, names: Sequence[str] | None, n: int, prefix: str) -> tuple[str, ...]:
    if names is None or len(names) == 0:
        return tuple(f"{prefix}{i + 1}" for i in range(n))
    out = tuple(str(s) for s in names)
    if len(out) != n:
        raise DimensionError(f"{len(out)} {kind} names given for {n} {kind}s")
    if len(set(out)) != n:
        raise DataError(f"{kind} names {list(out)} are not unique")
    return out


def _writable(a: ArrayLike) -> Array:
    """A writable C-contiguous float64 copy (the compiled kernels' argument type)."""
    return np.array(a, dtype=np.float64, order="C", copy=True)


# ---------------------------------------------------------------------------------------------
# the model
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True, eq=False, kw_only=True)
class LinearGaussianModel:
    """A discrete-time linear Gaussian state-space model for Kalman filtering.

    Parameters
    ----------
    A : array_like, shape (nx, nx)
    B : array_like, shape (nx, nu)
    C : array_like, shape (ny, nx)
    D : array_like, shape (ny, nu), optional
        Zero by default.
    Q : array_like, shape (nx, nx)
        Process noise covariance (positive semidefinite) [state units squared].
    R : array_like, shape (ny, ny)
        Measurement noise covariance (positive definite) [output units squared].
    S_cross : array_like, shape (nx, ny), optional
        Cross-covariance ``E[w_k v_k^T]`` of the process noise entering ``x[k+1]`` and the
        measurement noise of ``y[k]``; the joint covariance must be positive semidefinite. Zero by
        default.
    dt : float
        Sample time [s], > 0.
    x0 : array_like, shape (nx,), optional
        Default initial state estimate (zero by default).
    u0, y0 : array_like, shapes (nu,) and (ny,), optional
        Operating point: the model maps ``u - u0`` to ``y - y0``.
    state_names, input_names, output_names : sequence of str, optional
        Default ``x1.., u1.., y1..``.

    Raises
    ------
    DimensionError
        Matrices whose shapes do not fit together.
    DataError
        Non-finite entries, a covariance that is not symmetric positive (semi)definite, ``dt <= 0``.
    """

    A: Array
    B: Array
    C: Array
    D: Array | None = None
    Q: Array
    R: Array
    S_cross: Array | None = None
    dt: float
    x0: Array | None = None
    u0: Array | None = None
    y0: Array | None = None
    state_names: tuple[str, ...] = ()
    input_names: tuple[str, ...] = ()
    output_names: tuple[str, ...] = ()
    # the decorrelated form (module docstring): A - J C, J = S_cross R^-1, Q - J S_cross^T
    A_dec: Array = field(init=False, repr=False)
    J: Array = field(init=False, repr=False)
    Q_dec: Array = field(init=False, repr=False)

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        A = _float_array("A", self.A)
        if A.ndim != 2 or A.shape[0] != A.shape[1]:
            raise DimensionError(f"A has shape {A.shape} but should be square (nx, nx)")
        nx = A.shape[0]
        if nx == 0:
            raise DimensionError("the model has no states (nx = 0); a Kalman filter needs at least one")
        A = _matrix("A", A, (nx, nx))
        C0 = _float_array("C", self.C)
        if C0.ndim == 1 and C0.size == nx:
            C0 = C0.reshape(1, nx)
        if C0.ndim != 2 or C0.shape[1] != nx:
            raise DimensionError(f"C has shape {C0.shape} but should be (ny, {nx})")
        ny = C0.shape[0]
        if ny == 0:
            raise DimensionError("the model has no outputs (ny = 0); a Kalman filter needs measurements")
        B0 = _float_array("B", self.B)
        if B0.ndim == 1 and B0.size == nx:
            B0 = B0.reshape(nx, 1)
        if B0.size == 0:
            B0 = np.zeros((nx, 0))
        if B0.ndim != 2 or B0.shape[0] != nx:
            raise DimensionError(f"B has shape {B0.shape} but should be ({nx}, nu)")
        nu = B0.shape[1]
        B = _matrix("B", B0, (nx, nu))
        C = _matrix("C", C0, (ny, nx))
        D = _matrix("D", self.D, (ny, nu), default_zero=True)
        Q = _covariance("Q", self.Q, nx)
        R = _covariance("R", self.R, ny, definite=True)
        S = _matrix("S_cross", self.S_cross, (nx, ny), default_zero=True)
        try:
            dt = float(self.dt)
        except (TypeError, ValueError):
            raise DataError(f"dt={self.dt!r} is not a number; give the sample time in seconds") from None
        if not (math.isfinite(dt) and dt > 0):
            raise DataError(
                f"dt={self.dt!r} is not a positive sample time; a Kalman filter needs a discrete-time model "
                "(discretise a continuous one with the data's sample time first)"
            )
        # decorrelation (Simon 2006, sec. 7.1): J = S R^-1 (R is positive definite), Q~ = Q - J S^T
        cR = scipy.linalg.cho_factor(R, lower=True)
        J = scipy.linalg.cho_solve(cR, S.T).T
        A_dec = A - J @ C
        Qd = Q - J @ S.T
        Qd = 0.5 * (Qd + Qd.T)
        if np.any(S != 0):
            dq = np.diag(Q)
            scale = np.where(dq > 0, np.sqrt(np.where(dq > 0, dq, 1.0)), 1.0)
            Qd = _psd_part(
                "the joint noise covariance [[Q, S_cross], [S_cross^T, R]]", Qd, scale, definite=False
            )
            # diagonal entries that rounding made slightly negative (bounded by PSD_TOL above)
            np.fill_diagonal(Qd, np.maximum(np.diag(Qd), 0.0))
        x0 = _vector("x0", self.x0, nx)
        u0 = _vector("u0", self.u0, nu)
        y0 = _vector("y0", self.y0, ny)
        sn = _names("state", self.state_names, nx, "x")
        un = _names("input", self.input_names, nu, "u")
        yn = _names("output", self.output_names, ny, "y")
        lock((A, B, C, D, Q, R, S, J, A_dec, Qd, x0, u0, y0))
        for k, v in (
            ("A", A),
            ("B", B),
            ("C", C),
            ("D", D),
            ("Q", Q),
            ("R", R),
            ("S_cross", S),
            ("dt", dt),
            ("x0", x0),
            ("u0", u0),
            ("y0", y0),
            ("state_names", sn),
            ("input_names", un),
            ("output_names", yn),
            ("A_dec", A_dec),
            ("J", J),
            ("Q_dec", Qd),
        ):
            set_(self, k, v)

    # -- sizes -------------------------------------------------------------------------------
    @property
    def nx(self) -> int:
        """Number of states."""
        return int(self.A.shape[0])

    @property
    def nu(self) -> int:
        """Number of inputs."""
        return int(self.B.shape[1])

    @property
    def ny(self) -> int:
        """Number of outputs."""
        return int(self.C.shape[0])

    @property
    def correlated(self) -> bool:
        """Whether the process and measurement noises are correlated (``S_cross != 0``)."""
        return bool(np.any(self.S_cross != 0))

    # -- constructors ------------------------------------------------------------------------
    @classmethod
    def from_identified(cls, model: IdentifiedModel) -> LinearGaussianModel:
        """The filter model of an identified model in innovations form.

        ``Q = K Sigma K^T``, ``R = Sigma``, ``S_cross = K Sigma`` with ``Sigma = noise_cov``; the
        operating point, initial state, sample time and names are taken over.

        Raises
        ------
        DataError
            A continuous-time model, or one without a noise model (``noise_cov`` zero: an
            output-error model -- then give Q and R with :meth:`from_statespace`).
        """
        if not isinstance(model, IdentifiedModel):
            raise DataError(f"expected a sysid.models.IdentifiedModel, got {type(model).__name__}")
        if model.dt <= 0:
            raise DataError(
                "the model is continuous-time (dt = 0); discretise it with the data's sample time "
                "(control.sample_system) and give Q and R (LinearGaussianModel.from_statespace), or identify a "
                "discrete model from the data (sysid identify)"
            )
        Sigma = np.asarray(model.noise_cov, dtype=np.float64)
        if not np.any(Sigma != 0):
            raise DataError(
                "the model has no noise model (noise_cov is zero, an output-error fit); give Q and R "
                "(LinearGaussianModel.from_statespace, or --q and --r on the command line)"
            )
        K = np.asarray(model.K, dtype=np.float64)
        if model.nx and not np.any(K != 0):
            raise DataError(
                "the model's innovations gain K is zero (an output-error fit, e.g. pem --focus simulation): "
                "its filter would never correct; give Q and R (LinearGaussianModel.from_statespace, or --q and "
                "--r on the command line) or use an innovations model (n4sid, arx, pem --focus prediction)"
            )
        Sigma = 0.5 * (Sigma + Sigma.T)
        return cls(
            A=model.A,
            B=model.B,
            C=model.C,
            D=model.D,
            Q=K @ Sigma @ K.T,
            R=Sigma,
            S_cross=K @ Sigma,
            dt=model.dt,
            x0=model.x0,
            u0=model.u0,
            y0=model.y0,
            state_names=model.state_names,
            input_names=model.input_names,
            output_names=model.output_names,
        )

    @classmethod
    def from_statespace(
        cls,
        sys: control.StateSpace | IdentifiedModel,
        *,
        Q: ArrayLike,
        R: ArrayLike,
        S_cross: ArrayLike | None = None,
        x0: ArrayLike | None = None,
        u0: ArrayLike | None = None,
        y0: ArrayLike | None = None,
    ) -> LinearGaussianModel:
        """A filter model from a discrete-time ``(A, B, C, D)`` with chosen noise covariances.

        Parameters
        ----------
        sys : control.StateSpace or IdentifiedModel
            Discrete time (``dt > 0``); names are taken over. For a plant, discretise its
            linearisation with the zero-order hold first. An IdentifiedModel's operating point and
            initial state are used unless given here; its own noise model is replaced.
        Q, R, S_cross : array_like
            See :class:`LinearGaussianModel`.
        """
        if isinstance(sys, IdentifiedModel):
            u0 = sys.u0 if u0 is None else u0
            y0 = sys.y0 if y0 is None else y0
            x0 = sys.x0 if x0 is None else x0
            sys = sys.sys
        if not isinstance(sys, control.StateSpace):
            raise DataError(f"expected a control.StateSpace or IdentifiedModel, got {type(sys).__name__}")
        dt = sys.dt
        if dt is None or dt is True or not float(dt) > 0:
            raise DataError(
                f"the system has dt={dt!r}; a Kalman filter needs a discrete-time model with a sample time "
                "in seconds (discretise it with control.sample_system(sys, dt, 'zoh'))"
            )
        return cls(
            A=np.asarray(sys.A),
            B=np.asarray(sys.B),
            C=np.asarray(sys.C),
            D=np.asarray(sys.D),
            Q=Q,
            R=R,
            S_cross=S_cross,
            dt=float(dt),
            x0=x0,
            u0=u0,
            y0=y0,
            state_names=tuple(sys.state_labels),
            input_names=tuple(sys.input_labels),
            output_names=tuple(sys.output_labels),
        )

    def with_noise(
        self, *, Q: ArrayLike, R: ArrayLike, S_cross: ArrayLike | None = None
    ) -> LinearGaussianModel:
        """A copy with other noise covariances (``S_cross`` zero unless given), validated again."""
        return dataclasses.replace(self, Q=Q, R=R, S_cross=S_cross)


def _as_model(model: LinearGaussianModel | IdentifiedModel) -> LinearGaussianModel:
    if isinstance(model, LinearGaussianModel):
        return model
    if isinstance(model, IdentifiedModel):
        return LinearGaussianModel.from_identified(model)
    raise DataError(
        f"model is a {type(model).__name__}; pass a LinearGaussianModel or a sysid.models.IdentifiedModel"
    )


# ---------------------------------------------------------------------------------------------
# results
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True, eq=False)
class SteadyState:
    """The steady-state (constant-gain) Kalman filter of a model.

    Attributes
    ----------
    P_pred : ndarray, shape (nx, nx)
        A priori error covariance, the stabilising solution of the Riccati equation.
    P_filt : ndarray, shape (nx, nx)
        A posteriori error covariance ``(I - L C) P_pred (I - L C)^T + L R L^T``.
    L : ndarray, shape (nx, ny)
        Filter gain: ``x_filt = x_pred + L e``.
    K : ndarray, shape (nx, ny)
        Predictor gain: ``x_pred[k+1] = A x_pred[k] + B (u[k] - u0) + K e[k]``. For an identified
        innovations model this is the model's own ``K``.
    S : ndarray, shape (ny, ny)
        Innovation covariance ``C P_pred C^T + R``.
    poles : ndarray of complex, shape (nx,)
        Eigenvalues of the predictor ``A - K C`` (inside the unit circle).
    """

    P_pred: Array
    P_filt: Array
    L: Array
    K: Array
    S: Array
    poles: NDArray[np.complex128]


@dataclass(frozen=True, slots=True, eq=False)
class FilterResult:
    """Estimates, covariances, innovations and consistency figures of a state estimator.

    Arrays are read-only. The steady-state filter's constant covariances are broadcast (read-only,
    zero-copy) views of shape ``(N, ., .)``.

    Attributes
    ----------
    kind : str
        ``"kf"`` (time-varying), ``"ss"`` (steady state), ``"ekf"`` or ``"ukf"``.
    backend : str
        ``"fast"`` or ``"filterpy"``.
    x_filt : ndarray, shape (N, nx)
        ``E[x_k | y_0..y_k]`` [state units].
    P_filt : ndarray, shape (N, nx, nx)
        Its error covariance.
    x_pred : ndarray, shape (N, nx)
        ``E[x_k | y_0..y_{k-1}]`` (``x_pred[0]`` is the initial estimate).
    P_pred : ndarray, shape (N, nx, nx)
    innovations : ndarray, shape (N, ny)
        ``y_k`` minus its prediction from ``x_pred[k]`` [output units].
    S : ndarray, shape (N, ny, ny)
        Innovation covariances.
    nis : ndarray, shape (N,)
        ``innovations[k]^T S[k]^-1 innovations[k]``.
    loglik : float
        Gaussian log-likelihood of the outputs by the prediction-error decomposition
        (:func:`log_likelihood`).
    nis_test : ConsistencyTest
    state_names, output_names : tuple of str
    dt, t0 : float
        Sample time and time of the first sample [s].
    nees, nees_test : ndarray (N,) and ConsistencyTest, or None
        Given only when the true states were given.
    x_smooth, P_smooth : ndarray or None
        ``E[x_k | all y]`` and its covariance, when smoothed (:func:`rts_smoother`).
    steady : SteadyState or None
        The gains of the steady-state filter.
    spd_repairs : int
        How many times a covariance had to be replaced by the nearest positive definite matrix
        (UKF: a failed Cholesky factorisation). Zero otherwise.
    repair_steps : tuple of int
        The samples at which that happened.
    """

    kind: str
    backend: str
    x_filt: Array
    P_filt: Array
    x_pred: Array
    P_pred: Array
    innovations: Array
    S: Array
    nis: Array
    loglik: float
    nis_test: ConsistencyTest
    state_names: tuple[str, ...]
    output_names: tuple[str, ...]
    dt: float
    t0: float = 0.0
    nees: Array | None = None
    nees_test: ConsistencyTest | None = None
    x_smooth: Array | None = None
    P_smooth: Array | None = None
    steady: SteadyState | None = None
    spd_repairs: int = 0
    repair_steps: tuple[int, ...] = ()

    @property
    def N(self) -> int:
        """Number of samples."""
        return int(self.x_filt.shape[0])

    @property
    def nx(self) -> int:
        """Number of states."""
        return int(self.x_filt.shape[1])

    @property
    def ny(self) -> int:
        """Number of outputs."""
        return int(self.innovations.shape[1])

    @property
    def t(self) -> Array:
        """Sample times ``t0 + k dt`` [s], shape (N,)."""
        return self.t0 + self.dt * np.arange(self.N)

    @property
    def smoothed(self) -> bool:
        """Whether smoothed estimates are present."""
        return self.x_smooth is not None

    def std(self, which: Literal["filtered", "predicted", "smoothed"] = "filtered") -> Array:
        """Standard deviations ``sqrt(diag P_k)``, shape (N, nx) [state units]."""
        if which not in ("filtered", "predicted", "smoothed"):
            raise OptionError(f"unknown estimate {which!r}; use 'filtered', 'predicted' or 'smoothed'")
        P = {"filtered": self.P_filt, "predicted": self.P_pred, "smoothed": self.P_smooth}[which]
        if P is None:
            raise OptionError("no smoothed estimates: run rts_smoother (or pass smooth=True) first")
        return np.sqrt(np.maximum(np.diagonal(P, axis1=1, axis2=2), 0.0))

    def estimates(self, which: Literal["filtered", "predicted", "smoothed"] = "filtered") -> Array:
        """``x_filt``, ``x_pred`` or ``x_smooth``, shape (N, nx)."""
        if which not in ("filtered", "predicted", "smoothed"):
            raise OptionError(f"unknown estimate {which!r}; use 'filtered', 'predicted' or 'smoothed'")
        x = {"filtered": self.x_filt, "predicted": self.x_pred, "smoothed": self.x_smooth}[which]
        if x is None:
            raise OptionError("no smoothed estimates: run rts_smoother (or pass smooth=True) first")
        return x

    def summary(self) -> dict[str, Any]:
        """JSON-ready figures (no per-sample arrays)."""
        out: dict[str, Any] = {
            "kind": self.kind,
            "backend": self.backend,
            "N": self.N,
            "dt": self.dt,
            "states": list(self.state_names),
            "outputs": list(self.output_names),
            "loglik": self.loglik,
            "nis": self.nis_test.summary(),
            "smoothed": self.smoothed,
            "spd_repairs": self.spd_repairs,
        }
        if self.nees_test is not None:
            out["nees"] = self.nees_test.summary()
        if self.steady is not None:
            out["steady_state"] = {
                "L": self.steady.L.tolist(),
                "K": self.steady.K.tolist(),
                "S": self.steady.S.tolist(),
                "predictor_poles_abs": np.abs(self.steady.poles).tolist(),
            }
        return out


def log_likelihood(innovations: ArrayLike, S: ArrayLike) -> float:
    """Gaussian log-likelihood of a record by the prediction-error decomposition.

    ``log L = -1/2 sum_k [ny log(2 pi) + log det S_k + e_k^T S_k^-1 e_k]`` (Harvey, *Forecasting,
    Structural Time Series Models and the Kalman Filter*, 1989, sec. 3.4; Durbin & Koopman, *Time
    Series Analysis by State Space Methods*, 2nd ed. 2012, sec. 7.2).

    Parameters
    ----------
    innovations : array_like, shape (N, ny)
    S : array_like, shape (N, ny, ny) or (ny, ny)
    """
    from estimators.consistency import nis

    e = np.asarray(innovations, dtype=np.float64)
    if e.ndim == 1:
        e = e[:, None]
    q = nis(e, S)
    Sa = np.asarray(S, dtype=np.float64)
    logdet = np.linalg.slogdet(Sa)[1]
    total = float(np.sum(logdet)) if Sa.ndim == 3 else float(logdet) * e.shape[0]
    return -0.5 * (e.size * math.log(2.0 * math.pi) + total + float(np.sum(q)))


def _loglik(nis: Array, logdet: Array | float, N: int, ny: int) -> float:
    total = float(np.sum(logdet)) if np.ndim(logdet) else float(logdet) * N
    return -0.5 * (N * ny * math.log(2.0 * math.pi) + total + float(np.sum(nis)))


# ---------------------------------------------------------------------------------------------
# compiled kernels (numba). Each equation names its source; the operations are those of
# filterpy 2.0.0's KalmanFilter.update/predict, in the same order.
# ---------------------------------------------------------------------------------------------
_V = float64[::1]
_M = float64[:, ::1]
_T = float64[:, :, ::1]


@njit(cache=True)
def _chol_inverse(S, Lc, Y, Sinv):  # pragma: no cover - compiled
    """Cholesky ``S = Lc Lc^T`` and ``Sinv = S^-1``; returns ``log det S`` (NaN: S not positive definite)."""
    m = S.shape[0]
    for j in range(m):
        d = S[j, j]
        for k in range(j):
            d -= Lc[j, k] * Lc[j, k]
        if not d > 0.0:
            return np.nan
        Lc[j, j] = math.sqrt(d)
        for i in range(j + 1, m):
            t = S[i, j]
            for k in range(j):
                t -= Lc[i, k] * Lc[j, k]
            Lc[i, j] = t / Lc[j, j]
        for i in range(j):
            Lc[i, j] = 0.0
    # Y = Lc^-1 by forward substitution, then S^-1 = Y^T Y
    for c in range(m):
        for i in range(m):
            if i < c:
                Y[i, c] = 0.0
            else:
                t = 1.0 if i == c else 0.0
                for k in range(c, i):
                    t -= Lc[i, k] * Y[k, c]
                Y[i, c] = t / Lc[i, i]
    logdet = 0.0
    for i in range(m):
        logdet += 2.0 * math.log(Lc[i, i])
        for j in range(m):
            s = 0.0
            for k in range(max(i, j), m):
                s += Y[k, i] * Y[k, j]
            Sinv[i, j] = s
    return logdet


@njit(cache=True)
def _joseph_workspace(nx, ny):  # pragma: no cover - compiled
    """Work arrays of :func:`_joseph_update`: ``(S, Sinv, Lc, Y, PHt, K, KR, IKH, T)``."""
    return (
        np.empty((ny, ny)),
        np.empty((ny, ny)),
        np.zeros((ny, ny)),
        np.zeros((ny, ny)),
        np.empty((nx, ny)),
        np.empty((nx, ny)),
        np.empty((nx, ny)),
        np.empty((nx, nx)),
        np.empty((nx, nx)),
    )


@njit(cache=True)
def _joseph_update(x, P, e, H, R, xf, Pf, ws):  # pragma: no cover - compiled
    """Measurement update in Joseph form; writes ``xf, Pf`` and ``S = ws[0]``; returns ``(nis, log det S)``.

    ``S = H P H^T + R``, ``K = P H^T S^-1``, ``xf = x + K e``,
    ``Pf = (I - K H) P (I - K H)^T + K R K^T`` -- the Joseph form keeps ``Pf`` symmetric positive
    semidefinite for any gain, where ``(I - K H) P`` loses it to rounding (Bucy & Joseph 1968;
    Simon 2006, sec. 5.1; filterpy ``KalmanFilter.update``). ``e`` is the innovation, ``ws`` the
    arrays of :func:`_joseph_workspace`.
    """
    S, Sinv, Lc, Y, PHt, K, KR, IKH, T = ws
    nx = x.size
    ny = e.size
    for i in range(nx):  # PHt = P H^T
        for j in range(ny):
            s = 0.0
            for k in range(nx):
                s += P[i, k] * H[j, k]
            PHt[i, j] = s
    for i in range(ny):  # S = H PHt + R
        for j in range(ny):
            s = 0.0
            for k in range(nx):
                s += H[i, k] * PHt[k, j]
            S[i, j] = s + R[i, j]
    logdet = _chol_inverse(S, Lc, Y, Sinv)
    if not np.isfinite(logdet):
        return np.nan, np.nan
    for i in range(nx):  # K = PHt S^-1
        for j in range(ny):
            s = 0.0
            for k in range(ny):
                s += PHt[i, k] * Sinv[k, j]
            K[i, j] = s
    for i in range(nx):  # xf = x + K e
        s = 0.0
        for k in range(ny):
            s += K[i, k] * e[k]
        xf[i] = x[i] + s
    for i in range(nx):  # IKH = I - K H
        for j in range(nx):
            s = 0.0
            for k in range(ny):
                s += K[i, k] * H[k, j]
            IKH[i, j] = (1.0 if i == j else 0.0) - s
    for i in range(nx):  # T = IKH P
        for j in range(nx):
            s = 0.0
            for k in range(nx):
                s += IKH[i, k] * P[k, j]
            T[i, j] = s
    for i in range(nx):  # KR = K R
        for j in range(ny):
            s = 0.0
            for k in range(ny):
                s += K[i, k] * R[k, j]
            KR[i, j] = s
    for i in range(nx):  # Pf = T IKH^T + KR K^T
        for j in range(nx):
            s = 0.0
            for k in range(nx):
                s += T[i, k] * IKH[j, k]
            r = 0.0
            for k in range(ny):
                r += KR[i, k] * K[j, k]
            Pf[i, j] = s + r
    _symmetrise(Pf)
    q = 0.0  # NIS = e^T S^-1 e
    for i in range(ny):
        for j in range(ny):
            q += e[i] * Sinv[i, j] * e[j]
    return q, logdet


@njit(cache=True)
def _update_step(k, x, P, e, H, R, xk, Pk, ws, out):  # pragma: no cover - compiled
    """Sample ``k`` of a filter loop: store the prior, Joseph update, store the posterior, the
    innovation, S, NIS and log det S in ``out = (xp, Pp, xf, Pf, E, S, nis, logdet)``.

    Returns False when S is not positive definite (nothing of the posterior is stored then).
    """
    xp, Pp, xf, Pf, E, S, nis, logdet = out
    xp[k] = x
    Pp[k] = P
    q, ld = _joseph_update(x, P, e, H, R, xk, Pk, ws)
    if not np.isfinite(ld):
        return False
    xf[k] = xk
    Pf[k] = Pk
    E[k] = e
    S[k] = ws[0]
    nis[k] = q
    logdet[k] = ld
    return True


@njit(cache=True)
def _symmetrise(P):  # pragma: no cover - compiled
    n = P.shape[0]
    for i in range(n):
        for j in range(i + 1, n):
            a = 0.5 * (P[i, j] + P[j, i])
            P[i, j] = a
            P[j, i] = a


@njit(cache=True)
def _propagate_cov(F, Pf, Q, P, T):  # pragma: no cover - compiled
    """``P = F Pf F^T + Q`` (filterpy ``predict``), symmetrised."""
    n = F.shape[0]
    for i in range(n):
        for j in range(n):
            s = 0.0
            for k in range(n):
                s += F[i, k] * Pf[k, j]
            T[i, j] = s
    for i in range(n):
        for j in range(n):
            s = 0.0
            for k in range(n):
                s += T[i, k] * F[j, k]
            P[i, j] = s + Q[i, j]
    _symmetrise(P)


@njit(int64(_M, _M, _M, _M, _M, _M, _M, _M, _V, _M, _M, _T, _M, _T, _M, _T, _V, _V), cache=True)
def _kf_kernel(Ad, B, J, C, Qd, R, Z, U, x0, P0, xp, Pp, xf, Pf, E, S, nis, logdet):  # pragma: no cover
    """Time-varying Kalman filter over a record; returns -1, or the sample where S lost definiteness.

    Per sample: innovation ``e = z - C x``; Joseph update (:func:`_joseph_update`); prediction of
    the decorrelated model ``x = (A - J C) xf + B u + J z``, ``P = (A - J C) Pf (A - J C)^T + Q~``
    (module docstring; Simon 2006, sec. 7.1).
    """
    N, ny = Z.shape
    nx = x0.size
    nu = U.shape[1]
    x = x0.copy()
    P = P0.copy()
    e = np.empty(ny)
    ws = _joseph_workspace(nx, ny)
    T = np.empty((nx, nx))
    xk = np.empty(nx)
    Pk = np.empty((nx, nx))
    out = (xp, Pp, xf, Pf, E, S, nis, logdet)
    for k in range(N):
        for i in range(ny):  # e = z - C x
            s = 0.0
            for j in range(nx):
                s += C[i, j] * x[j]
            e[i] = Z[k, i] - s
        if not _update_step(k, x, P, e, C, R, xk, Pk, ws, out):
            return k
        for i in range(nx):  # x = (A - J C) xf + B u + J z
            s = 0.0
            for j in range(nx):
                s += Ad[i, j] * xk[j]
            for j in range(nu):
                s += B[i, j] * U[k, j]
            for j in range(ny):
                s += J[i, j] * Z[k, j]
            x[i] = s
        _propagate_cov(Ad, Pk, Qd, P, T)
    return -1


@njit(
    int64(_M, _M, _M, _M, _M, _M, _M, _M, _V, _M, _M, _M, _V),
    cache=True,
)
def _ss_kernel(A, B, C, L, K, Sinv, Z, U, x0, xp, xf, E, nis):  # pragma: no cover - compiled
    """Steady-state filter: an LTI recursion with constant gains.

    ``e = z - C x``, ``xf = x + L e``, ``x <- A x + B u + K e`` (the predictor form of the
    steady-state filter: ``K = (A - J C) L + J``, :func:`steady_state`).
    """
    N, ny = Z.shape
    nx = x0.size
    nu = U.shape[1]
    x = x0.copy()
    e = np.empty(ny)
    xn = np.empty(nx)
    for k in range(N):
        for i in range(nx):
            xp[k, i] = x[i]
        for i in range(ny):
            s = 0.0
            for j in range(nx):
                s += C[i, j] * x[j]
            e[i] = Z[k, i] - s
            E[k, i] = e[i]
        q = 0.0
        for i in range(ny):
            for j in range(ny):
                q += e[i] * Sinv[i, j] * e[j]
        nis[k] = q
        for i in range(nx):
            s = 0.0
            r = x[i]
            for j in range(ny):
                r += L[i, j] * e[j]
                s += K[i, j] * e[j]
            xf[k, i] = r
            for j in range(nx):
                s += A[i, j] * x[j]
            for j in range(nu):
                s += B[i, j] * U[k, j]
            xn[i] = s
        for i in range(nx):
            x[i] = xn[i]
    return -1


@njit(cache=True)
def _rts_kernel(G, xf, Pf, xp, Pp, xs, Ps):  # pragma: no cover - compiled
    """Rauch-Tung-Striebel backward pass (Rauch, Tung & Striebel, AIAA J. 3(8), 1965; Sarkka,
    *Bayesian Filtering and Smoothing*, 2013, Theorem 8.2).

    ``xs[k] = xf[k] + G_k (xs[k+1] - xp[k+1])``, ``Ps[k] = Pf[k] + G_k (Ps[k+1] - Pp[k+1]) G_k^T``
    with ``G_k = Pf[k] A~^T Pp[k+1]^-1``. Covariance stacks of length 1 hold one matrix for all k
    (the steady-state filter).
    """
    N, nx = xf.shape
    one_g = G.shape[0] == 1
    one_p = Pf.shape[0] == 1
    xs[N - 1] = xf[N - 1]
    Ps[N - 1] = Pf[0 if one_p else N - 1]
    d = np.empty(nx)
    Dm = np.empty((nx, nx))
    T = np.empty((nx, nx))
    for k in range(N - 2, -1, -1):
        g = G[0 if one_g else k]
        pf = Pf[0 if one_p else k]
        pp = Pp[0 if one_p else k + 1]
        for i in range(nx):
            d[i] = xs[k + 1, i] - xp[k + 1, i]
        for i in range(nx):
            s = 0.0
            for j in range(nx):
                s += g[i, j] * d[j]
            xs[k, i] = xf[k, i] + s
        for i in range(nx):
            for j in range(nx):
                Dm[i, j] = Ps[k + 1, i, j] - pp[i, j]
        for i in range(nx):
            for j in range(nx):
                s = 0.0
                for m in range(nx):
                    s += g[i, m] * Dm[m, j]
                T[i, j] = s
        for i in range(nx):
            for j in range(nx):
                s = 0.0
                for m in range(nx):
                    s += T[i, m] * g[j, m]
                Ps[k, i, j] = pf[i, j] + s
        _symmetrise(Ps[k])


# ---------------------------------------------------------------------------------------------
# helpers of the public functions
# ---------------------------------------------------------------------------------------------
def _signals(
    data: Experiment,
    input_names: tuple[str, ...],
    output_names: tuple[str, ...],
    dt: float,
    match: Literal["names", "order"],
) -> tuple[Array, Array]:
    """The model's inputs and outputs, in the model's order, from an Experiment."""
    if not isinstance(data, Experiment):
        raise DataError(f"data is a {type(data).__name__}; pass a sysid.data.Experiment")
    if match not in ("names", "order"):
        raise OptionError(f"unknown match {match!r}; use 'names' or 'order'")
    if not math.isclose(data.dt, dt, rel_tol=1e-9, abs_tol=0.0):
        raise DataError(
            f"the data have dt={data.dt:g} s but the model dt={dt:g} s; resample the data "
            "(sysid.data.resample) or use a model of the data's sample time"
        )
    if match == "order":
        if data.nu != len(input_names) or data.ny != len(output_names):
            raise DimensionError(
                f"the data have {data.nu} inputs and {data.ny} outputs but the model {len(input_names)} and "
                f"{len(output_names)}; select the model's channels"
            )
        return np.array(data.u, dtype=np.float64), np.array(data.y, dtype=np.float64)
    cols = []
    for kind, want, have, arr in (
        ("input", input_names, data.input_names, data.u),
        ("output", output_names, data.output_names, data.y),
    ):
        missing = [n for n in want if n not in have]
        if missing:
            raise DataError(
                f"the data lack the model's {kind}(s) {missing} (the data have {list(have) or 'none'}); "
                "rename the channels, or pass match='order' to take them by position"
            )
        cols.append(np.array(arr[:, [have.index(n) for n in want]], dtype=np.float64, order="C"))
    return cols[0], cols[1]


def _measurements(model: LinearGaussianModel, u: Array, y: Array) -> tuple[Array, Array]:
    """``(u - u0, y - y0 - D (u - u0))``: inputs and feedthrough-free measurements, C-contiguous."""
    ub = np.ascontiguousarray(u - model.u0)
    z = y - model.y0
    if model.nu and np.any(model.D != 0):
        z = z - ub @ model.D.T
    return ub, np.ascontiguousarray(z)


def _initial(model: LinearGaussianModel, x0: ArrayLike | None, P0: ArrayLike | None) -> tuple[Array, Array]:
    x = model.x0.copy() if x0 is None else _vector("x0", x0, model.nx)
    P = stationary_covariance(model) if P0 is None else _covariance("P0", P0, model.nx)
    return np.ascontiguousarray(x), np.ascontiguousarray(P)


def stationary_covariance(model: LinearGaussianModel) -> Array:
    """Covariance of the stationary state process, ``P = A P A^T + Q`` (the default ``P0``).

    The prior of a state about which nothing but the model is known. It exists only when every
    eigenvalue of ``A`` lies inside the unit circle.

    Raises
    ------
    OptionError
        ``A`` has an eigenvalue on or outside the unit circle (give ``P0`` then).
    """
    model = _as_model(model)
    rho = float(np.max(np.abs(np.linalg.eigvals(model.A))))
    if not rho < 1.0:
        raise OptionError(
            f"A has an eigenvalue of magnitude {rho:.6g} (an integrator or an unstable mode), so the state "
            "has no stationary covariance to start from; pass P0, the covariance of the initial state"
        )
    P = scipy.linalg.solve_discrete_lyapunov(model.A, model.Q)
    P = 0.5 * (P + P.T)
    if not np.all(np.isfinite(P)):
        raise SolverError("the stationary covariance is not finite (A is too close to instability); pass P0")
    return P


def _check_truth(x_true: ArrayLike | None, N: int, nx: int) -> Array | None:
    if x_true is None:
        return None
    xt = np.asarray(x_true, dtype=np.float64)
    if xt.ndim == 1 and nx == 1:
        xt = xt[:, None]
    if xt.shape != (N, nx):
        if xt.shape == (nx, N):
            raise DimensionError(f"x_true has shape {xt.shape} but should be ({N}, {nx}); transpose it")
        raise DimensionError(f"x_true has shape {xt.shape} but should be ({N}, {nx})")
    if not np.all(np.isfinite(xt)):
        raise DataError("x_true has non-finite entries")
    return xt


@dataclass(slots=True, eq=False)
class _Run:
    """Output buffers of one filter run, filled in place by a compiled kernel or a Python loop."""

    xp: Array
    Pp: Array
    xf: Array
    Pf: Array
    E: Array
    S: Array
    nis: Array
    logdet: Array | float

    @classmethod
    def empty(cls, N: int, nx: int, ny: int) -> _Run:
        """Uninitialised buffers for ``N`` samples."""
        return cls(
            xp=np.empty((N, nx)),
            Pp=np.empty((N, nx, nx)),
            xf=np.empty((N, nx)),
            Pf=np.empty((N, nx, nx)),
            E=np.empty((N, ny)),
            S=np.empty((N, ny, ny)),
            nis=np.empty(N),
            logdet=np.empty(N),
        )

    def buffers(self) -> tuple[Array, ...]:
        """The arrays in the order of the kernels' trailing arguments."""
        return (self.xp, self.Pp, self.xf, self.Pf, self.E, self.S, self.nis, self.logdet)  # type: ignore[return-value]

    def record(
        self, k: int, x_prior: Array, P_prior: Array, x_post: Array, P_post: Array, e: Array, S: Array
    ) -> None:
        """Store sample ``k`` of a Python loop."""
        self.xp[k], self.Pp[k], self.xf[k], self.Pf[k], self.E[k], self.S[k] = (
            x_prior,
            P_prior,
            x_post,
            P_post,
            e,
            S,
        )

    def stack_stats(self) -> None:
        """NIS and ``log det S`` of every sample from the stored covariances (after a Python loop)."""
        try:
            Lc = np.linalg.cholesky(self.S)
        except np.linalg.LinAlgError:
            raise SolverError(
                "an innovation covariance lost positive definiteness; check Q, R and P0"
            ) from None
        w = np.linalg.solve(Lc, self.E[:, :, None])[:, :, 0]
        self.logdet = 2.0 * np.sum(np.log(np.diagonal(Lc, axis1=1, axis2=2)), axis=1)
        self.nis = np.einsum("ij,ij->i", w, w)


def _finish(
    kind: str,
    backend: str,
    run: _Run,
    model: Any,
    data: Experiment,
    x_true: Array | None,
    level: float,
    *,
    steady: SteadyState | None = None,
    spd_repairs: int = 0,
    repair_steps: tuple[int, ...] = (),
) -> FilterResult:
    """Assemble a FilterResult (names and ``dt`` from the model, ``t0`` from the data), run the
    consistency tests and warn when they fail far."""
    N, ny = run.E.shape
    what = {"kf": "Kalman filter", "ss": "steady-state Kalman filter", "ekf": "EKF", "ukf": "UKF"}[kind]
    nt = from_statistic("NIS", run.nis, ny, level=level)
    warn_if_inconsistent(nt, what=what)
    ne = nees_arr = None
    if x_true is not None:
        Pn = run.Pf[0] if run.Pf.strides[0] == 0 else run.Pf
        try:
            ne = nees_test(x_true, run.xf, Pn, level=level)
        except DataError as exc:
            # the filter ran, but its covariance collapsed (typically Q = 0 on an observable
            # model): the NEES through a singular P is undefined, and the filter is overconfident
            raise DataError(
                f"the {what}'s NEES is undefined: {exc}. Its covariance collapsed; give the model process "
                "noise Q > 0 (or leave x_true out to run the filter without the NEES test)"
            ) from None
        nees_arr = ne.statistic
        warn_if_inconsistent(ne, what=what)
    lock((run.xf, run.Pf, run.xp, run.Pp, run.E, run.S, run.nis))
    return FilterResult(
        kind=kind,
        backend=backend,
        x_filt=run.xf,
        P_filt=run.Pf,
        x_pred=run.xp,
        P_pred=run.Pp,
        innovations=run.E,
        S=run.S,
        nis=run.nis,
        loglik=_loglik(run.nis, run.logdet, N, ny),
        nis_test=nt,
        state_names=model.state_names,
        output_names=model.output_names,
        dt=model.dt,
        t0=data.t0,
        nees=nees_arr,
        nees_test=ne,
        steady=steady,
        spd_repairs=spd_repairs,
        repair_steps=repair_steps,
    )


def _check_backend(backend: str) -> None:
    if backend not in ("fast", "filterpy"):
        raise OptionError(f"unknown backend {backend!r}; use 'fast' or 'filterpy'")


# ---------------------------------------------------------------------------------------------
# the filters
# ---------------------------------------------------------------------------------------------
def _kf_filterpy(m: LinearGaussianModel, Z: Array, U: Array, x0: Array, P0: Array) -> _Run:
    """The time-varying filter run by filterpy's KalmanFilter (the reference implementation)."""
    from filterpy.kalman import KalmanFilter

    N, ny = Z.shape
    nx, nu = m.nx, m.nu
    kf = KalmanFilter(dim_x=nx, dim_z=ny, dim_u=nu + ny)
    kf.x = x0.copy()
    kf.P = P0.copy()
    kf.F = np.array(m.A_dec)
    kf.B = np.hstack([m.B, m.J])  # input [u - u0; z]: B (u - u0) + J z
    kf.H = np.array(m.C)
    kf.R = np.array(m.R)
    kf.Q = np.array(m.Q_dec)
    run = _Run.empty(N, nx, ny)
    ua = np.empty(nu + ny)
    for k in range(N):
        x_prior, P_prior = kf.x, kf.P  # filterpy rebinds x and P, so these stay the prior
        kf.update(Z[k])
        run.record(k, x_prior, P_prior, kf.x, kf.P, kf.y, kf.S)
        ua[:nu] = U[k]
        ua[nu:] = Z[k]
        kf.predict(u=ua)
    run.stack_stats()
    return run


def kalman_filter(
    data: Experiment,
    model: LinearGaussianModel | IdentifiedModel,
    *,
    x0: ArrayLike | None = None,
    P0: ArrayLike | None = None,
    backend: Literal["fast", "filterpy"] = "fast",
    smooth: bool = False,
    x_true: ArrayLike | None = None,
    match: Literal["names", "order"] = "names",
    level: float = 0.95,
) -> FilterResult:
    """Time-varying Kalman filter (Joseph-form update) over a record.

    Parameters
    ----------
    data : Experiment
        Inputs and outputs; the model's channels are taken by name (or by position with
        ``match="order"``); ``data.dt`` must equal the model's.
    model : LinearGaussianModel or IdentifiedModel
        An IdentifiedModel is converted with :meth:`LinearGaussianModel.from_identified`.
    x0 : array_like, shape (nx,), optional
        Initial estimate ``E[x_0]`` before ``y_0``; the model's ``x0`` by default.
    P0 : array_like, shape (nx, nx), optional
        Its covariance; by default the stationary covariance (:func:`stationary_covariance`).
    backend : {"fast", "filterpy"}
        ``"fast"``: compiled loop (>= 1e5 samples/s for nx = 6; see bench/bench_estimation.py).
        ``"filterpy"``: filterpy's KalmanFilter, the reference (same results to rounding).
    smooth : bool
        Also run the RTS smoother (:func:`rts_smoother`).
    x_true : array_like, shape (N, nx), optional
        True states in the model's coordinates: NEES and its test are added.
    match : {"names", "order"}
        How the data's channels are matched to the model's.
    level : float
        Two-sided level of the consistency bands.

    Returns
    -------
    FilterResult

    Raises
    ------
    DataError, DimensionError, OptionError
        Bad data, model or options.
    SolverError
        An innovation covariance lost positive definiteness.
    DataError
        ``x_true`` was given and the filtered covariance lost definiteness (the NEES is undefined).

    Warns
    -----
    ConsistencyWarning
        The time-averaged NIS (or NEES) is far outside its band (a diverging or mistuned filter).
    """
    m = _as_model(model)
    _check_backend(backend)
    u, y = _signals(data, m.input_names, m.output_names, m.dt, match)
    U, Z = _measurements(m, u, y)
    xi, Pi = _initial(m, x0, P0)
    xt = _check_truth(x_true, Z.shape[0], m.nx)
    if backend == "filterpy":
        run = _kf_filterpy(m, Z, U, xi, Pi)
    else:
        run = _Run.empty(Z.shape[0], m.nx, m.ny)
        c = _writable
        matrices = (c(m.A_dec), c(m.B), c(m.J), c(m.C), c(m.Q_dec), c(m.R))
        status = _kf_kernel(*matrices, Z, U, xi, Pi, *run.buffers())
        if status >= 0:
            raise SolverError(
                f"the innovation covariance is not positive definite at sample {status}; check that R is "
                "positive definite and that Q and P0 are not far too large"
            )
    res = _finish("kf", backend, run, m, data, xt, level)
    return rts_smoother(res, m) if smooth else res


def steady_state(model: LinearGaussianModel | IdentifiedModel) -> SteadyState:
    """Gains and covariances of the steady-state Kalman filter.

    ``P`` is the stabilising solution of the discrete algebraic Riccati equation of the
    decorrelated model (``A~ = A - J C``, ``Q~``; module docstring)::

        P = A~ P A~^T - A~ P C^T (C P C^T + R)^-1 C P A~^T + Q~

    (:func:`scipy.linalg.solve_discrete_are` with ``a = A~^T``, ``b = C^T``, ``q = Q~``, ``r = R``),
    then ``S = C P C^T + R``, ``L = P C^T S^-1``, ``K = A~ L + J``.

    Raises
    ------
    SolverError
        No stabilising solution: ``(A, C)`` not detectable, or a mode on the unit circle that the
        process noise does not excite.
    """
    m = _as_model(model)
    At, C, R, Qd = m.A_dec, m.C, m.R, m.Q_dec
    hint = (
        "check that (A, C) is detectable (every unstable mode is seen in the outputs) and that Q excites "
        "every mode on the unit circle"
    )
    # solved with the states balanced (a diagonal similarity x = T xb, exact): P = T Pb T. States
    # in mixed units (Pa beside m) otherwise leave the solution's small-unit block at rounding
    # level, and the residual test below refused the swashplate pump's linearisation
    Ab, tb = balance(At)
    Cb = C * tb[None, :]
    try:
        Pb = scipy.linalg.solve_discrete_are(Ab.T, Cb.T, Qd / np.outer(tb, tb), R)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise SolverError(
            f"the steady-state Riccati equation has no stabilising solution ({exc}); {hint}"
        ) from None
    P = Pb * np.outer(tb, tb)
    P = 0.5 * (P + P.T)
    S = C @ P @ C.T + R
    S = 0.5 * (S + S.T)
    cS = scipy.linalg.cho_factor(S, lower=True)
    L = scipy.linalg.cho_solve(cS, C @ P).T
    K = At @ L + m.J
    IKH = np.eye(m.nx) - L @ C
    Pf = IKH @ P @ IKH.T + L @ R @ L.T
    Pf = 0.5 * (Pf + Pf.T)
    # check the solution: residual of the Riccati equation relative to its terms, and stability
    resid = At @ Pf @ At.T + Qd - P
    # the scale of the equation: its terms, and Q itself (for an innovations model P and Q~ vanish
    # and only rounding of the size of Q = K Sigma K^T is left), all in the balanced coordinates
    # the equation was solved in (in raw units the largest entries, of the states in large units,
    # would set the tolerance of all)
    tt = np.outer(tb, tb)
    size = (float(np.max(np.abs(P / tt))) + float(np.max(np.abs(m.Q / tt)))
            + float(np.max(np.abs(L @ S @ L.T / tt))) + 1e-300)  # fmt: skip
    poles = np.linalg.eigvals(m.A - K @ C)
    rel = float(np.max(np.abs(resid / tt))) / size
    rho = float(np.max(np.abs(poles)))
    # 1e-8: a converged Riccati solution satisfies its equation to a few hundred ulp of its terms
    if not np.all(np.isfinite(P)) or rel > 1e-8 or rho >= 1.0:
        raise SolverError(
            f"the steady-state Riccati solution is not stabilising (largest predictor pole {rho:.6g}, "
            f"relative residual {rel:.3g}); {hint}"
        )
    for a in (P, Pf, L, K, S, poles):
        a.setflags(write=False)
    return SteadyState(P_pred=P, P_filt=Pf, L=L, K=K, S=S, poles=poles)


def steady_state_filter(
    data: Experiment,
    model: LinearGaussianModel | IdentifiedModel,
    *,
    x0: ArrayLike | None = None,
    backend: Literal["fast", "filterpy"] = "fast",
    smooth: bool = False,
    x_true: ArrayLike | None = None,
    match: Literal["names", "order"] = "names",
    level: float = 0.95,
) -> FilterResult:
    """Steady-state (constant-gain) Kalman filter over a record.

    The gains come from :func:`steady_state`; the recursion ``x_pred[k+1] = A x_pred[k] + B (u[k]
    - u0) + K e[k]``, ``x_filt[k] = x_pred[k] + L e[k]`` is an LTI filter, run compiled
    (``"fast"``, >= 2e6 samples/s for nx = 6, ny = 2; see bench/bench_estimation.py) or by
    filterpy's ``update_steadystate``/``predict_steadystate`` (``"filterpy"``). It equals the
    time-varying filter once that has converged; before, its covariances are the steady ones.

    Parameters are those of :func:`kalman_filter` (there is no ``P0``: the covariance is the
    steady one from the start). The covariances in the result are broadcast views.
    """
    m = _as_model(model)
    _check_backend(backend)
    u, y = _signals(data, m.input_names, m.output_names, m.dt, match)
    U, Z = _measurements(m, u, y)
    xi = np.ascontiguousarray(m.x0.copy() if x0 is None else _vector("x0", x0, m.nx))
    xt = _check_truth(x_true, Z.shape[0], m.nx)
    ss = steady_state(m)
    N, ny, nx = Z.shape[0], m.ny, m.nx
    Sinv = np.linalg.inv(ss.S)
    Sinv = np.ascontiguousarray(0.5 * (Sinv + Sinv.T))
    run = _Run(
        xp=np.empty((N, nx)),
        Pp=np.broadcast_to(ss.P_pred, (N, nx, nx)),
        xf=np.empty((N, nx)),
        Pf=np.broadcast_to(ss.P_filt, (N, nx, nx)),
        E=np.empty((N, ny)),
        S=np.broadcast_to(ss.S, (N, ny, ny)),
        nis=np.empty(N),
        logdet=float(np.linalg.slogdet(ss.S)[1]),
    )
    if backend == "filterpy":
        from filterpy.kalman import KalmanFilter

        kf = KalmanFilter(dim_x=nx, dim_z=ny, dim_u=m.nu + ny)
        kf.x = xi.copy()
        kf.F = np.array(m.A_dec)
        kf.H = np.array(m.C)
        kf.K = np.array(ss.L)
        Ba = np.hstack([m.B, m.J])
        ua = np.empty(m.nu + ny)
        for k in range(N):
            run.xp[k] = kf.x
            kf.update_steadystate(Z[k])
            run.xf[k] = kf.x
            run.E[k] = kf.y
            ua[: m.nu] = U[k]
            ua[m.nu :] = Z[k]
            kf.predict_steadystate(u=ua, B=Ba)
        run.nis = np.einsum("ij,jk,ik->i", run.E, Sinv, run.E)
    else:
        c = _writable
        _ss_kernel(c(m.A), c(m.B), c(m.C), c(ss.L), c(ss.K), Sinv, Z, U, xi, run.xp, run.xf, run.E, run.nis)
    res = _finish("ss", backend, run, m, data, xt, level, steady=ss)
    return rts_smoother(res, m) if smooth else res


#: a predicted covariance whose condition number exceeds 1/RTS_RCOND is inverted by its
#: pseudo-inverse in the smoother gain (beyond 1e12 a direct solve keeps fewer than 4 of 16 digits;
#: a singular one occurs for an innovations model, whose state is a function of the past outputs)
RTS_RCOND = 1e-12


def rts_smoother(result: FilterResult, model: LinearGaussianModel | IdentifiedModel) -> FilterResult:
    """Rauch-Tung-Striebel smoother on a linear filter's result.

    ``G_k = P_filt[k] A~^T P_pred[k+1]^-1``, ``x_smooth[k] = x_filt[k] + G_k (x_smooth[k+1] -
    x_pred[k+1])``, ``P_smooth[k] = P_filt[k] + G_k (P_smooth[k+1] - P_pred[k+1]) G_k^T`` (Rauch,
    Tung & Striebel 1965; Sarkka 2013, Theorem 8.2), on the decorrelated model, whose input
    ``J z_k`` is known given all the data, so correlated noise is smoothed exactly.

    Parameters
    ----------
    result : FilterResult
        Of :func:`kalman_filter` or :func:`steady_state_filter` with the same ``model``.
    model : LinearGaussianModel or IdentifiedModel

    Returns
    -------
    FilterResult
        ``result`` with ``x_smooth`` and ``P_smooth``.
    """
    m = _as_model(model)
    if not isinstance(result, FilterResult) or result.kind not in ("kf", "ss"):
        raise OptionError("rts_smoother needs the FilterResult of kalman_filter or steady_state_filter")
    if result.nx != m.nx or result.ny != m.ny:
        raise DimensionError(
            f"the result has {result.nx} states and {result.ny} outputs but the model {m.nx} and {m.ny}; "
            "smooth with the model that was filtered"
        )
    At = m.A_dec
    N, nx = result.N, result.nx
    if result.kind == "ss" and result.steady is not None:
        Pf = np.ascontiguousarray(result.steady.P_filt)[None]
        Pp = np.ascontiguousarray(result.steady.P_pred)[None]
        G = _smoother_gains(Pf, Pp, At)
    else:
        Pf = np.ascontiguousarray(result.P_filt)
        Pp = np.ascontiguousarray(result.P_pred)
        G = _smoother_gains(Pf[:-1], Pp[1:], At) if N > 1 else np.zeros((1, nx, nx))
    xs = np.empty((N, nx))
    Ps = np.empty((N, nx, nx))
    _rts_kernel(
        np.ascontiguousarray(G),
        np.ascontiguousarray(result.x_filt),
        Pf,
        np.ascontiguousarray(result.x_pred),
        Pp,
        xs,
        Ps,
    )
    lock((xs, Ps))
    return dataclasses.replace(result, x_smooth=xs, P_smooth=Ps)


def _smoother_gains(Pf: Array, Pp_next: Array, At: Array) -> Array:
    """``G_k = Pf_k A~^T Pp_{k+1}^-1`` for a stack, by ``G_k^T = solve(Pp_{k+1}, A~ Pf_k)``."""
    return _gains(np.einsum("ij,kjl->kil", At, Pf), Pp_next)  # A~ Pf_k (Pp and Pf are symmetric)


def _gains(rhs: Array, Pp_next: Array) -> Array:
    """Smoother gains ``G_k = rhs_k^T Pp_{k+1}^-1`` for a stack, ``rhs_k`` the transposed
    cross-covariance ``cov(x_{k+1}, x_k | y_0..y_k)`` (``A~ Pf_k`` for a linear model); a nearly
    singular ``Pp_{k+1}`` is inverted by its pseudo-inverse (:data:`RTS_RCOND`).

    Singularity is judged on the correlation matrix ``D^-1 Pp D^-1`` (``D = sqrt(diag Pp)``):
    states in different units (an angle of 1e-4 rad and a pressure of 1e5 Pa) give a covariance
    whose eigenvalues span twenty decades without being near singular, and a pseudo-inverse of
    the raw matrix would discard the small-variance states. ``Pp^-1 rhs = D^-1 (D^-1 Pp
    D^-1)^-1 D^-1 rhs``.
    """
    d = np.sqrt(np.maximum(np.diagonal(Pp_next, axis1=1, axis2=2), 0.0))
    d = np.where(d > 0, d, 1.0)
    Pn = Pp_next / (d[:, :, None] * d[:, None, :])
    rn = rhs / d[:, :, None]
    lam = np.linalg.eigvalsh(Pn)
    lmax = np.maximum(lam[:, -1], 0.0)
    bad = lam[:, 0] <= RTS_RCOND * lmax
    Gt = np.empty_like(rhs)
    good = ~bad
    if np.any(good):
        Gt[good] = np.linalg.solve(Pn[good], rn[good])
    if np.any(bad):
        Gt[bad] = np.linalg.pinv(Pn[bad], rtol=RTS_RCOND, hermitian=True) @ rn[bad]
    Gt /= d[:, :, None]
    return np.ascontiguousarray(np.transpose(Gt, (0, 2, 1)))
