"""Compiled inner loops of the LTI engine (numba), imported on first use by :mod:`sysid._lti`.

:func:`state_recursion` is the state recursion of a simulation or a one-step predictor,
``x[t+1] = F x[t] + w[t]`` (the forcing ``w = G v`` and the outputs are matrix products done by
the caller), :func:`modal_regressors` fills the regressors of subspace identification's B, x0
regression, :func:`dare_doubling` iterates the Riccati doubling algorithm. All run in IEEE
arithmetic (no ``fastmath``), so results are deterministic. The Python-level alternatives cost a
call per sample, per mode or per tiny matrix product, and dominate the time on the short records
of order selection and prediction-error refinement.
"""

from __future__ import annotations

import numpy as np
from numba import complex128, float64, int64, njit, void

__all__ = ["state_recursion", "modal_regressors", "dare_doubling"]

_M = float64[:, ::1]
_V = float64[::1]
_CM = complex128[:, ::1]
_CV = complex128[::1]
_IV = int64[::1]


@njit(void(_M, _M, _V, _M), cache=True)
def state_recursion(F, w, x, out):  # pragma: no cover - compiled
    """``out[t] = x[t]`` for ``x[t+1] = F x[t] + w[t]`` from the given ``x`` (``w`` and ``out``
    (N, n)); on return ``x`` holds ``x[N]``, the state after the block."""
    n = F.shape[0]
    N = w.shape[0]
    xn = np.empty(n)
    for t in range(N):
        for i in range(n):
            out[t, i] = x[i]
        for i in range(n):
            acc = w[t, i]
            for j in range(n):
                acc += F[i, j] * x[j]
            xn[i] = acc
        for i in range(n):
            x[i] = xn[i]


@njit(void(_CV, _M, _CM, _IV, _IV, _CM, _IV, int64, int64, int64, int64, _CM, _CV, float64[:, :]), cache=True)
def modal_regressors(lm, u, Wb, kb, jb, Wx, kx, xo, L, a, b, w, q, X):  # pragma: no cover - compiled
    """The regressors of the modal B, x0 regression (:func:`sysid.subspace._bd_simulation`) for
    samples ``a .. b-1`` of one record, written into ``X`` ((b - a) ny rows, output by output;
    each column written in one sweep down its rows: the block is a column-major buffer).

    B column ``c``: ``Re(Wb[k, c] w[kb[c], jb[c]](t))`` with ``w_ij(t) = l_i w_ij(t-1) + u_j(t-1)``
    (the filter ``1 / (q - l_i)``); x0 column ``xo + c``, for ``t < L``:
    ``Re(Wx[k, c] l_{kx[c]}^t)``. ``w`` (modes, nu) and ``q`` (modes,), the filter states and the
    powers ``l^t``, carry from one block of samples to the next (zeros and ones at ``t = 0``).
    """
    nm, nu = w.shape
    ny = Wb.shape[0]
    nbc = kb.shape[0]
    nxc = kx.shape[0]
    m = b - a
    for t in range(a, b):
        r = t - a
        for c in range(nbc):
            z = w[kb[c], jb[c]]
            for k in range(ny):
                X[k * m + r, c] = Wb[k, c].real * z.real - Wb[k, c].imag * z.imag
        if t < L:
            for c in range(nxc):
                z = q[kx[c]]
                for k in range(ny):
                    X[k * m + r, xo + c] = Wx[k, c].real * z.real - Wx[k, c].imag * z.imag
        # the independent recursions side by side (their latencies overlap)
        for i in range(nm):
            li = lm[i]
            for j in range(nu):
                w[i, j] = li * w[i, j] + u[t, j]
            q[i] = li * q[i] if t < L else 0.0


@njit(cache=True)
def dare_doubling(A, G, Q, max_iter, rtol):  # pragma: no cover - compiled
    """The structure-preserving doubling iteration of :func:`sysid._lti._dare_doubling` (same
    equations): ``W = I + G_k H_k``, ``A_{k+1} = A_k W^-1 A_k``, ``G_{k+1} = G_k + A_k W^-1 G_k
    A_k^T``, ``H_{k+1} = H_k + A_k^T H_k W^-1 A_k`` from ``G_0 = G``, ``H_0 = Q``.

    Returns ``(H, status)``: status 0 converged (``||H_{k+1} - H_k||_F <= rtol ||H_{k+1}||_F``),
    1 not converged in ``max_iter`` doublings, 2 non-finite iterate.
    """
    n = A.shape[0]
    eye = np.eye(n)
    Ak = A.copy()
    Gk = G.copy()
    H = Q.copy()
    rhs = np.empty((n, 2 * n))
    for _ in range(max_iter):
        W = eye + Gk @ H
        rhs[:, :n] = Ak
        rhs[:, n:] = Gk
        sol = np.linalg.solve(W, rhs)  # [W^-1 A_k, W^-1 G_k] with one LU
        WiA = np.ascontiguousarray(sol[:, :n])
        WiG = np.ascontiguousarray(sol[:, n:])
        Hn = H + Ak.T @ H @ WiA
        Gk = Gk + Ak @ WiG @ Ak.T
        Ak = Ak @ WiA
        if not np.all(np.isfinite(Hn)):
            return Hn, 2
        if np.linalg.norm(Hn - H) <= rtol * max(np.linalg.norm(Hn), 1e-300):
            return 0.5 * (Hn + Hn.T), 0
        H = Hn
    return H, 1
