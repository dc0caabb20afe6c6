"""Subspace identification of MIMO state-space models: N4SID, MOESP and CVA weightings.

One implementation (:func:`n4sid`; :func:`moesp` and :func:`cva` only fix the weighting) of the
combined deterministic-stochastic subspace algorithm of Van Overschee & De Moor [1]_ in the
unifying weighted-SVD form of their ch. 4 (combined deterministic-stochastic identification), which
returns the innovations form

    x[t+1] = A x[t] + B (u[t] - u0) + K e[t],    y[t] = C x[t] + D (u[t] - u0) + y0 + e[t]

with ``cov(e) = noise_cov``, around the operating point ``(u0, y0)`` of the estimation data.

Algorithm
---------
1. **Data.** The operating point (means) is removed and every channel is scaled to unit RMS.
   For each experiment, the block-Hankel data matrix ``D`` has one row per time ``t`` holding
   ``u(t), ..., u(t+s-1), y(t), ..., y(t+s-1)`` (window ``s >= p + f``); rows never straddle two
   experiments. Its R factor (``D = Q R``) is accumulated block of rows by block of rows
   (:class:`sysid._lti.QRAccumulator`), so memory is O(s^2 (nu+ny)^2) whatever N and the cost is
   about one Householder QR of ``D``. Every later step works on columns of ``R``: a signal that is
   a linear combination ``D c`` of data columns is ``Q (R c)``, so projections of data rows are
   small least-squares problems on ``R``'s columns (the "LQ" formulation of [1]_, ch. 6).
2. **Projections** ([1]_, ch. 1 and 4): the oblique projection ``O_f = Y_f /_{U_f} W_p`` of the
   future outputs along the future inputs onto the past ``W_p = [U_p, Y_p]``, and
   ``O_{f-1} = Y_f^- /_{U_f^-} W_p^+`` one block later.
3. **Weighted SVD** ``W1 O_f W2 = U S V^T`` ([1]_, ch. 4, the unifying theorem):
   ``"n4sid"`` ``W1 = I, W2 = I``; ``"moesp"`` ``W1 = I, W2 = Pi_{U_f}^perp`` (PO-MOESP,
   Verhaegen [2]_); ``"cva"`` ``W1 = (Y_f Pi_{U_f}^perp Y_f^T)^(-1/2), W2 = Pi_{U_f}^perp``
   (Larimore [3]_; the singular values are canonical correlations).
4. **A, C** from the extended observability matrix ``Gamma_f = W1^-1 U_1 S_1^(1/2)`` by its shift
   invariance, ``Gamma_f[:-ny] A = Gamma_f[ny:]``, ``C = Gamma_f[:ny]`` ([1]_, ch. 4). With
   ``stable=True`` and an unstable estimate, the unstable eigenvalues of ``A`` are mirrored into
   the unit circle, ``z -> 1 / conj(z)`` (radius at most ``1 - 1e-6``), in its eigenvector basis:
   the mirrored pole changes the frequency response by an all-pass factor only (Oppenheim &
   Schafer, *Discrete-Time Signal Processing*, 3rd ed., 2010, sec. 5.6), so an integrator
   identified with a pole at ``1 + 1e-6`` stays an integrator and the other modes are untouched.
   When ``A`` is defective or nearly so (eigenvector condition number above ``1e8``), ``A``
   solves ``Gamma_f A = [Gamma_f[ny:]; 0]`` instead, which is guaranteed stable (Maciejowski [4]_).
5. **B, D** (and the initial state) by linear least squares on the simulation error for the
   fixed ``A, C`` (the regression MATLAB's ``n4sid`` documents for B, D and the initial state): the output is
   linear in ``B``, ``D`` and ``x0``. This is consistent in open loop whatever the noise colour
   and, for a model of lower order than the system, gives the best simulation for its ``A, C``.
   When ``A`` is unstable (simulation regressors diverge) the PO-MOESP step ([2]_; Katayama
   [5]_, MOESP) is used instead: ``Gamma_perp^T H_f = Gamma_perp^T Theta_U^T``, with
   ``Gamma_perp^T Gamma_f = 0``, ``H_f`` the block-Toeplitz matrix of ``D, CB, CAB, ...`` and
   ``Theta_U`` the ``U_f`` coefficients of the regression behind ``O_f``.
6. **K, noise_cov**: the Kalman-filter state sequences ``X_p = Gamma_f^+ O_f`` and
   ``X_{p+1} = Gamma_{f-1}^+ O_{f-1}`` ([1]_, ch. 4) give the residuals
   ``X_{p+1} - A X_p - B U_p`` and ``Y_p - C X_p - D U_p``, their covariances ``Q, S, R`` and the
   steady-state Kalman gain from the Riccati equation ([1]_, ch. 4). ``noise_cov`` is then the
   covariance of the final model's one-step prediction errors on the estimation records (as
   MATLAB's ``NoiseVariance``), so that its Kalman filter is consistent on such data.
7. The initial state of each record is estimated by least squares, and the model is
   checked for stability (:class:`~sysid.errors.StabilityWarning`).

Horizons (``horizon=None``)
---------------------------
The window is ``s = 2 max(ceil(n_max / ny) + 1, 10)`` block rows (``n_max`` the largest order
considered), shortened when the data are too short (the Hankel matrix needs at least two rows per
column) but never below ``p_min + f_min`` with ``p_min = ceil(n_max / ny)`` (the state must be a
function of the past) and ``f_min = p_min + 1`` (shift invariance). The past horizon ``p`` is
the ARX order with the smallest AIC among ``p_min .. s/2``, as MATLAB's ``n4sid`` does for
``'N4Horizon', 'auto'`` (the ARX fits come for free from the same R factor); the future horizon
is the rest of the window, ``f = s - p >= p``. ``horizon=h`` gives ``p = f = h``,
``horizon=(p, f)`` sets both.

Order selection (``order="auto"``)
----------------------------------
For each candidate order (default ``1 .. min(10, p ny, (f-1) ny)`` for a given horizon, else
``1 .. 10`` capped at the largest order whose shortest window fits the records; a cap below 10
is noted in ``provenance["subspace"]["note"]``) the model is estimated (steps 4-6 reuse the one
SVD) and scored by the one-step prediction errors on the estimation data (initial state
estimated): ``AIC = N ln det(Lambda) + 2 d``, ``BIC = N ln det(Lambda) + d ln N``
(Akaike; Rissanen/Schwarz; Ljung [6]_, ch. 16), ``d = n (nu + 2 ny) + ny nu [feedthrough]`` the
number of free parameters of the innovations form, and, with ``val`` data, by the simulation fit
on them. The order picked is, by ``criterion``: ``"bic"`` (default; consistent) the smallest BIC,
``"aic"`` the smallest AIC, ``"val"`` the best mean validation fit, ``"gap"`` the largest gap
``log10(s_n / s_{n+1})`` of the singular values. ``Lambda`` is floored at ``1e-16`` times the
output variances (the float64 resolution of a simulated model), so that noise-free data do not
let rounding noise decide. Everything is returned in an :class:`OrderSelection`.

References
----------
.. [1] P. Van Overschee, B. De Moor, *Subspace Identification for Linear Systems*, Kluwer, 1996.
.. [2] M. Verhaegen, "Identification of the deterministic part of MIMO state space models given
   in innovations form from input-output data", Automatica 30(1), 61-74, 1994.
.. [3] W. E. Larimore, "Canonical variate analysis in identification, filtering and adaptive
   control", Proc. 29th IEEE CDC, 596-604, 1990.
.. [4] J. M. Maciejowski, "Guaranteed stability with subspace methods", Systems & Control
   Letters 26, 153-156, 1995.
.. [5] T. Katayama, *Subspace Methods for System Identification*, Springer, 2005.
.. [6] L. Ljung, *System Identification: Theory for the User*, 2nd ed., Prentice Hall, 1999.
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
from numpy.typing import NDArray

from sysid import _lti
from sysid._frozen import lock_fields
from sysid._lti import Offset, Prepared, lsq
from sysid.data import Experiment
from sysid.errors import IdentifiabilityWarning, IdentificationError, OptionError
from sysid.models import IdentifiedModel

__all__ = ["n4sid", "moesp", "cva", "select_order", "OrderSelection", "WEIGHTINGS"]

Weighting = Literal["moesp", "cva", "n4sid"]
Criterion = Literal["bic", "aic", "val", "gap"]
WEIGHTINGS = ("moesp", "cva", "n4sid")
CRITERIA = ("bic", "aic", "val", "gap")

#: default largest order considered by order="auto" (as MATLAB's n4sid 'best': 1:10)
DEFAULT_MAX_ORDER = 10
#: floor on prediction-error variances relative to the output variances (see module docstring)
LAMBDA_FLOOR = 1e-16


@dataclass(frozen=True, slots=True, eq=False)
class OrderSelection:
    """What the order selection saw and what it picked.

    Attributes
    ----------
    orders : tuple of int
        Candidate orders, increasing.
    singular_values : ndarray, shape (f ny,)
        Singular values of the weighted projection (``"n4sid"``, ``"moesp"``: divided by
        ``sqrt(number of Hankel rows)``, data scaled to unit RMS; ``"cva"``: canonical
        correlations).
    gap : ndarray, shape (len(orders),)
        ``log10(s_n / s_{n+1})`` for each candidate ``n``.
    aic, bic : ndarray, shape (len(orders),)
        Criteria of the one-step prediction errors on the estimation data.
    val_fit : ndarray, shape (len(orders), ny), or None
        Simulation fit [%] on the validation data, when given.
    criterion : str
        The rule used (see the module docstring).
    chosen : int
        The order picked.
    gap_order : int
        The order with the largest singular-value gap (reported whatever the criterion).
    horizon : tuple of int
        ``(p, f)``, the past and future horizons.
    weighting : str
    """

    orders: tuple[int, ...]
    singular_values: NDArray[np.float64]
    gap: NDArray[np.float64]
    aic: NDArray[np.float64]
    bic: NDArray[np.float64]
    val_fit: NDArray[np.float64] | None
    criterion: str
    chosen: int
    gap_order: int
    horizon: tuple[int, int]
    weighting: str

    def __post_init__(self) -> None:
        lock_fields(self)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary (stored in the model's provenance)."""
        return {
            "orders": list(self.orders),
            "singular_values": self.singular_values.tolist(),
            "gap": self.gap.tolist(),
            "aic": self.aic.tolist(),
            "bic": self.bic.tolist(),
            "val_fit": None if self.val_fit is None else self.val_fit.tolist(),
            "criterion": self.criterion,
            "chosen": self.chosen,
            "gap_order": self.gap_order,
            "horizon": list(self.horizon),
            "weighting": self.weighting,
        }


# ---------------------------------------------------------------------------------------------
# the data matrix
# ---------------------------------------------------------------------------------------------
def _hankel_r(us: Sequence[NDArray[np.float64]], ys: Sequence[NDArray[np.float64]], s: int) -> NDArray[np.float64]:
    """R factor of the stacked block-Hankel matrices of all experiments (columns: u lags then y lags)."""
    nu, ny = us[0].shape[1], ys[0].shape[1]
    c = s * (nu + ny)
    J_max = max(u.shape[0] - s + 1 for u in us)
    acc = _lti.QRAccumulator(c, rows_per_block=min(_lti.block_rows(c), max(J_max, 1)))
    for u, y in zip(us, ys, strict=True):
        uf, yf = np.asfortranarray(u), np.asfortranarray(y)
        J = u.shape[0] - s + 1
        for a in range(0, J, acc.b):
            b = min(J, a + acc.b)
            blk = acc.block(b - a)
            for j in range(s):
                blk[:, j * nu : (j + 1) * nu] = uf[a + j : b + j]
                blk[:, s * nu + j * ny : s * nu + (j + 1) * ny] = yf[a + j : b + j]
            acc.commit(b - a)
    return acc.R


class _Factor:
    """Column bookkeeping on the Hankel R factor (window s, horizons p, f)."""

    def __init__(self, R: NDArray[np.float64], s: int, nu: int, ny: int, J: int) -> None:
        self.R, self.s, self.nu, self.ny, self.J = R, s, nu, ny, J

    def U(self, lo: int, hi: int) -> NDArray[np.float64]:
        """Columns of ``u(t+lo) .. u(t+hi-1)``."""
        return self.R[:, lo * self.nu : hi * self.nu]

    def Y(self, lo: int, hi: int) -> NDArray[np.float64]:
        """Columns of ``y(t+lo) .. y(t+hi-1)``."""
        o = self.s * self.nu
        return self.R[:, o + lo * self.ny : o + hi * self.ny]


def _logdet(E2: NDArray[np.float64], floor: NDArray[np.float64]) -> Any:
    """``ln det(E2 + diag(floor))`` of a covariance matrix, or of each of a stack (k, ny, ny);
    ``-inf`` where the determinant is not positive."""
    sign, ld = np.linalg.slogdet(0.5 * (E2 + np.swapaxes(E2, -1, -2)) + np.diag(floor))
    out = np.where(sign > 0, ld, -np.inf)
    return float(out) if out.ndim == 0 else out


def _arx_aic_lag(F: _Factor, kmin: int, kmax: int, feedthrough: bool) -> int:
    """Past horizon: the ARX order ``k`` in ``kmin..kmax`` with the smallest AIC, fitted on the
    Hankel columns (``y(t+k)`` on ``u(t..t+k-1), y(t..t+k-1)`` [and ``u(t+k)``]).

    The columns are re-triangularised once in lag order ``u(t), y(t), u(t+1), ...``; the
    regressors of every ARX order are then a prefix, and the residual of ``y(t+k)`` is the part of
    its column below that prefix (Golub & Van Loan, *Matrix Computations*, sec. 5.3), so all orders cost one small QR.
    """
    nu, ny, J, s = F.nu, F.ny, F.J, F.s
    cols: list[int] = []
    for j in range(kmax + 1):
        cols += list(range(j * nu, (j + 1) * nu)) + list(range(s * nu + j * ny, s * nu + (j + 1) * ny))
    Rl = scipy.linalg.qr(F.R[:, cols], mode="r")[0]
    ks = range(kmin, kmax + 1)
    E2 = np.empty((len(ks), ny, ny))
    d = np.empty(len(ks))
    for i, k in enumerate(ks):
        r0 = k * (nu + ny) + (nu if feedthrough else 0)
        E = Rl[r0:, k * (nu + ny) + nu : (k + 1) * (nu + ny)]
        E2[i] = E.T @ E / J
        d[i] = r0 * ny
    aic = J * _logdet(E2, np.full(ny, LAMBDA_FLOOR)) + 2 * d  # Akaike's criterion (Ljung 1999, ch. 16); unit variances
    return kmin + int(np.argmin(aic))


# ---------------------------------------------------------------------------------------------
# the algorithm on the R factor
# ---------------------------------------------------------------------------------------------
class _Core:
    """Projections and weighted SVD (steps 2-3), then models of any order (steps 4-6)."""

    def __init__(
        self,
        F: _Factor,
        p: int,
        f: int,
        weighting: str,
        feedthrough: bool,
        records: tuple[Sequence[NDArray[np.float64]], Sequence[NDArray[np.float64]]],
    ) -> None:
        self.F, self.p, self.f, self.weighting, self.feedthrough = F, p, f, weighting, feedthrough
        self.records = records
        nu, ny = F.nu, F.ny
        Uf, Wp, Yf = F.U(p, p + f), np.hstack([F.U(0, p), F.Y(0, p)]), F.Y(p, p + f)
        # step 2: O_f = Y_f /_{U_f} W_p: regress Y_f on [U_f, W_p], keep the W_p part (VODM ch. 1, oblique projection)
        theta = lsq(np.hstack([Uf, Wp]), Yf)
        self.theta_u = theta[: f * nu]  # (f nu, f ny): U_f coefficients, ~ H_f^T
        self.MO = Wp @ theta[f * nu :]
        # O_{f-1} = Y_f^- /_{U_f^-} W_p^+
        Ufm, Wpp, Yfm = F.U(p + 1, p + f), np.hstack([F.U(0, p + 1), F.Y(0, p + 1)]), F.Y(p + 1, p + f)
        theta1 = lsq(np.hstack([Ufm, Wpp]), Yfm)
        self.MO1 = Wpp @ theta1[(f - 1) * nu :]
        # step 3: weighted SVD
        if weighting == "n4sid":
            G = self.MO.T
            self.Winv = None
        else:
            # W2 = Pi_{U_f}^perp: remove from O_f its projection on U_f
            Operp = self.MO - Uf @ lsq(Uf, self.MO)
            G = Operp.T
            self.Winv = None
            if weighting == "cva":
                # W1 = (Y_f Pi^perp Y_f^T)^(-1/2) through the triangular factor Ry^T Ry = Yperp^T Yperp
                Yperp = Yf - Uf @ lsq(Uf, Yf)
                Ry = scipy.linalg.qr(Yperp, mode="r")[0][: f * ny]
                d = np.abs(np.diag(Ry))
                if d.min() <= 1e-10 * d.max():
                    # exactly predictable future (noise-free data): regularise the weighting
                    Ry = scipy.linalg.qr(np.vstack([Yperp, 1e-8 * d.max() * np.eye(f * ny)]), mode="r")[0][: f * ny]
                G = scipy.linalg.solve_triangular(Ry, G, trans="T")  # Ry^-T G
                self.Winv = Ry.T
                self.Ry = Ry
        # G is (f ny, columns of R) with f ny <= its columns: U is square either way, and the
        # right singular vectors are not needed
        self.Usvd, sv = scipy.linalg.svd(G, full_matrices=False, check_finite=False)[:2]
        self.sv_raw = sv
        self.sv = sv if weighting == "cva" else sv / math.sqrt(F.J)

    def model(self, n: int, stable: bool) -> tuple[Any, ...]:
        """``A, B, C, D, K, Lambda`` of order ``n`` in the scaled units of the data, and from the B,
        D regression the initial states of the records and their fitted outputs (``None`` when
        ``A`` is unstable; see :func:`_bd_simulation`)."""
        F, p = self.F, self.p
        ny = F.ny
        U1 = self.Usvd[:, :n]
        Gam = U1 * np.sqrt(self.sv_raw[:n])
        if self.Winv is not None:
            Gam = self.Winv @ Gam
        # step 4: shift invariance of the extended observability matrix (VODM ch. 4)
        C = Gam[:ny].copy()
        A = lsq(Gam[:-ny], Gam[ny:], rcond=1e-14)
        eig = np.linalg.eig(A)  # the stability test, the mirroring and the B/x0 regression share it
        if stable and A.size and np.max(np.abs(eig[0])) >= 1.0:
            mirrored = _mirror_unstable(eig)
            if mirrored is not None:
                A, eig = mirrored
            else:
                # Maciejowski (1995): Gamma A = [Gamma_down; 0] has a stable solution
                A = lsq(Gam, np.vstack([Gam[ny:], np.zeros((ny, n))]), rcond=1e-14)
                eig = np.linalg.eig(A)
        # step 5: B, D (and, by the simulation regression, the initial states of the records and
        # their fitted outputs)
        sim = None
        if A.size == 0 or np.max(np.abs(eig[0])) < 1.0:
            B, D, sim = _bd_simulation(A, C, *self.records, self.feedthrough, eig=eig)
        else:
            B, D = self._bd_moesp(A, C, n)
        # step 6: Kalman states and residual covariances
        J = F.J
        sv_n = self.sv_raw[:n]
        if self.Winv is None and n > 0 and sv_n[-1] > 1e-13 * sv_n[0]:
            # Gam = U1 diag(sqrt(sv)) with orthonormal U1: its pseudo-inverse needs no SVD
            pinv_gam = (U1 / np.sqrt(sv_n)).T
        else:
            pinv_gam = np.linalg.pinv(Gam)
        Xp = self.MO @ pinv_gam.T
        Xp1 = self.MO1 @ np.linalg.pinv(Gam[:-ny]).T
        Up, Ypp = F.U(p, p + 1), F.Y(p, p + 1)
        rw = Xp1 - Xp @ A.T - Up @ B.T
        rv = Ypp - Xp @ C.T - Up @ D.T
        K, Lam = _lti.kalman_gain(A, C, rw.T @ rw / J, rw.T @ rv / J, rv.T @ rv / J, np.ones(ny))
        return A, B, C, D, K, Lam, sim

    def _bd_moesp(self, A: NDArray[np.float64], C: NDArray[np.float64], n: int) -> tuple[NDArray[np.float64], ...]:
        """B, D from Gamma_perp^T H_f = Gamma_perp^T Theta_U^T (Verhaegen 1994)."""
        F, f = self.F, self.f
        nu, ny = F.nu, F.ny
        U2 = self.Usvd[:, n:]
        Gp = U2 if self.Winv is None else scipy.linalg.solve_triangular(self.Ry, U2)  # W1^T U2
        M = Gp.T @ self.theta_u.T  # (r, f nu)
        r = Gp.shape[1]
        Z = [Gp[j * ny : (j + 1) * ny].T for j in range(f)]  # (r, ny) blocks of Gamma_perp^T
        Psi = [np.zeros((r, n)) for _ in range(f)]
        for j in range(f - 2, -1, -1):
            Psi[j] = Z[j + 1] @ C + Psi[j + 1] @ A  # Psi_j = sum_{i>j} Z_i C A^(i-j-1)
        rhs = np.vstack([M[:, j * nu : (j + 1) * nu] for j in range(f)])
        if self.feedthrough:
            X = lsq(np.vstack([np.hstack([Z[j], Psi[j]]) for j in range(f)]), rhs, rcond=1e-14)
            D, B = X[:ny], X[ny:]
        else:
            B = lsq(np.vstack(Psi), rhs, rcond=1e-14)
            D = np.zeros((ny, nu))
        return B, D


#: largest pole radius after mirroring (an integrator mirrored onto the circle stays inside it)
MIRROR_RADIUS = 1.0 - 1e-6


def _mirror_unstable(
    eig: tuple[NDArray[Any], NDArray[Any]],
) -> tuple[NDArray[np.float64], tuple[NDArray[Any], NDArray[Any]]] | None:
    """From ``np.linalg.eig(A)``: ``A`` with its eigenvalues outside the unit circle mirrored,
    ``z -> z / |z|^2``, radius at most :data:`MIRROR_RADIUS` (module docstring, step 4), and its
    eigendecomposition; ``None`` when the eigenvector basis is too ill-conditioned
    (``cond(V) > 1e8``) for the result to be accurate."""
    lam, V = eig[0].astype(complex), eig[1].astype(complex)
    if np.linalg.cond(V) > 1e8:
        return None
    r = np.abs(lam)
    out = r >= 1.0
    lam[out] = lam[out] / r[out] * np.minimum(1.0 / r[out], MIRROR_RADIUS)
    # conjugate pairs are mirrored alike, so the product is real up to rounding
    return (V @ np.diag(lam) @ np.linalg.inv(V)).real, (lam, V)


def _bd_simulation(
    A: NDArray[np.float64],
    C: NDArray[np.float64],
    us: Sequence[NDArray[np.float64]],
    ys: Sequence[NDArray[np.float64]],
    feedthrough: bool,
    *,
    eig: tuple[NDArray[Any], NDArray[Any]] | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.float64], tuple[list[Any], list[Any]]]:
    """B, D and the initial states of the records minimising the simulation error for fixed A, C.

    Returns ``(B, D, (x0s, yfits))``: the initial state of each record and, for a record whose
    regressors fit in one block, its fitted outputs ``Phi theta`` (the simulation from that
    initial state, shape (N, ny); ``None`` otherwise).

    ``y(t) = sum_ij B_ij [C (qI - A)^-1 e_i u_j(t)] + D u(t) + C A^t x0`` is linear in ``B``,
    ``D`` and ``x0`` (MATLAB's n4sid B, D regression). In the modal basis
    ``A = V diag(l) V^-1`` the regressors are first-order filters ``u_j / (q - l_k)`` weighted by
    ``C V`` (O(N nx nu) work); a defective or nearly defective ``A`` (``cond(V) > 1e8``) uses the
    state recursion in the Schur basis instead. ``eig``: ``np.linalg.eig(A)`` when the caller has it.
    """
    from sysid._kernels import modal_regressors  # numba: imported on first use

    n, ny, nu = A.shape[0], C.shape[0], us[0].shape[1]
    lam, V = eig if eig is not None else np.linalg.eig(A)
    lam, V = lam.astype(complex), V.astype(complex)  # eig returns real arrays when all poles are real
    if n == 0 or np.linalg.cond(V) > 1e8:
        return _bd_schur(A, C, us, ys, feedthrough)
    # one mode per real eigenvalue and per conjugate pair (the one with positive imaginary part)
    modes = [k for k in range(n) if lam[k].imag >= 0]
    pair = [lam[k].imag > 0 for k in modes]
    if sum(2 if c else 1 for c in pair) != n:
        return _bd_schur(A, C, us, ys, feedthrough)
    W = C @ V  # (ny, n) output weights of the modes
    ne = len(us)
    nd = ny * nu if feedthrough else 0
    p = n * nu + nd + n * ne
    # every parameter column is Re(coef W_k w_kj(t)): coef 1 for a real mode; for a conjugate pair
    # with parameters a + ib, 2 Re(W w (a + ib)) = a Re(2 W w) + b Re(2i W w)
    kb, jb, cb = [], [], []  # B columns: mode, input, coefficient
    kx, cx = [], []  # x0 columns: mode, coefficient
    for i in range(len(modes)):
        coefs = (2.0, 2.0j) if pair[i] else (1.0,)
        for cf in coefs:
            kb += [i] * nu
            jb += list(range(nu))
            cb += [cf] * nu
            kx.append(i)
            cx.append(cf)
    Wb = np.ascontiguousarray(W[:, [modes[i] for i in kb]] * np.array(cb))  # (ny, n nu)
    Wx = np.ascontiguousarray(W[:, [modes[i] for i in kx]] * np.array(cx))  # (ny, n)
    kbv, jbv, kxv = (np.array(v, dtype=np.int64) for v in (kb, jb, kx))
    lm = np.ascontiguousarray(lam[modes])
    N_max = max(u.shape[0] for u in us)
    acc = _lti.QRAccumulator(p + 1, rows_per_block=min(_lti.block_rows(p + 1), N_max * ny))
    blk = max(1, acc.b // max(ny, 1))
    # records that fit in one block keep their regressors: their fitted outputs are Phi theta
    kept: list[NDArray[np.float64] | None] = []
    for e, (u, y) in enumerate(zip(us, ys, strict=True)):
        N = u.shape[0]
        # free responses l_k^t until they are below 1e-18 of their start
        L = 1
        for rk in np.abs(lm).tolist():
            if rk >= 1.0:
                L = N
            elif rk > 0.0:
                L = max(L, math.ceil(math.log(1e-18) / math.log(rk)) + 1)
        L = min(N, L)
        uc = np.ascontiguousarray(u, dtype=np.float64)
        w = np.zeros((lm.size, nu), dtype=complex)  # filter states w_k(t) = l_k w_k(t-1) + u(t-1)
        q = np.ones(lm.size, dtype=complex)  # the powers l_k^t
        regs = None
        for a in range(0, N, blk):
            b = min(N, a + blk)
            m = b - a
            # the block's rows output by output (row k m + i: output k at sample a + i; the R
            # factor does not depend on the order of the rows), every column contiguous
            X = acc.block(m * ny)
            X[:, n * nu : p] = 0.0
            modal_regressors(lm, uc, Wb, kbv, jbv, Wx, kxv, n * nu + nd + e * n, L, a, b, w, q, X)
            for k in range(ny):
                rk = slice(k * m, (k + 1) * m)
                if feedthrough:
                    X[rk, n * nu + k * nu : n * nu + (k + 1) * nu] = u[a:b]
                X[rk, p] = y[a:b, k]
            if blk >= N:
                regs = X[:, :p].copy()
            acc.commit(m * ny)
        kept.append(regs)
    R = acc.R
    theta = _lti._tri_lstsq(R[:p, :p], R[:p, p])
    yfits = [None if r is None else (r @ theta).reshape(ny, -1).T for r in kept]
    conj = {k: _conjugate(lam, k) for i, k in enumerate(modes) if pair[i]}

    def physical(th: NDArray[np.float64], width: int) -> NDArray[np.float64]:
        """``V Pt`` (n, width) from the modal parameters ``th``: a real mode's row, or for a pair
        ``a + ib`` at the mode and ``a - ib`` at its conjugate."""
        Pt = np.zeros((n, width), dtype=complex)
        c = 0
        for i, k in enumerate(modes):
            if pair[i]:
                Pt[k] = th[c : c + width] + 1j * th[c + width : c + 2 * width]
                Pt[conj[k]] = np.conj(Pt[k])
                c += 2 * width
            else:
                Pt[k] = th[c : c + width]
                c += width
        return (V @ Pt).real

    B = physical(theta[: n * nu], nu)
    D = theta[n * nu : n * nu + nd].reshape(ny, nu) if feedthrough else np.zeros((ny, nu))
    # initial states: the x0 parameters of record e in the same modal form
    o = n * nu + nd
    x0s = [physical(theta[o + e * n : o + (e + 1) * n], 1)[:, 0] for e in range(ne)]
    return B, D, (x0s, yfits)


def _conjugate(lam: NDArray[np.complex128], k: int) -> int:
    """Index of the eigenvalue paired with ``lam[k]`` (its complex conjugate)."""
    d = np.abs(lam - np.conj(lam[k]))
    d[k] = np.inf
    return int(np.argmin(d))


def _bd_schur(
    A: NDArray[np.float64],
    C: NDArray[np.float64],
    us: Sequence[NDArray[np.float64]],
    ys: Sequence[NDArray[np.float64]],
    feedthrough: bool,
) -> tuple[NDArray[np.float64], NDArray[np.float64], tuple[list[Any], list[Any]]]:
    """:func:`_bd_simulation` by the state recursion (any ``A``): one recursion with ``nx nu``
    columns, simulated block of samples by block and reduced to its R factor on the fly."""
    n, ny, nu = A.shape[0], C.shape[0], us[0].shape[1]
    ne = len(us)
    nd = ny * nu if feedthrough else 0
    p = n * nu + nd + n * ne
    acc = _lti.QRAccumulator(p + 1)
    rec = _lti.Recursion(A)
    blk = max(64, acc.b // max(ny, 1))  # one QR update per block of samples
    for e, (u, y) in enumerate(zip(us, ys, strict=True)):
        N = u.shape[0]
        xb_prev = None
        xf_prev = None
        decayed = False
        for a in range(0, N, blk):
            b = min(N, a + blk)
            m = b - a
            # forcing of state (i, j): e_i u_j(t-1), zero initial state
            w = np.zeros((n, n * nu, m))
            src = u[a - 1 : b - 1] if a > 0 else np.vstack([np.zeros((1, nu)), u[: b - 1]])
            for j in range(nu):
                w[np.arange(n), j * n + np.arange(n), :] = src[:, j]
            Xb = rec.run(w, xb_prev)
            xb_prev = Xb[:, :, -1]
            rows = np.zeros((m, ny, p + 1))
            # column j*n + i of the B block is parameter B[i, j]
            rows[:, :, : n * nu] = np.tensordot(C, Xb, axes=(1, 0)).transpose(2, 0, 1)
            if feedthrough:
                for k in range(ny):
                    rows[:, k, n * nu + k * nu : n * nu + (k + 1) * nu] = u[a:b]
            if not decayed:
                wf = np.zeros((n, n, m))
                if xf_prev is None:
                    wf[:, :, 0] = np.eye(n)
                Xf = rec.run(wf, xf_prev)
                xf_prev = Xf[:, :, -1]
                o = n * nu + nd + e * n
                rows[:, :, o : o + n] = np.tensordot(C, Xf, axes=(1, 0)).transpose(2, 0, 1)
                decayed = bool(np.max(np.abs(xf_prev)) < _lti.DECAY_RTOL) and _lti.spectral_radius(A) < 1.0
            rows[:, :, p] = y[a:b]
            acc.add(rows.reshape(m * ny, p + 1))
    R = acc.R
    theta = _lti._tri_lstsq(R[:p, :p], R[:p, p])
    B = theta[: n * nu].reshape(nu, n).T
    D = theta[n * nu : n * nu + nd].reshape(ny, nu) if feedthrough else np.zeros((ny, nu))
    x0s = [theta[n * nu + nd + e * n : n * nu + nd + (e + 1) * n].copy() for e in range(ne)]
    return B, D, (x0s, [None] * ne)


# ---------------------------------------------------------------------------------------------
# public API
# ---------------------------------------------------------------------------------------------
def _parse_horizon(horizon: int | tuple[int, int]) -> tuple[int, int, bool]:
    """``(p, f, both)`` of a given horizon (``both``: one value for p and f)."""
    if isinstance(horizon, tuple | list) and len(horizon) == 2:
        return _lti.check_int("horizon p", horizon[0], 1), _lti.check_int("horizon f", horizon[1], 2), False
    h = _lti.check_int("horizon", horizon, 2)
    return h, h, True


class _Window:
    """Which Hankel windows the records allow: at least two Hankel rows per column,
    ``sum_e (N_e - w + 1) >= 2 w (nu + ny)``, and no window longer than the shortest record."""

    def __init__(self, prep: Prepared) -> None:
        self.nu, self.ny = prep.nu, prep.ny
        self.n_exp, self.N_min, self.N_tot = len(prep.u), min(prep.lengths), sum(prep.lengths)

    def fits(self, w: int) -> bool:
        return w <= self.N_min and self.N_tot - self.n_exp * (w - 1) >= 2 * w * (self.nu + self.ny)

    def largest(self) -> int:
        """The longest window that fits (``fits`` is monotone in ``w``)."""
        return min(self.N_min, (self.N_tot + self.n_exp) // (2 * (self.nu + self.ny) + self.n_exp))

    def need(self, w: int) -> str:
        """What a window of ``w`` samples needs, for a message."""
        total = 2 * w * (self.nu + self.ny) + self.n_exp * (w - 1)
        have = f"{self.N_tot} samples in all" if self.n_exp > 1 else f"{self.N_tot} samples"
        if self.n_exp > 1 and w > self.N_min:
            have += f" (the shortest record {self.N_min})"
        return (
            f"a Hankel window of {w} samples needs {total} samples "
            f"({2 * w * (self.nu + self.ny)} Hankel rows for {self.nu} input(s) and {self.ny} output(s)) "
            f"but the records have {have}"
        )


def _min_window(n: int, ny: int) -> int:
    """Shortest window for order ``n``: ``p_min + f_min`` (see :func:`_horizons`)."""
    return 2 * math.ceil(n / ny) + 1


def _auto_max_order(prep: Prepared, horizon: int | tuple[int, int] | None) -> tuple[int, str | None]:
    """Largest default candidate order of ``order="auto"`` (at most :data:`DEFAULT_MAX_ORDER`)
    that the records, and a given horizon, support; with a note when it is below the default.

    Raises :class:`~sysid.errors.IdentificationError` when the records are too short for order 1.
    """
    ny = prep.ny
    win = _Window(prep)
    if horizon is not None:
        p, f, _ = _parse_horizon(horizon)
        n = min(DEFAULT_MAX_ORDER, p * ny, (f - 1) * ny)
        why = f"the horizons p={p}, f={f} support no higher order"
    else:
        n = DEFAULT_MAX_ORDER
        while n >= 1 and not win.fits(_min_window(n, ny)):
            n -= 1
        if n < 1:
            raise IdentificationError(
                f"the records are too short for subspace identification even of order 1: "
                f"{win.need(_min_window(1, ny))}; give longer records"
            )
        why = f"the records ({win.N_tot} samples) support no higher order"
    if n == DEFAULT_MAX_ORDER:
        return n, None
    return n, f"order auto: candidate orders 1..{n} only, not 1..{DEFAULT_MAX_ORDER}: {why}"


def _horizons(prep: Prepared, n_max: int, horizon: int | tuple[int, int] | None) -> tuple[int, int | None, int | None]:
    """Window ``s`` and the horizons (``None`` where the ARX-AIC rule is to pick ``p``).

    Order ``n`` needs ``p ny >= n`` (the state is a function of the past) and ``(f - 1) ny >= n``
    (shift invariance of ``Gamma_f``), so the window is at least ``p_min + f_min``.
    """
    ny = prep.ny
    p_min = math.ceil(n_max / ny)
    f_min = p_min + 1
    win = _Window(prep)

    if horizon is None:
        s = 2 * max(f_min, 10)
        while s > p_min + f_min and not win.fits(s):
            s -= 1
        if not win.fits(s):
            raise IdentificationError(
                f"order {n_max} is too large for the data: {win.need(s)}; use a lower order or more data"
            )
        return s, None, None
    p, f, both = _parse_horizon(horizon)
    s = p + f
    if f < f_min:
        raise OptionError(f"future horizon f={f} is too short for order {n_max} with {ny} outputs; use f >= {f_min}")
    if p < p_min:
        raise OptionError(f"past horizon p={p} is too short for order {n_max} with {ny} outputs; use p >= {p_min}")
    if not win.fits(s):
        # the horizon was given: it is what does not fit; say the largest that does
        w = win.largest()
        given = f"horizon {p}" if both else f"horizon p={p}, f={f}"
        if w < p_min + f_min:
            fix = f"even the shortest horizon for order {n_max} does not fit; use a lower order or more data"
        elif both:
            fix = f"use a horizon <= {w // 2}"
        else:
            fix = f"use horizons with p + f <= {w}"
        raise IdentificationError(f"{given} is too long for the data: {win.need(s)}; {fix}")
    return s, p, f


def _check_order_args(order: int | str, orders: Sequence[int] | None) -> tuple[int | None, list[int] | None]:
    if isinstance(order, str):
        if order != "auto":
            raise OptionError(f"order={order!r} must be a positive integer or 'auto'")
        fixed = None
    else:
        fixed = _lti.check_int("order", order, 1)
    cand = None
    if orders is not None:
        cand = sorted({_lti.check_int(f"orders[{k}]", o, 1) for k, o in enumerate(orders)})
        if not cand:
            raise OptionError("orders is empty; give candidate orders such as range(1, 11)")
        if fixed is not None:
            raise OptionError(f"orders={list(orders)} are candidates for order='auto'; with order={fixed} leave it out")
    return fixed, cand


def _run(
    data: Experiment | Sequence[Experiment],
    order: int | str,
    *,
    weighting: str,
    horizon: int | tuple[int, int] | None,
    orders: Sequence[int] | None,
    criterion: str,
    val: Experiment | Sequence[Experiment] | None,
    feedthrough: bool,
    stable: bool,
    offset: Offset,
) -> tuple[Prepared, tuple[Any, ...], OrderSelection | None, dict[str, Any]]:
    if weighting not in WEIGHTINGS:
        raise OptionError(f"unknown weighting {weighting!r}; use one of {', '.join(WEIGHTINGS)}")
    if criterion not in CRITERIA:
        raise OptionError(f"unknown criterion {criterion!r}; use one of {', '.join(CRITERIA)}")
    if criterion == "val" and val is None:
        raise OptionError("criterion='val' needs validation data (val=...)")
    if not isinstance(feedthrough, bool) or not isinstance(stable, bool):
        raise OptionError("feedthrough and stable must be True or False")
    fixed, cand = _check_order_args(order, orders)
    prep = _lti.prepare(data, offset)
    nu, ny = prep.nu, prep.ny
    if val is not None:
        vus, vys = _lti.val_records(val, prep)  # checked before the work
    note = None  # why the default candidates of order="auto" stop below DEFAULT_MAX_ORDER
    if fixed is not None:
        n_max = fixed
    elif cand is not None:
        n_max = cand[-1]
    else:
        n_max, note = _auto_max_order(prep, horizon)
    s, p, f = _horizons(prep, n_max, horizon)
    # step 1: scale to unit RMS and factor the Hankel matrix
    su, sy = prep.u_rms, prep.y_rms
    us = [u / su for u in prep.u]
    ys = [y / sy for y in prep.y]
    R = _hankel_r(us, ys, s)
    if fixed is not None:
        # an order-n model needs at least an input persistently exciting of order n (2n for every
        # n-th order system, Ljung 1999, sec. 13.4; n is the bound that certainly fails below it);
        # the Hankel factor's leading columns are the unit-RMS inputs at lags 0 .. s-1
        _lti.check_excitation_order(us, fixed, f"a model of order {fixed}", R=R)
    J = sum(N - s + 1 for N in prep.lengths)
    fac = _Factor(R, s, nu, ny, J)
    if p is None:
        p_min = math.ceil(n_max / ny)
        p_hi = max(p_min, min(s // 2, s - p_min - 1))  # p <= f where the window allows it
        p = _arx_aic_lag(fac, p_min, p_hi, feedthrough)
        f = s - p
    if fixed is None and cand is None:
        cand = list(range(1, n_max + 1))
    core = _Core(fac, p, f, weighting, feedthrough, (us, ys))

    def unscale(mats: tuple[Any, ...]) -> tuple[Any, ...]:
        # the states are not scaled: B, C, D, K, Lambda change, A and the initial states do not
        A, B, C, D, K, Lam, sim = mats
        if sim is not None:
            sim = (sim[0], [None if yf is None else yf * sy for yf in sim[1]])
        return (
            A,
            B / su,
            C * sy[:, None],
            D * sy[:, None] / su,
            K / sy,
            Lam * np.outer(sy, sy),
            sim,
        )

    info: dict[str, Any] = {"horizon": [p, f], "window": s, "hankel_rows": J, "weighting": weighting}
    if note is not None:
        info["note"] = note
    if fixed is not None:
        return prep, unscale(core.model(fixed, stable)), None, info
    cand = [n for n in cand if n <= (f - 1) * ny]
    if not cand:
        raise IdentificationError(f"no candidate order fits the horizons (p={p}, f={f}); give smaller orders")
    N_tot = sum(prep.lengths)
    floor = LAMBDA_FLOOR * prep.y_rms**2
    aic, bic, vfit, models = [], [], [], []
    for n in cand:
        mats = unscale(core.model(n, stable))
        models.append(mats)
        A, B, C, D, K, _, _ = mats
        E2 = _lti.prediction_error_sum(A, B, C, D, K, prep.u, prep.y)
        ld = _logdet(E2 / N_tot, floor) if np.all(np.isfinite(E2)) else np.inf
        d = n * (nu + 2 * ny) + (ny * nu if feedthrough else 0)
        aic.append(N_tot * ld + 2 * d)  # Akaike's criterion (Ljung 1999, ch. 16)
        bic.append(N_tot * ld + d * math.log(N_tot))  # Rissanen's MDL / Schwarz's BIC
        if val is not None:
            yh, _ = _lti.simulate_records(A, B, C, D, vus, vys)
            vfit.append(_lti.pooled_fit_rmse(vys, yh)[0])
    sv = core.sv
    tiny = np.finfo(float).tiny
    gap = np.array([math.log10(max(sv[n - 1], tiny) / max(sv[n], tiny)) if n < sv.size else 0.0 for n in cand])
    aic_a, bic_a = np.array(aic), np.array(bic)
    vfit_a = np.array(vfit) if val is not None else None
    gap_order = cand[int(np.argmax(gap))]
    if criterion == "bic":
        chosen = cand[int(np.argmin(bic_a))]
    elif criterion == "aic":
        chosen = cand[int(np.argmin(aic_a))]
    elif criterion == "val":
        chosen = cand[int(np.argmax(vfit_a.mean(axis=1)))]  # type: ignore[union-attr]
    else:
        chosen = gap_order
    if criterion != "gap" and len(cand) > 1 and chosen == cand[-1]:
        # an edge choice: the criterion may keep improving beyond the candidates
        span = f"{cand[0]}..{cand[-1]}" if cand == list(range(cand[0], cand[-1] + 1)) else ", ".join(map(str, cand))
        edge = (
            f"the order search picked its largest candidate, nx={chosen} (orders {span}, by "
            f"{criterion}), so a larger order may score better; widen the candidates (orders=..., sysid identify "
            "--orders A..B), or look for drift, an integrator or nonlinearity in the data"
        )
        warnings.warn(edge, IdentifiabilityWarning, stacklevel=3)
        info["note"] = f"{info['note']}; {edge}" if "note" in info else edge
    sel = OrderSelection(
        orders=tuple(cand),
        singular_values=sv.copy(),
        gap=gap,
        aic=aic_a,
        bic=bic_a,
        val_fit=vfit_a,
        criterion=criterion,
        chosen=chosen,
        gap_order=gap_order,
        horizon=(p, f),
        weighting=weighting,
    )
    return prep, models[cand.index(chosen)], sel, info


def select_order(
    data: Experiment | Sequence[Experiment],
    orders: Sequence[int] | None = None,
    *,
    weighting: Weighting = "moesp",
    horizon: int | tuple[int, int] | None = None,
    criterion: Criterion = "bic",
    val: Experiment | Sequence[Experiment] | None = None,
    feedthrough: bool = False,
    stable: bool = False,
    offset: Offset = "mean",
) -> OrderSelection:
    """Order selection for subspace identification (see the module docstring for the rule).

    Parameters
    ----------
    data : Experiment or sequence of Experiment
    orders : sequence of int, optional
        Candidate orders (default ``1 .. 10``, capped at what the records and the horizon
        support; module docstring).
    weighting, horizon, feedthrough, stable, offset
        As for :func:`n4sid`.
    criterion : {"bic", "aic", "val", "gap"}
    val : Experiment or sequence of Experiment, optional
        Validation data (raw; the estimation operating point is removed).

    Returns
    -------
    OrderSelection
    """
    _, _, sel, _ = _run(
        data,
        "auto",
        weighting=weighting,
        horizon=horizon,
        orders=orders,
        criterion=criterion,
        val=val,
        feedthrough=feedthrough,
        stable=stable,
        offset=offset,
    )
    return sel  # type: ignore[return-value]


def n4sid(
    data: Experiment | Sequence[Experiment],
    order: int | Literal["auto"] = "auto",
    *,
    weighting: Weighting = "moesp",
    horizon: int | tuple[int, int] | None = None,
    orders: Sequence[int] | None = None,
    criterion: Criterion = "bic",
    val: Experiment | Sequence[Experiment] | None = None,
    feedthrough: bool = False,
    stable: bool = False,
    offset: Offset = "mean",
) -> IdentifiedModel:
    """Identify an innovations-form state-space model by subspace identification.

    Parameters
    ----------
    data : Experiment or sequence of Experiment
        Estimation records (same channels and ``dt``); several records are stacked row-wise in
        the Hankel matrix, none straddling two records.
    order : int or "auto"
        Model order ``nx``; ``"auto"`` picks it by ``criterion`` among ``orders``.
    weighting : {"moesp", "cva", "n4sid"}
        The weighting of the SVD (module docstring, step 3).
    horizon : int or (int, int), optional
        ``p = f = horizon`` or ``(p, f)``; default chosen from the data (module docstring).
    orders : sequence of int, optional
        Candidate orders for ``order="auto"``.
    criterion : {"bic", "aic", "val", "gap"}
        Rule for ``order="auto"``.
    val : Experiment or sequence of Experiment, optional
        Validation records (raw): scored in the order selection and in ``model.fit["validation"]``.
    feedthrough : bool
        Estimate ``D`` (default ``False``: ``D = 0``, as for sampled physical systems and MATLAB's
        ``n4sid``).
    stable : bool
        Enforce a stable ``A`` when the estimate is unstable: unstable poles mirrored into the
        unit circle (Maciejowski's method for a defective ``A``); module docstring, step 4.
    offset : {"mean", "none", "linear"}
        Operating point handling (:func:`sysid._lti.prepare`); ``u0``, ``y0`` are stored.

    Returns
    -------
    IdentifiedModel
        ``method`` is the weighting name; ``orders = {"nx": n}``;
        ``provenance["order_selection"]`` holds the :class:`OrderSelection` (``order="auto"``),
        ``provenance["subspace"]`` the horizons.

    Raises
    ------
    IdentificationError
        Order too large for the data, constant input or output.
    DataError
        Experiments with different channels or sample times.
    OptionError
        Bad options.

    Warns
    -----
    StabilityWarning
        The identified model is unstable.

    Examples
    --------
    >>> import numpy as np
    >>> from sysid.data import Experiment
    >>> from sysid.subspace import n4sid
    >>> rng = np.random.default_rng(0)
    >>> u = rng.standard_normal((2000, 1))
    >>> y = np.zeros((2000, 1))
    >>> for t in range(1, 2000):
    ...     y[t] = 0.9 * y[t - 1] + 0.5 * u[t - 1]
    >>> m = n4sid(Experiment(u=u, y=y, dt=0.1), 1)
    >>> round(float(m.poles[0].real), 6)
    0.9
    """
    prep, mats, sel, info = _run(
        data,
        order,
        weighting=weighting,
        horizon=horizon,
        orders=orders,
        criterion=criterion,
        val=val,
        feedthrough=feedthrough,
        stable=stable,
        offset=offset,
    )
    A, B, C, D, K, Lam, sim = mats
    Lam = _prediction_error_covariance(A, B, C, D, K, prep, Lam)
    extra: dict[str, Any] = {"subspace": info}
    if sel is not None:
        extra["order_selection"] = sel.to_dict()
    options = {
        "order": order if isinstance(order, str) else int(order),
        "weighting": weighting,
        "horizon": horizon if horizon is None or isinstance(horizon, int) else list(horizon),
        "criterion": criterion,
        "feedthrough": feedthrough,
        "stable": stable,
        "offset": offset,
    }
    return _lti.finish(
        A,
        B,
        C,
        D,
        K,
        Lam,
        prep,
        method=weighting,
        orders={"nx": int(A.shape[0])},
        options=options,
        val=val,
        extra=extra,
        simulation=sim,
    )


def _prediction_error_covariance(
    A: NDArray[np.float64],
    B: NDArray[np.float64],
    C: NDArray[np.float64],
    D: NDArray[np.float64],
    K: NDArray[np.float64],
    prep: Prepared,
    fallback: NDArray[np.float64],
) -> NDArray[np.float64]:
    """The innovations covariance as the covariance of the model's one-step prediction errors on
    the estimation records (MATLAB's ``NoiseVariance`` of an estimated model; Ljung 1999, sec. 7.2,
    eq. 7.13).

    The subspace residuals' covariance (step 6) is the innovations covariance of the *system*;
    the model's own predictor, with its finite-data ``A, B, C, D, K``, makes errors of a different
    size, and a Kalman filter built from the model (the identification-to-estimator hand-off) is
    consistent on data like the estimation records only with the latter. The predictor starts at
    zero, as such a filter does, and its transient (until ``rho(A - K C)^k < 1e-3``, at most a
    quarter of a record) is left out; with the initial state estimated instead (the order
    selection's :func:`sysid._lti.prediction_error_sum`) the VCC walls filter's mean NIS on its
    estimation record is 4.78 for ny = 5, against 4.99 this way. Falls back to ``fallback`` when
    the predictor is unstable.
    """
    F = A - K @ C
    rho = _lti.spectral_radius(F) if F.size else 0.0
    if rho >= 1.0:
        return fallback
    errs = []
    for u, y in zip(prep.u, prep.y, strict=True):
        skip = 0 if rho == 0.0 else int(min(np.ceil(np.log(1e-3) / np.log(rho)), y.shape[0] // 4))
        e = y - _lti.predict(A, B, C, D, K, u, y, 1)
        errs.append(e[skip:])
    E = np.vstack(errs)
    if E.shape[0] <= E.shape[1] or not np.all(np.isfinite(E)):
        return fallback
    return E.T @ E / E.shape[0]


def _with_weighting(weighting: Weighting, doc: str):
    """:func:`n4sid` with the weighting fixed (the convenience names :func:`moesp`, :func:`cva`)."""

    def identify(
        data: Experiment | Sequence[Experiment],
        order: int | Literal["auto"] = "auto",
        *,
        horizon: int | tuple[int, int] | None = None,
        orders: Sequence[int] | None = None,
        criterion: Criterion = "bic",
        val: Experiment | Sequence[Experiment] | None = None,
        feedthrough: bool = False,
        stable: bool = False,
        offset: Offset = "mean",
    ) -> IdentifiedModel:
        return n4sid(
            data,
            order,
            weighting=weighting,
            horizon=horizon,
            orders=orders,
            criterion=criterion,
            val=val,
            feedthrough=feedthrough,
            stable=stable,
            offset=offset,
        )

    identify.__name__ = identify.__qualname__ = weighting
    identify.__doc__ = doc + "\n\n    Parameters and result as :func:`n4sid` (without ``weighting``).\n"
    return identify


moesp = _with_weighting("moesp", ":func:`n4sid` with the PO-MOESP weighting (``W1 = I``, ``W2 = Pi_{U_f}^perp``).")
cva = _with_weighting("cva", ":func:`n4sid` with the CVA weighting (canonical correlations of future and past).")
