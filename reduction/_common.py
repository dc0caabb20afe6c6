"""Pieces shared by the reduction modules: input checks, time bases, mode rates, the result type.

Private: the public names are re-exported by :mod:`reduction`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Literal

import control
import numpy as np
from numpy.typing import ArrayLike, NDArray

from plants.pi_groups import nondimensionalize
from sysid._frozen import frozen_statespace, lock_fields, readonly
from sysid.errors import DataError, DimensionError, OptionError
from sysid.models import statespace

if TYPE_CHECKING:  # pragma: no cover
    from reduction.singular_perturbation import TimeScale

__all__ = [
    "Reduction",
    "STABILITY_TOL",
    "EIGENVALUE_ROUNDING",
    "check_statespace",
    "check_names",
    "is_discrete",
    "sample_time",
    "mode_rates",
    "stable_mask",
    "readonly",
    "rebuild",
]

Array = NDArray[np.float64]

#: a pole counts as stable when |p| < 1 - STABILITY_TOL (discrete) or, in continuous time, when
#: Re(p) < -max(STABILITY_TOL max(1, |Im p|), EIGENVALUE_ROUNDING rho): MATLAB's stabsep boundary
#: (Offset = STABILITY_TOL, pole by pole), not closer to the axis than the rounding error of a
#: computed eigenvalue, about eps ||A|| for a balanced A (rho, the spectral radius, stands in for
#: ||A||). An integrator of a model with rho = 1e7 computes as +/- 3e-10; the floor is 2e-6 there,
#: while a -0.005 1/s mode beside it stays stable (a bound relative to rho alone put it at -0.01).
STABILITY_TOL = 1e-9
#: the floor's multiple of eps rho (1000 eps: eigenvalue errors up to 1000 times the ideal one)
EIGENVALUE_ROUNDING = 1e3 * float(np.finfo(float).eps)


#: the largest matrix entry accepted: squares (Gramians, Hamiltonian pencils) stay finite
_MAX_ENTRY = 1e150


def check_statespace(sys: Any, what: str = "sys", *, static: bool = False) -> control.StateSpace:
    """Validate a state-space model given to a public function.

    Raises :class:`DimensionError` when it is not a :class:`control.StateSpace`, :class:`DataError`
    when a matrix holds NaN or inf, and :class:`OptionError` when it has no states (unless
    ``static``: a reduced model may be a static gain).
    """
    if not isinstance(sys, control.StateSpace):
        raise DimensionError(
            f"{what} must be a control.StateSpace, got {type(sys).__name__}; "
            "build one with sysid.models.statespace(A, B, C, D, dt, ...)"
        )
    for name in ("A", "B", "C", "D"):
        m = np.asarray(getattr(sys, name), dtype=float)
        if not np.all(np.isfinite(m)):
            raise DataError(f"{what}.{name} holds NaN or inf entries; the model must be finite")
        if m.size and float(np.max(np.abs(m))) > _MAX_ENTRY:
            raise DataError(
                f"{what}.{name} has an entry of {float(np.max(np.abs(m))):.3g}, whose square (the Gramians, "
                f"the H-infinity norm) overflows; give the model in units that keep its entries below {_MAX_ENTRY:g}"
            )
    if sys.nstates == 0 and not static:
        raise OptionError(f"{what} is a static gain (no states); there is nothing to reduce")
    return sys


def is_discrete(sys: control.StateSpace) -> bool:
    """True for a discrete-time model (``dt > 0`` or ``dt is True``)."""
    dt = sys.dt
    return dt is True or (dt is not None and dt is not False and float(dt) > 0)


def sample_time(sys: control.StateSpace) -> float:
    """Sample time [s]: 0 for continuous time, 1 for a discrete model with unspecified ``dt=True``."""
    if not is_discrete(sys):
        return 0.0
    return 1.0 if sys.dt is True else float(sys.dt)


def mode_rates(poles: NDArray[np.complex128], dt: float) -> Array:
    """Rate of each mode [rad/s]: ``|p|`` in continuous time, ``|ln z| / dt`` in discrete time.

    The discrete rate is the modulus of the continuous-time pole that ``z = exp(p dt)`` samples
    (principal branch), so the two are comparable. ``z = 0`` (a deadbeat mode) has rate ``inf``.
    """
    p = np.asarray(poles, dtype=complex)
    if dt == 0.0:
        return np.abs(p)
    out = np.full(p.shape, np.inf)
    nz = p != 0
    out[nz] = np.abs(np.log(p[nz])) / dt
    return out


def stable_mask(poles: ArrayLike, discrete: bool, rho: float | None = None) -> NDArray[np.bool_]:
    """Which poles are asymptotically stable, with the margin :data:`STABILITY_TOL` (its comment).

    ``rho``: the model's spectral radius, for poles given one at a time (default: theirs).
    """
    p = np.atleast_1d(np.asarray(poles, dtype=complex))
    if discrete:
        return np.abs(p) < 1.0 - STABILITY_TOL
    if rho is None:
        rho = float(np.max(np.abs(p))) if p.size else 0.0
    return p.real < -np.maximum(STABILITY_TOL * np.maximum(1.0, np.abs(p.imag)), EIGENVALUE_ROUNDING * rho)


def check_names(names: Any, what: str, universe: Sequence[str]) -> tuple[str, ...]:
    """A sequence of distinct names, each from ``universe``; a bare string is refused."""
    if isinstance(names, str) or not isinstance(names, Sequence):
        raise OptionError(f"{what} must be a list of state names such as ['xf', 'vf'], got {names!r}")
    out = tuple(names)
    for n in out:
        if not isinstance(n, str):
            raise OptionError(f"{what} must hold state names (strings), got {n!r}")
    dup = sorted({n for n in out if out.count(n) > 1})
    if dup:
        raise OptionError(f"{what} names {dup} more than once; list each state once")
    unknown = [n for n in out if n not in universe]
    if unknown:
        raise OptionError(f"{what}: unknown state(s) {unknown}; the model's states are {list(universe)}")
    return out


def rebuild(
    like: control.StateSpace,
    A: Array,
    B: Array,
    C: Array,
    D: Array,
    state_names: Sequence[str],
    *,
    suffix: str,
) -> control.StateSpace:
    """A StateSpace with ``like``'s ``dt``, input and output names, and the given state names."""
    return statespace(
        A,
        B,
        C,
        D,
        like.dt,
        input_names=like.input_labels,
        output_names=like.output_labels,
        state_names=list(state_names),
        name=f"{like.name}_{suffix}",
    )


def weighted(sys: control.StateSpace, us: Array, ys: Array) -> control.StateSpace:
    """``diag(1/ys) G diag(us)``, the model per typical variation of each channel, with its own
    names, states and ``dt`` (:func:`plants.pi_groups.nondimensionalize` at time scale 1);
    ``weighted(sys, 1/us, 1/ys)`` undoes it."""
    return nondimensionalize(sys, 1.0, input_scales=us, output_scales=ys, input_names=sys.input_labels,
                             output_names=sys.output_labels)  # fmt: skip


@dataclass(frozen=True, slots=True, eq=False)
class Reduction:
    """A reduced-order model and how it was obtained.

    Parameters
    ----------
    sys : control.StateSpace
        The reduced model, ``nr`` states; same inputs, outputs (names) and ``dt`` as the full model.
    method : {"spa", "bt", "bt-dc"}
        ``"spa"``: singular perturbation (residualisation) of chosen physical states or coordinates;
        ``"bt"``: square-root balanced truncation; ``"bt-dc"``: balanced residualisation
        (DC-matching singular perturbation approximation of the balanced realisation).
    kept : tuple of str, length nr
        The reduced model's state names: physical names (``"spa"``) or ``"bt1".."btk"`` for the
        kept balanced states and ``"btu1"..`` for kept unstable modes (``"bt"``, ``"bt-dc"``).
    removed : tuple of str
        What was eliminated: the fast states/coordinates (``"spa"``) or the names the removed
        balanced states would have had (``"bt{k+1}"..``).
    hsv : ndarray, shape (ns,)
        Hankel singular values of the (stable part of the) full model, descending; empty for
        ``"spa"``.
    error_bound : float or None
        A-priori bound ``2 * sum(removed hsv)`` on ``||G - Gr||_inf`` (``"bt"``, ``"bt-dc"``);
        None for ``"spa"``, which has no a-priori bound.
    full_state_names : tuple of str, length nx
        State names of the full model (the rows of ``lift``).
    lift : ndarray, shape (nx, nr)
    lift_u : ndarray, shape (nx, nu)
        Full state recovered from the reduced one: ``x ~= lift @ xr + lift_u @ (u - u0)``
        (exact on the quasi-steady-state manifold for ``"spa"``, ``"bt-dc"``; ``lift_u = 0``
        for ``"bt"``).
    restrict : ndarray, shape (nr, nx)
        Reduced state of a full state: ``xr = restrict @ x`` (initial states), and
        ``restrict @ lift = I``.
    n_unstable : int
        Unstable modes kept unchanged (``unstable="keep"``); 0 otherwise.
    cond : float or None
        Condition number of the matrix that was inverted (``A22`` in continuous, ``I - A22`` in
        discrete time, after diagonal balancing); None for ``"bt"``.
    timescale : TimeScale or None
        The time-scale diagnostic of a ``"spa"`` reduction.
    manifold : {"quasi-steady", "corrected", "invariant"} or None
        The slow manifold of a ``"spa"`` reduction (:func:`reduction.residualize`); None for
        the balanced methods.
    """

    sys: control.StateSpace
    method: Literal["spa", "bt", "bt-dc"]
    kept: tuple[str, ...]
    removed: tuple[str, ...]
    hsv: Array
    error_bound: float | None
    full_state_names: tuple[str, ...]
    lift: Array
    lift_u: Array
    restrict: Array
    n_unstable: int = 0
    cond: float | None = None
    timescale: TimeScale | None = None
    manifold: str | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "sys", frozen_statespace(self.sys))
        lock_fields(self)

    @property
    def order(self) -> int:
        """Number of states of the reduced model."""
        return int(self.sys.nstates)

    @property
    def full_order(self) -> int:
        """Number of states of the full model."""
        return len(self.full_state_names)

    def summary(self) -> dict[str, Any]:
        """JSON-ready description (no matrices)."""
        out: dict[str, Any] = {
            "method": self.method,
            "order": self.order,
            "full_order": self.full_order,
            "kept": list(self.kept),
            "removed": list(self.removed),
            "hsv": self.hsv.tolist(),
            "error_bound": self.error_bound,
            "n_unstable": self.n_unstable,
            "cond": self.cond,
        }
        if self.manifold is not None:
            out["manifold"] = self.manifold
        if self.timescale is not None:
            out["timescale"] = self.timescale.summary()
        return out
