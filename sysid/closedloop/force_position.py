"""Force control versus position control of a hydraulic servo (Alleyne & Liu 1999; PLANTS.md sec. 1).

The servo-cylinder drives a mass-spring load ``m s^2 + b s + k``. With the velocity-source
reduction (PLANTS.md R2, the paper's eqs. 3.9 and 4.2)

    G_xu(s) = Kv a / (s (s + a)),        G_Fu(s) = (m s^2 + b s + k) Kv a / (s (s + a)),

so the force loop's open-loop zeros are the load's poles ``(-b +/- j sqrt(4 m k - b^2)) / 2m``,
while in the position loop they cancel. Consequences, computed here on any linear model:

- :func:`transmission_zeros`: the zeros of one channel (the full 6-state ``F/i`` has exactly the
  load poles as zeros, PLANTS.md sec. 1);
- :func:`breakaway`: P control of force, ``i = Kp (F_ref - F)``. The root locus of
  ``1 + Kp G_Fu`` starts at the open-loop poles (the near-integrator and the spool pole of R2, both
  real) and ends at the zeros (the lightly damped load poles). Between the two real poles the
  locus runs on the real axis until the closed-loop poles meet and *break away* into the complex
  plane, heading for the zeros: the breakaway gain is the largest gain with a real, non-oscillating
  force loop, and the gain beyond which high gain only drives the poles onto the load's
  resonance. It is the maximum of ``K(sigma) = -1 / G(sigma)`` on that real segment, where
  ``dK/dsigma = 0`` (the root-locus breakaway condition ``D'N - D N' = 0`` for ``G = N/D``; Ogata,
  *Modern Control Engineering*, 5th ed., sec. 6-2, rule 5). The paper's parameters give
  1.01e-4 A/N at ``sigma = -22.7`` 1/s on R2 (the paper: about 9e-5);
- :func:`pid_equations`: PID pole placement as coefficient matching. With ``G = N/D`` and
  ``C = (Kd s^2 + Kp s + Ki) / s`` the closed-loop polynomial ``s D + N (Kd s^2 + Kp s + Ki)`` must
  equal ``lambda prod(s - p_i)`` (``lambda`` its leading coefficient, free unless the polynomial is
  monic by construction). For the force loop (``deg N = deg D = 2``) the polynomial is quartic:
  five coefficient equations in the four unknowns ``Kp, Ki, Kd, lambda`` (eq. 3.14), so the poles
  cannot be placed freely (the equations are consistent only on a 3-parameter family of pole
  sets). For the position loop (``deg N = 0``) it is cubic, ``s^3 + (a + Kv a Kd) s^2 + Kv a Kp s +
  Kv a Ki`` (eq. 4.4): four equations, four unknowns, any three poles.

References
----------
.. [AL] A. Alleyne, R. Liu, "On the limitations of force tracking control for hydraulic
   servosystems", *ASME J. Dyn. Syst. Meas. Control* 121(2), 1999: eqs. 3.9, 3.14, 4.2, 4.4.
.. [OG] K. Ogata, *Modern Control Engineering*, 5th ed., Prentice Hall, 2010, sec. 6-2.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType

import control
import numpy as np
import scipy.linalg
import scipy.optimize
from numpy.typing import ArrayLike, NDArray

from sysid._frozen import lock
from sysid.closedloop import _checks as chk
from sysid.errors import DataError, DimensionError, OptionError, SolverError
from sysid.models import scale_states, state_scaling

__all__ = [
    "load_poles",
    "transmission_zeros",
    "channel_polynomials",
    "Breakaway",
    "breakaway",
    "PIDEquations",
    "pid_equations",
]

Array = NDArray[np.float64]
CArray = NDArray[np.complex128]


def load_poles(m: float, b: float, k: float) -> CArray:
    """Roots of ``m s^2 + b s + k``: ``(-b +/- sqrt(b^2 - 4 m k)) / 2m`` [1/s], the load's poles."""
    m, b, k = (chk.number(n, v, lo=0.0, lo_open=(n == "m")) for n, v in (("m", m), ("b", b), ("k", k)))
    disc = complex(b * b - 4.0 * m * k)
    r = np.sqrt(disc)
    return np.array([(-b + r) / (2.0 * m), (-b - r) / (2.0 * m)], dtype=complex)


def _channel(sys: control.StateSpace, input: str, output: str) -> tuple[Array, Array, Array, Array]:
    if not isinstance(sys, control.StateSpace):
        raise OptionError(f"sys must be a control.StateSpace, got {type(sys).__name__}")
    if chk.sample_time(sys) != 0:
        raise OptionError("the force/position analysis is in continuous time; give the continuous linearisation")
    ins, outs = list(sys.input_labels), list(sys.output_labels)
    i = ins.index(chk.choice("input", input, ins))
    o = outs.index(chk.choice("output", output, outs))
    A, B, C, D = (np.asarray(M, dtype=float) for M in (sys.A, sys.B, sys.C, sys.D))
    if not all(np.all(np.isfinite(M)) for M in (A, B, C, D)):
        raise DataError("the model's matrices have non-finite entries (NaN or inf)")
    n = A.shape[0] if A.size else 0
    nu, ny = len(ins), len(outs)
    return A.reshape(n, n), B.reshape(n, nu)[:, [i]], C.reshape(ny, n)[[o]], D.reshape(ny, nu)[[o]][:, [i]]


def _balanced(A: Array, B: Array, C: Array) -> tuple[Array, Array, Array]:
    """``T^-1 A T, T^-1 B, C T`` with ``T`` the diagonal balancing of ``A`` (states of very different
    sizes, metres and pascals, would cost the eigenvalue solvers their accuracy)."""
    if A.shape[0] == 0:
        return A, B, C
    return scale_states(state_scaling(A), A, B, C)


def transmission_zeros(sys: control.StateSpace, input: str, output: str, *, rtol: float = 1e-10) -> CArray:
    """Finite zeros of the SISO channel ``input -> output`` of a continuous model [1/s].

    The eigenvalues of the zero dynamics (Isidori, *Nonlinear Control Systems*, 3rd ed., 1995,
    section 4.3; linear case), computed on the diagonally balanced model. With ``D != 0`` they are
    the eigenvalues of ``A - B D^-1 C``. With ``D = 0`` and relative degree ``r`` (the first
    Markov parameter ``C A^(r-1) B`` above ``rtol`` of ``||C A^(r-1)|| ||B||``), the largest
    subspace in ``ker C`` that feedback can hold invariant is ``V = ker [C; C A; ...; C A^(r-1)]``,
    the feedback ``F = -(C A^(r-1) B)^-1 C A^r`` holds it, and the zeros are the eigenvalues of
    ``Q' (A + B F) Q`` with ``Q`` an orthonormal basis of ``V``: ``n - r`` zeros, exactly as many as
    the channel has. (The finite eigenvalues of the Rosenbrock pencil give the same zeros, but the
    pencil's Jordan blocks at infinity split under rounding into spurious finite zeros of size
    ``||A|| eps^(-1/(r+1))``.) Sorted by real then imaginary part.
    """
    rtol = chk.number("rtol", rtol, lo=0.0, lo_open=True)
    A, B, C, D = _channel(sys, input, output)
    A, B, C = _balanced(A, B, C)
    n = A.shape[0]
    if n == 0:
        return np.zeros(0, dtype=complex)
    if D[0, 0] != 0.0:
        z = scipy.linalg.eigvals(A - B @ C / D[0, 0])
        return z[np.lexsort((z.imag, z.real))]
    rows, CAk = [], C.copy()
    for _ in range(n):
        h = float((CAk @ B)[0, 0])
        if abs(h) > rtol * np.linalg.norm(CAk) * np.linalg.norm(B):
            break
        rows.append(CAk / max(np.linalg.norm(CAk), np.finfo(float).tiny))
        CAk = CAk @ A
    else:
        raise SolverError(f"the channel {input} -> {output} is identically zero; it has no zeros to compute")
    r = len(rows) + 1
    if r == n:
        return np.zeros(0, dtype=complex)
    O = np.vstack([*rows, CAk / np.linalg.norm(CAk)])  # [C; C A; ...; C A^(r-1)], rows normalised
    Q = scipy.linalg.null_space(O)
    F = -(CAk @ A) / h  # -(C A^(r-1) B)^-1 C A^r
    z = scipy.linalg.eigvals(Q.T @ (A + B @ F) @ Q)
    return z[np.lexsort((z.imag, z.real))]


def channel_polynomials(sys: control.StateSpace, input: str, output: str) -> tuple[Array, Array]:
    """``(N, D)``, numerator and denominator of ``G(s) = N(s) / D(s)`` of one channel, highest power first.

    ``D = det(sI - A)`` (monic) and ``N = gain * prod(s - z)`` from :func:`transmission_zeros`, the
    gain matched at a real frequency where ``G`` is well conditioned. Meant for the low-order
    reduced models of this module's analyses (coefficient matching); a high-order model's
    polynomial coefficients are ill-conditioned.
    """
    A, B, C, D = _channel(sys, input, output)
    Ab, Bb, Cb = _balanced(A, B, C)
    poles = np.linalg.eigvals(Ab)
    zeros = transmission_zeros(sys, input, output)
    den = np.real(np.poly(poles)) if poles.size else np.ones(1)
    num_monic = np.real(np.poly(zeros)) if zeros.size else np.ones(1)
    scale = max(1.0, float(np.max(np.abs(np.concatenate([poles, zeros]))))) if poles.size + zeros.size else 1.0
    s0 = 1j * 0.37 * scale  # away from the poles and zeros on the real axis
    G = complex((Cb @ np.linalg.solve(s0 * np.eye(Ab.shape[0]) - Ab, Bb) + D)[0, 0]) if Ab.size else complex(D[0, 0])
    gain = G * np.polyval(den, s0) / np.polyval(num_monic, s0)
    if abs(gain.imag) > 1e-6 * max(abs(gain), 1e-300):
        raise SolverError("the channel's polynomials are ill-conditioned (a complex gain); use a lower-order model")
    return gain.real * num_monic, den


@dataclass(frozen=True, slots=True)
class Breakaway:
    """A breakaway point of the P root locus of one channel.

    Attributes
    ----------
    gain : float
        The gain ``Kp`` [input unit / output unit] at which the closed-loop poles leave the real axis.
    point : float
        Where they meet, ``sigma`` [1/s].
    segment : (float, float)
        The real-axis locus segment (between two real open-loop poles) it lies on.
    """

    gain: float
    point: float
    segment: tuple[float, float]


def _g_real(A: Array, B: Array, C: Array, D: Array, s: float) -> tuple[float, float]:
    """``G(s)`` and ``G'(s) = -C (sI - A)^-2 B`` at a real ``s``."""
    M = s * np.eye(A.shape[0]) - A
    X = np.linalg.solve(M, B)
    return float((C @ X + D)[0, 0]), float(-(C @ np.linalg.solve(M, X))[0, 0])


def breakaway(sys: control.StateSpace, input: str, output: str, *, grid: int = 400) -> tuple[Breakaway, ...]:
    """Breakaway points of the root locus of ``1 + Kp G(s)``, ``Kp > 0``, of one channel.

    On each real-axis segment between two consecutive real open-loop poles that carries the
    locus for positive gain (``K(sigma) = -1 / G(sigma) > 0`` inside it), the poles travel towards
    each other and meet where ``K`` is largest: ``dK/dsigma = G'(sigma) / G(sigma)^2 = 0``, solved
    by :func:`scipy.optimize.brentq` on ``G'`` between the grid points that bracket the maximum
    ([OG] sec. 6-2). Segments with a zero inside are skipped (the locus ends there).

    Parameters
    ----------
    sys : control.StateSpace
        Continuous model (any order: ``G`` is evaluated from the state space, not from polynomials).
    input, output : str
        The channel (for the force loop ``"i"`` and ``"F"``).
    grid : int
        Points per segment (on a scale uniform in ``asinh``), >= 20.

    Returns
    -------
    tuple of Breakaway
        In increasing gain.
    """
    if isinstance(grid, bool) or not isinstance(grid, int) or grid < 20:
        raise OptionError(f"grid={grid!r} must be an integer >= 20")
    A, B, C, D = _channel(sys, input, output)
    A, B, C = _balanced(A, B, C)
    poles = np.linalg.eigvals(A)
    zeros = transmission_zeros(sys, input, output)
    scale = max(1.0, float(np.max(np.abs(poles)))) if poles.size else 1.0
    real = np.sort(poles.real[np.abs(poles.imag) <= 1e-9 * scale])
    zr = zeros.real[np.abs(zeros.imag) <= 1e-9 * scale]
    out: list[Breakaway] = []
    for lo, hi in zip(real[:-1], real[1:], strict=True):
        if hi - lo <= 1e-9 * scale or np.any((zr > lo) & (zr < hi)):
            continue
        u = np.linspace(math.asinh(lo), math.asinh(hi), grid + 2)[1:-1]
        sig = np.sinh(u)
        vals = [_g_real(A, B, C, D, s) for s in sig]
        K = np.array([-1.0 / g if g != 0 else math.inf for g, _ in vals])
        if not np.all(np.isfinite(K)) or not np.all(K > 0):
            continue
        j = int(np.argmax(K))
        j = min(max(j, 1), sig.size - 2)
        dG = np.array([d for _, d in vals])
        a, b = (sig[j - 1], sig[j]) if dG[j - 1] * dG[j] <= 0 else (sig[j], sig[j + 1])
        f = lambda s: _g_real(A, B, C, D, s)[1]  # noqa: E731
        if f(a) * f(b) > 0:
            raise SolverError(f"no breakaway bracketed on the real segment [{lo:.6g}, {hi:.6g}]; raise grid")
        s_b = float(scipy.optimize.brentq(f, a, b, xtol=1e-12 * scale, rtol=1e-14))
        out.append(Breakaway(gain=-1.0 / _g_real(A, B, C, D, s_b)[0], point=s_b, segment=(float(lo), float(hi))))
    return tuple(sorted(out, key=lambda r: r.gain))


@dataclass(frozen=True, slots=True, eq=False)
class PIDEquations:
    """PID pole placement as coefficient matching (module docstring).

    Attributes
    ----------
    matrix : ndarray, shape (n_eq, 4)
        Columns ``Kp, Ki, Kd, lambda``; one row per power of ``s``, highest first.
    rhs : ndarray, shape (n_eq,)
        ``-`` the coefficients of ``s D(s)``.
    n_equations, n_unknowns : int
    rank, rank_augmented : int
        Ranks of ``matrix`` and ``[matrix | rhs]``: the poles can be placed iff they are equal.
    placeable : bool
        ``rank == rank_augmented``.
    gains : mapping
        ``Kp, Ki, Kd, lambda`` of the least-squares solution (the exact one when placeable).
    residual : float
        Relative residual ``||M g - rhs|| / ||rhs||`` of that solution.
    requested, achieved : ndarray of complex
        The asked poles and the roots of the closed-loop polynomial with the gains.
    """

    matrix: Array
    rhs: Array
    n_equations: int
    n_unknowns: int
    rank: int
    rank_augmented: int
    placeable: bool
    gains: Mapping[str, float]
    residual: float
    requested: CArray
    achieved: CArray

    def __post_init__(self) -> None:
        for n in ("matrix", "rhs", "requested", "achieved"):
            object.__setattr__(self, n, lock(np.array(getattr(self, n))))
        object.__setattr__(self, "gains", MappingProxyType({str(k): float(v) for k, v in dict(self.gains).items()}))


def _poly(name: str, c: ArrayLike) -> Array:
    """Real 1-D polynomial coefficients, leading zeros trimmed."""
    try:
        a = np.atleast_1d(np.asarray(c))
    except (TypeError, ValueError):
        raise OptionError(f"{name} must be real polynomial coefficients, highest power first") from None
    if a.ndim != 1:
        raise DimensionError(f"{name} has shape {a.shape}; give a 1-D list of coefficients, highest power first")
    if a.dtype.kind not in "biuf":
        raise OptionError(f"{name} must be real polynomial coefficients (numbers, not {a.dtype}), highest power first")
    return np.trim_zeros(a.astype(float), "f")


def pid_equations(num: ArrayLike, den: ArrayLike, poles: ArrayLike, *, rtol: float = 1e-9) -> PIDEquations:
    """The coefficient equations of PID pole placement for ``G = num / den`` (module docstring).

    Parameters
    ----------
    num, den : array_like
        Polynomial coefficients of ``G``, highest power first (:func:`channel_polynomials`).
    poles : array_like of complex
        Requested closed-loop poles, as many as the closed-loop degree
        ``max(deg den + 1, deg num + 2)``.
    rtol : float
        Relative tolerance of the rank decisions (singular values below ``rtol`` times the
        largest count as zero), on columns scaled to unit norm.

    Returns
    -------
    PIDEquations
    """
    N, Dn = _poly("num", num), _poly("den", den)
    if N.size == 0 or Dn.size == 0 or not (np.all(np.isfinite(N)) and np.all(np.isfinite(Dn))):
        raise OptionError("num and den must be non-zero finite polynomial coefficients")
    if N.size > Dn.size:
        raise OptionError("G must be proper (deg num <= deg den)")
    rtol = chk.number("rtol", rtol, lo=0.0, lo_open=True)
    p = chk.poles_closed("poles", poles).copy()
    sD = np.polymul([1.0, 0.0], Dn)
    cols = {"Kp": np.polymul(N, [1.0, 0.0]), "Ki": N, "Kd": np.polymul(N, [1.0, 0.0, 0.0])}
    deg = max(sD.size, max(c.size for c in cols.values())) - 1
    if p.size != deg:
        raise OptionError(f"the PID loop of this G has {deg} closed-loop poles; {p.size} were given")
    target = np.real(np.poly(p))

    def pad(c: Array) -> Array:
        return np.concatenate([np.zeros(deg + 1 - c.size), c])

    # s D + N (Kd s^2 + Kp s + Ki) = lambda prod(s - p)   <=>   [N s, N, N s^2, -poly(p)] g = -s D
    M = np.column_stack([pad(cols["Kp"]), pad(cols["Ki"]), pad(cols["Kd"]), -target])
    rhs = -pad(sD)
    scale = np.linalg.norm(M, axis=0)
    scale = np.where(scale > 0, scale, 1.0)
    Ms = M / scale
    sv = np.linalg.svd(Ms, compute_uv=False)
    rank = int(np.sum(sv > rtol * sv[0]))
    aug = np.column_stack([Ms, rhs / max(np.linalg.norm(rhs), 1e-300)])
    sva = np.linalg.svd(aug, compute_uv=False)
    rank_aug = int(np.sum(sva > rtol * sva[0]))
    g, *_ = np.linalg.lstsq(Ms, rhs, rcond=None)
    g = g / scale
    resid = float(np.linalg.norm(M @ g - rhs) / max(np.linalg.norm(rhs), 1e-300))
    gains = dict(zip(("Kp", "Ki", "Kd", "lambda"), (float(v) for v in g), strict=True))
    closed = pad(sD) + gains["Kp"] * pad(cols["Kp"]) + gains["Ki"] * pad(cols["Ki"]) + gains["Kd"] * pad(cols["Kd"])
    achieved = np.roots(np.trim_zeros(closed, "f")) if np.any(closed != 0) else np.zeros(0, dtype=complex)
    return PIDEquations(
        matrix=M, rhs=rhs, n_equations=deg + 1, n_unknowns=4, rank=rank, rank_augmented=rank_aug,
        placeable=rank == rank_aug, gains=gains, residual=resid, requested=p,
        achieved=np.sort_complex(achieved.astype(complex)),
    )  # fmt: skip
