"""Buckingham pi groups and dimensionless forms of linear models.

Dimensional analysis (Buckingham, "On physically similar systems", Phys. Rev. 4, 345-376, 1914):
``n`` physical quantities whose units span ``k`` base dimensions form ``n - k`` independent
dimensionless products. Choosing ``k`` *repeating* quantities whose dimension vectors are
independent, every other quantity ``q`` gives one group ``Pi_q = q * prod_j r_j^(e_j)`` with the
exponents solving ``D_r e = -d_q`` (``D_r``: the dimension matrix of the repeating quantities,
``d_q``: that of ``q``). Two systems with equal groups are *similar*: their dimensionless
responses coincide.

This module holds the machinery, independent of any plant:

* :func:`buckingham_groups` - the groups of a set of quantities for chosen repeating quantities;
* :func:`nondimensionalize` - a :class:`control.StateSpace` (continuous or discrete) in
  dimensionless time ``t* = t / T`` and scaled inputs and outputs;
* :func:`d2c` - the continuous-time model whose zero-order-hold sampling is a given discrete
  model (needed to compare identified models sampled at different dimensionless rates);
* :func:`frequency_response` - ``G(j w)`` or ``G(e^{j w dt})`` on a grid, time-first.

The bicycle's groups and dimensionless model are in :mod:`plants.bicycle`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from fractions import Fraction

import control
import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike, NDArray

from sysid.errors import DimensionError, OptionError
from sysid.models import statespace

__all__ = [
    "BASE_DIMENSIONS",
    "PiGroup",
    "buckingham_groups",
    "group_value",
    "nondimensionalize",
    "d2c",
    "frequency_response",
]

#: base dimensions: mass, length, time (angles are dimensionless)
BASE_DIMENSIONS: tuple[str, ...] = ("M", "L", "T")


@dataclass(frozen=True)
class PiGroup:
    """One dimensionless group ``Pi = prod_q q^(exponents[q])``.

    Attributes
    ----------
    name : str
        ``"Pi_<quantity>"`` (the non-repeating quantity it is built on), or a given name.
    exponents : mapping quantity -> Fraction
        Exponent of each quantity (non-zero entries only).
    """

    name: str
    exponents: Mapping[str, Fraction]

    def describe(self) -> str:
        """The group as a formula, e.g. ``C_af^1 L^1 m^-1 U^-2``."""
        return " ".join(f"{q}^{e}" for q, e in self.exponents.items())


def _dimension_vector(name: str, dims: Mapping[str, float]) -> NDArray[np.float64]:
    unknown = set(dims) - set(BASE_DIMENSIONS)
    if unknown:
        raise OptionError(f"quantity {name!r} has unknown base dimensions {sorted(unknown)}; use {BASE_DIMENSIONS}")
    return np.array([float(dims.get(b, 0.0)) for b in BASE_DIMENSIONS])


def buckingham_groups(quantities: Mapping[str, Mapping[str, float]], repeating: Sequence[str]) -> tuple[PiGroup, ...]:
    """The pi groups of ``quantities`` for the chosen repeating quantities.

    Parameters
    ----------
    quantities : mapping name -> {base dimension: exponent}
        E.g. ``{"m": {"M": 1}, "U": {"L": 1, "T": -1}, "C_af": {"M": 1, "L": 1, "T": -2}}``.
    repeating : sequence of str
        As many quantities as the rank of the dimension matrix, with independent dimension
        vectors.

    Returns
    -------
    tuple of PiGroup
        One group per non-repeating quantity, in the order of ``quantities``: exponent 1 on that
        quantity and rational exponents (``fractions.Fraction``, denominators up to 12) on the
        repeating ones.

    Raises
    ------
    OptionError
        Unknown or dependent repeating quantities, or too few of them.
    """
    names = list(quantities)
    for r in repeating:
        if r not in quantities:
            raise OptionError(f"repeating quantity {r!r} is not among the quantities {names}")
    if len(set(repeating)) != len(repeating):
        raise OptionError("repeating quantities must be distinct")
    D = np.column_stack([_dimension_vector(n, quantities[n]) for n in names]) if names else np.zeros((3, 0))
    rank = int(np.linalg.matrix_rank(D))
    Dr = np.column_stack([_dimension_vector(r, quantities[r]) for r in repeating]) if repeating else np.zeros((3, 0))
    if len(repeating) != rank or int(np.linalg.matrix_rank(Dr)) != rank:
        raise OptionError(
            f"the quantities span {rank} base dimensions; choose {rank} repeating quantities with independent "
            f"dimensions (got {list(repeating)})"
        )
    rows = np.flatnonzero(np.any(D != 0, axis=1))
    groups = []
    for q in names:
        if q in repeating:
            continue
        dq = _dimension_vector(q, quantities[q])
        # D_r e = -d_q on the base dimensions that occur (Buckingham 1914, the pi theorem)
        e, *_ = np.linalg.lstsq(Dr[rows], -dq[rows], rcond=None)
        exps = {q: Fraction(1)}
        for r, v in zip(repeating, e, strict=True):
            f = Fraction(float(v)).limit_denominator(12)
            if f != 0:
                exps[r] = f
        groups.append(PiGroup(name=f"Pi_{q}", exponents=exps))
    return tuple(groups)


def group_value(group: PiGroup, values: Mapping[str, float]) -> float:
    """The value of a group for given quantity values (consistent SI units)."""
    out = 1.0
    for q, e in group.exponents.items():
        if q not in values:
            raise OptionError(f"no value for {q!r}, needed by {group.name}")
        v = float(values[q])
        if not (math.isfinite(v) and v > 0):
            raise OptionError(f"{q}={v!r} must be finite and positive to form {group.name}")
        out *= v ** float(e)
    return out


def channel_scales(name: str, given: ArrayLike | None, n: int, *, broadcast: bool = False) -> NDArray[np.float64]:
    """Positive, finite scales of ``n`` channels (default ones); ``broadcast``: one value for all."""
    if given is None:
        return np.ones(n)
    try:
        s = np.asarray(given, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise OptionError(f"{name} must be {n} positive numbers, got {given!r}") from None
    if broadcast and s.size == 1 and n != 1:
        s = np.full(n, float(s[0]))
    if s.shape != (n,):
        raise DimensionError(f"{name} has {s.size} entries but the model has {n} channels")
    if not np.all(np.isfinite(s) & (s > 0)):
        raise OptionError(f"{name} must be positive and finite, got {s.tolist()}")
    return s


def nondimensionalize(
    sys: control.StateSpace,
    time_scale: float,
    *,
    input_scales: ArrayLike | None = None,
    output_scales: ArrayLike | None = None,
    input_names: Sequence[str] | None = None,
    output_names: Sequence[str] | None = None,
) -> control.StateSpace:
    """The model in dimensionless time ``t* = t / T`` and variables ``u* = u / u_s``, ``y* = y / y_s``.

    ``G*(s*) = diag(1/y_s) G(s* / T) diag(u_s)``. Continuous: ``A* = T A``, ``B* = T B diag(u_s)``;
    discrete: ``A``, ``B diag(u_s)`` and the sample time ``dt* = dt / T``; both with
    ``C* = diag(1/y_s) C``, ``D* = diag(1/y_s) D diag(u_s)``. Eigenvalues scale as
    ``lambda* = T lambda`` (continuous); the state basis is unchanged.

    Parameters
    ----------
    sys : control.StateSpace
    time_scale : float
        ``T`` [s], e.g. ``L / U`` for a vehicle.
    input_scales, output_scales : array_like, optional
        ``u_s`` (nu,) and ``y_s`` (ny,) in the channels' units (default 1).
    input_names, output_names : sequence of str, optional
        Names of the dimensionless channels (default: the model's, with a ``*`` appended).
    """
    if not isinstance(sys, control.StateSpace):
        raise OptionError(f"sys must be a control.StateSpace, got {type(sys).__name__}")
    if not (isinstance(time_scale, int | float) and math.isfinite(time_scale) and time_scale > 0):
        raise OptionError(f"time_scale={time_scale!r} must be a positive time in seconds")
    A, B, C, D = (np.asarray(m, dtype=float) for m in (sys.A, sys.B, sys.C, sys.D))
    nu, ny = B.shape[1] if B.size else D.shape[1], D.shape[0]
    us = channel_scales("input_scales", input_scales, nu, broadcast=True)
    ys = channel_scales("output_scales", output_scales, ny, broadcast=True)
    dt = sys.dt
    discrete = dt not in (0, None) and dt is not True
    if dt is True:
        raise OptionError("the model's sample time is unspecified (dt=True); give it a numeric dt")
    T = float(time_scale)
    if discrete:
        As, Bs, dts = A, B * us[None, :], float(dt) / T
    else:
        As, Bs, dts = T * A, T * B * us[None, :], 0
    Cs = C / ys[:, None]
    Ds = D * us[None, :] / ys[:, None]
    return statespace(
        As,
        Bs,
        Cs,
        Ds,
        dts,
        input_names=list(input_names) if input_names is not None else [f"{n}*" for n in sys.input_labels],
        output_names=list(output_names) if output_names is not None else [f"{n}*" for n in sys.output_labels],
        state_names=list(sys.state_labels),
        name=f"{sys.name}*",
    )


def d2c(sys: control.StateSpace) -> control.StateSpace:
    """The continuous model whose zero-order-hold sampling at ``sys.dt`` is ``sys``.

    ``[[A_c, B_c], [0, 0]] = logm([[A_d, B_d], [0, I]]) / dt`` (the inverse of the ZOH
    discretisation ``expm([[A_c, B_c], [0, 0]] dt)``, the block form of Van Loan, "Computing
    integrals involving the matrix exponential", IEEE TAC 23(3), 1978), ``C_c = C_d``,
    ``D_c = D_d``. Exact for
    inputs that are held between samples (a PRBS, a ZOH-driven actuator).

    Raises
    ------
    OptionError
        ``sys`` is continuous, or ``A_d`` has an eigenvalue on the closed negative real axis (no
        real continuous equivalent; sample faster).
    """
    if not isinstance(sys, control.StateSpace):
        raise OptionError(f"sys must be a control.StateSpace, got {type(sys).__name__}")
    dt = sys.dt
    if dt in (0, None) or dt is True:
        raise OptionError("d2c needs a discrete model with a numeric sample time")
    A, B, C, D = (np.asarray(m, dtype=float) for m in (sys.A, sys.B, sys.C, sys.D))
    n, m = B.shape
    if n:
        ev = np.linalg.eigvals(A)
        bad = ev[(np.abs(ev.imag) <= 1e-12 * np.maximum(1.0, np.abs(ev))) & (ev.real <= 0)]
        if bad.size:
            raise OptionError(
                f"A has the eigenvalue {bad[0].real:.3g} on the negative real axis: no continuous ZOH equivalent "
                "exists; sample faster or identify with a lower order"
            )
    M = np.zeros((n + m, n + m))
    M[:n, :n] = A
    M[:n, n:] = B
    M[n:, n:] = np.eye(m)
    L = scipy.linalg.logm(M) / float(dt)
    L = np.real_if_close(L, tol=1e6)
    if np.iscomplexobj(L):
        raise OptionError("the matrix logarithm of the discrete model is complex; sample faster")
    return statespace(
        L[:n, :n],
        L[:n, n:],
        C,
        D,
        0,
        input_names=list(sys.input_labels),
        output_names=list(sys.output_labels),
        state_names=list(sys.state_labels),
        name=sys.name,
    )


def frequency_response(sys: control.StateSpace, w: ArrayLike) -> NDArray[np.complex128]:
    """``G(j w)`` (continuous) or ``G(e^{j w dt})`` (discrete) at angular frequencies ``w`` [rad/s].

    Returns
    -------
    ndarray, shape (len(w), ny, nu), complex
    """
    if not isinstance(sys, control.StateSpace):
        raise OptionError(f"sys must be a control.StateSpace, got {type(sys).__name__}")
    w = np.asarray(w, dtype=float).ravel()
    if not np.all(np.isfinite(w) & (w >= 0)):
        raise OptionError("frequencies must be finite and >= 0 (rad/s)")
    A, B, C, D = (np.asarray(m, dtype=float) for m in (sys.A, sys.B, sys.C, sys.D))
    dt = sys.dt
    discrete = dt not in (0, None) and dt is not True
    if discrete and np.any(w > math.pi / float(dt) * (1 + 1e-12)):
        raise OptionError(
            f"frequencies above the Nyquist frequency {math.pi / float(dt):.6g} rad/s of a discrete model"
        )
    s = np.exp(1j * w * float(dt)) if discrete else 1j * w
    n = A.shape[0]
    out = np.empty((w.size, D.shape[0], D.shape[1]), dtype=complex)
    if n == 0:
        out[:] = D
        return out
    # one Hessenberg reduction (Laub, IEEE TAC 26(2), 1981), then a shifted solve per frequency
    H, Q = scipy.linalg.hessenberg(A, calc_q=True)
    Bh = Q.T @ B
    Ch = C @ Q
    eye = np.eye(n)
    for k, sk in enumerate(s):
        out[k] = Ch @ np.linalg.solve(sk * eye - H, Bh) + D
    return out
