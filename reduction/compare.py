"""Full model against reduced model: time responses, frequency responses, H-infinity error.

=================================  ==============================================================
:func:`compare`                    step and PRBS responses, frequency responses, error figures
:class:`Comparison`                the frozen result
:func:`freqresp`                   frequency response on a grid (Schur form, triangular solves)
:func:`hinf_norm`                  H-infinity norm (Hamiltonian method, continuous and discrete)
=================================  ==============================================================

Error figures (per output channel; for steps per output and input), with ``y`` the full and
``yr`` the reduced response (PLANTS.md sec. 0):

* max abs error ``100 * max|y - yr| / (max y - min y)`` [% of the output range];
* ``NRMSE_fit = ||y - yr|| / ||y - mean(y)||`` (MATLAB fit % = ``100 (1 - NRMSE_fit)``);
* ``NRMSE_pp = rms(y - yr) / (max y - min y)``.

A figure is NaN where the full response is constant (nothing to normalise by).

In frequency, the relative error is ``sigma_max(G(jw) - Gr(jw)) / sigma_max(G(jw))`` (for SISO
``|G - Gr| / |G|``); the bandwidth is the frequency up to which it stays below ``rel_tol``
(default 10 %).

References
----------
.. [1] N. A. Bruinsma, M. Steinbuch, "A fast algorithm to compute the H-infinity-norm of a
   transfer function matrix", Systems & Control Letters 14(4), 1990, pp. 287-293.
.. [2] S. Boyd, V. Balakrishnan, P. Kabamba, "A bisection method for computing the H-infinity norm
   of a transfer matrix and related problems", Math. Control Signals Systems 2, 1989, pp. 207-219
   (theorem 1: gamma is a singular value of G(jw) iff jw is an eigenvalue of H(gamma)).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import control
import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike, NDArray

from plants.pi_groups import channel_scales
from reduction._common import (
    check_statespace,
    is_discrete,
    mode_rates,
    readonly,
    sample_time,
    stable_mask,
    weighted,
)
from reduction.balanced import stable_unstable_split
from sysid.errors import DataError, DimensionError, OptionError, SolverError
from sysid.models import scale_states, state_scaling
from sysid.signals import prbs

__all__ = ["Comparison", "compare", "freqresp", "hinf_norm"]

Array = NDArray[np.float64]
CArray = NDArray[np.complex128]


# ---------------------------------------------------------------------------------------------
# frequency response
# ---------------------------------------------------------------------------------------------
def _points(dt: float, omega: Array) -> CArray:
    """Evaluation points: ``s = j w`` (continuous) or ``z = exp(j w dt)`` (discrete)."""
    return np.exp(1j * omega * dt) if dt > 0 else 1j * omega


def _freqresp_mats(A: Array, B: Array, C: Array, D: Array, pts: CArray) -> CArray:
    """``C (p I - A)^-1 B + D`` at each point ``p``, shape ``(len(pts), ny, nu)``.

    ``A`` is first balanced by a diagonal similarity (LAPACK ``dgebal``, powers of 2, exact):
    ``A = S Ab S^-1``, so ``G = (C S) (p I - Ab)^-1 (S^-1 B) + D``. Without it, the Schur form of a
    physical model whose states span many units (Pa beside rad) carries off-diagonal entries
    orders of magnitude above its diagonal, and the back substitution loses every digit at low
    frequency (the load emulator's 8-state linearisation: 150 % error at DC, against 1e-13
    balanced). With the complex Schur form ``Ab = Z T Z^H`` (``T`` upper triangular),
    ``(p I - T) W = Z^H B`` is solved by back substitution for all points at once, row by row:
    ``W_k = (Bt_k + sum_{j>k} T_kj W_j) / (p - T_kk)``: ``O(n^2 nu)`` per point in ``n`` vectorised
    steps. A point on a pole gives ``inf``/``nan`` entries.
    """
    n = A.shape[0]
    ny, nu = D.shape
    pts = np.asarray(pts, dtype=complex)
    if n == 0:
        return np.broadcast_to(D.astype(complex), (len(pts), ny, nu)).copy()
    A, B, C = scale_states(state_scaling(A), A, B, C)
    T, Z = scipy.linalg.schur(A.astype(complex), output="complex")
    Bt = Z.conj().T @ B
    Ct = C @ Z
    W = np.empty((len(pts), n, nu), dtype=complex)
    with np.errstate(all="ignore"):
        for k in range(n - 1, -1, -1):
            acc = Bt[k][None, :] + np.tensordot(W[:, k + 1 :, :], T[k, k + 1 :], axes=([1], [0]))
            W[:, k, :] = acc / (pts - T[k, k])[:, None]
        return np.einsum("yn,pnm->pym", Ct, W) + D


def freqresp(sys: control.StateSpace, omega: ArrayLike) -> CArray:
    """Frequency response ``G(jw)`` (continuous) or ``G(exp(j w dt))`` (discrete).

    Parameters
    ----------
    sys : control.StateSpace
    omega : array_like, shape (nw,)
        Frequencies [rad/s], finite and >= 0.

    Returns
    -------
    ndarray of complex, shape (nw, ny, nu)
        ``inf``/``nan`` entries at a pole on the axis.
    """
    if not isinstance(sys, control.StateSpace):
        raise DimensionError(f"sys must be a control.StateSpace, got {type(sys).__name__}")
    w = _check_omega(omega)
    A, B, C, D = (np.asarray(m, dtype=float) for m in (sys.A, sys.B, sys.C, sys.D))
    return _freqresp_mats(A, B, C, D, _points(sample_time(sys), w))


def _check_omega(omega: ArrayLike) -> Array:
    w = np.asarray(omega, dtype=float)
    if w.ndim != 1 or w.size == 0:
        raise DimensionError(f"omega has shape {w.shape} but should be (nw,) with nw >= 1")
    if not np.all(np.isfinite(w)) or np.any(w < 0):
        raise OptionError("omega must hold finite frequencies >= 0 [rad/s]")
    return w


# ---------------------------------------------------------------------------------------------
# H-infinity norm
# ---------------------------------------------------------------------------------------------
def _to_continuous(A: Array, B: Array, C: Array, D: Array) -> tuple[Array, Array, Array, Array]:
    """Bilinear map ``z = (1 + s)/(1 - s)``: a continuous model with the same values on the axis.

    ``G_d(exp(j theta)) = G_c(j tan(theta / 2))``, so the two have the same H-infinity norm.
    """
    n = A.shape[0]
    F = np.linalg.solve(A + np.eye(n), np.eye(n))  # (A + I)^-1
    Ac = F @ (A - np.eye(n))
    Bc = np.sqrt(2.0) * F @ B
    Cc = np.sqrt(2.0) * C @ F
    Dc = D - C @ F @ B
    return Ac, Bc, Cc, Dc


def _sigma_max(A: Array, B: Array, C: Array, D: Array, w: Array) -> Array:
    G = _freqresp_mats(A, B, C, D, 1j * w)
    return np.linalg.svd(G, compute_uv=False)[:, 0]


def _hamiltonian_crossings(A: Array, B: Array, C: Array, D: Array, gamma: float, sd: float, rho: float) -> Array:
    """Frequencies ``w >= 0`` at which ``gamma`` is a singular value of ``G(jw)`` (sorted).

    They are the imaginary eigenvalues ``jw`` of the Hamiltonian matrix of ``G`` at ``gamma``
    ([2]_ thm 1; [1]_ eq. 3). The Hamiltonian needs ``(D^T D - gamma^2 I)^-1``, which is
    ill-conditioned when ``gamma`` is close to ``sigma_max(D)``; there (``gamma < 2 sigma_max(D)``)
    the equivalent extended pencil ``M - lambda N`` with ``N = diag(I, I, 0, 0)`` and
    ``M = [[A, 0, B, 0], [0, -A^T, 0, -C^T], [0, B^T, -gamma I, D^T], [C, 0, D, -gamma I]]``
    needs no inverse: ``(M - jw N) [x; y; u; v] = 0`` says ``G(jw) u = gamma v`` and
    ``G(jw)^H v = gamma u``. ``sd`` is ``sigma_max(D)``, ``rho`` the largest pole modulus.
    """
    n = A.shape[0]
    ny, nu = D.shape
    if sd <= 0.5 * gamma:
        # gamma well away from sigma_max(D): the Hamiltonian itself ([1] eq. 3), with
        # R = D^T D - gamma^2 I and S = D D^T - gamma^2 I,
        # H = [[A - B R^-1 D^T C, -gamma B R^-1 B^T], [gamma C^T S^-1 C, -A^T + C^T D R^-1 B^T]],
        # a standard eigenproblem, which LAPACK's dgeev balances (the pencil below is not
        # balanced, and for a physical model with B and C in mixed units its eigenvalues near the
        # axis come out too inaccurate for the test below: the swashplate pump's peak was missed
        # by 0.3 %)
        R = D.T @ D - gamma**2 * np.eye(nu)
        S = D @ D.T - gamma**2 * np.eye(ny)
        RiDtC = np.linalg.solve(R, D.T @ C)
        RiBt = np.linalg.solve(R, B.T)
        H = np.block(
            [
                [A - B @ RiDtC, -gamma * B @ RiBt],
                [gamma * C.T @ np.linalg.solve(S, C), -A.T + C.T @ D @ RiBt],
            ]
        )
        with np.errstate(all="ignore"):
            lam = np.linalg.eigvals(H)
    else:
        Z = np.zeros
        M = np.block(
            [
                [A, Z((n, n)), B, Z((n, ny))],
                [Z((n, n)), -A.T, Z((n, nu)), -C.T],
                [Z((nu, n)), B.T, -gamma * np.eye(nu), D.T],
                [C, Z((ny, n)), D, -gamma * np.eye(ny)],
            ]
        )
        N = scipy.linalg.block_diag(np.eye(2 * n), Z((nu + ny, nu + ny)))
        # a diagonal similarity commutes with the diagonal N, so balancing M (dgebal) leaves the
        # pencil's eigenvalues as they are and makes them accurate for mixed units
        M, _ = scipy.linalg.matrix_balance(M, permute=False)
        with np.errstate(all="ignore"):
            lam = scipy.linalg.eigvals(M, N)
    lam = lam[np.isfinite(lam)]
    # an eigenvalue counts as imaginary when |Re| <= 1e-6 of its modulus (floored at 1e-6 of the
    # largest pole rate): generous, because a missed crossing would stop the iteration early,
    # while a spurious one only costs an evaluation at a midpoint (see hinf_norm)
    scale = np.maximum(np.abs(lam), 1e-6 * max(rho, 1e-300))
    imag = lam[(np.abs(lam.real) <= 1e-6 * scale) & (lam.imag >= 0.0)]
    # the eigenvalues come as {l, -conj(l), conj(l), -l}: an imaginary one as the pair +-jw, of
    # which the one with w >= 0 is kept
    return np.sort(imag.imag)


def hinf_norm(sys: control.StateSpace, *, rtol: float = 1e-10) -> tuple[float, float]:
    """H-infinity norm of a stable model and the frequency where it is reached.

    Continuous time: the two-step algorithm of Bruinsma and Steinbuch [1]_. Start from a lower
    bound ``g`` (the largest singular value at ``w = 0``, ``w = inf`` and the poles' natural
    frequencies); with ``gamma = (1 + 2 rtol) g``, the imaginary eigenvalues of the Hamiltonian
    ``H(gamma)`` mark the frequencies where ``sigma_max`` crosses ``gamma``; ``g`` becomes the
    largest ``sigma_max`` at the midpoints of consecutive crossings; stop when ``H(gamma)`` has no
    imaginary eigenvalue, which certifies ``g <= ||G||_inf < (1 + 2 rtol) g`` [2]_. Quadratic
    convergence, typically 3-6 iterations. Discrete time: the same on the bilinear transform
    ``z = (1 + s)/(1 - s)`` (same norm), frequencies mapped back by ``w = 2 atan(w_c) / dt``.

    Parameters
    ----------
    sys : control.StateSpace
        Asymptotically stable model (the norm of an unstable one is infinite: OptionError).
    rtol : float
        Relative accuracy, ``1e-14 <= rtol <= 1e-2``.

    Returns
    -------
    norm : float
        ``||G||_inf`` (a lower bound within the factor ``1 + 2 rtol`` of the true value).
    omega : float
        Frequency [rad/s] of the peak (``inf`` when the peak is the feedthrough ``D`` of a
        continuous model).
    """
    sys = check_statespace(sys)
    if not (isinstance(rtol, float | int) and 1e-14 <= rtol <= 1e-2):
        raise OptionError(f"rtol={rtol!r} must be a number in [1e-14, 1e-2]")
    A, B, C, D = (np.asarray(m, dtype=float) for m in (sys.A, sys.B, sys.C, sys.D))
    discrete = is_discrete(sys)
    dt = sample_time(sys)
    if not np.all(stable_mask(np.linalg.eigvals(A), discrete)):
        raise OptionError("hinf_norm needs an asymptotically stable model (the norm is infinite otherwise)")
    if discrete:
        A, B, C, D = _to_continuous(A, B, C, D)
    norm, wc = _hinf_continuous(A, B, C, D, float(rtol))
    if discrete:
        return norm, (2.0 * math.atan(wc) / dt if math.isfinite(wc) else math.pi / dt)
    return norm, wc


def _hinf_continuous(A: Array, B: Array, C: Array, D: Array, rtol: float) -> tuple[float, float]:
    # physical models (Pa beside m) are badly scaled; every step balances what it solves: the
    # frequency responses (_freqresp_mats), the Hamiltonian (LAPACK dgeev) and the extended pencil
    p = np.linalg.eigvals(A)
    # starting lower bound: sigma_max at 0, at the natural frequency of every pole
    # (Bruinsma-Steinbuch's initialisation, [1] sec. 3) and on a coarse logarithmic grid across
    # the pole rates, so that the first gamma is rarely close to sigma_max(D)
    r = np.abs(p)
    rho = float(r.max()) if r.size else 1.0
    r = r[r > 0]
    grid = np.logspace(np.log10(r.min() / 10), np.log10(r.max() * 10), 64) if r.size else np.zeros(0)
    cand = np.unique(np.concatenate([[0.0], np.abs(p), grid]))
    sd = float(np.linalg.svd(D, compute_uv=False)[0]) if D.size else 0.0
    sig = _sigma_max(A, B, C, D, cand)
    j = int(np.argmax(sig))
    g, w_peak = float(sig[j]), float(cand[j])
    if sd > g:
        g, w_peak = sd, math.inf
    if g == 0.0:
        return 0.0, 0.0
    for _ in range(60):
        gamma = (1.0 + 2.0 * rtol) * g
        w = _hamiltonian_crossings(A, B, C, D, gamma, sd, rho)
        if w.size == 0:
            return g, w_peak
        # between crossings sigma_max may lie above gamma: evaluate the midpoints (and, for an odd
        # count, the interval that runs to infinity is closed by the feedthrough bound already)
        mids = 0.5 * (w[:-1] + w[1:]) if w.size > 1 else w
        sig = _sigma_max(A, B, C, D, mids)
        j = int(np.argmax(sig))
        if sig[j] <= g * (1.0 + rtol):
            # every crossing was spurious (eigenvalues counted as imaginary by the tolerance):
            # g is already within the requested accuracy at every candidate
            return g, w_peak
        g, w_peak = float(sig[j]), float(mids[j])
    raise SolverError("the H-infinity norm iteration did not converge in 60 steps")


# ---------------------------------------------------------------------------------------------
# time responses
# ---------------------------------------------------------------------------------------------
def _zoh(A: Array, B: Array, h: float) -> tuple[Array, Array]:
    """Exact zero-order-hold discretisation: ``expm([[A, B], [0, 0]] h)``."""
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n] = A * h
    M[:n, n:] = B * h
    E = scipy.linalg.expm(M)
    return E[:n, :n], E[:n, n:]


def _simulate(Phi: Array, Gam: Array, C: Array, D: Array, u: Array) -> Array:
    """``x[k+1] = Phi x[k] + Gam u[k]``, ``y[k] = C x[k] + D u[k]``, ``x[0] = 0``; u (N, m) -> y (N, p).

    ``u`` may also be ``(N, m, q)``: q experiments at once (the step in each input).
    """
    N = u.shape[0]
    x = np.zeros((Phi.shape[0],) + u.shape[2:])
    y = np.empty((N, C.shape[0]) + u.shape[2:])
    for k in range(N):
        y[k] = C @ x + D @ u[k]
        x = Phi @ x + Gam @ u[k]
    return y


def _errors(y: Array, yr: Array) -> tuple[Array, Array, Array]:
    """Max abs error [% of range], NRMSE_fit and NRMSE_pp along axis 0."""
    e = y - yr
    rng = y.max(axis=0) - y.min(axis=0)
    dev = np.sqrt(np.sum((y - y.mean(axis=0)) ** 2, axis=0))
    with np.errstate(divide="ignore", invalid="ignore"):
        max_pct = np.where(rng > 0, 100.0 * np.abs(e).max(axis=0) / rng, np.nan)
        fit = np.where(dev > 0, np.sqrt(np.sum(e**2, axis=0)) / dev, np.nan)
        pp = np.where(rng > 0, np.sqrt(np.mean(e**2, axis=0)) / rng, np.nan)
    return max_pct, fit, pp


def _default_t_final(sys: control.StateSpace) -> float:
    """Step horizon: 6 time constants of the slowest mode that is not an integrator-like outlier.

    Modes slower than 1e-3 of the fastest one (near-integrators such as a servo-cylinder's
    position, 0.0038 rad/s beside 5060 rad/s) are left out, since waiting for them hides
    everything else; the horizon is then ``6 / rate`` of the slowest remaining mode.
    """
    dt = sample_time(sys)
    r = mode_rates(np.linalg.eigvals(np.asarray(sys.A, dtype=float)), dt)
    r = r[np.isfinite(r) & (r > 0)]
    if r.size == 0:
        return 100.0 * dt if dt > 0 else 1.0
    keep = r[r >= 1e-3 * r.max()]
    return float(6.0 / keep.min())


def _default_omega(full: control.StateSpace, red: control.StateSpace, n: int) -> Array:
    dt = sample_time(full)
    rates = np.concatenate(
        [mode_rates(np.linalg.eigvals(np.asarray(s.A, dtype=float)), dt) for s in (full, red) if s.nstates]
    )
    rates = rates[np.isfinite(rates) & (rates > 0)]
    lo = rates.min() / 10.0 if rates.size else 1e-2
    hi = rates.max() * 10.0 if rates.size else 1e2
    if dt > 0:
        hi = math.pi / dt
        lo = min(lo, hi / 1e3)
    return np.logspace(math.log10(lo), math.log10(hi), n)


# ---------------------------------------------------------------------------------------------
# the comparison
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True, eq=False)
class Comparison:
    """Full model against reduced model.

    Parameters
    ----------
    input_names, output_names : tuple of str
    dt : float
        Sample time of the models [s] (0: continuous; responses then sampled every ``t[1]``).
    t : ndarray, shape (N,)
        Step response times [s].
    y_step, yr_step : ndarray, shape (N, ny, nu)
        Unit-step responses of the full and reduced models, ``[:, i, j]`` output ``i`` to a step in
        input ``j``.
    step_max_error_pct, step_nrmse_fit, step_nrmse_pp : ndarray, shape (ny, nu)
    t_prbs : ndarray, shape (M,)
    u_prbs : ndarray, shape (M, nu)
        The PRBS (levels -1, +1; channel ``j`` the maximum-length sequence shifted by
        ``j * P / nu`` bits).
    y_prbs, yr_prbs : ndarray, shape (M, ny)
    prbs_max_error_pct, prbs_nrmse_fit, prbs_nrmse_pp : ndarray, shape (ny,)
    omega : ndarray, shape (nw,)
        Frequency grid [rad/s] (logarithmic).
    G, Gr : ndarray of complex, shape (nw, ny, nu)
    rel_error : ndarray, shape (nw,)
        ``sigma_max(G - Gr) / sigma_max(G)`` on the grid.
    hinf_error : float
        ``||G - Gr||_inf``: exact (Hamiltonian method, :func:`hinf_norm`) when both models are
        stable or share their unstable part, else the grid maximum refined by a golden-section
        search around it (a lower bound), as ``hinf_method`` says.
    hinf_error_omega : float
        Where it is reached [rad/s].
    hinf_method : str
        ``"hamiltonian"``; ``"hamiltonian (stable parts; the unstable parts are equal)"`` when both
        models keep the same unstable part (then ``G - Gr`` is the stable parts' difference, exactly);
        else ``"grid"``.
    hinf_full : float
        ``||G||_inf`` (Hamiltonian), to read ``hinf_error`` relatively; ``inf`` when the full model
        has unstable or marginal modes.
    peak_rel_error : float
        Largest ``rel_error`` on the grid, at ``peak_rel_error_omega`` [rad/s].
    peak_rel_error_omega : float
    rel_tol : float
        Threshold of the bandwidth figure (0.1 = 10 %).
    bandwidth : float
        Frequency [rad/s] up to which ``rel_error < rel_tol``: the first crossing on the grid,
        interpolated in ``log w``; ``inf`` when it never crosses on the grid, 0 when it starts
        above.
    input_scales, output_scales : ndarray, shape (nu,), (ny,)
        The channel scales the models were compared in (ones: their own units).
    """

    input_names: tuple[str, ...]
    output_names: tuple[str, ...]
    dt: float
    t: Array
    y_step: Array
    yr_step: Array
    step_max_error_pct: Array
    step_nrmse_fit: Array
    step_nrmse_pp: Array
    t_prbs: Array
    u_prbs: Array
    y_prbs: Array
    yr_prbs: Array
    prbs_max_error_pct: Array
    prbs_nrmse_fit: Array
    prbs_nrmse_pp: Array
    omega: Array
    G: CArray
    Gr: CArray
    rel_error: Array
    hinf_error: float
    hinf_error_omega: float
    hinf_method: str
    hinf_full: float
    peak_rel_error: float
    peak_rel_error_omega: float
    rel_tol: float
    bandwidth: float
    input_scales: Array
    output_scales: Array

    def max_rel_error(self, w_max: float, w_min: float = 0.0) -> float:
        """Largest relative frequency-response error on the grid for ``w_min <= w <= w_max`` [rad/s]."""
        sel = (self.omega >= w_min) & (self.omega <= w_max)
        if not np.any(sel):
            raise OptionError(
                f"no grid frequency in [{w_min:g}, {w_max:g}] rad/s; the grid spans "
                f"{self.omega[0]:.3g}..{self.omega[-1]:.3g} rad/s"
            )
        return float(np.max(self.rel_error[sel]))

    def summary(self) -> dict[str, Any]:
        """JSON-ready figures per channel (no time series)."""

        def per_out(a: Array) -> dict[str, float]:
            return {n: float(v) for n, v in zip(self.output_names, a, strict=True)}

        def per_pair(a: Array) -> dict[str, dict[str, float]]:
            return {
                o: {i: float(a[k, j]) for j, i in enumerate(self.input_names)}
                for k, o in enumerate(self.output_names)
            }

        return {
            "step": {
                "t_final": float(self.t[-1]),
                "max_error_pct": per_pair(self.step_max_error_pct),
                "nrmse_fit": per_pair(self.step_nrmse_fit),
                "nrmse_pp": per_pair(self.step_nrmse_pp),
            },
            "prbs": {
                "duration": float(self.t_prbs[-1]),
                "max_error_pct": per_out(self.prbs_max_error_pct),
                "nrmse_fit": per_out(self.prbs_nrmse_fit),
                "nrmse_pp": per_out(self.prbs_nrmse_pp),
            },
            "frequency": {
                "omega_min": float(self.omega[0]),
                "omega_max": float(self.omega[-1]),
                "hinf_error": self.hinf_error,
                "hinf_error_omega": self.hinf_error_omega,
                "hinf_method": self.hinf_method,
                "hinf_full": self.hinf_full,
                "peak_rel_error": self.peak_rel_error,
                "peak_rel_error_omega": self.peak_rel_error_omega,
                "rel_tol": self.rel_tol,
                "bandwidth": self.bandwidth,
            },
            "scales": {
                "inputs": {n: float(v) for n, v in zip(self.input_names, self.input_scales, strict=True)},
                "outputs": {n: float(v) for n, v in zip(self.output_names, self.output_scales, strict=True)},
            },
        }


def _grid_norm(A: Array, B: Array, C: Array, D: Array, dt: float, omega: Array) -> tuple[float, float]:
    """Largest ``sigma_max`` on the grid, refined by golden-section search in ``log w`` around it."""
    sig = np.linalg.svd(_freqresp_mats(A, B, C, D, _points(dt, omega)), compute_uv=False)[:, 0]
    sig = np.where(np.isfinite(sig), sig, np.inf)
    j = int(np.argmax(sig))
    if not math.isfinite(sig[j]) or omega.size < 3 or omega[0] <= 0:
        return float(sig[j]), float(omega[j])
    lo, hi = math.log(omega[max(j - 1, 0)]), math.log(omega[min(j + 1, omega.size - 1)])

    def f(lw: float) -> float:
        v = np.linalg.svd(_freqresp_mats(A, B, C, D, _points(dt, np.array([math.exp(lw)]))), compute_uv=False)
        return float(v[0, 0])

    phi = (math.sqrt(5.0) - 1.0) / 2.0
    a, b = lo, hi
    c, d = b - phi * (b - a), a + phi * (b - a)
    fc, fd = f(c), f(d)
    for _ in range(60):
        if fc > fd:
            b, d, fd = d, c, fc
            c = b - phi * (b - a)
            fc = f(c)
        else:
            a, c, fc = c, d, fd
            d = a + phi * (b - a)
            fd = f(d)
    best = max((float(sig[j]), float(omega[j])), (fc, math.exp(c)), (fd, math.exp(d)))
    return best


def _error_of_kept_unstable_parts(full: control.StateSpace, red: control.StateSpace) -> tuple[float, float] | None:
    """``||G - Gr||_inf`` exactly when both models have the same unstable part, else ``None``.

    A reduction that keeps the unstable modes (``balanced_reduction(..., unstable='keep')``) leaves
    ``G_u = Gr_u``, so ``G - Gr = G_s - Gr_s`` (:func:`~reduction.balanced.stable_unstable_split`),
    whose norm the Hamiltonian method gives. A grid cannot: at a kept pole on the boundary (an
    integrator, ``z = -1`` at the Nyquist frequency) both responses are infinite and their difference
    is rounding. The unstable parts count as the same when their responses agree to 1e-8 at three
    points off every pole (outside the circle, or right of the poles, that holds all of them).
    """
    try:
        sf, sr = stable_unstable_split(full), stable_unstable_split(red)
    except (OptionError, SolverError, DataError):
        return None
    uf, ur = sf.unstable, sr.unstable
    if uf.nstates == 0 or uf.nstates != ur.nstates:
        return None
    dt = sample_time(full)
    mf = [np.asarray(m, dtype=float) for m in (uf.A, uf.B, uf.C, uf.D)]
    mr = [np.asarray(m, dtype=float) for m in (ur.A, ur.B, ur.C, ur.D)]
    p = np.concatenate([np.linalg.eigvals(mf[0]), np.linalg.eigvals(mr[0])])
    if dt > 0:
        radius = 2.0 * float(np.max(np.abs(p))) + 1.0
        pts = radius * np.exp(1j * np.array([0.3, 1.1, 2.3]))
    else:
        shift = 2.0 * float(np.max(p.real)) + 1.0 + float(np.max(np.abs(p)))
        pts = shift + 1j * np.array([0.0, 1.0, 3.0]) * max(1.0, float(np.max(np.abs(p))))
    Gf, Gr = _freqresp_mats(*mf, pts), _freqresp_mats(*mr, pts)
    if not np.all(np.abs(Gf - Gr) <= 1e-8 * (np.abs(Gf) + np.abs(Gr)) + 1e-300):
        return None
    Ae, Be, Ce, De = _difference(sf.stable, sr.stable)
    if Ae.shape[0] == 0:
        return float(np.linalg.norm(De, 2)), 0.0
    return hinf_norm(control.ss(Ae, Be, Ce, De, full.dt))


def _difference(full: control.StateSpace, red: control.StateSpace) -> tuple[Array, Array, Array, Array]:
    """``G - Gr`` as one state-space model (parallel connection)."""
    A = scipy.linalg.block_diag(np.asarray(full.A, dtype=float), np.asarray(red.A, dtype=float))
    B = np.vstack([np.asarray(full.B, dtype=float), np.asarray(red.B, dtype=float)])
    C = np.hstack([np.asarray(full.C, dtype=float), -np.asarray(red.C, dtype=float)])
    D = np.asarray(full.D, dtype=float) - np.asarray(red.D, dtype=float)
    return A, B, C, D


def compare(
    full: control.StateSpace,
    reduced: control.StateSpace,
    *,
    t_final: float | None = None,
    n_samples: int = 2000,
    prbs_periods: float = 4.0,
    prbs_bits: int = 50,
    omega: Sequence[float] | None = None,
    n_freq: int = 400,
    rel_tol: float = 0.1,
    input_scales: ArrayLike | None = None,
    output_scales: ArrayLike | None = None,
) -> Comparison:
    """Compare a reduced model with the full one in time and frequency.

    Parameters
    ----------
    full, reduced : control.StateSpace
        Same inputs and outputs (names and order) and the same ``dt``.
    t_final : float, optional
        Step window [s]. Default: six time constants of the full model's slowest mode, leaving out
        modes slower than 1e-3 of the fastest (near-integrators).
    n_samples : int
        Step samples for a continuous model (sample time ``t_final / (n_samples - 1)``, exact
        zero-order-hold discretisation of both models); a discrete model is simulated at its own
        ``dt`` over ``t_final``.
    prbs_periods : float
        Length of the PRBS record in step windows.
    prbs_bits : int
        PRBS bits per step window (clock period ``t_final / prbs_bits``).
    omega : sequence of float, optional
        Frequency grid [rad/s]. Default: ``n_freq`` log-spaced points from a tenth of the slowest
        to ten times the fastest mode rate of either model (discrete: up to Nyquist ``pi/dt``).
    n_freq : int
    rel_tol : float
        Relative-error threshold of the bandwidth figure.
    input_scales, output_scales : array_like, optional
        Typical variations of the channels, in their units (default 1). Both models are then
        compared as ``diag(1/y_s) G diag(u_s)``: steps and PRBS of one typical variation of each
        input, and the frequency-domain figures (``rel_error``, the H-infinity norms, the
        bandwidth) with every output in its typical scale, so that no output counts by its unit
        (``sigma_max`` of a model in Pa and K is the pressure's alone). The errors in % of the
        range and the NRMSE are per channel and do not depend on the scales.

    Returns
    -------
    Comparison
        In the scaled units when scales are given (``input_scales``, ``output_scales``).
    """
    full = check_statespace(full, "full")
    reduced = check_statespace(reduced, "reduced", static=True)
    if tuple(full.input_labels) != tuple(reduced.input_labels) or tuple(full.output_labels) != tuple(
        reduced.output_labels
    ):
        raise DimensionError(
            f"the models do not have the same channels: full {list(full.input_labels)} -> "
            f"{list(full.output_labels)}, reduced {list(reduced.input_labels)} -> "
            f"{list(reduced.output_labels)}"
        )
    if is_discrete(full) != is_discrete(reduced) or sample_time(full) != sample_time(reduced):
        raise DimensionError(f"the models have different sample times (dt {full.dt} and {reduced.dt})")
    us = channel_scales("input_scales", input_scales, int(full.ninputs))
    ys = channel_scales("output_scales", output_scales, int(full.noutputs))
    if input_scales is not None or output_scales is not None:
        full, reduced = weighted(full, us, ys), weighted(reduced, us, ys)
    for name, v, lo in (("n_samples", n_samples, 10), ("prbs_bits", prbs_bits, 2), ("n_freq", n_freq, 3)):
        if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < lo:
            raise OptionError(f"{name}={v!r} must be an integer >= {lo}")
    if not (isinstance(prbs_periods, int | float) and 0 < prbs_periods <= 1000):
        raise OptionError(f"prbs_periods={prbs_periods!r} must be a number in (0, 1000]")
    if not (isinstance(rel_tol, int | float) and 0 < rel_tol < 1):
        raise OptionError(f"rel_tol={rel_tol!r} must be in (0, 1)")
    dt = sample_time(full)
    if t_final is None:
        t_final = _default_t_final(full)
    if not (isinstance(t_final, int | float) and math.isfinite(t_final) and t_final > 0):
        raise OptionError(f"t_final={t_final!r} must be a positive number of seconds")
    nu = int(full.ninputs)
    mats = [tuple(np.asarray(m, dtype=float) for m in (s.A, s.B, s.C, s.D)) for s in (full, reduced)]

    # -- time responses: exact ZOH discretisation (continuous) or the model itself (discrete)
    if dt > 0:
        h = dt
        N = int(math.floor(t_final / dt + 1e-9)) + 1
        if N < 2:
            raise OptionError(f"t_final={t_final} s is shorter than one sample (dt {dt} s)")
        if N > 1_000_000:
            raise OptionError(f"t_final={t_final} s is {N} samples of {dt} s; give a shorter window")
        disc = [(A, B, C, D) for A, B, C, D in mats]
    else:
        h = float(t_final) / (n_samples - 1)
        N = int(n_samples)
        disc = [(*_zoh(A, B, h), C, D) for A, B, C, D in mats]
    t = h * np.arange(N)
    steps = np.broadcast_to(np.eye(nu), (N, nu, nu))
    y_step, yr_step = (_simulate(*d, steps) for d in disc)
    s_max, s_fit, s_pp = _errors(y_step, yr_step)
    clock = max(1, int(round((N - 1) / prbs_bits)))
    M = max(2 * clock, int(round(prbs_periods * (N - 1))) + 1)
    u = prbs(M, nu, clock=clock)
    y_prbs, yr_prbs = (_simulate(*d, u) for d in disc)
    p_max, p_fit, p_pp = _errors(y_prbs, yr_prbs)

    # -- frequency responses
    w = _default_omega(full, reduced, n_freq) if omega is None else _check_omega(omega)
    pts = _points(dt, w)
    G = _freqresp_mats(*mats[0], pts)
    Gr = _freqresp_mats(*mats[1], pts)
    with np.errstate(invalid="ignore", divide="ignore"):
        sg = np.linalg.svd(G, compute_uv=False)[:, 0]
        se = np.linalg.svd(G - Gr, compute_uv=False)[:, 0]
        rel = np.where(sg > 0, se / sg, np.where(se > 0, np.inf, 0.0))
    jp = int(np.nanargmax(rel)) if np.any(np.isfinite(rel)) else 0
    above = np.nonzero(~(rel < rel_tol))[0]
    if above.size == 0:
        bw = math.inf
    elif above[0] == 0:
        bw = 0.0
    else:
        # linear interpolation of the crossing in (log w, rel)
        k = int(above[0])
        r0, r1 = rel[k - 1], rel[k]
        f = (rel_tol - r0) / (r1 - r0) if math.isfinite(r1) and r1 != r0 else 0.0
        bw = float(math.exp(math.log(w[k - 1]) + f * (math.log(w[k]) - math.log(w[k - 1]))))
    Ae, Be, Ce, De = _difference(full, reduced)
    full_stable, red_stable = (
        m[0].size == 0 or bool(np.all(stable_mask(np.linalg.eigvals(m[0]), dt > 0))) for m in mats
    )
    # ||G||_inf is infinite for a model with unstable or marginal modes
    gfull = hinf_norm(full)[0] if full_stable else math.inf
    if full_stable and red_stable:
        err_sys = control.ss(Ae, Be, Ce, De, full.dt)
        hinf, hw = hinf_norm(err_sys) if Ae.shape[0] else (float(np.linalg.norm(De, 2)), 0.0)
        method = "hamiltonian"
    else:
        exact = _error_of_kept_unstable_parts(full, reduced)
        if exact is not None:
            (hinf, hw), method = exact, "hamiltonian (stable parts; the unstable parts are equal)"
        else:
            (hinf, hw), method = _grid_norm(Ae, Be, Ce, De, dt, w), "grid"
    return Comparison(
        input_names=tuple(full.input_labels),
        output_names=tuple(full.output_labels),
        dt=dt,
        t=readonly(t),
        y_step=readonly(y_step),
        yr_step=readonly(yr_step),
        step_max_error_pct=readonly(s_max),
        step_nrmse_fit=readonly(s_fit),
        step_nrmse_pp=readonly(s_pp),
        t_prbs=readonly(h * np.arange(M)),
        u_prbs=readonly(u),
        y_prbs=readonly(y_prbs),
        yr_prbs=readonly(yr_prbs),
        prbs_max_error_pct=readonly(p_max),
        prbs_nrmse_fit=readonly(p_fit),
        prbs_nrmse_pp=readonly(p_pp),
        omega=readonly(w),
        G=readonly(G, complex),
        Gr=readonly(Gr, complex),
        rel_error=readonly(rel),
        hinf_error=float(hinf),
        hinf_error_omega=float(hw),
        hinf_method=method,
        hinf_full=float(gfull),
        peak_rel_error=float(rel[jp]),
        peak_rel_error_omega=float(w[jp]),
        rel_tol=float(rel_tol),
        bandwidth=bw,
        input_scales=readonly(us),
        output_scales=readonly(ys),
    )
