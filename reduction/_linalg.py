"""Compiled dense linear algebra for the tiny matrices of the quasi-steady-state solver.

The Newton Jacobian of :mod:`reduction.qss` has as many rows as there are fast coordinates
(1 to 5 in PLANTS.md's splits) and is re-evaluated a few thousand times per simulated record.
numba's ``np.linalg`` calls LAPACK through wrappers that copy, check and allocate: at 4 x 4 an
inverse costs 0.5 us, a determinant 0.3 us and the complex eigenvalues of a real matrix 6-8 us,
against 0.06 us for an evaluation of the plant's right-hand side. Written out, the same work on
matrices this small takes tens of nanoseconds. ``tests/reduction/test_small_linalg.py`` checks
every routine against numpy.

=======================  ======================================================================
:func:`lu_factor`        LU with partial pivoting, in place (Golub & Van Loan, alg. 3.4.1)
:func:`lu_solve`         solve with those factors
:func:`scaled_inverse`   inverse and 1-norm condition number of a row- and column-scaled matrix
:func:`is_hurwitz`       all eigenvalues in the open left half-plane (Routh-Hurwitz)
=======================  ======================================================================
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["lu_factor", "lu_solve", "scaled_inverse", "is_hurwitz"]


@njit(cache=True)
def lu_factor(A, piv):  # pragma: no cover - compiled
    """``P A = L U`` in place (``L`` unit lower below the diagonal, ``U`` on and above it).

    Gaussian elimination with partial pivoting (Golub & Van Loan, *Matrix Computations*, 4th ed.,
    alg. 3.4.1); ``piv[k]`` is the row swapped with row ``k`` at step ``k``. Returns False when a
    pivot is exactly zero (singular ``A``).
    """
    n = A.shape[0]
    for k in range(n):
        p = k
        m = abs(A[k, k])
        for i in range(k + 1, n):
            if abs(A[i, k]) > m:
                m = abs(A[i, k])
                p = i
        piv[k] = p
        if m == 0.0:
            return False
        if p != k:
            for j in range(n):
                t = A[k, j]
                A[k, j] = A[p, j]
                A[p, j] = t
        for i in range(k + 1, n):
            A[i, k] /= A[k, k]
            a = A[i, k]
            for j in range(k + 1, n):
                A[i, j] -= a * A[k, j]
    return True


@njit(cache=True)
def lu_solve(LU, piv, b):  # pragma: no cover - compiled
    """Overwrite ``b`` (n,) with the solution of ``A x = b`` from :func:`lu_factor`'s factors."""
    n = LU.shape[0]
    for k in range(n):
        p = piv[k]
        if p != k:
            t = b[k]
            b[k] = b[p]
            b[p] = t
    for i in range(n):  # L y = P b
        s = b[i]
        for j in range(i):
            s -= LU[i, j] * b[j]
        b[i] = s
    for i in range(n - 1, -1, -1):  # U x = y
        s = b[i]
        for j in range(i + 1, n):
            s -= LU[i, j] * b[j]
        b[i] = s / LU[i, i]


@njit(cache=True)
def scaled_inverse(M, cs, out):  # pragma: no cover - compiled
    """``out = M^-1`` and the 1-norm condition number of ``Ms = R^-1 M diag(cs)``.

    ``cs`` (n,) are the columns' units (the unknowns' typical scales) and ``R`` the rows' largest
    entries after that scaling, so that units (pressures in Pa beside positions in m) do not
    decide the condition number. ``cond = |Ms|_1 |Ms^-1|_1``; ``inf`` (and ``out`` undefined)
    when ``M`` is singular, has a zero row or a non-finite entry. ``M^-1 = diag(cs) Ms^-1 R^-1``.
    """
    n = M.shape[0]
    Ms = np.empty((n, n))
    r = np.empty(n)
    piv = np.empty(n, dtype=np.int64)
    for i in range(n):
        m = 0.0
        for j in range(n):
            Ms[i, j] = M[i, j] * cs[j]
            if not np.isfinite(Ms[i, j]):  # max() would pass a NaN over
                return np.inf
            m = max(m, abs(Ms[i, j]))
        if m == 0.0:
            return np.inf
        r[i] = m
        for j in range(n):
            Ms[i, j] /= m
    a = 0.0
    for j in range(n):
        c = 0.0
        for i in range(n):
            c += abs(Ms[i, j])
        a = max(a, c)
    if not lu_factor(Ms, piv):
        return np.inf
    e = np.empty(n)
    b = 0.0
    for j in range(n):  # column j of Ms^-1, then of M^-1 = diag(cs) Ms^-1 R^-1
        for i in range(n):
            e[i] = 0.0
        e[j] = 1.0
        lu_solve(Ms, piv, e)
        c = 0.0
        for i in range(n):
            c += abs(e[i])
            out[i, j] = cs[i] * e[i] / r[j]
        b = max(b, c)
    cond = a * b
    return cond if np.isfinite(cond) else np.inf


@njit(cache=True)
def _hessenberg(H):  # pragma: no cover - compiled
    """Reduce ``H`` in place to upper Hessenberg form by Householder similarity transformations
    (Golub & Van Loan, alg. 7.4.2); the eigenvalues are unchanged."""
    n = H.shape[0]
    v = np.empty(n)
    for k in range(n - 2):
        alpha = 0.0
        for i in range(k + 1, n):
            alpha += H[i, k] * H[i, k]
        alpha = np.sqrt(alpha)
        if alpha == 0.0:
            continue
        if H[k + 1, k] > 0.0:
            alpha = -alpha
        # v = x - alpha e_1, the reflector I - 2 v v^T / (v^T v) maps x onto alpha e_1
        vv = 0.0
        for i in range(k + 1, n):
            v[i] = H[i, k]
        v[k + 1] -= alpha
        for i in range(k + 1, n):
            vv += v[i] * v[i]
        if vv == 0.0:
            continue
        for j in range(n):  # H <- (I - 2 v v^T / vv) H
            s = 0.0
            for i in range(k + 1, n):
                s += v[i] * H[i, j]
            s *= 2.0 / vv
            for i in range(k + 1, n):
                H[i, j] -= s * v[i]
        for i in range(n):  # H <- H (I - 2 v v^T / vv)
            s = 0.0
            for j in range(k + 1, n):
                s += H[i, j] * v[j]
            s *= 2.0 / vv
            for j in range(k + 1, n):
                H[i, j] -= s * v[j]
        for i in range(k + 2, n):
            H[i, k] = 0.0


@njit(cache=True)
def is_hurwitz(M):  # pragma: no cover - compiled
    """True when every eigenvalue of ``M`` (n, n) has a negative real part.

    ``M`` is scaled to unit largest entry (the eigenvalues scale by a positive factor) and reduced
    to Hessenberg form ``H``; the characteristic polynomial ``det(s I - H) = s^n + a_1 s^(n-1) +
    ... + a_n`` follows from La Budde's recurrence on the leading principal submatrices,
    ``p_k(s) = (s - h_kk) p_(k-1)(s) - sum_(i<k) h_ik (h_(i+1,i) ... h_(k,k-1)) p_(i-1)(s)``
    (Wilkinson, *The Algebraic Eigenvalue Problem*, 1965, sec. 6.57), and the test is Routh's: all
    entries of the first column of the Routh array positive (Gantmacher, *The Theory of Matrices*,
    vol. 2, ch. XV). A zero entry is not Hurwitz; an eigenvalue on or within rounding of the
    imaginary axis can fall either way, as it can with computed eigenvalues. A non-finite entry is
    not Hurwitz.
    """
    n = M.shape[0]
    if n == 0:
        return True
    m = 0.0
    for i in range(n):
        for j in range(n):
            if not np.isfinite(M[i, j]):
                return False
            m = max(m, abs(M[i, j]))
    if m == 0.0:
        return False
    if n == 1:
        return M[0, 0] < 0.0
    if n == 2:  # trace < 0 and determinant > 0
        return M[0, 0] + M[1, 1] < 0.0 and (M[0, 0] / m) * M[1, 1] - (M[0, 1] / m) * M[1, 0] > 0.0
    H = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            H[i, j] = M[i, j] / m
    _hessenberg(H)
    # P[k, :k+1]: coefficients of p_k, highest power first
    P = np.zeros((n + 1, n + 1))
    P[0, 0] = 1.0
    for k in range(1, n + 1):
        kk = k - 1  # 0-based index of h_kk
        for c in range(k):  # s p_(k-1)
            P[k, c] += P[k - 1, c]
        for c in range(k):  # - h_kk p_(k-1)
            P[k, c + 1] -= H[kk, kk] * P[k - 1, c]
        beta = 1.0
        for i in range(k - 1, 0, -1):  # i = k-1 .. 1 (1-based)
            beta *= H[i, i - 1]  # h_(i+1,i) in 1-based indices
            w = H[i - 1, kk] * beta
            if w != 0.0:
                for c in range(i):  # p_(i-1) has degree i-1, aligned to the low end of p_k
                    P[k, c + k - i + 1] -= w * P[i - 1, c]
    a = P[n]
    # the Routh array, two rows at a time
    w0 = (n + 2) // 2 + 1
    r0 = np.zeros(w0)
    r1 = np.zeros(w0)
    for j in range(w0):
        if 2 * j <= n:
            r0[j] = a[2 * j]
        if 2 * j + 1 <= n:
            r1[j] = a[2 * j + 1]
    if not (r0[0] > 0.0 and r1[0] > 0.0):
        return False
    for _ in range(n - 1):
        r2 = np.zeros(w0)
        for j in range(w0 - 1):
            r2[j] = (r1[0] * r0[j + 1] - r0[0] * r1[j + 1]) / r1[0]
        if not r2[0] > 0.0:
            return False
        r0 = r1
        r1 = r2
    return True
