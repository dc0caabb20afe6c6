"""Balanced truncation and balanced residualisation, continuous and discrete time, without slycot.

=================================  ==============================================================
:func:`lyapunov_factor`            Cholesky factor ``L`` of a Lyapunov/Stein solution, ``X = L L^T``
:func:`gramian_factors`            factors of the controllability and observability Gramians
:func:`hankel_singular_values`     Hankel singular values (of the stable part)
:func:`stable_unstable_split`      additive decomposition ``G = G_s + G_u`` (ordered Schur + Sylvester)
:func:`balanced_reduction`         square-root balanced truncation (``"truncate"``) or balanced
                                   residualisation (``"residualize"``, DC-matching)
=================================  ==============================================================

The Gramians solve ``A P + P A^T + B B^T = 0`` and ``A^T Q + Q A + C^T C = 0`` (continuous) or
``A P A^T - P + B B^T = 0`` and ``A^T Q A - Q + C^T C = 0`` (discrete); the Hankel singular values
are ``sigma_i = sqrt(lambda_i(P Q))``. They are computed from Cholesky factors ``P = Lc Lc^T``,
``Q = Lo Lo^T`` as the singular values of ``Lo^T Lc`` (square-root method [2]_, [3]_), which
squares nothing and keeps small singular values accurate to about ``eps * sigma_1``. The factors come
straight from Hammarling's method [1]_ on scipy's complex Schur form: factoring a Gramian computed by
:func:`scipy.linalg.solve_continuous_lyapunov` instead (Cholesky, or an eigendecomposition when
the Gramian is semidefinite) limits every singular value to an absolute accuracy of about
``sqrt(eps) * sigma_1`` (measured: errors of 3e-9 sigma_1 against SLICOT's AB09AD on a 50-state
heat equation, 2e-17 with the factors below). scipy's solvers remain the check in the tests.

Both reductions obey ``||G - Gr||_inf <= 2 * sum(sigma_{r+1..n})`` ([4]_ for truncation, [5]_
for residualisation, continuous time). In discrete time the same holds: the bilinear map
``z = (1 + s)/(1 - s)`` keeps Hankel singular values, the H-infinity norm and balancedness [6]_,
and residualising ``x_f[k+1] = x_f[k]`` in discrete time is exactly residualising ``dx_f/dt = 0``
after that map (checked in the tests), so the continuous-time bounds carry over.

References
----------
.. [1] S. J. Hammarling, "Numerical solution of the stable, non-negative definite Lyapunov
   equation", IMA J. Numer. Anal. 2(3), 1982, pp. 303-323 (sec. 5-6: the factor ``U`` column by
   column; sec. 8: the discrete equation).
.. [2] M. S. Tombs, I. Postlethwaite, "Truncated balanced realization of a stable non-minimal
   state-space system", Int. J. Control 46(4), 1987, pp. 1319-1330 (square-root algorithm).
.. [3] A. Varga, "Balancing free square-root algorithm for computing singular perturbation
   approximations", Proc. 30th IEEE CDC, 1991, pp. 1062-1065.
.. [4] K. Glover, "All optimal Hankel-norm approximations of linear multivariable systems and
   their L-infinity error bounds", Int. J. Control 39(6), 1984, theorem 9.6; D. Enns, Proc. 23rd
   IEEE CDC, 1984.
.. [5] Y. Liu, B. D. O. Anderson, "Singular perturbation approximation of balanced systems",
   Int. J. Control 50(4), 1989, pp. 1379-1405 (theorem 3.2).
.. [6] U. M. Al-Saggaf, G. F. Franklin, "An error bound for a discrete reduced order model of a
   linear multivariable system", IEEE Trans. Autom. Control 32(9), 1987, pp. 815-819.
.. [7] S. Skogestad, I. Postlethwaite, *Multivariable Feedback Control*, 2nd ed., 2005, sec. 11.4
   (balanced truncation and residualisation; unstable models: sec. 11.6).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Literal

import control
import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike, NDArray

from plants.pi_groups import channel_scales
from reduction._common import (
    Reduction,
    check_statespace,
    is_discrete,
    readonly,
    rebuild,
    stable_mask,
    weighted,
)
from sysid.errors import DimensionError, OptionError, SolverError
from sysid.models import balance, scale_states, state_scaling, statespace

__all__ = [
    "lyapunov_factor",
    "gramian_factors",
    "hankel_singular_values",
    "AdditiveSplit",
    "stable_unstable_split",
    "balanced_reduction",
]

Array = NDArray[np.float64]
_EPS = float(np.finfo(float).eps)


# ---------------------------------------------------------------------------------------------
# Lyapunov factors
# ---------------------------------------------------------------------------------------------
def lyapunov_factor(
    A: ArrayLike, B: ArrayLike, *, kind: Literal["continuous", "discrete"] = "continuous"
) -> Array:
    """Cholesky factor of the solution of a stable Lyapunov or Stein equation.

    Returns ``L`` (lower triangular) with ``X = L @ L.T`` solving ``A X + X A^T + B B^T = 0``
    (``kind="continuous"``, ``A`` Hurwitz) or ``A X A^T - X + B B^T = 0`` (``kind="discrete"``,
    ``A`` Schur stable), without forming ``X`` (Hammarling [1]_).

    Parameters
    ----------
    A : array_like, shape (n, n)
    B : array_like, shape (n, m)
    kind : {"continuous", "discrete"}

    Returns
    -------
    ndarray, shape (n, n)
    """
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    if A.ndim != 2 or A.shape[0] != A.shape[1]:
        raise DimensionError(f"A has shape {A.shape} but should be square (n, n)")
    n = A.shape[0]
    if B.ndim == 1:
        B = B.reshape(n, 1) if B.size == n else B
    if B.ndim != 2 or B.shape[0] != n:
        raise DimensionError(f"B has shape {B.shape} but should be ({n}, m)")
    if not (np.all(np.isfinite(A)) and np.all(np.isfinite(B))):
        raise DimensionError("A and B must be finite")
    if kind not in ("continuous", "discrete"):
        raise OptionError(f"unknown kind={kind!r}; use 'continuous' or 'discrete'")
    discrete = kind == "discrete"
    if n == 0:
        return np.zeros((0, 0))
    T, Z = _complex_schur(A)
    _check_schur_stable(np.diag(T), discrete)
    return _hammarling(T, Z, B, discrete)


def _complex_schur(A: Array) -> tuple[NDArray[np.complex128], NDArray[np.complex128]]:
    """Complex Schur form ``A = Z T Z^H`` (``T`` upper triangular): the real form, then rsf2csf.

    About twice as fast as a complex Schur decomposition of the complexified matrix.
    """
    T, Z = scipy.linalg.schur(A, output="real")
    return scipy.linalg.rsf2csf(T, Z, check_finite=False)


def _check_schur_stable(lam: NDArray[np.complex128], discrete: bool) -> None:
    if discrete and np.any(np.abs(lam) >= 1.0):
        raise OptionError(
            f"A has eigenvalues on or outside the unit circle (max |z| = {np.abs(lam).max():.6g}); "
            "the discrete Lyapunov equation needs a Schur-stable A"
        )
    if not discrete and np.any(lam.real >= 0.0):
        raise OptionError(
            f"A has eigenvalues with Re >= 0 (max {lam.real.max():.6g}); "
            "the continuous Lyapunov equation needs a Hurwitz A"
        )


def _hammarling(T: NDArray[np.complex128], Z: NDArray[np.complex128], B: Array, discrete: bool) -> Array:
    """Hammarling's recursion on the complex Schur form ``A = Z T Z^H`` of a stable ``A``.

    The equation becomes ``T Xt + Xt T^H + Bt Bt^H = 0`` (or ``T Xt T^H - Xt + Bt Bt^H = 0``) with
    ``Xt = Z^H X Z`` and ``Bt = Z^H B``, solved for an upper triangular ``Ut`` with
    ``Xt = Ut Ut^H`` [1, sec. 5], last column first.
    """
    n = T.shape[0]
    Bt = Z.conj().T @ B.astype(complex)
    U = np.zeros((n, n), dtype=complex)
    for k in range(n - 1, -1, -1):
        # partition T = [T1 t; 0 lam], Bt = [B1; b], Ut = [U1 u; 0 mu] (last row/column first)
        lam = T[k, k]
        b = Bt[k, :]
        nb = float(np.linalg.norm(b))
        if nb == 0.0:
            # b = 0: mu = 0 and u = 0; the leading block solves the same equation with B1
            Bt = Bt[:k, :]
            continue
        if discrete:
            # (2,2) block: |lam|^2 |mu|^2 - |mu|^2 + ||b||^2 = 0  [1, sec. 8]
            mu = nb / np.sqrt(1.0 - abs(lam) ** 2)
        else:
            # (2,2) block: 2 Re(lam) |mu|^2 + ||b||^2 = 0  [1, eq. 6.3]
            mu = nb / np.sqrt(-2.0 * lam.real)
        U[k, k] = mu
        if k == 0:
            break
        T1, t, B1 = T[:k, :k], T[:k, k], Bt[:k, :]
        if discrete:
            # (1,2) block: (conj(lam) T1 - I) u = -(conj(lam) t mu + B1 b^H / mu)
            M = np.conj(lam) * T1
            M[np.diag_indices(k)] -= 1.0
            u = scipy.linalg.solve_triangular(
                M, -(np.conj(lam) * mu * t + B1 @ b.conj() / mu), check_finite=False
            )
            # (1,1) block: T1 X1 T1^H - X1 + Bn Bn^H = 0 with Bn Bn^H = [B1 w](I - g g^H)[B1 w]^H,
            # w = T1 u + t mu and the unit vector g = [b^H / mu; conj(lam)] (||g|| = 1 by the (2,2)
            # block); Bn = [B1 w] H with H an orthonormal basis of g's complement keeps m columns
            w = T1 @ u + mu * t
            g = np.concatenate([b.conj() / mu, [np.conj(lam)]])
            Qg = np.linalg.qr(g.reshape(-1, 1), mode="complete")[0]
            Bt = np.column_stack([B1, w]) @ Qg[:, 1:]
        else:
            # (1,2) block: (T1 + conj(lam) I) u = -(t mu + B1 b^H / mu)  [1, eq. 6.4]
            M = T1.copy()
            M[np.diag_indices(k)] += np.conj(lam)
            u = scipy.linalg.solve_triangular(M, -(mu * t + B1 @ b.conj() / mu), check_finite=False)
            # (1,1) block: T1 X1 + X1 T1^H + Bn Bn^H = 0 with Bn = B1 - u b / mu  [1, eq. 6.5]
            Bt = B1 - np.outer(u, b / mu)
        U[:k, k] = u
    # X = (Z U)(Z U)^H is real: with S = Z U = Sr + i Si, X = Sr Sr^T + Si Si^T = [Sr Si][Sr Si]^T,
    # and the QR factorisation [Sr Si]^T = Q R gives the real factor X = R^T R
    S = Z @ U
    R = scipy.linalg.qr(np.hstack([S.real, S.imag]).T, mode="economic")[1]
    if not np.all(np.isfinite(R)):
        raise SolverError(
            "the Lyapunov factor has non-finite entries; the model is too badly scaled to balance"
        )
    return np.ascontiguousarray(R.T)


# ---------------------------------------------------------------------------------------------
# Gramians and Hankel singular values
# ---------------------------------------------------------------------------------------------
def _factors(A: Array, B: Array, C: Array, discrete: bool) -> tuple[Array, Array]:
    """``(Lc, Lo)`` from one Schur decomposition.

    ``A = Z T Z^H`` gives ``A^T = conj(Z) T^T Z^T``; with the reversal permutation ``J``,
    ``A^T = (conj(Z) J) (J T^T J) (conj(Z) J)^H`` and ``J T^T J`` is upper triangular again.
    """
    T, Z = _complex_schur(A)
    _check_schur_stable(np.diag(T), discrete)
    Lc = _hammarling(T, Z, B, discrete)
    Lo = _hammarling(
        np.ascontiguousarray(T.T[::-1, ::-1]), np.ascontiguousarray(Z.conj()[:, ::-1]), C.T, discrete
    )
    return Lc, Lo


def gramian_factors(sys: control.StateSpace) -> tuple[Array, Array]:
    """Cholesky factors of the controllability and observability Gramians of a stable model.

    Returns ``(Lc, Lo)``, each of shape ``(nx, nx)``, with ``P = Lc Lc^T`` and ``Q = Lo Lo^T``
    (continuous or discrete Gramians by ``sys.dt``). Raises :class:`OptionError` for a model
    that is not asymptotically stable.
    """
    sys = check_statespace(sys)
    A, B, C = (np.asarray(m, dtype=float) for m in (sys.A, sys.B, sys.C))
    _require_stable(A, is_discrete(sys), "gramian_factors")
    return _factors(A, B, C, is_discrete(sys))


def _require_stable(A: Array, discrete: bool, what: str) -> None:
    p = np.linalg.eigvals(A)
    bad = ~stable_mask(p, discrete)
    if np.any(bad):
        worst = p[bad][np.argmax(np.abs(p[bad]) if discrete else p[bad].real)]
        where = f"|z| = {abs(worst):.6g}" if discrete else f"Re = {worst.real:.6g}"
        fix = (
            "pass the stable part of stable_unstable_split(sys)"
            if what == "gramian_factors"
            else "pass unstable='keep' (CLI: --keep-unstable) to reduce the stable part and keep those modes"
        )
        raise OptionError(
            f"{what}: the model has {int(bad.sum())} unstable or marginally stable pole(s) "
            f"(worst {worst:.6g}, {where}); {fix}"
        )


def _hsv_core(
    A: Array, B: Array, C: Array, discrete: bool
) -> tuple[Array, Array, Array, Array, Array, Array]:
    """Balanced square-root quantities of a stable model: ``(hsv, Lc, Lo, U, V, s)``.

    ``Lo^T Lc = U diag(hsv) V^T`` in the coordinates scaled by ``s`` (``x = diag(s) x_scaled``).
    """
    s = state_scaling(A)
    Lc, Lo = _factors(*scale_states(s, A, B, C), discrete)
    # sigma_i = singular values of Lo^T Lc  [2, eq. 9]
    U, hsv, Vt = scipy.linalg.svd(Lo.T @ Lc, lapack_driver="gesvd")
    return hsv, Lc, Lo, U, Vt.T, s


def hankel_singular_values(sys: control.StateSpace, *, unstable: Literal["error", "keep"] = "error") -> Array:
    """Hankel singular values of a model, descending.

    Parameters
    ----------
    sys : control.StateSpace
        Continuous (``dt = 0``) or discrete model.
    unstable : {"error", "keep"}
        With ``"keep"``, those of the stable part of the additive decomposition
        (:func:`stable_unstable_split`); the unstable modes have none. ``"error"`` refuses a model
        with poles on or beyond the stability boundary.

    Returns
    -------
    ndarray, shape (ns,)
        ``ns = nx`` minus the number of unstable modes.
    """
    sys = check_statespace(sys)
    _check_unstable_option(unstable)
    if unstable == "keep":
        sys = stable_unstable_split(sys).stable
        if sys.nstates == 0:
            return readonly(np.zeros(0))
    A, B, C = (np.asarray(m, dtype=float) for m in (sys.A, sys.B, sys.C))
    _require_stable(A, is_discrete(sys), "hankel_singular_values")
    return readonly(_hsv_core(A, B, C, is_discrete(sys))[0])


# ---------------------------------------------------------------------------------------------
# stable/unstable split
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True, eq=False)
class AdditiveSplit:
    """``G = G_s + G_u``: the stable part (with ``D``) and the unstable part (``D = 0``).

    Parameters
    ----------
    stable : control.StateSpace
        ``ns`` states named ``"s1".."s{ns}"``, all poles stable; carries the full model's ``D``.
    unstable : control.StateSpace
        ``nu`` states named ``"u1"..``, every pole on or beyond the stability boundary.
    transform : ndarray, shape (nx, nx)
        ``x = transform @ [xs; xu]``.
    inverse : ndarray, shape (nx, nx)
        ``[xs; xu] = inverse @ x``.
    cond : float
        Condition number of ``transform`` (large when stable and unstable poles nearly meet).
    """

    stable: control.StateSpace
    unstable: control.StateSpace
    transform: Array
    inverse: Array
    cond: float


def stable_unstable_split(sys: control.StateSpace) -> AdditiveSplit:
    """Additive decomposition of a model into its stable and unstable parts.

    An ordered real Schur form puts the stable poles first, ``A = Z [T11 T12; 0 T22] Z^T``, and the
    Sylvester equation ``T11 X - X T22 + T12 = 0`` block-diagonalises it:
    ``[I -X; 0 I] T [I X; 0 I] = diag(T11, T22)`` ([7]_ sec. 11.6; Hsu & Hou, Electron. Lett. 27,
    1991). A pole counts as stable when ``Re p < -max(1e-9 max(1, |Im p|), 1000 eps rho(A))``
    (continuous: MATLAB's stabsep boundary, not closer to the axis than eigenvalue rounding) or
    ``|p| < 1 - 1e-9`` (discrete), so integrators and poles on the unit circle go to the
    unstable part (:func:`reduction._common.stable_mask`).
    """
    sys = check_statespace(sys)
    discrete = is_discrete(sys)
    A, B, C, D = (np.asarray(m, dtype=float) for m in (sys.A, sys.B, sys.C, sys.D))
    n = A.shape[0]
    rho = float(np.max(np.abs(np.linalg.eigvals(A))))

    def select(re: float, im: float) -> bool:
        return bool(stable_mask(complex(re, im), discrete, rho)[0])

    # balance first (a diagonal similarity, exact): LAPACK's ordered Schur form (dgees) does not,
    # and on a physical model (Pa beside rad/s) the unbalanced form put the load emulator's
    # eigenvalues 82 % off on its diagonal. A = S Ab S^-1, Ab = Z T Z^T, so x = S Z W [xs; xu]
    Ab, s = balance(A)
    T, Z, ns = scipy.linalg.schur(Ab, output="real", sort=select)
    ns = int(ns)
    T11, T12, T22 = T[:ns, :ns], T[:ns, ns:], T[ns:, ns:]
    X = scipy.linalg.solve_sylvester(T11, -T22, -T12) if 0 < ns < n else np.zeros((ns, n - ns))
    if not np.all(np.isfinite(X)):
        raise SolverError("the stable and unstable parts cannot be separated (singular Sylvester equation)")
    W = np.eye(n)
    W[:ns, ns:] = X
    Winv = np.eye(n)
    Winv[:ns, ns:] = -X
    Tr = s[:, None] * (Z @ W)  # x = S Z W [xs; xu]
    Tl = (Winv @ Z.T) / s[None, :]
    Bz, Cz = Tl @ B, C @ Tr
    names_s = [f"s{i + 1}" for i in range(ns)]
    names_u = [f"u{i + 1}" for i in range(n - ns)]
    kw = {"input_names": sys.input_labels, "output_names": sys.output_labels}
    stable = statespace(
        T11, Bz[:ns], Cz[:, :ns], D, sys.dt, state_names=names_s, name=f"{sys.name}_stable", **kw
    )
    unst = statespace(
        T22,
        Bz[ns:],
        Cz[:, ns:],
        np.zeros_like(D),
        sys.dt,
        state_names=names_u,
        name=f"{sys.name}_unstable",
        **kw,
    )
    return AdditiveSplit(
        stable=stable,
        unstable=unst,
        transform=readonly(Tr),
        inverse=readonly(Tl),
        cond=float(np.linalg.cond(W)),
    )


# ---------------------------------------------------------------------------------------------
# balanced truncation / residualisation
# ---------------------------------------------------------------------------------------------
def _check_unstable_option(unstable: str) -> None:
    if unstable not in ("error", "keep"):
        raise OptionError(f"unknown unstable={unstable!r}; use 'error' or 'keep'")


def _orth(M: Array) -> Array:
    return scipy.linalg.qr(M, mode="economic")[0]


def _reduce_stable(
    A: Array, B: Array, C: Array, D: Array, r: int, discrete: bool, residualize: bool
) -> tuple[Array, Array, Array, Array, Array, Array, Array, Array, float | None]:
    """Reduce a stable model to order ``r``.

    Returns ``(Ar, Br, Cr, Dr, hsv, lift, lift_u, restrict, cond)``.
    """
    n = A.shape[0]
    hsv, Lc, Lo, U, V, s = _hsv_core(A, B, C, discrete)
    # numerical rank: with Hammarling factors the singular values are accurate to a few
    # eps * sigma_1 (absolute), so smaller ones are uncontrollable/unobservable directions
    tol = max(n, B.shape[1], C.shape[0]) * _EPS * (hsv[0] if hsv.size else 0.0)
    k = int(np.sum(hsv > tol))
    if k == 0 and r > 0:
        raise OptionError(
            "every Hankel singular value of the stable part is zero: no input reaches its output through "
            "the states (B or C is zero, or C does not see what B reaches): no state to keep; the model is its D"
        )
    if r > k:
        raise OptionError(
            f"order {r} exceeds the numerically minimal order {k} of the stable part "
            f"(hankel singular value {r} is {hsv[r - 1]:.3g} <= {tol:.3g}); choose an order <= {k}"
        )
    Sinv = 1.0 / np.sqrt(hsv[:r])
    # square-root projections T_r = Lc V1 S1^-1/2, T_l = S1^-1/2 U1^T Lo^T, T_l T_r = I  [2, eq. 11]
    Tr = (Lc @ V[:, :r]) * Sinv[None, :]
    Tl = (U[:, :r] * Sinv[None, :]).T @ Lo.T
    # back to the unscaled coordinates x = diag(s) x_scaled
    Tr = s[:, None] * Tr
    Tl = Tl / s[None, :]
    if not residualize or r == k:
        Ar, Br, Cr = Tl @ A @ Tr, Tl @ B, C @ Tr
        return Ar, Br, Cr, D.copy(), hsv, Tr, np.zeros((n, B.shape[1])), Tl, None
    # balanced residualisation of the balanced states r+1..k. Only the subspaces matter
    # (residualisation is invariant under block-diagonal changes of coordinates), so the
    # fast block uses orthonormal bases X2 = orth(Lc V2), Y2 = orth(Lo U2), W2 = (Y2^T X2)^-1 Y2^T
    # instead of the ill-conditioned S2^-1/2 scaling (balancing-free square root [3]); states
    # beyond k (hsv below tol) are truncated, which changes G by at most 2 * sum(hsv[k:]) ~ eps
    X2 = s[:, None] * _orth(Lc @ V[:, r:k])
    Y2 = _orth(Lo @ U[:, r:k]) / s[:, None]
    W2 = np.linalg.solve(Y2.T @ X2, Y2.T)
    Xr = np.hstack([Tr, X2])
    Wl = np.vstack([Tl, W2])
    Ab, Bb, Cb = Wl @ A @ Xr, Wl @ B, C @ Xr
    A11, A12, A21, A22 = Ab[:r, :r], Ab[:r, r:], Ab[r:, :r], Ab[r:, r:]
    B1, B2, C1, C2 = Bb[:r], Bb[r:], Cb[:, :r], Cb[:, r:]
    # continuous: x2 = -A22^-1 (A21 x1 + B2 u); discrete: x2 = (I - A22)^-1 (A21 x1 + B2 u)  [5, eq. 2.4]
    M = np.eye(k - r) - A22 if discrete else -A22
    cond = float(np.linalg.cond(M))
    if not np.isfinite(cond) or cond > 1.0 / (1e3 * _EPS):
        raise SolverError(
            f"balanced residualisation: {'I - A22' if discrete else 'A22'} is singular (cond {cond:.3g}); "
            "use method 'truncate'"
        )
    KA, KB = np.hsplit(np.linalg.solve(M, np.hstack([A21, B2])), [r])
    Ar = A11 + A12 @ KA  # continuous: A11 - A12 A22^-1 A21; discrete: A11 + A12 (I - A22)^-1 A21
    Br = B1 + A12 @ KB
    Cr = C1 + C2 @ KA
    Dr = D + C2 @ KB
    lift = Tr + X2 @ KA
    lift_u = X2 @ KB
    return Ar, Br, Cr, Dr, hsv, lift, lift_u, Tl, cond


def balanced_reduction(
    sys: control.StateSpace,
    order: int,
    *,
    method: Literal["truncate", "residualize"] = "truncate",
    unstable: Literal["error", "keep"] = "error",
    input_scales: ArrayLike | None = None,
    output_scales: ArrayLike | None = None,
) -> Reduction:
    """Balanced truncation or balanced residualisation to a given order.

    Parameters
    ----------
    sys : control.StateSpace
        Full model, continuous (``dt = 0``) or discrete (``dt > 0``).
    order : int
        States of the reduced model, including kept unstable modes (``1 <= order <= nx``).
    method : {"truncate", "residualize"}
        ``"truncate"``: square-root balanced truncation [2]_ (exact at infinite frequency in
        continuous time). ``"residualize"``: balanced residualisation (singular perturbation
        approximation [5]_), which keeps the steady-state gain: ``Gr(0) = G(0)`` in continuous
        time, ``Gr(1) = G(1)`` in discrete time, by solving the removed balanced states from
        ``dx2/dt = 0`` (``A22^-1``) or ``x2[k+1] = x2[k]`` (``(I - A22)^-1``).
    unstable : {"error", "keep"}
        A model with poles on or beyond the stability boundary (integrators included):
        ``"error"`` refuses it; ``"keep"`` reduces the stable part of ``G = G_s + G_u``
        (:func:`stable_unstable_split`) and keeps ``G_u`` unchanged.
    input_scales, output_scales : array_like, optional
        Typical variations ``u_s`` (nu,) and ``y_s`` (ny,) of the channels, in their units
        (default 1). Hankel singular values depend on the units of the inputs and outputs:
        balanced in physical units, a pressure in Pa outweighs a temperature in K by orders of
        magnitude, and the outputs in small units are all but dropped. With scales, the model
        balanced is ``W_y G W_u = diag(1/y_s) G diag(u_s)`` (constant frequency weights); the
        reduced model is returned in the physical units, and ``hsv`` and ``error_bound`` are
        those of the scaled model.

    Returns
    -------
    Reduction
        ``sys`` with states ``"bt1".."bt{order - nu}"`` (balanced, by decreasing Hankel singular
        value) followed by ``"btu1".."btu{nu}"`` (unstable modes), the model's input and output
        names and ``dt``; ``hsv`` of the stable part; ``error_bound = 2 * sum(hsv[order - nu:])``
        bounds ``||W_y (G - Gr) W_u||_inf`` (both methods, continuous and discrete; ``W = I``
        without scales).
    """
    sys = check_statespace(sys)
    if method not in ("truncate", "residualize"):
        raise OptionError(f"unknown method={method!r}; use 'truncate' or 'residualize'")
    _check_unstable_option(unstable)
    n = int(sys.nstates)
    if isinstance(order, bool) or not isinstance(order, int | np.integer) or not (1 <= order <= n):
        raise OptionError(f"order={order!r} must be an integer in 1..{n} (the model has {n} states)")
    order = int(order)
    if sys.ninputs == 0 or sys.noutputs == 0:
        raise OptionError("balanced reduction needs at least one input and one output")
    discrete = is_discrete(sys)
    us = channel_scales("input_scales", input_scales, int(sys.ninputs))
    ys = channel_scales("output_scales", output_scales, int(sys.noutputs))
    if input_scales is not None or output_scales is not None:
        # balance W_y G W_u, then return diag(y_s) Gr diag(1/u_s): the state basis is unchanged
        red = balanced_reduction(weighted(sys, us, ys), order, method=method, unstable=unstable)
        phys = weighted(red.sys, 1.0 / us, 1.0 / ys)
        return dataclasses.replace(
            red,
            sys=rebuild(sys, phys.A, phys.B, phys.C, phys.D, red.kept, suffix=f"{red.method}{order}"),
            lift_u=readonly(np.asarray(red.lift_u) / us[None, :]),  # x = lift xi + lift_u u_scaled
        )
    A, B, C, D = (np.asarray(m, dtype=float) for m in (sys.A, sys.B, sys.C, sys.D))
    if unstable == "error":
        _require_stable(A, discrete, "balanced reduction")
        split = None
        As, Bs, Cs = A, B, C
        nun = 0
    else:
        split = stable_unstable_split(sys)
        As, Bs, Cs = (np.asarray(m, dtype=float) for m in (split.stable.A, split.stable.B, split.stable.C))
        nun = int(split.unstable.nstates)
    ns = n - nun
    if order < nun:
        raise OptionError(
            f"order {order} is below the number of unstable modes {nun}, which are kept; "
            f"choose an order >= {nun}"
        )
    rs = order - nun
    nu_in = B.shape[1]
    if rs > 0:
        Ar, Br, Cr, Dr, hsv, lift_s, liftu_s, restr_s, cond = _reduce_stable(
            As, Bs, Cs, D, rs, discrete, method == "residualize"
        )
    else:
        # nothing stable is kept: the stable part collapses to its steady-state gain (residualize)
        # or to D (truncate)
        hsv = _hsv_core(As, Bs, Cs, discrete)[0] if ns else np.zeros(0)
        Ar, Br, Cr = np.zeros((0, 0)), np.zeros((0, nu_in)), np.zeros((D.shape[0], 0))
        lift_s, restr_s = np.zeros((ns, 0)), np.zeros((0, ns))
        cond = None
        if method == "residualize" and ns:
            M = np.eye(ns) - As if discrete else -As
            KB = np.linalg.solve(M, Bs)
            Dr, liftu_s = D + Cs @ KB, KB
            cond = float(np.linalg.cond(M))
        else:
            Dr, liftu_s = D.copy(), np.zeros((ns, nu_in))
    if split is not None:
        Ts, Tsi = np.asarray(split.transform), np.asarray(split.inverse)
        Au, Bu, Cu = (
            np.asarray(m, dtype=float) for m in (split.unstable.A, split.unstable.B, split.unstable.C)
        )
        Ar = scipy.linalg.block_diag(Ar, Au)
        Br = np.vstack([Br, Bu])
        Cr = np.hstack([Cr, Cu])
        lift = np.hstack([Ts[:, :ns] @ lift_s, Ts[:, ns:]])
        lift_u = Ts[:, :ns] @ liftu_s
        restrict = np.vstack([restr_s @ Tsi[:ns], Tsi[ns:]])
    else:
        lift, lift_u, restrict = lift_s, liftu_s, restr_s
    kept = tuple(f"bt{i + 1}" for i in range(rs)) + tuple(f"btu{i + 1}" for i in range(nun))
    removed = tuple(f"bt{i + 1}" for i in range(rs, ns))
    label: Literal["bt", "bt-dc"] = "bt" if method == "truncate" else "bt-dc"
    return Reduction(
        sys=rebuild(sys, Ar, Br, Cr, Dr, kept, suffix=f"{label}{order}"),
        method=label,
        kept=kept,
        removed=removed,
        hsv=readonly(hsv),
        # a-priori bound ||G - Gr||_inf <= 2 sum_{i > r} sigma_i  [4, thm 9.6], [5, thm 3.2]
        error_bound=float(2.0 * np.sum(hsv[rs:])),
        full_state_names=tuple(sys.state_labels),
        lift=readonly(lift),
        lift_u=readonly(lift_u),
        restrict=readonly(restrict),
        n_unstable=nun,
        cond=cond,
        timescale=None,
    )
