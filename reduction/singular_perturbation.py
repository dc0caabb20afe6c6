"""Singular perturbation of a linear model on its physical states, continuous and discrete time.

=================================  ==============================================================
:func:`residualize`                residualise fast states (or fast linear coordinates) by name
:func:`participation_factors`      modal participation factors ``p_ki = |l_ki r_ki|``
:func:`suggest_fast`               which states are fast, from the participation factors
:class:`TimeScale`                 the time-scale diagnostic attached to a residualisation
=================================  ==============================================================

With the state split ``x = [x_s; x_f]`` (slow states kept, fast ones removed), residualisation
puts the fast states on their quasi-steady-state manifold (Kokotovic, Khalil, O'Reilly [1]_,
ch. 2; PLANTS.md sec. 0):

* continuous time, ``dx_f/dt = 0``: ``x_f = -A22^-1 (A21 x_s + B2 u)``, hence
  ``A_r = A11 - A12 A22^-1 A21``, ``B_r = B1 - A12 A22^-1 B2``, ``C_r = C1 - C2 A22^-1 A21``,
  ``D_r = D - C2 A22^-1 B2``;
* discrete time, ``x_f[k+1] = x_f[k]``: ``x_f = (I - A22)^-1 (A21 x_s + B2 u)``, hence
  ``A_r = A11 + A12 (I - A22)^-1 A21``, ``B_r = B1 + A12 (I - A22)^-1 B2``,
  ``C_r = C1 + C2 (I - A22)^-1 A21``, ``D_r = D + C2 (I - A22)^-1 B2``.

Both keep the steady-state gain exactly (``G_r(0) = G(0)``, ``G_r(1) = G(1)``) and the kept
states keep their physical meaning and names.

The quasi-steady manifold ``x_f = K x_s + L u`` is exact only as ``epsilon -> 0``: the reduced poles
are ``O(epsilon)`` from the full model's slow poles (``manifold="quasi-steady"``, the classical
reduction). Two refinements keep the same states and the exact steady state:

* ``manifold="invariant"``: the exact slow manifold, the invariant subspace ``x_f = K x_s`` of the
  unforced model's ``ns`` slowest modes (``ns`` kept states), which solves the nonsymmetric
  Riccati equation

      ``R(K) = A21 + A22 K - K A11 - K A12 K = 0``      (Kokotovic [5]_; the same in discrete time).

  It is computed from an ordered real Schur form (the subspace as a graph over the kept states)
  and polished by a Newton step on ``R``. The reduced poles are then the full model's ``ns``
  slowest poles, ``eig(A11 + A12 K)``, to rounding; with a constant input the manifold is
  ``x_f = K x_s + L u``, ``(delta I - A22 + K A12) L = B2 - K B1``, which is invariant too, so the
  steady state stays exact. What is left out is only the boundary layer (the fast transient off
  the manifold). It needs a gap between the ``ns``-th and ``(ns+1)``-th slowest rates (no complex
  pair across the cut) and kept states that parametrise the slow modes; else :class:`SolverError`.
* ``manifold="corrected"``: one semi-implicit fixed-point step of the same equation from the
  quasi-steady manifold, ``[K1, L1] = (delta I - A22 + K0 A12)^-1 [A21 - K0 (A11 - delta I),
  B2 - K0 B1]``, with ``delta = 0`` (continuous) or ``1`` (discrete); the quasi-steady manifold
  is the same step from ``K = 0``. In continuous time it is the manifold of ``d^2 x_f / dt^2 = 0``
  under a constant input (the zero-derivative principle of Gear et al. [4]_, one order above
  ``dx_f/dt = 0``); its poles are ``O(epsilon^2)`` from the full model's.

Neither is better everywhere. On the vapour-compression SP6 split (``epsilon = 0.29``) the
quasi-steady reduction errs 13.9 % of the range on the evaporator pressure after a compressor
step, the corrected one 3.4 % and the invariant one 2.9 %; on the servo-cylinder's R2 frequency
response to 15 Hz the order reverses: 4.6 % quasi-steady, 4.4 % corrected, 17.9 % invariant
(``tests/reduction/test_plant_reductions.py``). The nonlinear :mod:`reduction.qss` has the
quasi-steady manifold only.

A fast *coordinate* may be a linear combination of states, such as the flow-mismatch velocity
``eta = v - c xv`` of a servo-cylinder (PLANTS.md sec. 1, R2): the change of coordinates
``z = T x`` stacks the kept physical states (slow coordinates, rows of the identity) over the fast
coordinates, the model ``(T A T^-1, T B, C T^-1, D)`` is residualised on its fast block, and since
the slow coordinates *are* physical states the reduced model's states keep their names.

References
----------
.. [1] P. Kokotovic, H. K. Khalil, J. O'Reilly, *Singular Perturbation Methods in Control:
   Analysis and Design*, SIAM, 1999, ch. 2 (sec. 2.1: the quasi-steady state; sec. 2.2: the
   time-scale separation of the eigenvalues, eq. 2.2.13).
.. [2] I. J. Perez-Arriaga, G. C. Verghese, F. C. Schweppe, "Selective modal analysis with
   applications to electric power systems, part I", IEEE Trans. PAS 101(9), 1982, pp. 3117-3125
   (participation factors, eq. 9).
.. [3] G. C. Verghese, I. J. Perez-Arriaga, F. C. Schweppe, "Selective modal analysis ... part II:
   the dynamic stability problem", IEEE Trans. PAS 101(9), 1982, pp. 3126-3134.
.. [4] C. W. Gear, T. J. Kaper, I. G. Kevrekidis, A. Zagaris, "Projecting to a slow manifold:
   singularly perturbed systems and legacy codes", SIAM J. Appl. Dyn. Syst. 4(3), 2005,
   pp. 711-732 (the zero-derivative principle).
.. [5] P. V. Kokotovic, "A Riccati equation for block-diagonalization of ill-conditioned
   systems", IEEE Trans. Automatic Control 20(6), 1975, pp. 812-814.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal, get_args

import control
import numpy as np
import scipy.linalg
from numpy.typing import NDArray

from reduction._common import (
    Reduction,
    check_names,
    check_statespace,
    is_discrete,
    mode_rates,
    readonly,
    rebuild,
    sample_time,
)
from sysid.errors import OptionError, SolverError
from sysid.models import balance

__all__ = [
    "Manifold",
    "TimeScale",
    "Participation",
    "FastSuggestion",
    "residualize",
    "participation_factors",
    "suggest_fast",
]

Array = NDArray[np.float64]
CArray = NDArray[np.complex128]

#: which manifold the fast coordinates are put on (module docstring)
Manifold = Literal["quasi-steady", "corrected", "invariant"]


# ---------------------------------------------------------------------------------------------
# time-scale diagnostic
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True, eq=False)
class TimeScale:
    """How well the slow and fast parts of a residualisation are separated.

    The *fast* (boundary-layer) modes are the eigenvalues of ``A22``, the fast block with the
    slow coordinates frozen (``dz_f/dt = A22 z_f``, or ``z_f[k+1] = A22 z_f[k]``); the *slow*
    modes are the poles of the reduced model ``A_r``. Each mode has a rate [rad/s]: ``|p|`` in
    continuous time, ``|ln z| / dt`` in discrete time (the modulus of the continuous pole it
    samples). Then

        ``epsilon = slow_rate / fast_rate``
        ``        = (fastest slow rate) / (slowest fast rate)``
        ``        = (slowest fast time constant) / (fastest slow time constant)``,

    the small parameter of singular perturbation theory ([1]_ sec. 2.2): ``epsilon << 1``
    justifies the reduction, the reduced model's errors are ``O(epsilon)``, and
    ``epsilon >= 1`` means a "fast" state is slower than a kept one (the split is invalid).

    Parameters
    ----------
    slow_poles : ndarray of complex, shape (nr,)
        Poles of the reduced model (s-plane, or z-plane for a discrete model).
    fast_poles : ndarray of complex, shape (nf,)
        Eigenvalues of ``A22`` (the boundary layer); on the invariant manifold those of the exact
        boundary layer ``A22 - K A12``, the full model's fast poles.
    full_poles : ndarray of complex, shape (nx,)
    slow_rate : float
        Fastest slow rate [rad/s] (0 when every slow pole is an integrator).
    fast_rate : float
        Slowest fast rate [rad/s].
    epsilon : float
        ``slow_rate / fast_rate``.
    pole_shift : float
        ``max_i min_j |p_r,i - p_j| / |p_j|`` over the reduced poles ``p_r`` and the full poles
        ``p``, in the s-plane (discrete poles through ``ln z / dt``): how far the reduced model
        moved the slow poles, relative to their size; ``O(epsilon)`` for a valid split.
    """

    slow_poles: CArray
    fast_poles: CArray
    full_poles: CArray
    slow_rate: float
    fast_rate: float
    epsilon: float
    pole_shift: float

    def summary(self) -> dict[str, Any]:
        """JSON-ready figures."""
        return {
            "epsilon": self.epsilon,
            "slow_rate": self.slow_rate,
            "fast_rate": self.fast_rate,
            "pole_shift": self.pole_shift,
            "slow_poles": [complex(p) for p in self.slow_poles],
            "fast_poles": [complex(p) for p in self.fast_poles],
        }


def _s_plane(p: CArray, dt: float) -> CArray:
    """Continuous-time equivalents of poles (``ln z / dt`` for a discrete model)."""
    if dt == 0.0:
        return p
    out = np.full(p.shape, complex(-math.inf, 0.0))  # z = 0: a deadbeat mode, infinitely fast
    nz = p != 0
    out[nz] = np.log(p[nz].astype(complex)) / dt
    return out


def _timescale(A: Array, Ar: Array, A22: Array, dt: float) -> TimeScale:
    full = np.linalg.eigvals(A)
    slow = np.linalg.eigvals(Ar) if Ar.size else np.zeros(0, dtype=complex)
    fast = np.linalg.eigvals(A22)
    slow_rate = float(np.max(mode_rates(slow, dt))) if slow.size else 0.0
    fast_rate = float(np.min(mode_rates(fast, dt)))
    # epsilon = fastest slow rate / slowest fast rate  [1, sec. 2.2, eq. 2.2.13]; deadbeat modes
    # (z = 0, rate inf) on both sides are equally fast
    if math.isinf(fast_rate):
        eps = 1.0 if math.isinf(slow_rate) else 0.0
    else:
        eps = slow_rate / fast_rate if fast_rate > 0 else math.inf
    ps, pf = _s_plane(slow, dt), _s_plane(full, dt)
    shift = 0.0
    for p in ps:
        with np.errstate(invalid="ignore"):
            d = np.abs(pf - p)
        d[np.isinf(pf) & np.isinf(p)] = 0.0  # a deadbeat mode kept as one
        d[np.isnan(d)] = math.inf
        j = int(np.argmin(d))
        scale = abs(pf[j])
        shift = max(shift, float(d[j] / scale) if scale > 0 else (0.0 if d[j] == 0 else math.inf))
    return TimeScale(
        slow_poles=readonly(slow, complex),
        fast_poles=readonly(fast, complex),
        full_poles=readonly(full, complex),
        slow_rate=slow_rate,
        fast_rate=fast_rate,
        epsilon=float(eps),
        pole_shift=shift,
    )


# ---------------------------------------------------------------------------------------------
# residualisation
# ---------------------------------------------------------------------------------------------
def _coordinate_rows(
    coordinates: Mapping[str, Mapping[str, float]] | None, states: tuple[str, ...]
) -> dict[str, Array]:
    if coordinates is None:
        return {}
    if not isinstance(coordinates, Mapping):
        raise OptionError(
            "coordinates must map a coordinate name to {state: coefficient}, e.g. {'eta': {'v': 1.0, 'xv': -8.99}}"
        )
    rows: dict[str, Array] = {}
    for name, combo in coordinates.items():
        if not isinstance(name, str) or not name:
            raise OptionError(f"coordinate name {name!r} must be a non-empty string")
        if name in states:
            raise OptionError(f"coordinate {name!r} has the name of a state; give it a name of its own")
        if not isinstance(combo, Mapping) or not combo:
            raise OptionError(f"coordinate {name!r} must map state names to coefficients, got {combo!r}")
        row = np.zeros(len(states))
        for st, c in combo.items():
            if st not in states:
                raise OptionError(f"coordinate {name!r}: unknown state {st!r}; the model's states are {list(states)}")
            try:
                cf = float(c)
            except (TypeError, ValueError):
                raise OptionError(f"coordinate {name!r}: coefficient of {st!r} must be a number, got {c!r}") from None
            if not math.isfinite(cf):
                raise OptionError(f"coordinate {name!r}: coefficient of {st!r} is {cf}; it must be finite")
            row[states.index(st)] = cf
        if not np.any(row):
            raise OptionError(f"coordinate {name!r} has only zero coefficients")
        rows[name] = row
    return rows


def _balanced_solve(M: Array, R: Array, what: str, max_cond: float) -> tuple[Array, float]:
    """Solve ``M X = R`` after diagonal balancing of ``M``; refuse a badly conditioned ``M``.

    Residualisation does not depend on how the fast states are scaled (``z_f -> S z_f`` turns
    ``A22`` into ``S A22 S^-1``), so the condition number that matters is that of the diagonally
    balanced matrix (Parlett-Reinsch scaling), not the raw one, which physical units
    (pressures in Pa beside spool positions in m) can inflate by many orders of magnitude.
    """
    Mb, s = balance(M)  # diag(1/s) M diag(s)
    with np.errstate(all="ignore"):
        cond = float(np.linalg.cond(Mb))
    if not math.isfinite(cond) or cond > max_cond:
        shown = "inf" if not math.isfinite(cond) else f"{cond:.3g}"
        raise OptionError(
            f"{what} is singular or badly conditioned (condition number {shown} > {max_cond:.3g}): "
            "the fast set "
            "holds an integrator or a slow mode; choose other fast states (see reduction.suggest_fast)"
        )
    # M X = R  <=>  Mb (diag(1/s) X) = diag(1/s) R
    Y = np.linalg.solve(Mb, R / s[:, None])
    return s[:, None] * Y, cond


def _manifold_step(
    KA: Array, Az: Array, Bz: Array, ns: int, delta: float, what: str, max_cond: float
) -> tuple[Array, float]:
    """One fixed-point step of the slow manifold ``z_f = KA x_s + KB u`` (module docstring):

        ``[KA+, KB+] = (delta I - A22 + KA A12)^-1 [A21 - KA (A11 - delta I), B2 - KA B1]``,

    the quasi-steady manifold from ``KA = 0``; a fixed point solves ``R(KA) = 0``. Returns
    ``[KA+, KB+]``, shape (nf, ns + nu), and the balanced condition number of the matrix inverted.
    """
    A11, A12, A21, A22 = Az[:ns, :ns], Az[:ns, ns:], Az[ns:, :ns], Az[ns:, ns:]
    B1, B2 = Bz[:ns], Bz[ns:]
    M = delta * np.eye(A22.shape[0]) - A22 + KA @ A12
    R = np.hstack([A21 - KA @ (A11 - delta * np.eye(ns)), B2 - KA @ B1])
    return _balanced_solve(M, R, what, max_cond)


def _invariant_manifold(Az: Array, ns: int, dt: float, slow: list[str], max_cond: float) -> Array:
    """The invariant subspace ``z_f = K x_s`` of the ``ns`` slowest modes of ``Az``: ``R(K) = 0``.

    Computed from an ordered real Schur form ``Az = Q T Q^T`` whose leading ``ns`` columns span the
    slowest modes (rates below the geometric mean of the ``ns``-th and ``(ns+1)``-th slowest):
    ``K = Q21 Q11^-1`` (the subspace as a graph over the kept coordinates), then one Newton step
    on ``R(K)``, ``(A22 - K A12) dK - dK (A11 + A12 K) = -R(K)``, to polish it (Kokotovic [5]_).
    All in diagonally balanced coordinates, so that physical units do not decide the condition
    numbers. :class:`SolverError` when the ``ns``-th and ``(ns+1)``-th slowest rates are equal (a
    tie or a complex pair across the cut: no ``ns``-dimensional slow subspace) or when the kept
    states do not parametrise the subspace (``cond(Q11) > max_cond``: the fast set holds a slow
    mode, or a kept state none).
    """
    Ab, sc = balance(Az)  # diag(1/sc) Az diag(sc)
    with np.errstate(divide="ignore", invalid="ignore"):
        rates = np.sort(mode_rates(np.linalg.eigvals(Ab), dt))
    r_in, r_out = float(rates[ns - 1]), float(rates[ns])

    def no_gap() -> SolverError:
        modes = f"{ns} slowest modes are" if ns > 1 else "slowest mode is"
        keep = f"{ns - 1} or {ns + 1}" if ns > 1 else "2"
        return SolverError(
            f"the full model's {modes} not separated from the next (both rates {r_in:.4g} rad/s: a complex pair "
            f"or a tie across the cut), so it has no {ns}-state slow invariant manifold; use the quasi-steady or "
            f"corrected manifold, or keep {keep} states"
        )

    if not r_out > r_in * (1.0 + 1e-9):
        raise no_gap()
    thr = math.sqrt(r_in * r_out) if r_in > 0.0 else 0.5 * r_out

    def slow_mode(re: float, im: float) -> bool:
        with np.errstate(divide="ignore"):
            return bool(mode_rates(np.array([complex(re, im)]), dt)[0] < thr)

    _, Q, sdim = scipy.linalg.schur(Ab, output="real", sort=slow_mode)
    if sdim != ns:  # the Schur form's eigenvalues fell otherwise than eigvals' (a gap at rounding level)
        raise no_gap()
    Q11, Q21 = Q[:ns, :ns], Q[ns:, :ns]
    with np.errstate(all="ignore"):
        cond = float(np.linalg.cond(Q11))
    if not math.isfinite(cond) or cond > max_cond:
        raise SolverError(
            f"the kept states {slow} do not parametrise the full model's {ns} slowest modes (condition number "
            f"{cond:.3g} > {max_cond:.3g}): the fast set holds one of those modes; use the quasi-steady or "
            "corrected manifold, or other fast states"
        )
    K = np.linalg.solve(Q11.T, Q21.T).T
    A11, A12, A21, A22 = Ab[:ns, :ns], Ab[:ns, ns:], Ab[ns:, :ns], Ab[ns:, ns:]

    def residual(K: Array) -> Array:
        return A21 + A22 @ K - K @ A11 - K @ A12 @ K

    R = residual(K)
    with np.errstate(all="ignore"):
        Kn = K + scipy.linalg.solve_sylvester(A22 - K @ A12, -(A11 + A12 @ K), -R)
    if np.all(np.isfinite(Kn)) and np.linalg.norm(residual(Kn), 1) < np.linalg.norm(R, 1):
        K = Kn  # the polish is kept only where it improves (a weak gap makes the Sylvester step ill-conditioned)
    ss, sf = sc[:ns], sc[ns:]
    return K * (sf[:, None] / ss[None, :])


def residualize(
    sys: control.StateSpace,
    fast: Sequence[str],
    *,
    coordinates: Mapping[str, Mapping[str, float]] | None = None,
    slow: Sequence[str] | None = None,
    max_cond: float = 1e10,
    manifold: Manifold = "quasi-steady",
) -> Reduction:
    """Residualise fast states (or fast linear coordinates) of a linear model, keeping names.

    Parameters
    ----------
    sys : control.StateSpace
        Full model with named states, continuous (``dt = 0``) or discrete (``dt > 0``).
    fast : sequence of str
        The fast coordinates: state names, or names defined in ``coordinates``.
    coordinates : mapping of str to mapping of str to float, optional
        Fast coordinates that are linear combinations of states,
        ``{"eta": {"v": 1.0, "xv": -c}}`` for ``eta = v - c xv`` [units of the first state].
        Each stands in for the first state of its mapping (``eta`` replaces ``v``) unless
        ``slow`` says which states are kept.
    slow : sequence of str, optional
        The kept (slow) states. Default: every state that is neither listed in ``fast`` nor
        replaced by a coordinate. Needed only when that default is not what is meant.
    max_cond : float
        Largest condition number accepted for ``A22`` (continuous) or ``I - A22`` (discrete),
        after diagonal balancing; above it the fast set holds a slow or integrating mode and
        :class:`OptionError` is raised. ``1e10`` leaves about six significant digits. The same
        bound applies to the slow subspace's basis on the kept states (``"invariant"``).
    manifold : {"quasi-steady", "corrected", "invariant"}
        Where the fast coordinates are put (module docstring): the classical quasi-steady
        manifold (``dx_f/dt = 0``), its first-order correction, or the exact invariant slow
        manifold, whose reduced poles are the full model's slow poles. All three keep the kept
        states' names and the exact steady state.

    Returns
    -------
    Reduction
        ``method="spa"``: the reduced model with the slow states' names (in the model's order),
        inputs, outputs and ``dt``; ``kept`` the slow states, ``removed`` the fast coordinates;
        ``lift``/``lift_u`` give the full state on the quasi-steady-state manifold; ``cond`` the
        condition number above; ``timescale`` the :class:`TimeScale` diagnostic. ``hsv`` is empty
        and ``error_bound`` None (no a-priori bound).

    Raises
    ------
    OptionError
        An unknown state or coordinate, a fast set that is empty or holds every state, fast
        coordinates that do not complete a coordinate system with the slow states, a singular
        or badly conditioned ``A22`` / ``I - A22``, or an unknown ``manifold``.
    SolverError
        ``manifold="invariant"`` when the full model has no slow invariant subspace of the kept
        dimension (a complex pair or a tie across the cut) or the kept states do not parametrise
        it (the fast set holds one of the slow modes).

    Examples
    --------
    The velocity-source reduction of a servo-cylinder (PLANTS.md sec. 1, R2): the flapper, the
    oil column and the flow mismatch ``eta = v - Kv xv - ...`` are fast.

    >>> from plants import get_plant
    >>> from reduction import plant_splits
    >>> servo = get_plant("servo_cylinder")
    >>> r2 = plant_splits(servo)["R2"]
    >>> r2.fast, sorted(r2.coordinates["eta"])
    (('xf', 'vf', 'eta', 'pL'), ['pL', 'v', 'xv'])
    >>> red = residualize(servo.linearize(), r2.fast, coordinates=r2.coordinates)
    >>> red.kept
    ('x', 'xv')
    """
    sys = check_statespace(sys)
    states = tuple(sys.state_labels)
    n = len(states)
    rows = _coordinate_rows(coordinates, states)
    fast_t = check_names(fast, "fast", states + tuple(rows))
    if not fast_t:
        raise OptionError(f"the fast set is empty; name at least one of the states {list(states)}")
    unused = [c for c in rows if c not in fast_t]
    if unused:
        raise OptionError(f"coordinate(s) {unused} are defined but not listed in fast; add them or drop them")
    nf = len(fast_t)
    if nf >= n:
        raise OptionError(
            f"the fast set {list(fast_t)} has {nf} coordinates for a model of {n} states; keep at least one slow state"
        )
    if not (isinstance(max_cond, int | float) and max_cond > 1):
        raise OptionError(f"max_cond={max_cond!r} must be a number > 1")
    max_cond = float(max_cond)
    if manifold not in get_args(Manifold):
        raise OptionError(f"unknown manifold {manifold!r}; use one of {', '.join(get_args(Manifold))}")
    if slow is None:
        replaced: list[str] = []
        for c in fast_t:
            if c in rows:
                first = next(st for st, v in coordinates[c].items() if float(v) != 0.0)  # type: ignore[index]
                if first in fast_t or first in replaced:
                    raise OptionError(
                        f"coordinate {c!r} stands in for {first!r}, which is already fast; "
                        "pass slow=[...] to say "
                        "which states are kept"
                    )
                replaced.append(first)
        slow_t = tuple(s for s in states if s not in fast_t and s not in replaced)
    else:
        slow_t = check_names(slow, "slow", states)
        both = [s for s in slow_t if s in fast_t]
        if both:
            raise OptionError(f"state(s) {both} are listed both as slow and as fast")
        slow_t = tuple(s for s in states if s in slow_t)  # the model's order
    ns = len(slow_t)
    if ns != n - nf:
        raise OptionError(
            f"{ns} slow states {list(slow_t)} and {nf} fast coordinates do not make the model's {n} states; "
            f"list {n - nf} slow states"
        )
    # z = T x with z = [x_s; z_f]: slow coordinates are rows of the identity (physical states)
    T = np.zeros((n, n))
    for i, s in enumerate(slow_t):
        T[i, states.index(s)] = 1.0
    for i, c in enumerate(fast_t):
        if c in rows:
            T[ns + i] = rows[c]
        else:
            T[ns + i, states.index(c)] = 1.0
    with np.errstate(all="ignore"):
        condT = float(np.linalg.cond(T))
    if not math.isfinite(condT) or condT > 1e12:
        raise OptionError(
            f"the fast coordinates {list(fast_t)} with the slow states {list(slow_t)} are not a change of "
            f"coordinates (condition number {condT:.3g}); each fast coordinate must involve a state "
            "that is not kept"
        )
    A, B, C, D = (np.asarray(m, dtype=float) for m in (sys.A, sys.B, sys.C, sys.D))
    Tinv = np.linalg.solve(T, np.eye(n))
    Az, Bz, Cz = T @ A @ Tinv, T @ B, C @ Tinv
    A11, A12, A22 = Az[:ns, :ns], Az[:ns, ns:], Az[ns:, ns:]
    B1, C1, C2 = Bz[:ns], Cz[:, :ns], Cz[:, ns:]
    discrete = is_discrete(sys)
    delta = 1.0 if discrete else 0.0
    # quasi-steady state z_f = M^-1 (A21 x_s + B2 u) with M = -A22 (dz_f/dt = 0) or
    # M = I - A22 (z_f[k+1] = z_f[k])  [1, sec. 2.1]; PLANTS.md sec. 0: the step from KA = 0
    what = "I - A22 (discrete time)" if discrete else "A22"
    K, cond = _manifold_step(np.zeros((nf, ns)), Az, Bz, ns, delta, f"{what} of the fast set {list(fast_t)}", max_cond)
    step_what = "I - A22 + K A12" if discrete else "-A22 + K A12"
    if manifold == "corrected":
        K, _ = _manifold_step(K[:, :ns], Az, Bz, ns, delta, f"{step_what} (corrected manifold)", max_cond)
    elif manifold == "invariant":
        KA_inv = _invariant_manifold(Az, ns, sample_time(sys), list(slow_t), max_cond)
        # a fixed point: the step returns KA_inv and the input part of the invariant manifold
        K, _ = _manifold_step(KA_inv, Az, Bz, ns, delta, f"{step_what} (invariant manifold)", max_cond)
    KA, KB = K[:, :ns], K[:, ns:]
    # z_f = KA x_s + KB u; quasi-steady: KA = -A22^-1 A21, KB = -A22^-1 B2 (continuous) or
    # (I - A22)^-1 A21, (I - A22)^-1 B2 (discrete)
    Ar = A11 + A12 @ KA
    Br = B1 + A12 @ KB
    Cr = C1 + C2 @ KA
    Dr = D + C2 @ KB
    # the full state on the manifold: x = T^-1 [x_s; KA x_s + KB u]
    lift = Tinv @ np.vstack([np.eye(ns), KA])
    lift_u = Tinv @ np.vstack([np.zeros((ns, B.shape[1])), KB])
    return Reduction(
        sys=rebuild(sys, Ar, Br, Cr, Dr, slow_t, suffix=f"spa{ns}"),
        method="spa",
        kept=slow_t,
        removed=fast_t,
        hsv=readonly(np.zeros(0)),
        error_bound=None,
        full_state_names=states,
        lift=readonly(lift),
        lift_u=readonly(lift_u),
        restrict=readonly(T[:ns]),
        n_unstable=0,
        cond=cond,
        # the boundary layer: A22 with the slow coordinates frozen; on the invariant manifold the
        # exact one, A22 - K A12, whose poles are the full model's fast poles
        timescale=_timescale(A, Ar, A22 - KA @ A12 if manifold == "invariant" else A22, sample_time(sys)),
        manifold=manifold,
    )


# ---------------------------------------------------------------------------------------------
# participation factors
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True, eq=False)
class Participation:
    """Modal participation factors, modes ordered from slowest to fastest.

    Parameters
    ----------
    poles : ndarray of complex, shape (nx,)
        Eigenvalues of ``A`` (s- or z-plane), by increasing rate.
    rates : ndarray, shape (nx,)
        Their rates [rad/s] (``|p|``, or ``|ln z| / dt``).
    factors : ndarray, shape (nx, nx)
        ``factors[k, i] = |l_ki r_ki| / |l_i r_i|`` [2]_, normalised so that each column (mode)
        sums to 1: the share of state ``k`` in mode ``i``. Independent of the units (diagonal
        scaling) of the states.
    state_names : tuple of str
    """

    poles: CArray
    rates: Array
    factors: Array
    state_names: tuple[str, ...]


def participation_factors(sys: control.StateSpace) -> Participation:
    """Participation factors ``p_ki = |l_ki r_ki|`` of every state ``k`` in every mode ``i``.

    ``r_i`` and ``l_i`` are the right and left eigenvectors of ``A`` (``A r_i = lambda_i r_i``,
    ``l_i A = lambda_i l_i``), normalised ``l_i r_i = 1`` (Perez-Arriaga, Verghese, Schweppe
    [2]_, eq. 9; magnitudes for complex modes). Raises :class:`SolverError` when ``A`` is
    defective (an eigenvalue whose left and right eigenvectors are orthogonal to working
    precision), where participation factors are not defined.
    """
    sys = check_statespace(sys)
    A = np.asarray(sys.A, dtype=float)
    # p_ki does not change under diagonal scaling of the states (l_ki r_ki is invariant), but the
    # conditioning of the eigenvectors does: work on the diagonally balanced A
    A, _ = balance(A)
    lam, vl, vr = scipy.linalg.eig(A, left=True, right=True)
    # scipy: vl[:, i]^H A = lam_i vl[:, i]^H, so the left eigenvector (row) is l_i = vl[:, i]^H
    L = vl.conj().T
    lr = np.einsum("ik,ki->i", L, vr)  # l_i r_i
    # reciprocal condition number of each eigenvalue, |l_i r_i| / (||l_i|| ||r_i||) (Wilkinson)
    s = np.abs(lr) / (np.linalg.norm(L, axis=1) * np.linalg.norm(vr, axis=0))
    # an exact Jordan block computes as two eigenvalues sqrt(eps) apart with s ~ sqrt(eps) ~ 1e-8;
    # refusing s < 1e-6 keeps participation factors to at least ~10 significant digits otherwise
    if np.any(s < 1e-6):
        i = int(np.argmin(s))
        raise SolverError(
            f"A is defective at the eigenvalue {lam[i]:.6g} (eigenvalue condition {1 / s[i]:.3g}); "
            "participation "
            "factors need a diagonalisable A (perturb repeated modes or group them by hand)"
        )
    P = np.abs(L.T * vr) / np.abs(lr)[None, :]  # P[k, i] = |l_ik r_ki| / |l_i r_i|
    P = P / P.sum(axis=0, keepdims=True)
    rates = mode_rates(lam, sample_time(sys))
    order = np.lexsort((lam.imag, lam.real, rates))  # by rate; ties broken deterministically
    return Participation(
        poles=readonly(lam[order], complex),
        rates=readonly(rates[order]),
        factors=readonly(P[:, order]),
        state_names=tuple(sys.state_labels),
    )


@dataclass(frozen=True, slots=True, eq=False)
class FastSuggestion:
    """States suggested as fast by their participation in the fastest modes.

    Parameters
    ----------
    fast, slow : tuple of str
        Suggested fast and slow states (in the model's order).
    fast_share : ndarray, shape (nx,)
        For each state, the share of its participation that lies in the fast modes,
        ``sum_{i fast} p_ki / sum_i p_ki`` (1: purely fast; 0: purely slow).
    n_fast_modes : int
        How many of the fastest modes were taken as fast.
    gap : float
        Rate ratio across the split, ``(slowest fast rate) / (fastest slow rate)``; ``1/gap`` is
        the modal estimate of epsilon.
    participation : Participation
    """

    fast: tuple[str, ...]
    slow: tuple[str, ...]
    fast_share: Array
    n_fast_modes: int
    gap: float
    participation: Participation


def suggest_fast(sys: control.StateSpace, n_fast: int | None = None) -> FastSuggestion:
    """Suggest which states to residualise, from modal participation factors.

    The modes are sorted by rate. The ``n_fast`` fastest ones are the fast modes (by default:
    the split at the largest ratio between consecutive rates, never inside a complex pair and
    never right above an integrator-like mode, one slower than 1e-3 of the fastest). Each
    state's *fast share* is the fraction of its participation in those modes [3]_; the
    ``n_fast`` states with the largest share are suggested.

    Parameters
    ----------
    sys : control.StateSpace
    n_fast : int, optional
        Number of fast states, ``1 <= n_fast < nx``.
    """
    part = participation_factors(sys)
    n = len(part.state_names)
    if n < 2:
        raise OptionError("a model with one state has nothing to split into fast and slow")
    rates = np.asarray(part.rates)
    poles = np.asarray(part.poles)

    def splits_pair(i: int) -> bool:  # modes i-1 and i are the two halves of a complex pair
        return bool(poles[i].imag != 0.0 and np.isclose(poles[i], np.conj(poles[i - 1]), rtol=1e-9, atol=0.0))

    if n_fast is None:
        best, n_fast = 1.0, 0
        # integrator-like modes (slower than 1e-3 of the fastest: a servo's position, 0.0038 rad/s
        # beside 5060 rad/s) always stay slow, and the split is not placed right above them: the
        # gap they open would suggest reducing the model to its integrators alone
        floor = 1e-3 * float(np.max(rates[np.isfinite(rates)], initial=0.0))
        for i in range(1, n):
            if rates[i - 1] <= floor or splits_pair(i):
                continue  # a complex pair is never split
            if rates[i] / rates[i - 1] > best:
                best, n_fast = float(rates[i] / rates[i - 1]), n - i
        if n_fast == 0:
            raise OptionError("the model's modes show no time-scale gap; pass n_fast")
    elif isinstance(n_fast, bool) or not isinstance(n_fast, int | np.integer) or not (1 <= n_fast < n):
        raise OptionError(f"n_fast={n_fast!r} must be an integer in 1..{n - 1}")
    elif splits_pair(n - int(n_fast)):
        # the nearest kept-state counts that keep every pair together (the CLI's --order is the kept count)
        keep = [n - k for k in (int(n_fast) - 1, int(n_fast) + 1) if 1 <= k < n and not splits_pair(n - k)]
        fix = f"keep {' or '.join(map(str, keep))} states instead" if keep else (
            "no order next to it keeps the pair together; use balanced truncation (method 'bt')"
        )
        raise OptionError(
            f"keeping {n - n_fast} of {n} states (n_fast={n_fast}) splits the complex pair "
            f"{poles[n - n_fast]:.6g}; {fix}"
        )
    n_fast = int(n_fast)
    split = n - n_fast
    Pf = np.asarray(part.factors)
    share = Pf[:, split:].sum(axis=1) / Pf.sum(axis=1)
    pick = np.argsort(-share, kind="stable")[:n_fast]
    names = part.state_names
    fast_set = {names[i] for i in pick}
    gap = float(rates[split] / rates[split - 1]) if rates[split - 1] > 0 else math.inf
    return FastSuggestion(
        fast=tuple(s for s in names if s in fast_set),
        slow=tuple(s for s in names if s not in fast_set),
        fast_share=readonly(share),
        n_fast_modes=n_fast,
        gap=gap,
        participation=part,
    )
