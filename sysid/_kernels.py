"""Compiled inner loops of the LTI engine (numba), imported on first use by :mod:`sysid._lti`.

:func:`state_run` is the state recursion of a simulation or a one-step predictor,
``x[t+1] = F x[t] + G v[t]``, with the outputs ``H x[t] + J v[t]`` (or the states) written as
it goes: O(N n (n + nv)) floating-point operations in one pass over the record, in IEEE
arithmetic (no ``fastmath``), so the result is deterministic and equal on every machine with the
same libm. The Python-level alternatives cost a call per sample or per mode and dominate the
time on the short records of order selection and prediction-error refinement.
"""

from __future__ import annotations

from numba import boolean, complex128, float64, int64, njit, void

__all__ = ["state_run", "modal_regressors"]

_M = float64[:, ::1]
_V = float64[::1]
_CM = complex128[:, ::1]
_CV = complex128[::1]
_IV = int64[::1]


@njit(void(_M, _M, _M, _V, _M, _M, boolean, _M), cache=True)
def state_run(F, G, v, x0, H, J, states, out):  # pragma: no cover - compiled
    """Run ``x[t+1] = F x[t] + G v[t]`` from ``x[0] = x0`` over ``v`` (N, nv).

    Writes ``x[t]`` (``states=True``; ``out`` is (N, n)) or ``H x[t] + J v[t]`` (``out`` is
    (N, ny)) into ``out``.
    """
    n = F.shape[0]
    N, nv = v.shape
    ny = H.shape[0]
    x = x0.copy()
    xn = x0.copy()
    for t in range(N):
        if states:
            for i in range(n):
                out[t, i] = x[i]
        else:
            for k in range(ny):
                acc = 0.0
                for i in range(n):
                    acc += H[k, i] * x[i]
                for j in range(nv):
                    acc += J[k, j] * v[t, j]
                out[t, k] = acc
        for i in range(n):
            acc = 0.0
            for j in range(n):
                acc += F[i, j] * x[j]
            for j in range(nv):
                acc += G[i, j] * v[t, j]
            xn[i] = acc
        for i in range(n):
            x[i] = xn[i]


@njit(void(_CV, _M, _CM, _IV, _IV, _CM, _IV, int64, int64, int64, int64, _CM, _CV, float64[:, :]), cache=True)
def modal_regressors(lm, u, Wb, kb, jb, Wx, kx, xo, L, a, b, w, q, X):  # pragma: no cover - compiled
    """The regressors of the modal B, x0 regression (:func:`sysid.subspace._bd_simulation`) for
    samples ``a .. b-1`` of one record, written into ``X`` ((b - a) ny rows, output by output).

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
                X[k * m + r, c] = (Wb[k, c] * z).real
        if t < L:
            for c in range(nxc):
                z = q[kx[c]]
                for k in range(ny):
                    X[k * m + r, xo + c] = (Wx[k, c] * z).real
        for i in range(nm):
            li = lm[i]
            for j in range(nu):
                w[i, j] = li * w[i, j] + u[t, j]
            q[i] = li * q[i]
