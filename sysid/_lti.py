"""Shared numerics of the identification modules (private; the public API is in :mod:`sysid.arx`,
:mod:`sysid.subspace`, :mod:`sysid.pem` and :mod:`sysid.metrics`).

Simulation engine
-----------------
Every simulation, k-step prediction and sensitivity computation of a linear model

    x[t+1] = F x[t] + G v[t],      yhat[t] = H x[t] + J v[t]

goes through :class:`Recursion`, which solves ``x[t] = F x[t-1] + w[t]`` in the real Schur basis
``F = Z T Z^T`` (Golub & Van Loan, *Matrix Computations*, 4th ed., sec. 7.4): each 1x1 diagonal
block of ``T`` is a first-order recursion and each 2x2 block (a complex pole pair ``l, conj(l)``)
is diagonalised into one complex first-order recursion, both run by :func:`scipy.signal.lfilter`
in compiled code; the blocks are coupled by back-substitution over the strictly upper part of
``T``, from the last block to the first. The cost is O(N nx^2) with no Python loop over time, and
a first-order recursion per mode keeps round-off at ``eps / (1 - |l|)`` also for the lightly damped
poles close to 1 of fast-sampled mechanical systems (a second-order direct form would lose
``1 / (1 - |l|)^2``).

Initial states enter by the "prepended sample" identity: with ``w[0] = x0`` and
``w[t] = G v[t-1]`` for ``t >= 1``, ``x[t] = F x[t-1] + w[t]`` (``x[-1] = 0``) is the simulation from
``x[0] = x0``.

Other helpers
-------------
- :func:`estimate_x0`: least-squares initial state over a record (MATLAB's
  ``compare(..., 'InitialCondition', 'estimate')``), each output weighted by the inverse of its
  standard deviation (:func:`output_weights`), accumulated block by block so memory stays
  O(nx^2) whatever the length.
- :class:`QRAccumulator`: the R factor of a tall matrix given as blocks of rows (LAPACK ``dgeqrt``
  of ``[R_prev; block]``), O(ncols^2) memory.
- :func:`prepare` and :func:`finish`: the operating point, detrending and excitation checks before
  identification, and the assembly of the :class:`~sysid.models.IdentifiedModel` after it.
"""

from __future__ import annotations

import math
import os
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
import scipy.linalg
import scipy.linalg.lapack
import scipy.signal
from numpy.typing import ArrayLike, NDArray

from sysid._version import __version__
from sysid.data import Experiment, as_experiments, thaw
from sysid.errors import (
    DataError,
    DimensionError,
    IdentificationError,
    OptionError,
    StabilityWarning,
)
from sysid.models import balance, scale_states, state_scaling

__all__ = [
    "Recursion",
    "simulate",
    "predict",
    "prediction_error_sum",
    "estimate_x0",
    "output_weights",
    "QRAccumulator",
    "Prepared",
    "prepare",
    "finish",
    "kalman_gain",
    "spectral_radius",
]

Offset = Literal["mean", "none", "linear"]

#: free responses below this fraction of their peak are treated as decayed (x0 estimation)
DECAY_RTOL = 1e-13
#: samples per block when free responses are computed block by block
TIME_BLOCK = 4096


# ---------------------------------------------------------------------------------------------
# the simulation engine
# ---------------------------------------------------------------------------------------------
class Recursion:
    """Solver of ``x[t] = F x[t-1] + w[t]`` (``x[-1] = 0``) for a fixed square ``F``.

    Parameters
    ----------
    F : ndarray, shape (n, n)

    Notes
    -----
    Built once per matrix and reused for every forcing. :meth:`trajectory` (one forcing, with
    its outputs) runs the compiled recursion :func:`sysid._kernels.state_recursion` on the diagonally
    balanced ``F``. :meth:`run` and :meth:`run_schur` (a batch of forcings: a Jacobian's columns,
    the columns of a free-response matrix) work in a balanced real Schur basis ``F = Z T Z^-1``
    (``Z`` orthogonal up to a diagonal scaling, and, per 2x2 block, a 2x2 eigenproblem), at one
    pass of :func:`scipy.signal.lfilter` per block for the whole batch; that decomposition is
    computed on first use.
    """

    __slots__ = ("n", "F", "_Fb", "_scale", "_schur")

    def __init__(self, F: NDArray[np.float64]) -> None:
        F = np.asarray(F, dtype=np.float64)
        self.n = F.shape[0]
        self.F = F
        self._schur: tuple[Any, ...] | None = None
        if self.n == 0:
            self._Fb, self._scale = F.reshape(0, 0), np.ones(0)
            self._schur = (np.zeros((0, 0)), np.zeros((0, 0)), np.zeros((0, 0)), [])
            return
        # balance first (LAPACK dgebal, diagonal scaling by powers of 2, exact): a badly scaled
        # matrix, such as the observer form of an ARX model whose outputs are in Pa and rad
        # (entries from 1e-3 to 1e8), has Schur diagonals far from its eigenvalues without it
        # (Golub & Van Loan, sec. 7.5.7); F = S Fb S^-1
        Fb, scale = balance(F)
        self._Fb, self._scale = np.ascontiguousarray(Fb), scale

    def _decompose(self) -> tuple[Any, ...]:
        """``(Z, Zinv, T, blocks)``: Fb = Zb T Zb^T, so F = Z T Z^-1 with Z = S Zb, Z^-1 = Zb^T S^-1."""
        if self._schur is not None:
            return self._schur
        scale = self._scale
        T, Zb = scipy.linalg.schur(self._Fb, output="real")
        blocks = []
        i = 0
        n = self.n
        while i < n:
            if i + 1 < n and T[i + 1, i] != 0.0:
                # 2x2 block with eigenvalues l, conj(l): Tb = [v, conj v] diag(l, conj l) [v, conj v]^-1
                lam, V = np.linalg.eig(T[i : i + 2, i : i + 2])
                k = int(np.argmax(lam.imag))
                v = V[:, k]
                W = np.linalg.inv(np.column_stack([v, v.conj()]))
                blocks.append((i, 2, complex(lam[k]), v, W[0]))
                i += 2
            else:
                blocks.append((i, 1, complex(T[i, i]), None, None))
                i += 1
        self._schur = (scale[:, None] * Zb, Zb.T / scale[None, :], T, blocks)
        return self._schur

    @property
    def Z(self) -> NDArray[np.float64]:
        """The Schur basis: ``F = Z T Z^-1``."""
        return self._decompose()[0]

    @property
    def Zinv(self) -> NDArray[np.float64]:
        """``Z^-1``."""
        return self._decompose()[1]

    @property
    def T(self) -> NDArray[np.float64]:
        """The quasi-upper-triangular real Schur form of the balanced ``F``."""
        return self._decompose()[2]

    @property
    def blocks(self) -> list[tuple[int, int, complex, Any, Any]]:
        """Diagonal blocks of ``T``: ``(start, size, eigenvalue, eigenvector, left row)``."""
        return self._decompose()[3]

    def run(self, w: NDArray[np.float64], x_prev: NDArray[np.float64] | None = None) -> NDArray[np.float64]:
        """States for forcing ``w`` of shape (n, m, N) (time last); ``x_prev`` (n, m) is ``x[-1]``.

        Works through the record in time blocks of about 2 MiB so that the intermediate arrays
        stay in cache; the state is carried from block to block.
        """
        n, m, N = w.shape
        if n == 0:
            return np.zeros_like(w)
        out = np.empty((n, m, N))
        step = int(min(16384, max(256, 2**18 // (n * m))))
        zprev = None if x_prev is None else self.Zinv @ x_prev
        for a in range(0, N, step):
            zs = self._run_schur(np.tensordot(self.Zinv, w[:, :, a : a + step], axes=1), zprev)
            zprev = zs[:, :, -1]
            out[:, :, a : a + step] = np.tensordot(self.Z, zs, axes=1)
        return out

    def run_schur(self, ws: NDArray[np.float64]) -> NDArray[np.float64]:
        """Like :meth:`run` (``x[-1] = 0``) for a forcing already in Schur coordinates
        (``Z^-1 w``), returning the states in Schur coordinates ``Z^-1 x``; ``ws`` is overwritten."""
        n, m, N = ws.shape
        if n == 0:
            return ws
        step = int(min(16384, max(256, 2**18 // (n * m))))
        zprev = None
        for a in range(0, N, step):
            zs = self._run_schur(ws[:, :, a : a + step], zprev)
            zprev = zs[:, :, -1]
            ws[:, :, a : a + step] = zs
        return ws

    def trajectory(
        self,
        G: NDArray[np.float64],
        v: NDArray[np.float64],
        x0: NDArray[np.float64],
        H: NDArray[np.float64] | None = None,
        J: NDArray[np.float64] | None = None,
    ) -> NDArray[np.float64]:
        """Run ``x[t+1] = F x[t] + G v[t]`` from ``x[0] = x0`` (``v`` is (N, nv)).

        Returns the states (N, n), or with ``H``, ``J`` the outputs ``H x[t] + J v[t]`` (N, ny).
        Block by block of :data:`TIME_BLOCK` samples (memory O(block n) beyond the result): the
        forcing ``G v`` and the outputs are matrix products (BLAS), the recursion between them
        runs compiled (:func:`sysid._kernels.state_recursion`), in the balanced coordinates
        ``S^-1 x`` (``F = S Fb S^-1``).
        """
        from sysid._kernels import state_recursion

        n, N = self.n, v.shape[0]
        s = self._scale
        v = np.asarray(v, dtype=np.float64)
        if n == 0:
            return np.zeros((N, 0)) if H is None else v @ np.asarray(J, dtype=np.float64).T
        GbT = (np.asarray(G, dtype=np.float64).reshape(n, -1) / s[:, None]).T  # (nv, n)
        xb = np.ascontiguousarray(np.asarray(x0, dtype=np.float64).reshape(n) / s)
        if H is None:
            out = np.empty((N, n))
        else:
            HbT = (np.asarray(H, dtype=np.float64) * s[None, :]).T  # (n, ny)
            JT = np.asarray(J, dtype=np.float64).T
            out = np.empty((N, HbT.shape[1]))
        for a in range(0, N, TIME_BLOCK):
            b = min(N, a + TIME_BLOCK)
            w = np.ascontiguousarray(v[a:b] @ GbT)  # (b - a, n): the forcing
            X = np.empty((b - a, n))
            state_recursion(self._Fb, w, xb, X)  # xb is advanced to x[b]
            if H is None:
                out[a:b] = X * s[None, :]
            else:
                out[a:b] = X @ HbT + v[a:b] @ JT
        return out

    def _run_schur(self, ws: NDArray[np.float64], zprev: NDArray[np.float64] | None) -> NDArray[np.float64]:
        """The recursion in Schur coordinates on one time block (``ws`` is overwritten)."""
        n = self.n
        _, _, T, blocks = self._decompose()
        if zprev is not None:
            ws[:, :, 0] += T @ zprev  # x[0] = F x[-1] + w[0]
        zs = np.empty_like(ws)
        for i, size, lam, v, wrow in reversed(blocks):
            g = ws[i : i + size]
            j = i + size
            if j < n:
                # coupling to the blocks below (already solved): g[t] += T[I, J] z_J[t-1]
                # (at t = 0 the coupling to x[-1] is part of T @ zprev above); element-wise
                # updates, not a BLAS call: these products are small and many
                for r in range(size):
                    gr = g[r, :, 1:]
                    for c in range(j, n):
                        if T[i + r, c] != 0.0:
                            gr += T[i + r, c] * zs[c, :, :-1]
            if size == 1:
                zs[i] = scipy.signal.lfilter([1.0], [1.0, -lam.real], g[0], axis=-1)
            else:
                h = wrow[0] * g[0] + wrow[1] * g[1]  # the mode of eigenvalue lam, complex (m, N)
                zc = scipy.signal.lfilter([1.0], [1.0, -lam], h, axis=-1)
                # x = v z + conj(v z) = 2 Re(v z)
                zs[i] = 2.0 * (v[0].real * zc.real - v[0].imag * zc.imag)
                zs[i + 1] = 2.0 * (v[1].real * zc.real - v[1].imag * zc.imag)
        return zs


def spectral_radius(A: ArrayLike) -> float:
    """Largest eigenvalue modulus of a square matrix (0 for an empty one)."""
    A = np.asarray(A, dtype=float)
    return float(np.max(np.abs(np.linalg.eigvals(A)))) if A.size else 0.0


def simulate(
    A: NDArray[np.float64],
    B: NDArray[np.float64],
    C: NDArray[np.float64],
    D: NDArray[np.float64],
    u: NDArray[np.float64],
    x0: NDArray[np.float64] | None = None,
    *,
    rec: Recursion | None = None,
    states: bool = False,
) -> tuple[NDArray[np.float64], NDArray[np.float64] | None]:
    """Simulate ``x[t+1] = A x[t] + B u[t]``, ``y[t] = C x[t] + D u[t]`` from ``x[0] = x0``.

    Parameters
    ----------
    u : ndarray, shape (N, nu)
    x0 : ndarray, shape (nx,), optional (zeros)

    Returns
    -------
    y : ndarray, shape (N, ny)
    x : ndarray, shape (N, nx), or None unless ``states=True``
    """
    n = A.shape[0]
    x0 = np.zeros(n) if x0 is None else np.asarray(x0, dtype=float)
    if n == 0:
        return (D @ u.T).T, (np.zeros((u.shape[0], 0)) if states else None)
    rec = rec or Recursion(A)
    with np.errstate(over="ignore", invalid="ignore"):
        if not states:
            return rec.trajectory(B, u, x0, C, D), None
        x = rec.trajectory(B, u, x0)
        return (C @ x.T + D @ u.T).T, x


def predictor(
    A: NDArray[np.float64],
    B: NDArray[np.float64],
    C: NDArray[np.float64],
    D: NDArray[np.float64],
    K: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """One-step predictor of the innovations form, driven by ``v = [u, y]``.

    ``xhat[t+1] = (A - K C) xhat[t] + [B - K D, K] v[t]``, ``yhat[t] = C xhat[t] + [D, 0] v[t]``
    (Ljung, *System Identification*, 2nd ed., 1999, ch. 4: the predictor of the innovations form).

    Returns
    -------
    F, G, J : ndarrays
        ``A - K C`` (n, n), ``[B - K D, K]`` (n, nu + ny) and ``[D, 0]`` (ny, nu + ny).
    """
    ny = C.shape[0]
    F = A - K @ C
    G = np.hstack([B - K @ D, K])
    J = np.hstack([D, np.zeros((ny, ny))])
    return F, G, J


def predict(
    A: NDArray[np.float64],
    B: NDArray[np.float64],
    C: NDArray[np.float64],
    D: NDArray[np.float64],
    K: NDArray[np.float64],
    u: NDArray[np.float64],
    y: NDArray[np.float64],
    kstep: int | None,
    x0: NDArray[np.float64] | None = None,
) -> NDArray[np.float64]:
    """k-step-ahead prediction ``yhat(t | t-k)`` of the innovations-form model, shape (N, ny).

    ``kstep=None`` (or ``kstep >= N``) is pure simulation. Measured outputs before sample 0 are
    unknown, so for ``t < k`` the prediction is the simulation from ``x0``.

    Notes
    -----
    With the one-step predictor states ``xhat(t | t-1)`` (see :func:`predictor`), the k-step
    predictor state is ``xhat(t | t-k) = A xhat(t-1 | t-k) + B u[t-1]`` applied ``k-1`` times
    (Ljung 1999, ch. 3: the k-step predictor): each pass shifts by one sample, with ``x0`` at ``t = 0``.
    """
    N = u.shape[0]
    n = A.shape[0]
    x0 = np.zeros(n) if x0 is None else np.asarray(x0, dtype=float)
    if kstep is None or kstep >= N:
        return simulate(A, B, C, D, u, x0)[0]
    if n == 0:
        return (D @ u.T).T
    F, G, Jp = predictor(A, B, C, D, K)
    v = np.hstack([u, y])
    with np.errstate(over="ignore", invalid="ignore"):
        if kstep == 1:
            return Recursion(F).trajectory(G, v, x0, C, Jp)
        x = Recursion(F).trajectory(G, v, x0).T  # (n, N): xhat(t | t-1)
        Bu = B @ u.T
        for _ in range(kstep - 1):
            z = np.empty_like(x)
            z[:, 0] = x0
            z[:, 1:] = A @ x[:, :-1] + Bu[:, :-1]
            x = z
        return (C @ x + D @ u.T).T


def _free_blocks(F: NDArray[np.float64], N: int, rec: Recursion):
    """Yield ``(t0, X)`` with ``X[:, :, k] = F^(t0+k)`` (shape (n, n, b)) block by block, stopping
    after the block in which the powers of a stable ``F`` have decayed below ``DECAY_RTOL`` of
    their peak."""
    n = F.shape[0]
    stable = spectral_radius(F) < 1.0
    x_prev = None
    peak = 0.0
    t0 = 0
    b = 256  # blocks grow geometrically: most responses decay within the first few hundred samples
    while t0 < N:
        b = min(b, N - t0)
        w = np.zeros((n, n, b))
        if x_prev is None:
            w[:, :, 0] = np.eye(n)
        with np.errstate(over="ignore", invalid="ignore"):
            X = rec.run(w, x_prev)
        yield t0, X
        x_prev = X[:, :, -1]
        size = float(np.max(np.abs(X))) if X.size else 0.0
        peak = max(peak, size)
        if not np.isfinite(size) or (stable and size <= DECAY_RTOL * peak):
            return
        t0 += b
        b = min(2 * b, TIME_BLOCK)


def _free_modal(F: NDArray[np.float64], H: NDArray[np.float64], N: int) -> NDArray[np.float64] | None:
    """``Phi[t] = H F^t`` (L, ny, n) up to its decay, from the eigen-decomposition of a stable,
    well-conditioned ``F`` (``cond(V) <= 1e8``): ``H F^t = (H V) diag(l^t) V^-1``. ``None`` when
    ``F`` is unstable, nearly defective or decays too slowly for a small array (the caller then
    uses the block recursion)."""
    n = F.shape[0]
    lam, V = np.linalg.eig(F)
    lam, V = lam.astype(complex), V.astype(complex)
    rho = float(np.max(np.abs(lam)))
    if rho >= 1.0 or np.linalg.cond(V) > 1e8:
        return None
    Vinv = np.linalg.inv(V)
    HV = H @ V
    # ||H F^t|| <= sum_k ||HV_k|| ||Vinv_k|| |l_k|^t: decayed below DECAY_RTOL ||H|| after L samples
    a = float(np.sum(np.linalg.norm(HV, axis=0) * np.linalg.norm(Vinv, axis=1)))
    h = max(float(np.linalg.norm(H)), np.finfo(float).tiny)
    if rho == 0.0:
        L = n + 1
    else:
        L = int(np.ceil(np.log(DECAY_RTOL * h / max(a, h)) / np.log(rho))) + 1
    L = max(1, min(N, L))
    if L * H.shape[0] * n > 2**21:
        return None
    t = np.arange(L)
    with np.errstate(under="ignore", divide="ignore"):
        logl = np.log(np.where(lam == 0, 1.0, lam))
        pw = np.exp(t[:, None] * logl[None, :])  # (L, n): l_k^t
        pw[1:, lam == 0] = 0.0
    return np.einsum("ik,tk,kj->tij", HV, pw, Vinv).real


def output_weights(y: NDArray[np.float64]) -> NDArray[np.float64]:
    """Weights ``w_i = 1 / std(y_i)`` of the outputs in the initial-state least squares, shape (ny,).

    With them ``sum_t ||diag(w) (y(t) - yhat(t))||^2 = N sum_i nrmse_i^2``: the initial state
    minimises the sum of the squared normalised errors of MATLAB's fit figure, so that every
    output counts as it does in the fit, whatever its unit. Unweighted least squares on raw
    units lets the outputs with large numbers (pressures in Pa beside temperatures in K) choose
    ``x0`` and can ruin the fit of the others (a vapour-compression linearisation: superheat fit
    84 % from rest, -217 % with the unweighted ``x0``, 84 % with these weights). The same
    per-output normalisation is the default output weighting of :func:`sysid.pem.pem`'s
    simulation criterion; MATLAB weights multi-output criteria by the inverse noise covariance
    (``OutputWeight``, Ljung, *System Identification*, 2nd ed., 1999, sec. 7.3, the weighted
    quadratic norm ``(1/N) sum e^T Lambda^-1 e``), which for a simulation error, whose
    covariance is not the model's innovations covariance, is taken here as the diagonal of the
    output variances. Constant channels get weight 0 (all ones when every channel is constant).
    """
    s = colwise(np.std, y) if y.shape[0] else np.zeros(y.shape[1])
    if not np.any(s > 0):
        return np.ones(y.shape[1])
    with np.errstate(divide="ignore"):
        return np.where(s > 0, 1.0 / np.where(s > 0, s, 1.0), 0.0)


def _x0_from_free(phi: NDArray[np.float64], e: NDArray[np.float64], w: NDArray[np.float64]) -> NDArray[np.float64]:
    """Weighted least-squares ``x0`` of ``w * e[t] = w * phi[t] x0`` (``phi`` (L, ny, n), ``e``
    (L, ny), ``w`` (ny,) from :func:`output_weights`) by QR."""
    L, ny, n = phi.shape
    if not np.all(np.isfinite(e)):
        return np.zeros(n)
    acc = QRAccumulator(n + 1, rows_per_block=min(block_rows(n + 1), max(L * ny, 1)))
    acc.add(np.concatenate([(phi * w[None, :, None]).reshape(L * ny, n), (e * w).reshape(L * ny, 1)], axis=1))
    R = acc.R
    return _tri_lstsq(R[:n, :n], R[:n, n])


def prediction_error_sum(
    A: NDArray[np.float64],
    B: NDArray[np.float64],
    C: NDArray[np.float64],
    D: NDArray[np.float64],
    K: NDArray[np.float64],
    us: Sequence[NDArray[np.float64]],
    ys: Sequence[NDArray[np.float64]],
    kstep: int | None = 1,
) -> NDArray[np.float64]:
    """``sum_e sum_t e(t) e(t)^T`` over the records of the k-step prediction errors
    ``e = y - yhat(t | t-k)``, each record predicted from its least-squares initial state
    (:func:`estimate_x0`), shape (ny, ny): divided by the number of samples, the model's
    prediction-error covariance (Ljung 1999, sec. 7.2, eq. 7.13)."""
    ny = C.shape[0]
    E2 = np.zeros((ny, ny))
    for u, y in zip(us, ys, strict=True):
        x0 = estimate_x0(A, B, C, D, K, u, y, kstep)
        e = y - predict(A, B, C, D, K, u, y, kstep, x0)
        E2 += e.T @ e
    return E2


def estimate_x0(
    A: NDArray[np.float64],
    B: NDArray[np.float64],
    C: NDArray[np.float64],
    D: NDArray[np.float64],
    K: NDArray[np.float64],
    u: NDArray[np.float64],
    y: NDArray[np.float64],
    kstep: int | None = None,
    *,
    samples: int | None = None,
    weight: NDArray[np.float64] | None = None,
) -> NDArray[np.float64]:
    """Least-squares initial state: ``argmin_x0 ||diag(w) (y - yhat(x0))||`` over the record (or
    its first ``samples`` samples), where ``yhat`` is the simulation (``kstep=None``) or the k-step
    prediction. ``u``, ``y`` are deviations from the operating point; ``weight`` (ny,) is ``w``,
    by default :func:`output_weights` of ``y`` (every output counts as in its fit figure).

    The prediction is affine in ``x0``: ``yhat(x0) = yhat(0) + Phi x0`` with ``Phi[t] = C A^t``
    for simulation and ``C A^min(k-1, t) (A - K C)^(t - min(k-1, t))`` for k-step prediction. Rows
    after the free response has decayed below ``DECAY_RTOL`` of its peak do not change the
    solution and are left out (so a long record costs no more than its transient). The
    least-squares problem is solved by QR (minimum-norm solution when ``x0`` is not fully
    determined, as for weakly observable modes), accumulated block by block.
    """
    n = A.shape[0]
    N = u.shape[0] if samples is None else min(samples, u.shape[0])
    if n == 0:
        return np.zeros(0)
    ny = C.shape[0]
    w = output_weights(y[:N]) if weight is None else np.asarray(weight, dtype=float)
    sim = kstep is None or kstep >= N
    F = A if sim else A - K @ C
    if sim or kstep == 1:
        modal = _free_modal(F, C, N)
        if modal is not None:
            L = modal.shape[0]
            return _x0_from_free(modal, y[:L] - predict(A, B, C, D, K, u[:L], y[:L], None if sim else kstep), w)
    rec = Recursion(F)
    blocks = list(_free_blocks(F, N, rec))
    L = min(N, sum(X.shape[2] for _, X in blocks))
    if not sim and kstep > 1:
        L = min(N, L + kstep)
    e = (y[:L] - predict(A, B, C, D, K, u[:L], y[:L], None if sim else kstep)) * w
    if not np.all(np.isfinite(e)):
        return np.zeros(n)
    acc = QRAccumulator(n + 1, rows_per_block=min(block_rows(n + 1), max(L * ny, 1)))
    if sim or kstep == 1:
        parts = []
        for t0, X in blocks:
            b = min(X.shape[2], L - t0)
            if b <= 0:
                break
            phi = np.tensordot(w[:, None] * C, X[:, :, :b], axes=1).transpose(2, 0, 1)  # (b, ny, n)
            parts.append(np.concatenate([phi.reshape(b * ny, n), e[t0 : t0 + b].reshape(b * ny, 1)], axis=1))
        if L * ny <= acc.b:
            # a short transient: one QR of the stacked rows
            acc.add(np.concatenate(parts))
        else:
            for rows in parts:
                acc.add(rows)
    else:
        X = np.zeros((n, n, L))
        X[:, :, 0] = np.eye(n)
        X = rec.run(X)  # (A - K C)^t
        for _ in range(kstep - 1):
            Z = np.empty_like(X)
            Z[:, :, 0] = np.eye(n)
            Z[:, :, 1:] = np.tensordot(A, X[:, :, :-1], axes=1)
            X = Z
        phi = np.tensordot(w[:, None] * C, X, axes=1).transpose(2, 0, 1)
        acc.add(np.concatenate([phi.reshape(L * ny, n), e.reshape(L * ny, 1)], axis=1))
    R = acc.R
    return _tri_lstsq(R[:n, :n], R[:n, n])


def _tri_lstsq(R: NDArray[np.float64], b: NDArray[np.float64], rcond: float = 1e-12) -> NDArray[np.float64]:
    """Minimum-norm solution of ``R x = b`` for a triangular (possibly singular) ``R``."""
    if R.size == 0:
        return np.zeros(R.shape[1:])
    d = np.abs(np.diag(R))
    if d.min() > rcond * max(d.max(), np.finfo(float).tiny) * 10:
        try:
            return scipy.linalg.solve_triangular(R, b, check_finite=False)
        except (np.linalg.LinAlgError, ValueError):
            pass
    return np.linalg.lstsq(R, b, rcond=rcond)[0]


# ---------------------------------------------------------------------------------------------
# tall QR, block of rows by block
# ---------------------------------------------------------------------------------------------
def _blas_threads() -> int:
    """The number of BLAS threads the environment asks for (OpenBLAS/OpenMP variables, else the
    CPU count): only used to size QR blocks."""
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        v = os.environ.get(var, "")
        if v.strip().isdigit() and int(v) > 0:
            return int(v)
    return os.cpu_count() or 1


def block_rows(ncols: int) -> int:
    """Rows per block for :class:`QRAccumulator`.

    Measured on the 2-core machine of this project (bench/bench_identification.py, 200000 x 80):
    single-threaded ``dgeqrf`` is fastest on blocks of about 1.5 MiB (2048 rows of 80 columns:
    0.26x the time of one ``dgeqrf`` of the whole matrix), a threaded one on blocks of about 8 MiB
    (13000 rows: 0.7x), where each call has enough work to amortise the threads.
    """
    if _blas_threads() == 1:
        return int(min(16384, max(1024, 2**18 // max(ncols, 1))))
    return int(min(16384, max(2048, 2**20 // max(ncols, 1))))


def qr_block(ncols: int) -> int:
    """WY block size for ``dgeqrt`` in :class:`QRAccumulator`: measured single-threaded on blocks
    of 2000-4000 rows, 8 is fastest (or within 3 %) up to 40 columns, 32 from 80 to 200 (at 19
    columns nb = 8 takes 173 us against 210 us for nb = 19; at 200 columns nb = 32 takes 4.0 ms
    against 5.6 ms for nb = 8)."""
    return max(1, min(ncols, 8 if ncols <= 64 else 32))


class QRAccumulator:
    """Upper-triangular ``R`` (ncols x ncols) with ``M^T M = R^T R`` for ``M`` given as row blocks.

    Each block is factored together with the current ``R`` (``qr([R; block])``), so memory is
    O(ncols^2 + block) and ``M`` is never formed. ``R`` equals the R factor of a Householder QR
    of ``M`` up to the signs of its rows. The factorisation is LAPACK ``dgeqrt`` (compact WY form
    with the recursive panel factorisation ``dgeqrt3``, Elmroth & Gustavson, *IBM J. Res. Dev.*
    44, 2000), which on these tall, narrow blocks takes half the time of ``dgeqrf``'s
    column-by-column panels (bench/bench_identification.py: 0.9 ms against 1.7 ms for
    2000 x 80, single-threaded); the triangular-pentagonal ``dtpqrt``, which skips the zeros
    below ``R``, measured slower still than ``dgeqrt``.
    """

    __slots__ = ("c", "b", "_buf", "_R", "_nb", "rows")

    def __init__(self, ncols: int, *, rows_per_block: int | None = None) -> None:
        self.c = int(ncols)
        self.b = int(rows_per_block or block_rows(self.c))
        self._buf = np.zeros((self.c + self.b, self.c), order="F")
        self._R = np.zeros((self.c, self.c))
        self._nb = qr_block(self.c)  # the WY block size of dgeqrt
        self.rows = 0

    def block(self, nrows: int) -> NDArray[np.float64]:
        """A writable (nrows, ncols) view to fill with the next rows; then call :meth:`commit`."""
        if nrows > self.b:
            raise DimensionError(f"a block of {nrows} rows exceeds the accumulator's {self.b}")
        return self._buf[self.c : self.c + nrows]

    def commit(self, nrows: int) -> None:
        """Factor the rows written into :meth:`block` together with the current ``R``."""
        c = self.c
        self._buf[:c] = self._R
        a = self._buf if nrows == self.b else np.asfortranarray(self._buf[: c + nrows])
        qr, _, info = scipy.linalg.lapack.dgeqrt(self._nb, a, overwrite_a=1)
        R = np.triu(qr[:c])
        if info != 0 or not np.isfinite(R).all():  # a NaN or Inf in any row reaches R
            raise IdentificationError("the QR factorisation met non-finite values; check the data for NaN or Inf")
        self._R = R
        self.rows += nrows

    def add(self, rows: NDArray[np.float64]) -> None:
        """Add rows (m, ncols), split into blocks as needed."""
        for s in range(0, rows.shape[0], self.b):
            part = rows[s : s + self.b]
            self.block(part.shape[0])[:] = part
            self.commit(part.shape[0])

    @property
    def R(self) -> NDArray[np.float64]:
        """The current (ncols, ncols) upper-triangular factor (a copy)."""
        return self._R.copy()


def lsq(X: NDArray[np.float64], Y: NDArray[np.float64], rcond: float = 1e-12) -> NDArray[np.float64]:
    """Minimum-norm least-squares ``argmin ||Y - X Theta||`` for small, possibly rank-deficient ``X``.

    LAPACK ``dgelsy`` (complete orthogonal factorisation with column pivoting; Golub & Van Loan,
    sec. 5.4): directions whose estimated singular values are below ``rcond`` times the largest
    are treated as zero. With exact (noise-free) data, regressor blocks such as past outputs are
    exactly dependent and their rounding-level singular values must not be inverted.
    """
    if X.shape[1] == 0:
        return np.zeros((0,) + Y.shape[1:])
    return scipy.linalg.lstsq(X, Y, cond=rcond, lapack_driver="gelsy", check_finite=False)[0]


# ---------------------------------------------------------------------------------------------
# noise model
# ---------------------------------------------------------------------------------------------
def _dare_doubling(
    A: NDArray[np.float64], B: NDArray[np.float64], Q: NDArray[np.float64], R: NDArray[np.float64]
) -> NDArray[np.float64] | None:
    """Stabilising solution of ``X = A^T X A - A^T X B (R + B^T X B)^-1 B^T X A + Q`` by the
    structure-preserving doubling algorithm (Chu, Fan & Lin, Linear Algebra Appl. 396, 2005):
    ``A_{k+1} = A_k W^-1 A_k``, ``G_{k+1} = G_k + A_k W^-1 G_k A_k^T``,
    ``H_{k+1} = H_k + A_k^T H_k W^-1 A_k`` with ``W = I + G_k H_k``, ``G_0 = B R^-1 B^T``,
    ``H_0 = Q``; ``H_k -> X``. ``None`` if it has not converged in 60 doublings."""
    from sysid._kernels import dare_doubling  # compiled: the iteration is many tiny products

    G = np.ascontiguousarray(B @ np.linalg.solve(R, B.T))
    H, status = dare_doubling(np.ascontiguousarray(A, dtype=float), G, np.ascontiguousarray(Q, dtype=float), 60, 1e-14)
    return H if status == 0 else None


def kalman_gain(
    A: NDArray[np.float64],
    C: NDArray[np.float64],
    Q: NDArray[np.float64],
    S: NDArray[np.float64],
    R: NDArray[np.float64],
    ref: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Steady-state innovations gain and covariance of ``x+ = A x + w``, ``y = C x + v``.

    ``cov([w; v]) = [[Q, S], [S^T, R]]``. Solves the filter Riccati equation
    ``P = A P A^T + Q - (A P C^T + S)(C P C^T + R)^-1 (A P C^T + S)^T`` (Van Overschee & De Moor,
    *Subspace Identification for Linear Systems*, 1996, ch. 4, the noise model of the combined
    algorithms) and returns
    ``K = (A P C^T + S)(C P C^T + R)^-1`` and ``Lambda = C P C^T + R``.

    Sample covariances need not be consistent: ``Q - S R^-1 S^T`` is projected onto the positive
    semidefinite cone before solving. ``ref`` (ny,) are the output variances: directions of ``R``
    below ``1e-14 ref`` (noise RMS below 1e-7 of the signal: noise-free data) carry no noise model
    and get no gain. When the Riccati equation has no stabilising solution, returns
    ``K = S R^-1`` if ``A - K C`` is stable, else ``K = 0``, with ``Lambda = R``.
    """
    n, ny = A.shape[0], C.shape[0]
    R = 0.5 * (R + R.T)
    Q = 0.5 * (Q + Q.T)
    if n == 0:
        return np.zeros((0, ny)), R
    # whiten by the output scale so that the threshold is relative to the signals
    sc = np.sqrt(np.maximum(np.asarray(ref, dtype=float), np.finfo(float).tiny))
    w, V = np.linalg.eigh(R / np.outer(sc, sc))
    if w.min() <= 1e-14:
        keep = w > 1e-14
        if not keep.any():
            return np.zeros((n, ny)), R
        Rp = ((V[:, keep] / w[keep]) @ V[:, keep].T) / np.outer(sc, sc)
        K = S @ Rp
        if spectral_radius(A - K @ C) >= 1.0:
            K = np.zeros((n, ny))
        return K, R
    Ri = np.linalg.inv(R)
    # solved with the states balanced (x = diag(s) xb, exact; :func:`sysid.models.state_scaling`):
    # in raw units the eigenvalues of a state in small units are rounding against those of a state
    # in large ones, and the semidefinite projection below removed the noise of the small-unit
    # states (a servo linearisation: all of the position's). K = diag(s) Kb; Lambda is unchanged.
    sb = state_scaling(A)
    Ab, Sb, Cb = scale_states(sb, A, S, C)
    Qbar = (Q - S @ Ri @ S.T) / np.outer(sb, sb)
    qw, qV = np.linalg.eigh(0.5 * (Qbar + Qbar.T))
    Qbar = (qV * np.clip(qw, 0.0, None)) @ qV.T  # the nearest semidefinite matrix (Higham 1988)
    # P = Abar P Abar^T - Abar P C^T (C P C^T + R)^-1 C P Abar^T + Qbar, Abar = A - S R^-1 C: the
    # doubling algorithm first (quadratic convergence, small dense products), scipy's Schur
    # method when it does not converge
    Abar = Ab - Sb @ Ri @ Cb
    for solver in ("doubling", "schur"):
        try:
            if solver == "doubling":
                P = _dare_doubling(Abar.T, Cb.T, Qbar, R)
                if P is None:
                    continue
            else:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    P = scipy.linalg.solve_discrete_are(Abar.T, Cb.T, Qbar, R)
            Lam = Cb @ P @ Cb.T + R
            K = sb[:, None] * ((Ab @ P @ Cb.T + Sb) @ np.linalg.inv(Lam))
            if np.all(np.isfinite(K)) and spectral_radius(A - K @ C) < 1.0:
                return K, 0.5 * (Lam + Lam.T)
        except (np.linalg.LinAlgError, ValueError):
            continue
    K = S @ Ri
    if spectral_radius(A - K @ C) >= 1.0:
        K = np.zeros((n, ny))
    return K, R


# ---------------------------------------------------------------------------------------------
# before identification: operating point, trends, checks
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True, eq=False)
class Prepared:
    """Deviation signals of one or several experiments, ready for identification.

    ``u[e]`` and ``y[e]`` are ``raw - u0`` / ``raw - y0`` (and minus the per-experiment linear
    trend when ``offset="linear"``), shapes (N_e, nu) and (N_e, ny); ``u_rms``, ``y_rms`` are the
    RMS values of these deviations over all records.
    """

    u: tuple[NDArray[np.float64], ...]
    y: tuple[NDArray[np.float64], ...]
    u0: NDArray[np.float64]
    y0: NDArray[np.float64]
    dt: float
    input_names: tuple[str, ...]
    output_names: tuple[str, ...]
    input_units: tuple[str, ...]
    output_units: tuple[str, ...]
    offset: str
    trends: tuple[dict[str, Any], ...]
    sources: tuple[dict[str, Any], ...]
    u_rms: NDArray[np.float64]
    y_rms: NDArray[np.float64]

    @property
    def nu(self) -> int:
        return self.u[0].shape[1]

    @property
    def ny(self) -> int:
        return self.y[0].shape[1]

    @property
    def lengths(self) -> tuple[int, ...]:
        return tuple(a.shape[0] for a in self.u)


def _rms(xs: Sequence[NDArray[np.float64]]) -> NDArray[np.float64]:
    """Per-channel RMS over all records (one pass per record)."""
    ss = sum(np.einsum("ij,ij->j", x, x) for x in xs)
    return np.sqrt(ss / sum(x.shape[0] for x in xs))


def _source(exp: Experiment) -> dict[str, Any]:
    meta = thaw(exp.meta)
    keep = {k: meta[k] for k in ("source", "plant", "signal", "seed", "sha256") if k in meta}
    return {"N": exp.N, "dt": exp.dt, "t0": exp.t0, **keep}


def colwise(fn: Any, a: NDArray[np.float64]) -> NDArray[np.float64]:
    """``fn`` (a reduction such as ``np.sum``) of each column of a time-first array.

    For the few-column, many-row arrays of signal records, one strided 1-D reduction per column
    is an order of magnitude faster than ``fn(a, axis=0)`` (which walks the short axis innermost).
    """
    return np.array([fn(a[:, j]) for j in range(a.shape[1])], dtype=float)


def excitation_order(us: Sequence[NDArray[np.float64]], m_max: int, *, rtol: float = 1e-9) -> int:
    """The largest ``m <= m_max`` for which the inputs are persistently exciting of order ``m``.

    ``u`` is persistently exciting of order ``m`` when the block-Toeplitz covariance of
    ``[u(t), u(t-1), ..., u(t-m+1)]`` is nonsingular (Ljung, *System Identification*, 2nd ed.,
    1999, def. 13.2): a sine is of order 2, a sum of ``k`` sines of order ``2k``, a PRBS of
    period ``P`` of order ``P - 1``. Computed from the R factor of the lagged-input matrix (each
    record's rows, inputs scaled to unit RMS); a singular value below ``rtol`` of the largest is
    a dependency. Records shorter than ``m`` contribute nothing; with fewer lagged rows than
    columns in all, ``m_max`` is returned (too little data is reported by the order checks).
    """
    nu = us[0].shape[1]
    U = np.vstack(us)
    peak = np.max(np.abs(U), axis=0) if U.size else np.ones(nu)
    peak = np.where(peak > 0, peak, 1.0)
    rms = peak * np.sqrt(np.mean((U / peak) ** 2, axis=0))  # scaled first: inputs near 1e160 do not overflow
    rms = np.where(rms > 0, rms, 1.0)
    c = m_max * nu
    acc = QRAccumulator(c)
    for u in us:
        J = u.shape[0] - m_max + 1
        if J <= 0:
            continue
        uc = u / rms
        for a in range(0, J, acc.b):
            b = min(J, a + acc.b)
            blk = acc.block(b - a)
            for j in range(m_max):
                blk[:, j * nu : (j + 1) * nu] = uc[a + m_max - 1 - j : b + m_max - 1 - j]
            acc.commit(b - a)
    if acc.rows < c:
        return m_max  # too few samples to tell; the order checks that follow refuse such records
    return _excitation_order_of_r(acc.R, nu, m_max, rtol)


def _excitation_order_of_r(R: NDArray[np.float64], nu: int, m_max: int, rtol: float = 1e-9) -> int:
    """:func:`excitation_order` from the R factor of a matrix whose first ``m_max nu`` columns are
    the inputs at lags ``0 .. m_max - 1`` (scaled to unit RMS), lag by lag."""
    for m in range(m_max, 0, -1):
        sv = np.linalg.svd(R[: m * nu, : m * nu], compute_uv=False)
        if sv[-1] > rtol * sv[0]:
            return m
    return 0


def check_excitation_order(
    us: Sequence[NDArray[np.float64]], m: int, what: str, *, R: NDArray[np.float64] | None = None
) -> None:
    """Refuse inputs that are not persistently exciting of order ``m`` (:func:`excitation_order`)
    with a message naming the order they reach and what ``what`` needs. ``R``: an R factor already
    at hand whose leading columns are the unit-RMS inputs at lags ``0, 1, ...`` (subspace
    identification's block-Hankel factor), used when it holds ``m`` lags."""
    if m <= 0:
        return
    nu = us[0].shape[1]
    if R is not None and R.shape[1] >= m * nu:
        got = _excitation_order_of_r(R, nu, m)
    else:
        got = excitation_order(us, m)
    if got < m:
        raise IdentificationError(
            f"the input is persistently exciting of order {got} only (a single sine gives 2), and {what} needs "
            f"order {m}; excite with a richer input (PRBS, multisine) or ask for a lower order"
        )


def constant_channels(arrays: Sequence[NDArray[np.float64]]) -> list[int]:
    """Columns that are constant over all the records ``arrays`` (each (N_e, n)): range at most
    ``1e-12`` of their largest magnitude."""
    lo = np.min([colwise(np.min, a) for a in arrays], axis=0)
    hi = np.max([colwise(np.max, a) for a in arrays], axis=0)
    level = np.maximum(np.maximum(np.abs(lo), np.abs(hi)), np.finfo(float).tiny)
    return [j for j in range(lo.size) if hi[j] - lo[j] <= 1e-12 * level[j]]


def _check_excitation(exps: Sequence[Experiment]) -> None:
    """Refuse records without inputs or outputs, and constant channels."""
    first = exps[0]
    if first.nu == 0:
        raise IdentificationError("the data have no input channel; input-output identification needs at least one")
    if first.ny == 0:
        raise IdentificationError("the data have no output channel; identification needs at least one output")
    for kind, names, key in (("input", first.input_names, "u"), ("output", first.output_names, "y")):
        const = constant_channels([getattr(e, key) for e in exps])
        if const:
            what = "no excitation" if kind == "input" else "nothing to identify"
            raise IdentificationError(
                f"{kind} {names[const[0]]!r} is constant over the record ({what}); excite it or leave it out"
            )


def prepare_for(model: Any, data: Experiment | Sequence[Experiment]) -> Prepared:
    """Like :func:`prepare`, with the operating point of an existing model (channels checked)."""
    us, ys, exps = as_records(data, model)
    _check_excitation(exps)
    first = exps[0]
    us = [np.ascontiguousarray(u) for u in us]
    ys = [np.ascontiguousarray(y) for y in ys]
    return Prepared(
        u=tuple(us),
        y=tuple(ys),
        u0=np.asarray(model.u0, dtype=float),
        y0=np.asarray(model.y0, dtype=float),
        dt=first.dt,
        input_names=first.input_names,
        output_names=first.output_names,
        input_units=first.input_units,
        output_units=first.output_units,
        offset="model",
        trends=(),
        sources=tuple(_source(e) for e in exps),
        u_rms=_rms(us),
        y_rms=_rms(ys),
    )


def prepare(data: Experiment | Sequence[Experiment], offset: Offset = "mean") -> Prepared:
    """Validate experiments for identification and remove the operating point.

    Parameters
    ----------
    data : Experiment or sequence of Experiment
        Same channels and sample time in each (else :class:`~sysid.errors.DataError`).
    offset : {"mean", "none", "linear"}
        ``"mean"``: ``u0``, ``y0`` are the means over all samples of all experiments;
        ``"none"``: ``u0 = y0 = 0``; ``"linear"``: a least-squares line is removed from each
        channel of each experiment and ``u0``, ``y0`` are the overall means (the trend itself is
        not part of the model; the slopes are recorded).

    Raises
    ------
    IdentificationError
        No inputs or no outputs, or a constant input or output channel (no excitation).
    """
    if offset not in ("mean", "none", "linear"):
        raise OptionError(f"unknown offset {offset!r}; use 'mean', 'none' or 'linear'")
    exps = as_experiments(data)
    _check_excitation(exps)
    first = exps[0]
    N = sum(e.N for e in exps)
    if offset == "none":
        u0, y0 = np.zeros(first.nu), np.zeros(first.ny)
    else:
        u0 = sum(colwise(np.sum, e.u) for e in exps) / N
        y0 = sum(colwise(np.sum, e.y) for e in exps) / N
    us, ys, trends = [], [], []
    for e in exps:
        du, dy = e.u - u0, e.y - y0
        if offset == "linear":
            tc = np.arange(e.N) - (e.N - 1) / 2.0
            su = tc @ (e.u - e.u.mean(0)) / (tc @ tc)
            sy = tc @ (e.y - e.y.mean(0)) / (tc @ tc)
            du = e.u - e.u.mean(0) - np.outer(tc, su)
            dy = e.y - e.y.mean(0) - np.outer(tc, sy)
            trends.append(
                {
                    "u_slope_per_s": dict(zip(e.input_names, (su / e.dt).tolist(), strict=True)),
                    "y_slope_per_s": dict(zip(e.output_names, (sy / e.dt).tolist(), strict=True)),
                }
            )
        us.append(np.ascontiguousarray(du))
        ys.append(np.ascontiguousarray(dy))
    return Prepared(
        u=tuple(us),
        y=tuple(ys),
        u0=u0,
        y0=y0,
        dt=first.dt,
        input_names=first.input_names,
        output_names=first.output_names,
        input_units=first.input_units,
        output_units=first.output_units,
        offset=offset,
        trends=tuple(trends),
        sources=tuple(_source(e) for e in exps),
        u_rms=_rms(us),
        y_rms=_rms(ys),
    )


def val_records(
    val: Experiment | Sequence[Experiment], prep: Prepared
) -> tuple[list[NDArray[np.float64]], list[NDArray[np.float64]]]:
    """Deviations of raw validation records from the estimation operating point, after checking
    that they have the estimation data's channels and sample time."""
    exps = as_experiments(val)
    for k, e in enumerate(exps):
        if e.input_names != prep.input_names or e.output_names != prep.output_names:
            raise DataError(
                f"validation record {k} has channels {list(e.input_names)} -> {list(e.output_names)} but the "
                f"estimation data have {list(prep.input_names)} -> {list(prep.output_names)}; select the same channels"
            )
        if not math.isclose(e.dt, prep.dt, rel_tol=1e-9):
            raise DataError(f"validation record {k} has dt={e.dt:g} s but the estimation data dt={prep.dt:g} s")
    return [e.u - prep.u0 for e in exps], [e.y - prep.y0 for e in exps]


# ---------------------------------------------------------------------------------------------
# after identification: the IdentifiedModel
# ---------------------------------------------------------------------------------------------
def pooled_fit_rmse(
    ys: Sequence[NDArray[np.float64]], yhats: Sequence[NDArray[np.float64]]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """MATLAB's fit [%] and the RMSE per channel, pooled over experiments:
    ``fit = 100 (1 - sqrt(sum_e ||y_e - yhat_e||^2) / sqrt(sum_e ||y_e - mean(y_e)||^2))`` and
    ``rmse = sqrt(sum_e ||y_e - yhat_e||^2 / sum_e N_e)``; ``-inf`` / ``inf`` for diverging models."""
    num = 0.0
    den = 0.0
    N = 0
    with np.errstate(over="ignore", invalid="ignore"):
        for y, yh in zip(ys, yhats, strict=True):
            e = y - yh
            yc = y - colwise(np.mean, y)
            num = num + np.einsum("ij,ij->j", e, e)
            den = den + np.einsum("ij,ij->j", yc, yc)
            N += y.shape[0]
        with np.errstate(divide="ignore"):
            f = 100.0 * (1.0 - np.sqrt(num) / np.sqrt(den))
        r = np.sqrt(num / N)
    return np.where(np.isfinite(f), f, -np.inf), np.where(np.isfinite(r), r, np.inf)


def simulate_records(
    A: NDArray[np.float64],
    B: NDArray[np.float64],
    C: NDArray[np.float64],
    D: NDArray[np.float64],
    us: Sequence[NDArray[np.float64]],
    ys: Sequence[NDArray[np.float64]],
    x0s: Sequence[NDArray[np.float64]] | None = None,
) -> tuple[list[NDArray[np.float64]], list[NDArray[np.float64]]]:
    """Simulations of each record from its least-squares initial state (weighted as
    :func:`output_weights`; or the given ``x0s``); returns (yhats, x0s)."""
    n = A.shape[0]
    K = np.zeros((n, C.shape[0]))
    rec = Recursion(A) if n else None
    yhats, out = [], []
    for e, (u, y) in enumerate(zip(us, ys, strict=True)):
        if x0s is not None:
            x0 = np.asarray(x0s[e], dtype=float)
            yhats.append(simulate(A, B, C, D, u, x0, rec=rec)[0])
        else:
            # one simulation from rest, the free response added with the least-squares x0
            y0 = simulate(A, B, C, D, u, rec=rec)[0]
            phi = _free_modal(A, C, u.shape[0]) if n else None
            if phi is None:
                x0 = estimate_x0(A, B, C, D, K, u, y)
                yhats.append(simulate(A, B, C, D, u, x0, rec=rec)[0])
            else:
                L = phi.shape[0]
                x0 = _x0_from_free(phi, y[:L] - y0[:L], output_weights(y))
                y0[:L] += phi @ x0
                yhats.append(y0)
        out.append(x0)
    return yhats, out


def finish(
    A: NDArray[np.float64],
    B: NDArray[np.float64],
    C: NDArray[np.float64],
    D: NDArray[np.float64],
    K: NDArray[np.float64],
    noise_cov: NDArray[np.float64],
    prep: Prepared,
    *,
    method: str,
    orders: dict[str, Any],
    options: dict[str, Any],
    val: Experiment | Sequence[Experiment] | None = None,
    extra: dict[str, Any] | None = None,
    simulation: tuple[Sequence[NDArray[np.float64]], Sequence[NDArray[np.float64] | None]] | None = None,
) -> Any:
    """Assemble the :class:`~sysid.models.IdentifiedModel`: names, ``dt``, operating point, the
    initial state of the first estimation record, simulation fit on the estimation (and
    validation) data, stability flag; warns :class:`~sysid.errors.StabilityWarning` when unstable.
    The initial states are estimated as :func:`sysid.metrics.compare` does, so that the stored
    fit is the one ``compare`` reports on the same data. ``simulation`` holds initial states (and
    the simulations from them, ``None`` where not at hand) that the method already has: the B, D
    regression of :mod:`sysid.subspace` estimates them jointly with B and D. They are used when
    that least squares weighted the outputs as compare's does (1 / RMS of the deviations equal to
    1 / std of each record, to rounding: one record, means removed), for then they are compare's
    own estimate (a joint minimiser minimises over ``x0`` alone too)."""
    from sysid import metrics
    from sysid.models import IdentifiedModel, statespace

    n = A.shape[0]
    sys = statespace(
        A,
        B,
        C,
        D,
        prep.dt,
        input_names=prep.input_names,
        output_names=prep.output_names,
        state_names=[f"x{i + 1}" for i in range(n)],
    )
    if simulation is not None and all(
        np.allclose(output_weights(y) * prep.y_rms, 1.0, rtol=1e-10, atol=0.0) for y in prep.y
    ):
        x0s = [np.asarray(x, dtype=float) for x in simulation[0]]
        if all(yf is not None for yf in simulation[1]):
            yhats = list(simulation[1])
        else:
            yhats, _ = simulate_records(A, B, C, D, prep.u, prep.y, x0s)
    else:
        yhats, x0s = simulate_records(A, B, C, D, prep.u, prep.y)
    fit_est, rmse_est = pooled_fit_rmse(prep.y, yhats)
    rho = spectral_radius(A)
    stable = bool(rho < 1.0)
    warn_list = []
    if not stable:
        fix = (
            "try another order (na, nb), the IV4 estimator (method='iv4', sysid identify --arx-method iv4), or "
            "check the data"
            if method.startswith("arx")
            else "use stable=True (sysid identify --stable), another order, or check the data"
        )
        msg = f"the identified {method} model is unstable (spectral radius {rho:.6g} >= 1); {fix}"
        warn_list.append(msg)
        warnings.warn(msg, StabilityWarning, stacklevel=3)
    names = prep.output_names
    fit: dict[str, Any] = {
        "kind": "simulation, initial state estimated",
        "estimation": dict(zip(names, fit_est.tolist(), strict=True)),
        "estimation_rmse": dict(zip(names, rmse_est.tolist(), strict=True)),
    }
    provenance: dict[str, Any] = {
        "package": f"sysid-workbench {__version__}",
        "data": list(prep.sources),
        "offset": prep.offset,
        "options": options,
        "stable": stable,
        "spectral_radius": rho,
        "x0_per_experiment": [x.tolist() for x in x0s],
        "warnings": warn_list,
    }
    if prep.trends:
        provenance["trends"] = list(prep.trends)
    if extra:
        provenance.update(extra)
    model = IdentifiedModel(
        sys=sys,
        K=K,
        noise_cov=0.5 * (noise_cov + noise_cov.T),
        x0=x0s[0],
        u0=prep.u0,
        y0=prep.y0,
        input_units=prep.input_units,
        output_units=prep.output_units,
        method=method,
        orders=orders,
        fit=fit,
        provenance=provenance,
    )
    if val is not None:
        cmp = metrics.compare(model, val)
        fit["validation"] = dict(zip(names, cmp.pooled_fit.tolist(), strict=True))
        fit["validation_rmse"] = dict(zip(names, cmp.pooled_rmse.tolist(), strict=True))
        model = model.replace(fit=fit)
    return model


def check_int(name: str, value: Any, lo: int = 0) -> int:
    """An integer option ``>= lo`` (bools refused)."""
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < lo:
        raise OptionError(f"{name}={value!r} must be an integer >= {lo}")
    return int(value)


def as_records(
    data: Experiment | Sequence[Experiment], model: Any, what: str = "data"
) -> tuple[list[NDArray[np.float64]], list[NDArray[np.float64]], list[Experiment]]:
    """Deviation signals ``(u - u0, y - y0)`` of raw experiments for a model, after checking that
    channels and sample time match it."""
    exps = as_experiments(data)
    nu, ny = model.B.shape[1], model.C.shape[0]
    in_names = getattr(model, "input_names", None)
    out_names = getattr(model, "output_names", None)
    for k, e in enumerate(exps):
        if e.nu != nu or e.ny != ny:
            raise DimensionError(
                f"{what} {k} has {e.nu} inputs and {e.ny} outputs but the model has {nu} and {ny}; "
                "select the model's channels"
            )
        if (
            in_names is not None
            and out_names is not None
            and (tuple(e.input_names) != tuple(in_names) or tuple(e.output_names) != tuple(out_names))
        ):
            raise DataError(
                f"{what} {k} has channels {list(e.input_names)} -> {list(e.output_names)} but the model has "
                f"{list(in_names)} -> {list(out_names)}; select the same channels (--inputs/--outputs)"
            )
        mdt = getattr(model, "dt", None)
        if mdt is not None and mdt > 0 and not math.isclose(mdt, e.dt, rel_tol=1e-6):
            raise DataError(f"{what} {k} has dt={e.dt:g} s but the model has dt={mdt:g} s; resample the data")
        if mdt is not None and mdt == 0:
            raise DataError("the model is continuous-time (dt=0); discretise it before comparing with sampled data")
    u0 = np.asarray(getattr(model, "u0", None) if getattr(model, "u0", None) is not None else np.zeros(nu))
    y0 = np.asarray(getattr(model, "y0", None) if getattr(model, "y0", None) is not None else np.zeros(ny))
    return [e.u - u0 for e in exps], [e.y - y0 for e in exps], exps
