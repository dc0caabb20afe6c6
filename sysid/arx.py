"""MIMO ARX models by least squares or instrumental variables, structure search and delay estimation.

The model (Ljung, *System Identification*, 2nd ed., 1999, ch. 4: the multivariable ARX model) relates the
deviations ``y - y0``, ``u - u0`` from the operating point by

    A(q) y(t) = B(q) u(t) + e(t),   A(q) = I + A_1 q^-1 + ... ,   B(q) = B_0 + B_1 q^-1 + ...

where entry ``(i, j)`` of ``A(q) - I`` has the ``na[i, j]`` coefficients of lags ``1..na[i, j]``
and entry ``(i, j)`` of ``B(q)`` the ``nb[i, j]`` coefficients of lags
``nk[i, j] .. nk[i, j] + nb[i, j] - 1``, as MATLAB's ``arx(data, [na nb nk])`` with its
``ny x ny`` and ``ny x nu`` order matrices (scalars are expanded to full matrices).

Estimation
----------
Output ``i`` is the linear regression ``y_i(t) = phi_i(t)^T theta_i + e_i(t)``. All regressors
(the union over outputs, then the outputs) are stacked, experiment by experiment with no row
straddling two records, and reduced to their R factor block by block
(:class:`sysid._lti.QRAccumulator`); each output's least-squares problem is then a small QR of the
selected columns of ``R`` (Golub & Van Loan, *Matrix Computations*, 4th ed., sec. 5.3), never
the normal equations. The parameter covariance is
``cov(theta_i, theta_j) = (Phi_i^T Phi_i)^-1 Phi_i^T Phi_j (Phi_j^T Phi_j)^-1 Lambda_ij``
(the asymptotic covariance of least squares, Ljung 1999, ch. 9; the cross terms follow the same
way).

``method="iv"`` replaces the lagged outputs in the instruments by the simulated outputs of the
least-squares model (Söderström & Stoica, *System Identification*, 1989, ch. 8);
``method="iv4"`` is the four-stage IV4 (Ljung 1999, ch. 15; MATLAB's ``iv4``): LS, IV
with simulated instruments, an AR model ``L_i(q)`` of order ``max na_i + max nb_i`` of each
output's equation error, and the IV estimate on data prefiltered by ``L_i``. IV solutions are
computed as ``(Q_z^T Phi) theta = Q_z^T y`` with ``Z = Q_z R_z`` (no cross-product matrices), and
their covariance is ``Lambda_ii (Q_z^T Phi)^-1 (Q_z^T Phi)^-T``.

State-space form
----------------
:attr:`ARXResult.model` is the exact innovations form of the ARX predictor in block observer
form (Kailath, *Linear Systems*, 1980, ch. 6): with ``L`` the largest lag and ``A_k``, ``B_k``
zero beyond their degree,

    F = [[-A_1, I, 0, ..], [-A_2, 0, I, ..], .., [-A_L, 0, .., 0]],   G_k = B_k - A_k B_0,
    K_k = -A_k,   C = [I, 0, .., 0],   D = B_0,

so ``x[t+1] = F x[t] + G u[t] + K e[t]``, ``y[t] = C x[t] + D u[t] + e[t]`` reproduces the ARX
equation and its one-step predictor exactly (``nx = ny L``; the poles are the roots of
``det(z^L A(z^-1))``, extra ones at 0 when the degrees differ).

Order search
------------
:func:`arxstruc` fits every structure of a grid from one R factor of the union regressor (rows
from the largest lag, so all candidates see the same samples) and scores it by
``AIC = N ln det Lambda + 2 d``, ``BIC = N ln det Lambda + d ln N``,
``FPE = det Lambda (1 + d/N) / (1 - d/N)`` (Akaike's AIC and FPE, Rissanen's MDL; Ljung 1999,
ch. 16), and on
validation data by the one-step prediction loss ``det Lambda_val`` (MATLAB's ``arxstruc``) and
the simulation fit. :func:`selstruc` picks one. :func:`delayest` scans the delay of each
input-output pair as MATLAB's ``delayest`` (ARX ``na``, ``nb`` fixed, smallest loss).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
import scipy.linalg
import scipy.signal
from numpy.typing import ArrayLike, NDArray

from sysid import _lti
from sysid._frozen import lock_fields
from sysid._lti import Offset, Prepared
from sysid.data import Experiment
from sysid.errors import DimensionError, IdentifiabilityWarning, IdentificationError, OptionError
from sysid.models import IdentifiedModel

__all__ = ["arx", "ARXResult", "arxstruc", "ARXStructures", "selstruc", "delayest", "arx_statespace"]

Method = Literal["ls", "iv", "iv4"]
StructCriterion = Literal["aic", "bic", "fpe", "val", "val_loss"]
#: floor on prediction-error variances relative to the output variances (noise-free data)
LAMBDA_FLOOR = 1e-16


# ---------------------------------------------------------------------------------------------
# orders
# ---------------------------------------------------------------------------------------------
def _order_matrix(name: str, value: Any, shape: tuple[int, int]) -> NDArray[np.int64]:
    """A scalar or an integer matrix of the given shape, entries >= 0."""
    arr = np.asarray(value)
    if arr.dtype == bool or not (np.issubdtype(arr.dtype, np.integer) or np.issubdtype(arr.dtype, np.floating)):
        raise OptionError(f"{name}={value!r} must be a non-negative integer or an integer matrix {shape}")
    if arr.ndim == 0:
        arr = np.full(shape, arr)
    elif arr.ndim == 1 and shape[0] == 1 and arr.size == shape[1]:
        arr = arr.reshape(shape)
    if arr.shape != shape:
        raise DimensionError(f"{name} has shape {arr.shape} but should be {shape} (or a scalar)")
    if not np.all(np.isfinite(arr)) or np.any(arr != np.round(arr)) or np.any(arr < 0):
        raise OptionError(f"{name} must hold non-negative integers, got {arr.tolist()}")
    return arr.astype(np.int64)


class _Columns:
    """The union regressor: lagged outputs ``y_j(t-k)``, lagged inputs ``u_j(t-k)``, lagged
    instruments ``x_j(t-k)`` (IV), then the targets ``y_i(t)``."""

    def __init__(self, ylags: dict[int, list[int]], ulags: dict[int, list[int]], ny: int, iv: bool) -> None:
        self.cols: list[tuple[str, int, int]] = []
        for j in sorted(ulags):
            self.cols += [("u", j, k) for k in ulags[j]]
        if iv:
            for j in sorted(ylags):
                self.cols += [("x", j, k) for k in ylags[j]]
        for j in sorted(ylags):
            self.cols += [("y", j, k) for k in ylags[j]]
        self.cols += [("t", i, 0) for i in range(ny)]
        self.index = {c: k for k, c in enumerate(self.cols)}
        lags = [k for kind, _, k in self.cols if kind != "t"]
        self.L = max(lags) if lags else 0

    def fill(
        self,
        out: NDArray[np.float64],
        a: int,
        b: int,
        u: NDArray[np.float64],
        y: NDArray[np.float64],
        x: NDArray[np.float64] | None,
    ) -> None:
        """Rows ``t = a .. b-1`` of the regressor of one record into ``out``."""
        src = {"u": u, "y": y, "x": x, "t": y}
        for c, (kind, j, k) in enumerate(self.cols):
            sign = -1.0 if kind in ("y", "x") else 1.0  # y(t) = -a y(t-k) + b u(t-k)
            out[:, c] = src[kind][a - k : b - k, j]
            if sign < 0:
                out[:, c] *= -1.0


def _union(na: NDArray[np.int64], nb: NDArray[np.int64], nk: NDArray[np.int64]) -> tuple[dict, dict]:
    ny, nu = nb.shape
    ylags = {j: list(range(1, int(na[:, j].max()) + 1)) for j in range(ny) if na[:, j].max() > 0}
    ulags = {}
    for j in range(nu):
        ks = sorted({int(nk[i, j]) + m for i in range(ny) for m in range(int(nb[i, j]))})
        if ks:
            ulags[j] = ks
    return ylags, ulags


def _regression_r(
    cols: _Columns,
    us: Sequence[NDArray[np.float64]],
    ys: Sequence[NDArray[np.float64]],
    xs: Sequence[NDArray[np.float64]] | None = None,
    start: int | None = None,
) -> tuple[NDArray[np.float64], int]:
    """R factor of the stacked regressors of all records (rows from ``start`` = the largest lag)."""
    L = cols.L if start is None else start
    longest = max((u.shape[0] - L for u in us), default=1)
    acc = _lti.QRAccumulator(len(cols.cols), rows_per_block=min(_lti.block_rows(len(cols.cols)), max(longest, 1)))
    rows = 0
    for e, (u, y) in enumerate(zip(us, ys, strict=True)):
        x = None if xs is None else xs[e]
        N = u.shape[0]
        for a in range(L, N, acc.b):
            b = min(N, a + acc.b)
            cols.fill(acc.block(b - a), a, b, u, y, x)
            acc.commit(b - a)
            rows += b - a
    return acc.R, rows


def _subset(cols: _Columns, i: int, na, nb, nk, kind_y: str = "y") -> list[int]:
    """Column indices of output ``i``'s regressor (``kind_y`` "y" for phi, "x" for instruments)."""
    ny, nu = nb.shape
    idx = [cols.index[("u", j, int(nk[i, j]) + m)] for j in range(nu) for m in range(int(nb[i, j]))]
    idx += [cols.index[(kind_y, j, k)] for j in range(ny) for k in range(1, int(na[i, j]) + 1)]
    return idx


def _solve_ls(
    R: NDArray[np.float64], S: list[int], t: int
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """LS of column ``t`` on columns ``S`` of the factored data: (theta, residual coefficients in
    the Q basis, the triangular factor of the regressors)."""
    p = len(S)
    r = scipy.linalg.qr(R[:, S + [t]], mode="r")[0][: p + 1] if p else np.zeros((1, 1))
    Rs = r[:p, :p]
    if p:
        d = np.abs(np.diag(Rs))
        if d.min() <= 1e-12 * d.max():
            warnings.warn(
                "the ARX regressors are nearly linearly dependent (poor excitation or too high orders); "
                "the estimate is the minimum-norm one",
                IdentifiabilityWarning,
                stacklevel=4,
            )
            theta = np.linalg.lstsq(Rs, r[:p, p], rcond=1e-12)[0]
        else:
            theta = scipy.linalg.solve_triangular(Rs, r[:p, p])
    else:
        theta = np.zeros(0)
    res = R[:, t] - R[:, S] @ theta
    return theta, res, Rs


def _solve_iv(
    R: NDArray[np.float64], Z: list[int], S: list[int], t: int
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """IV of column ``t`` on columns ``S`` with instruments ``Z``: (theta, residual coefficients,
    ``Q_z^T Phi``)."""
    Qz, _ = np.linalg.qr(R[:, Z])
    M = Qz.T @ R[:, S]
    rhs = Qz.T @ R[:, t]
    try:
        theta = np.linalg.solve(M, rhs)
    except np.linalg.LinAlgError:
        raise IdentificationError(
            "the instrumental-variable equations are singular (instruments uncorrelated with the regressors); "
            "use method='ls' (--arx-method ls)"
        ) from None
    return theta, R[:, t] - R[:, S] @ theta, M


# ---------------------------------------------------------------------------------------------
# result
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True, eq=False)
class ARXResult:
    """An estimated ARX model.

    Attributes
    ----------
    A : ndarray, shape (L + 1, ny, ny)
        ``A[k]`` multiplies ``q^-k``; ``A[0] = I``.
    B : ndarray, shape (L + 1, ny, nu)
        ``B[k]`` multiplies ``q^-k`` (zero for ``k < nk``).
    na, nb, nk : ndarray of int, shapes (ny, ny), (ny, nu), (ny, nu)
    params : ndarray, shape (d,)
        Free parameters, output by output: ``b`` then ``a`` coefficients (see ``param_names``).
    param_names : tuple of str
        ``"b[y1,u1,q^-1]"``, ``"a[y1,y2,q^-2]"``, ...
    cov : ndarray, shape (d, d)
        Parameter covariance.
    noise_cov : ndarray, shape (ny, ny)
        Innovations covariance, ``E^T E / (N - d_i)`` per output pair (unbiased for equal
        regressors).
    loss : float
        ``det(E^T E / N)``, the loss function of the estimate.
    aic, bic, fpe : float
        Akaike's AIC and FPE and the BIC/MDL (Ljung 1999, ch. 16) with ``d = len(params)``.
    N : int
        Regression rows (all records).
    method : str
        ``"ls"``, ``"iv"`` or ``"iv4"``.
    model : IdentifiedModel
        The innovations form (module docstring), with operating point, initial state and fits.
    """

    A: NDArray[np.float64]
    B: NDArray[np.float64]
    na: NDArray[np.int64]
    nb: NDArray[np.int64]
    nk: NDArray[np.int64]
    params: NDArray[np.float64]
    param_names: tuple[str, ...]
    cov: NDArray[np.float64]
    noise_cov: NDArray[np.float64]
    loss: float
    aic: float
    bic: float
    fpe: float
    N: int
    method: str
    model: IdentifiedModel

    def __post_init__(self) -> None:
        lock_fields(self)

    @property
    def poles(self) -> NDArray[np.complex128]:
        """Roots of ``det(z^L A(z^-1))`` (the eigenvalues of the state-space form)."""
        return self.model.poles

    @property
    def std(self) -> NDArray[np.float64]:
        """Standard deviations of ``params``."""
        return np.sqrt(np.clip(np.diag(self.cov), 0.0, None))


def arx_statespace(A: NDArray[np.float64], B: NDArray[np.float64]) -> tuple[NDArray[np.float64], ...]:
    """Block observer form ``(F, G, C, D, K)`` of ``A(q) y = B(q) u + e`` (module docstring).

    Parameters
    ----------
    A : ndarray, shape (L + 1, ny, ny), ``A[0] = I``
    B : ndarray, shape (L + 1, ny, nu)
    """
    L = A.shape[0] - 1
    ny, nu = B.shape[1], B.shape[2]
    n = ny * L
    F = np.zeros((n, n))
    G = np.zeros((n, nu))
    K = np.zeros((n, ny))
    B0 = B[0]
    for k in range(1, L + 1):
        r = slice((k - 1) * ny, k * ny)
        F[r, :ny] = -A[k]
        if k < L:
            F[r, k * ny : (k + 1) * ny] = np.eye(ny)
        G[r] = B[k] - A[k] @ B0
        K[r] = -A[k]
    C = np.zeros((ny, n))
    if n:
        C[:, :ny] = np.eye(ny)
    return F, G, C, B0.copy(), K


def _polys(thetas, na, nb, nk, L):
    ny, nu = nb.shape
    A = np.zeros((L + 1, ny, ny))
    A[0] = np.eye(ny)
    B = np.zeros((L + 1, ny, nu))
    for i in range(ny):
        th = thetas[i]
        c = 0
        for j in range(nu):
            for m in range(int(nb[i, j])):
                B[int(nk[i, j]) + m, i, j] = th[c]
                c += 1
        for j in range(ny):
            for k in range(1, int(na[i, j]) + 1):
                A[k, i, j] = th[c]
                c += 1
    return A, B


def _names(prep: Prepared, na, nb, nk) -> list[str]:
    ny, nu = nb.shape
    out = []
    for i in range(ny):
        yi = prep.output_names[i]
        out += [
            f"b[{yi},{prep.input_names[j]},q^-{int(nk[i, j]) + m}]" for j in range(nu) for m in range(int(nb[i, j]))
        ]
        out += [f"a[{yi},{prep.output_names[j]},q^-{k}]" for j in range(ny) for k in range(1, int(na[i, j]) + 1)]
    return out


def _criteria(loss_det: float, d: int, N: int) -> tuple[float, float, float]:
    ld = math.log(loss_det) if loss_det > 0 else -np.inf
    aic = N * ld + 2 * d  # Akaike's information criterion (Ljung 1999, ch. 16)
    bic = N * ld + d * math.log(N)  # Rissanen's MDL / Schwarz's BIC
    fpe = loss_det * (1 + d / N) / (1 - d / N) if d < N else np.inf  # Akaike's final prediction error
    return aic, bic, fpe


def _floored_det(E2: NDArray[np.float64], floor: NDArray[np.float64]) -> float:
    return float(np.linalg.det(0.5 * (E2 + E2.T) + np.diag(floor)))


# ---------------------------------------------------------------------------------------------
# estimation
# ---------------------------------------------------------------------------------------------
def _simulate_arx(A, B, us, ys):
    """Deterministic (noise-free) simulation of the ARX model from zero state, per record."""
    F, G, C, D, _ = arx_statespace(A, B)
    out = []
    for u in us:
        x = _lti.simulate(F, G, C, D, u)[0]
        if not np.all(np.isfinite(x)) or _lti.spectral_radius(F) >= 1.0:
            raise IdentificationError(
                "instrumental variables need a stable first-stage ARX model, but it is unstable; "
                "use method='ls' (--arx-method ls)"
            )
        out.append(x)
    return out


def _estimate(
    prep: Prepared, na, nb, nk, method: str
) -> tuple[list[NDArray[np.float64]], NDArray[np.float64], NDArray[np.float64], int, list[int]]:
    """Parameters per output, residual cross-products, covariance, rows and parameters per output."""
    ny, nu = prep.ny, prep.nu
    ylags, ulags = _union(na, nb, nk)
    cols = _Columns(ylags, ulags, ny, iv=False)
    us, ys = list(prep.u), list(prep.y)
    L = cols.L
    rows = sum(max(0, N - L) for N in prep.lengths)
    p = [int(na[i].sum() + nb[i].sum()) for i in range(ny)]
    if rows <= max(p):
        raise IdentificationError(
            f"the ARX orders are too large for the data: {max(p)} parameters per output but only {rows} "
            f"regression rows (records of {list(prep.lengths)} samples, largest lag {L}); lower na/nb/nk"
        )
    R, rows = _regression_r(cols, us, ys)
    subsets = [_subset(cols, i, na, nb, nk) for i in range(ny)]
    targets = [cols.index[("t", i, 0)] for i in range(ny)]
    thetas, res, invs = [], [], []
    for i in range(ny):
        th, r, Rs = _solve_ls(R, subsets[i], targets[i])
        thetas.append(th)
        res.append(r)
        invs.append(("ls", Rs, 0.0))
    if method in ("iv", "iv4"):
        A1, B1 = _polys(thetas, na, nb, nk, L)
        xs = _simulate_arx(A1, B1, us, ys)
        colsz = _Columns(ylags, ulags, ny, iv=True)
        Rz, _ = _regression_r(colsz, us, ys, xs, start=L)
        thetas, res, invs = [], [], []
        for i in range(ny):
            Z = _subset(colsz, i, na, nb, nk, "x")
            S = _subset(colsz, i, na, nb, nk, "y")
            th, r, M = _solve_iv(Rz, Z, S, colsz.index[("t", i, 0)])
            thetas.append(th)
            res.append(r)
            invs.append(("iv", M, float(r @ r) / max(rows - p[i], 1)))
        if method == "iv4":
            A2, B2 = _polys(thetas, na, nb, nk, L)
            xs = _simulate_arx(A2, B2, us, ys)
            thetas, res, invs = [], [], []
            for i in range(ny):
                # equation error w_i = A2_i(q) y - B2_i(q) u and its AR model L_i(q) w_i = e_i
                order = int(na[i].max() + nb[i].max())
                ws = []
                for u, y in zip(us, ys, strict=True):
                    w = sum(scipy.signal.lfilter(A2[:, i, j], [1.0], y[:, j]) for j in range(ny))
                    w = w - sum(scipy.signal.lfilter(B2[:, i, j], [1.0], u[:, j]) for j in range(nu))
                    ws.append(np.asarray(w)[L:])
                Lpoly = _ar_fit(ws, order)
                fu = [scipy.signal.lfilter(Lpoly, [1.0], u, axis=0) for u in us]
                fy = [scipy.signal.lfilter(Lpoly, [1.0], y, axis=0) for y in ys]
                fx = [scipy.signal.lfilter(Lpoly, [1.0], x, axis=0) for x in xs]
                # filtered regressors: rows from L + order so the filter start-up is left out
                Rf, rows_f = _regression_r(colsz, fu, fy, fx, start=L + order)
                Z = _subset(colsz, i, na, nb, nk, "x")
                S = _subset(colsz, i, na, nb, nk, "y")
                th, rf, M = _solve_iv(Rf, Z, S, colsz.index[("t", i, 0)])
                thetas.append(th)
                # covariance from the prefiltered (whitened) equation error (Ljung 1999, ch. 15)
                invs.append(("iv", M, float(rf @ rf) / max(rows_f - p[i], 1)))
            # residuals of the final estimate on the unfiltered equation, for the noise covariance
            Rr, _ = _regression_r(colsz, us, ys, xs, start=L)
            res = [
                Rr[:, colsz.index[("t", i, 0)]] - Rr[:, _subset(colsz, i, na, nb, nk, "y")] @ thetas[i]
                for i in range(ny)
            ]
    E2 = np.array([[res[i] @ res[j] for j in range(ny)] for i in range(ny)])
    # parameter covariance (module docstring)
    d = sum(p)
    cov = np.zeros((d, d))
    offs = np.cumsum([0] + p)
    denom = [max(rows - p[i], 1) for i in range(ny)]
    if method == "ls":
        Pinv = [scipy.linalg.solve_triangular(Rs, np.eye(Rs.shape[0])) if Rs.size else Rs for _, Rs, _ in invs]
        # (Phi_i^T Phi_i)^-1 Phi_i^T = Rinv_i Rinv_i^T Phi_i^T; Phi_i^T Phi_j = R[:,S_i]^T R[:,S_j]
        for i in range(ny):
            for j in range(ny):
                if not p[i] or not p[j]:
                    continue
                lam = E2[i, j] / math.sqrt(denom[i] * denom[j])
                Gi = Pinv[i] @ Pinv[i].T
                Gj = Pinv[j] @ Pinv[j].T
                cross = R[:, subsets[i]].T @ R[:, subsets[j]]
                cov[offs[i] : offs[i + 1], offs[j] : offs[j + 1]] = lam * (Gi @ cross @ Gj)
    else:
        for i in range(ny):
            if p[i]:
                Mi = np.linalg.inv(invs[i][1])
                cov[offs[i] : offs[i + 1], offs[i] : offs[i + 1]] = invs[i][2] * (Mi @ Mi.T)
    return thetas, E2, cov, rows, p


def _ar_fit(ws: Sequence[NDArray[np.float64]], order: int) -> NDArray[np.float64]:
    """Monic AR polynomial ``[1, l_1, .., l_order]`` of ``L(q) w = e`` by least squares (QR)."""
    if order == 0:
        return np.ones(1)
    acc = _lti.QRAccumulator(order + 1)
    for w in ws:
        if w.shape[0] <= order:
            continue
        rows = np.column_stack([-w[order - k : w.shape[0] - k] for k in range(1, order + 1)] + [w[order:]])
        acc.add(rows)
    R = acc.R
    coef = _lti._tri_lstsq(R[:order, :order], R[:order, order])
    return np.concatenate([[1.0], coef])


def arx(
    data: Experiment | Sequence[Experiment],
    na: int | ArrayLike,
    nb: int | ArrayLike,
    nk: int | ArrayLike = 1,
    *,
    method: Method = "ls",
    offset: Offset = "mean",
    val: Experiment | Sequence[Experiment] | None = None,
) -> ARXResult:
    """Estimate a MIMO ARX model.

    Parameters
    ----------
    data : Experiment or sequence of Experiment
        Estimation records; regressors are built per record (no row straddles two records).
    na : int or array_like (ny, ny)
        Orders of the entries of ``A(q) - I``.
    nb : int or array_like (ny, nu)
        Numbers of coefficients of the entries of ``B(q)``.
    nk : int or array_like (ny, nu)
        Input delays in samples (``0``: direct feedthrough).
    method : {"ls", "iv", "iv4"}
        Least squares, simple instrumental variables, or Ljung's IV4 (module docstring).
    offset : {"mean", "none", "linear"}
        Operating point handling; ``u0``, ``y0`` are stored in the model.
    val : Experiment or sequence of Experiment, optional
        Validation records (raw) for ``model.fit["validation"]``.

    Returns
    -------
    ARXResult

    Raises
    ------
    IdentificationError
        More parameters than regression rows, a constant input or output, an unstable first
        stage for IV.
    DimensionError, OptionError
        Order matrices of the wrong shape or with negative / non-integer entries.

    Examples
    --------
    >>> import numpy as np
    >>> from sysid.data import Experiment
    >>> from sysid.arx import arx
    >>> rng = np.random.default_rng(1)
    >>> u = rng.standard_normal(500)
    >>> y = np.zeros(500)
    >>> for t in range(2, 500):
    ...     y[t] = 1.5 * y[t - 1] - 0.7 * y[t - 2] + u[t - 1] + 0.5 * u[t - 2]
    >>> r = arx(Experiment(u=u, y=y, dt=1.0), 2, 2, 1, offset="none")
    >>> np.round(r.A[1:, 0, 0], 8).tolist(), np.round(r.B[1:, 0, 0], 8).tolist()
    ([-1.5, 0.7], [1.0, 0.5])
    """
    if method not in ("ls", "iv", "iv4"):
        raise OptionError(f"unknown ARX method {method!r}; use 'ls', 'iv' or 'iv4'")
    prep = _lti.prepare(data, offset)
    ny, nu = prep.ny, prep.nu
    if val is not None:
        _lti.val_records(val, prep)  # checked before the work
    na_m = _order_matrix("na", na, (ny, ny))
    nb_m = _order_matrix("nb", nb, (ny, nu))
    nk_m = _order_matrix("nk", nk, (ny, nu))
    if method != "ls" and not nb_m.any():
        raise OptionError("instrumental variables need input terms (nb > 0); use method='ls' (--arx-method ls)")
    # nb input coefficients per channel need an input persistently exciting of order nb (Ljung
    # 1999, sec. 13.4): otherwise the B polynomials are not determined by the data
    _lti.check_excitation_order(prep.u, int(nb_m.max()), f"nb={int(nb_m.max())}")
    thetas, E2, cov, rows, p = _estimate(prep, na_m, nb_m, nk_m, method)
    L = max(int(na_m.max()), int((nk_m + nb_m - 1)[nb_m > 0].max()) if nb_m.any() else 0)
    A, B = _polys(thetas, na_m, nb_m, nk_m, L)
    d = sum(p)
    lam_ml = E2 / rows
    floor = LAMBDA_FLOOR * prep.y_rms**2
    loss = float(np.linalg.det(lam_ml))
    aic, bic, fpe = _criteria(_floored_det(lam_ml, floor), d, rows)
    denom = np.sqrt(np.outer([max(rows - pi, 1) for pi in p], [max(rows - pi, 1) for pi in p]))
    noise_cov = E2 / denom
    F, G, C, D, K = arx_statespace(A, B)
    orders = {
        "na": na_m.tolist() if ny > 1 or na_m.size != 1 else int(na_m[0, 0]),
        "nb": nb_m.tolist() if nb_m.size != 1 else int(nb_m[0, 0]),
        "nk": nk_m.tolist() if nk_m.size != 1 else int(nk_m[0, 0]),
        "nx": int(F.shape[0]),
    }
    options = {"method": method, "offset": offset}
    model = _lti.finish(
        F,
        G,
        C,
        D,
        K,
        noise_cov,
        prep,
        method="arx",
        orders=orders,
        options=options,
        val=val,
        extra={"arx": {"loss": loss, "aic": aic, "bic": bic, "fpe": fpe, "rows": rows, "method": method}},
    )
    return ARXResult(
        A=A,
        B=B,
        na=na_m,
        nb=nb_m,
        nk=nk_m,
        params=np.concatenate(thetas) if thetas else np.zeros(0),
        param_names=tuple(_names(prep, na_m, nb_m, nk_m)),
        cov=cov,
        noise_cov=noise_cov,
        loss=loss,
        aic=aic,
        bic=bic,
        fpe=fpe,
        N=rows,
        method=method,
        model=model,
    )


# ---------------------------------------------------------------------------------------------
# structure search
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True, eq=False)
class ARXStructures:
    """Scores of a grid of ARX structures (see :func:`arxstruc`).

    Attributes
    ----------
    orders : ndarray of int, shape (k, 3)
        ``(na, nb, nk)`` per candidate (scalars, expanded to full matrices in the fits); for a
        fixed delay matrix ``nk`` is reported as -1 and stored in ``nk_matrix``.
    npar : ndarray of int, shape (k,)
    loss, aic, bic, fpe : ndarray, shape (k,)
        On the estimation data (``loss = det Lambda``).
    val_loss : ndarray, shape (k,), or None
        ``det`` of the one-step prediction-error covariance on the validation data.
    val_fit : ndarray, shape (k, ny), or None
        Simulation fit [%] on the validation data (initial state estimated).
    N : int
        Regression rows (the same for every candidate).
    nk_matrix : ndarray of int, shape (ny, nu), or None
    """

    orders: NDArray[np.int64]
    npar: NDArray[np.int64]
    loss: NDArray[np.float64]
    aic: NDArray[np.float64]
    bic: NDArray[np.float64]
    fpe: NDArray[np.float64]
    val_loss: NDArray[np.float64] | None
    val_fit: NDArray[np.float64] | None
    N: int
    nk_matrix: NDArray[np.int64] | None

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready table."""
        return {
            "orders": self.orders.tolist(),
            "npar": self.npar.tolist(),
            "loss": self.loss.tolist(),
            "aic": self.aic.tolist(),
            "bic": self.bic.tolist(),
            "fpe": self.fpe.tolist(),
            "val_loss": None if self.val_loss is None else self.val_loss.tolist(),
            "val_fit": None if self.val_fit is None else self.val_fit.tolist(),
            "N": self.N,
            "nk_matrix": None if self.nk_matrix is None else self.nk_matrix.tolist(),
        }


def _int_list(name: str, v: Any, lo: int) -> list[int]:
    vals = [v] if isinstance(v, int | np.integer) and not isinstance(v, bool) else list(v)
    out = sorted({_lti.check_int(f"{name}[{k}]", x, lo) for k, x in enumerate(vals)})
    if not out:
        raise OptionError(f"{name} is empty; give at least one value")
    return out


def arxstruc(
    data: Experiment | Sequence[Experiment],
    val: Experiment | Sequence[Experiment] | None = None,
    *,
    na: int | Sequence[int] = range(1, 11),
    nb: int | Sequence[int] = range(1, 11),
    nk: int | Sequence[int] | ArrayLike = (1,),
    offset: Offset = "mean",
) -> ARXStructures:
    """Fit and score every ARX structure of a grid, as MATLAB's ``arxstruc``.

    Parameters
    ----------
    data : Experiment or sequence of Experiment
        Estimation records.
    val : Experiment or sequence of Experiment, optional
        Validation records (raw) for ``val_loss`` and ``val_fit``.
    na, nb : int or sequence of int
        Values to try (scalars, expanded to all channel pairs).
    nk : int, sequence of int, or integer matrix (ny, nu)
        Delays to try, or one fixed delay matrix (e.g. from :func:`delayest`).
    offset : {"mean", "none", "linear"}

    Returns
    -------
    ARXStructures
    """
    prep = _lti.prepare(data, offset)
    ny, nu = prep.ny, prep.nu
    nas = _int_list("na", na, 0)
    nbs = _int_list("nb", nb, 0)
    nk_arr = np.asarray(nk)
    fixed_nk = None
    if nk_arr.ndim == 2:
        fixed_nk = _order_matrix("nk", nk_arr, (ny, nu))
        nks: list[int] = [-1]
    else:
        nks = _int_list("nk", nk, 0)
    na_max = max(nas)
    nk_lo = int(fixed_nk.min()) if fixed_nk is not None else min(nks)
    nk_hi = int(fixed_nk.max()) if fixed_nk is not None else max(nks)
    ylags = {j: list(range(1, na_max + 1)) for j in range(ny)} if na_max else {}
    ulags = {j: list(range(nk_lo, nk_hi + max(nbs))) for j in range(nu)} if max(nbs) else {}
    cols = _Columns(ylags, ulags, ny, iv=False)
    rows = sum(max(0, N - cols.L) for N in prep.lengths)
    d_max = ny * na_max + nu * max(nbs)
    if rows <= d_max:
        raise IdentificationError(
            f"the largest ARX structure has {d_max} parameters per output but only {rows} regression rows; "
            "lower the grid"
        )
    R, rows = _regression_r(cols, list(prep.u), list(prep.y))
    floor = LAMBDA_FLOOR * prep.y_rms**2
    if val is not None:
        vus, vys = _lti.val_records(val, prep)
        vphi = []
        for u, y in zip(vus, vys, strict=True):
            if y.shape[0] <= cols.L + 1:
                raise IdentificationError(f"a validation record of {y.shape[0]} samples is shorter than the lags")
            out = np.empty((y.shape[0] - cols.L, len(cols.cols)))
            cols.fill(out, cols.L, y.shape[0], u, y, None)
            vphi.append(out)
    table, vloss, vfit = [], [], []
    targets = [cols.index[("t", i, 0)] for i in range(ny)]
    for k_ in nks:
        for a in nas:
            for b in nbs:
                na_m = np.full((ny, ny), a)
                nb_m = np.full((ny, nu), b)
                nk_m = fixed_nk if fixed_nk is not None else np.full((ny, nu), k_)
                S = _subset(cols, 0, na_m, nb_m, nk_m)
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore", IdentifiabilityWarning)
                    sols = [_solve_ls(R, _subset(cols, i, na_m, nb_m, nk_m), targets[i]) for i in range(ny)]
                res = [s[1] for s in sols]
                E2 = np.array([[res[i] @ res[j] for j in range(ny)] for i in range(ny)]) / rows
                d = ny * len(S)
                det = _floored_det(E2, floor)
                aic, bic, fpe = _criteria(det, d, rows)
                table.append((a, b, k_, d, float(np.linalg.det(E2)), aic, bic, fpe))
                if val is not None:
                    thetas = [s[0] for s in sols]
                    Ev = np.zeros((ny, ny))
                    nv = 0
                    for ph in vphi:
                        e = np.column_stack(
                            [
                                ph[:, targets[i]] - ph[:, _subset(cols, i, na_m, nb_m, nk_m)] @ thetas[i]
                                for i in range(ny)
                            ]
                        )
                        Ev += e.T @ e
                        nv += e.shape[0]
                    vloss.append(float(np.linalg.det(Ev / nv)))
                    L = max(a, int((nk_m + b - 1).max()) if b else 0)
                    A, B = _polys(thetas, na_m, nb_m, nk_m, L)
                    F, G, C, D, _ = arx_statespace(A, B)
                    yh, _ = _lti.simulate_records(F, G, C, D, vus, vys)
                    vfit.append(_lti.pooled_fit_rmse(vys, yh)[0])
    t = np.array(table, dtype=float)
    return ARXStructures(
        orders=t[:, :3].astype(np.int64),
        npar=t[:, 3].astype(np.int64),
        loss=t[:, 4],
        aic=t[:, 5],
        bic=t[:, 6],
        fpe=t[:, 7],
        val_loss=np.array(vloss) if val is not None else None,
        val_fit=np.array(vfit) if val is not None else None,
        N=rows,
        nk_matrix=fixed_nk,
    )


def selstruc(s: ARXStructures, criterion: StructCriterion = "bic") -> tuple[int, int, Any]:
    """Pick a structure from :func:`arxstruc`'s table, as MATLAB's ``selstruc``.

    Parameters
    ----------
    s : ARXStructures
    criterion : {"aic", "bic", "fpe", "val", "val_loss"}
        Smallest AIC / BIC (MATLAB's ``'mdl'``) / FPE on the estimation data; ``"val"``: best
        mean simulation fit on the validation data; ``"val_loss"``: smallest one-step prediction
        loss on the validation data (MATLAB's ``selstruc(V, 0)``). Ties go to the fewest
        parameters.

    Returns
    -------
    (na, nb, nk)
        ``nk`` is an int, or the fixed delay matrix (ndarray) of the search.
    """
    if not isinstance(s, ARXStructures):
        raise OptionError(f"selstruc needs the result of arxstruc, got {type(s).__name__}")
    if criterion in ("aic", "bic", "fpe"):
        score = getattr(s, criterion)
    elif criterion == "val":
        if s.val_fit is None:
            raise OptionError("criterion='val' needs arxstruc(..., val=...) with validation data")
        score = -s.val_fit.mean(axis=1)
    elif criterion == "val_loss":
        if s.val_loss is None:
            raise OptionError("criterion='val_loss' needs arxstruc(..., val=...) with validation data")
        score = s.val_loss
    else:
        raise OptionError(f"unknown criterion {criterion!r}; use aic, bic, fpe, val or val_loss")
    order = np.lexsort((s.npar, score))
    k = int(order[0])
    na, nb, nk = (int(v) for v in s.orders[k])
    return na, nb, (s.nk_matrix.copy() if s.nk_matrix is not None else nk)


def delayest(
    data: Experiment | Sequence[Experiment],
    *,
    na: int = 2,
    nb: int = 2,
    nk_min: int = 0,
    nk_max: int = 10,
    offset: Offset = "mean",
) -> NDArray[np.int64]:
    """Input delays by ARX loss, as MATLAB's ``delayest(data, na, nb, nkmin, nkmax)``.

    For output ``i`` and input ``j``, ARX models of ``y_i`` on ``na`` lags of every output, ``nb`` lags of
    ``u_j`` from delay ``nk``, and on all lags ``nk_min .. nk_max + nb - 1`` of the other inputs
    (so they do not act as noise) are fitted for ``nk = nk_min .. nk_max``; the delay with the
    smallest loss is returned (ties: the smaller delay).

    Parameters
    ----------
    data : Experiment or sequence of Experiment
        Estimation records; regressors are built per record (no row straddles two records).
    na : int
        Number of lags of every output in each ARX model (``>= 0``).
    nb : int
        Number of coefficients of the input whose delay is tested (``>= 1``).
    nk_min, nk_max : int
        Smallest and largest delay tried [samples], ``0 <= nk_min <= nk_max``.
    offset : {"mean", "none", "linear"}
        Operating point handling, as in :func:`arx`.

    Returns
    -------
    ndarray of int, shape (ny, nu)
        Delay [samples] from input ``j`` to output ``i``, in ``nk_min .. nk_max``.

    Raises
    ------
    IdentificationError
        Too few samples for the regressions up to ``nk_max``.
    """
    na = _lti.check_int("na", na, 0)
    nb = _lti.check_int("nb", nb, 1)
    nk_min = _lti.check_int("nk_min", nk_min, 0)
    nk_max = _lti.check_int("nk_max", nk_max, nk_min)
    prep = _lti.prepare(data, offset)
    ny, nu = prep.ny, prep.nu
    ylags = {j: list(range(1, na + 1)) for j in range(ny)} if na else {}
    ulags = {j: list(range(nk_min, nk_max + nb)) for j in range(nu)}
    cols = _Columns(ylags, ulags, ny, iv=False)
    rows = sum(max(0, N - cols.L) for N in prep.lengths)
    # each regression: ny na output lags, the other inputs' lags over the whole delay range, nb taps
    d = ny * na + (nu - 1) * (nk_max - nk_min + nb) + nb
    if rows <= d:
        raise IdentificationError(
            f"delay estimation up to nk_max={nk_max} fits {d} parameters per regression but the data give "
            f"{rows} rows; use a longer record or a smaller na, nb or nk_max"
        )
    R, _ = _regression_r(cols, list(prep.u), list(prep.y))
    out = np.zeros((ny, nu), dtype=np.int64)
    for i in range(ny):
        t = cols.index[("t", i, 0)]
        own = [cols.index[("y", jj, k)] for jj in range(ny) for k in range(1, na + 1)]
        for j in range(nu):
            others = [cols.index[("u", jj, k)] for jj in range(nu) if jj != j for k in range(nk_min, nk_max + nb)]
            best, best_nk = np.inf, nk_min
            for nk in range(nk_min, nk_max + 1):
                S = others + [cols.index[("u", j, nk + m)] for m in range(nb)] + own
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore", IdentifiabilityWarning)
                    _, r, _ = _solve_ls(R, S, t)
                loss = float(r @ r)
                if loss < best * (1 - 1e-12):
                    best, best_nk = loss, nk
            out[i, j] = best_nk
    return out
