"""Plant-level reductions: PLANTS.md's splits as data, and a plant reduced linearly or nonlinearly.

=================================  ==============================================================
:func:`plant_splits`               a plant's fast/slow splits in one form (:class:`PlantSplit`)
:func:`reduce_plant`               linearise and reduce (``spa``, ``bt``, ``bt-dc``) or build the
                                   quasi-steady-state plant (``qss``): a :class:`PlantReduction`
:func:`qss_plant`                  the :class:`~reduction.qss.QSSPlant` of a split
:func:`rate_coordinates`           which fast combinations are rates of fast states (flow mismatch)
:func:`discretize`                 zero-order-hold discretisation keeping names and ``dt``
=================================  ==============================================================

The plants' splits come through :meth:`plants.base.Plant.split` (slow and fast coordinates, the
recommended flag, a note) and :meth:`plants.base.Plant.fast_coordinates` (the combinations
linearised at an operating point); no plant module is imported here.

Flow-mismatch coordinates, nonlinearly. The plants publish the fast coordinates of a split as
linear combinations at the operating point: the servo-cylinder's ``eta = v - (Kq/alpha) xv +
((beta + Kc)/alpha) pL`` is the tangent of PLANTS.md's flow-mismatch velocity ``eta = v -
[gamma xv ssqrt(Ps - sgn(xv) pL) - beta pL] / alpha``, which is exactly ``-f_pL / alpha``: a
scaled rate of the load pressure (sec. 1, R2; the quarter car's ``eta``, sec. 5, is ``-f_pL /
(alpha A)``). :func:`rate_coordinates` recognises such a combination generally: a fast
coordinate whose row is parallel to the Jacobian row ``A_k`` of a state ``k`` that is fast in
the same split is the rate coordinate ``(c_j / A_kj) f_k``, and :func:`qss_plant` uses it
(:class:`~reduction.qss.RateCoordinate`: the exact chain rule of PLANTS.md's "two fixed-point
passes"), while the linear residualisation uses the published tangent: the two linearise to the
same model.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Literal

import control
import numpy as np
import scipy.linalg

from plants.base import OperatingPoint, Plant
from reduction._common import Reduction, check_statespace
from reduction.balanced import balanced_reduction
from reduction.qss import QSSPlant, RateCoordinate
from reduction.singular_perturbation import Manifold, residualize, suggest_fast
from sysid.errors import OptionError
from sysid.models import statespace

__all__ = [
    "PlantSplit",
    "PlantReduction",
    "plant_splits",
    "rate_coordinates",
    "reduce_plant",
    "qss_plant",
    "discretize",
]

Method = Literal["spa", "bt", "bt-dc", "qss"]
METHODS: tuple[str, ...] = ("spa", "bt", "bt-dc", "qss")

#: a combination counts as parallel to a Jacobian row when the two, in units of the states'
#: scales and normalised, differ by less than this (the plants compute both from the same valve
#: coefficients, so they agree to rounding, about 1e-15)
_PARALLEL_TOL = 1e-9


@dataclass(frozen=True, slots=True)
class PlantSplit:
    """One fast/slow split of a plant.

    Parameters
    ----------
    name : str
    fast : tuple of str
        Fast coordinates: states, or names in ``coordinates``.
    slow : tuple of str
        The kept states (plant order).
    coordinates : mapping name -> {state: coefficient}
        The fast coordinates that are combinations, linearised at the operating point.
    recommended : bool
        What the plant says (False for PLANTS.md's negative cases).
    note : str
    """

    name: str
    fast: tuple[str, ...]
    slow: tuple[str, ...]
    coordinates: Mapping[str, Mapping[str, float]]
    recommended: bool
    note: str = ""


def _check_plant(plant: object) -> Plant:
    if not isinstance(plant, Plant):
        raise OptionError(f"plant must be a plants.base.Plant, got {type(plant).__name__}")
    return plant


def _check_op(plant: Plant, op: OperatingPoint | None) -> OperatingPoint:
    if op is None:
        return plant.operating_point()
    if not isinstance(op, OperatingPoint) or op.state_names != plant.state_names:
        raise OptionError(f"op must be an OperatingPoint of {plant.name} (from plant.operating_point())")
    return op


def plant_splits(plant: Plant, op: OperatingPoint | None = None) -> dict[str, PlantSplit]:
    """The plant's named splits (:meth:`plants.base.Plant.split`), with linear fast coordinates at ``op``.

    ``op`` defaults to the plant's operating point (needed only by splits with combinations).
    Empty when the plant names no split.
    """
    plant = _check_plant(plant)
    states = plant.state_names
    out: dict[str, PlantSplit] = {}
    for name in plant.splits:
        sp = plant.split(name)
        combos = any(c not in states for c in sp.fast)
        coords = plant.fast_coordinates(name, _check_op(plant, op)) if combos else {}
        out[name] = PlantSplit(
            name=name,
            fast=tuple(sp.fast),
            slow=tuple(sp.slow),
            coordinates={c: dict(r) for c, r in coords.items()},
            recommended=bool(sp.recommended),
            note=str(sp.note),
        )
    return out


def _split(plant: Plant, split: str, op: OperatingPoint | None) -> PlantSplit:
    splits = plant_splits(plant, op)
    if split not in splits:
        known = ", ".join(splits) or "(none)"
        raise OptionError(f"{plant.name} has no split {split!r}; its splits are {known}")
    return splits[split]


def rate_coordinates(plant: Plant, split: PlantSplit, op: OperatingPoint | None = None) -> dict[str, RateCoordinate]:
    """The split's fast combinations that are scaled rates of fast states (see the module docstring).

    A combination ``c`` is the rate coordinate ``g f_k`` when ``c`` is parallel to the Jacobian
    row ``A_k`` (in units of the states' scales, to :data:`_PARALLEL_TOL`) for a state ``k`` in
    the split's fast set; ``g = c_j / A_kj`` on the state ``j`` the coordinate replaces (its
    first). Returns ``{name: RateCoordinate}`` for those, at ``op`` (default: the operating point).
    """
    plant = _check_plant(plant)
    if not isinstance(split, PlantSplit):
        raise OptionError(f"split must be a PlantSplit (from plant_splits), got {type(split).__name__}")
    if not split.coordinates:
        return {}
    op = _check_op(plant, op)
    states = plant.state_names
    A = np.asarray(plant.linearize(op).A, dtype=float)
    scale = plant.state_scale

    def unit(row: np.ndarray) -> np.ndarray | None:
        r = row * scale
        n = float(np.linalg.norm(r))
        return r / n if n > 0 else None

    out: dict[str, RateCoordinate] = {}
    for name, combo in split.coordinates.items():
        c = np.zeros(len(states))
        for s, v in combo.items():
            c[states.index(s)] = v
        cu = unit(c)
        first = next((s for s, v in combo.items() if v != 0.0), None)
        if cu is None or first is None:
            continue
        j = states.index(first)
        for k_name in split.fast:
            if k_name not in states:
                continue
            k = states.index(k_name)
            ak = unit(A[k])
            if ak is None or A[k, j] == 0.0:
                continue
            if min(np.linalg.norm(cu - ak), np.linalg.norm(cu + ak)) < _PARALLEL_TOL:
                out[name] = RateCoordinate(rate_of=k_name, gain=float(c[j] / A[k, j]), replaces=first)
                break
    return out


def discretize(sys: control.StateSpace, dt: float) -> control.StateSpace:
    """Exact zero-order-hold discretisation ``expm([[A, B], [0, 0]] dt)`` keeping the names, ``dt > 0`` [s]."""
    sys = check_statespace(sys)
    if sys.dt not in (0, None) and sys.dt is not False:
        raise OptionError(f"sys is already discrete (dt={sys.dt}); discretise the continuous model")
    if isinstance(dt, bool) or not isinstance(dt, int | float) or not (math.isfinite(dt) and dt > 0):
        raise OptionError(f"dt={dt!r} must be a positive sample time in seconds")
    A, B = np.asarray(sys.A, dtype=float), np.asarray(sys.B, dtype=float)
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = A * dt, B * dt
    E = scipy.linalg.expm(M)
    return statespace(
        E[:n, :n],
        E[:n, n:],
        sys.C,
        sys.D,
        float(dt),
        input_names=sys.input_labels,
        output_names=sys.output_labels,
        state_names=sys.state_labels,
        name=sys.name,
    )


@dataclass(frozen=True, slots=True, eq=False)
class PlantReduction:
    """A plant reduced at an operating point.

    Parameters
    ----------
    plant : Plant
    method : {"spa", "bt", "bt-dc", "qss"}
    split : str or None
        The split used (None for ``--fast`` lists, orders and balanced methods).
    op : OperatingPoint
        Where the plant was linearised.
    full : control.StateSpace
        The plant's linearisation (``dt = 0``, or its zero-order-hold discretisation).
    sys : control.StateSpace
        The reduced linear model; for ``qss`` the linearisation of the quasi-steady-state plant.
    reduction : Reduction
        The linear reduction (for ``qss``: the residualisation of ``full`` in the same
        coordinates, which ``sys`` equals; its time-scale diagnostic and lift maps apply).
    qss : QSSPlant or None
        The nonlinear reduced plant (``qss`` only).
    """

    plant: Plant
    method: str
    split: str | None
    op: OperatingPoint
    full: control.StateSpace
    sys: control.StateSpace
    reduction: Reduction
    qss: QSSPlant | None = None


def _fast_set(
    plant: Plant,
    full: control.StateSpace,
    split: str | None,
    fast: Sequence[str] | None,
    order: int | None,
    op: OperatingPoint,
    coordinates: Mapping[str, Mapping[str, float]] | None,
) -> tuple[tuple[str, ...], dict[str, Mapping[str, float]], tuple[str, ...] | None, PlantSplit | None]:
    """``(fast, linear coordinates, slow, split)`` from exactly one of ``split``, ``fast``, ``order``."""
    given = [k for k, v in (("split", split), ("fast", fast), ("order", order)) if v is not None]
    if len(given) != 1:
        raise OptionError(f"give exactly one of split, fast or order (got {', '.join(given) or 'none'})")
    if split is not None:
        if coordinates:
            raise OptionError("coordinates come with the split; pass them only with a fast list")
        sp = _split(plant, split, op)
        return sp.fast, dict(sp.coordinates), sp.slow, sp
    if fast is not None:
        if isinstance(fast, str):
            raise OptionError(f"fast must be a list of state names such as ['xf', 'vf'], got {fast!r}")
        return tuple(fast), dict(coordinates or {}), None, None
    if coordinates:
        raise OptionError("coordinates need a fast list that names them")
    n = plant.nx
    if isinstance(order, bool) or not isinstance(order, int | np.integer) or not (1 <= order < n):
        raise OptionError(f"order={order!r} must be an integer in 1..{n - 1} ({plant.name} has {n} states)")
    sug = suggest_fast(full, n - int(order))
    return sug.fast, {}, None, None


def reduce_plant(
    plant: Plant,
    *,
    method: Method = "spa",
    split: str | None = None,
    fast: Sequence[str] | None = None,
    order: int | None = None,
    coordinates: Mapping[str, Mapping[str, float]] | None = None,
    op: OperatingPoint | None = None,
    dt: float | None = None,
    unstable: Literal["error", "keep"] = "error",
    manifold: Manifold = "quasi-steady",
    scaled: bool = True,
) -> PlantReduction:
    """Linearise a plant at an operating point and reduce it.

    Parameters
    ----------
    plant : Plant
    method : {"spa", "bt", "bt-dc", "qss"}
        ``"spa"``: residualise the fast coordinates of the linearisation (physical states kept);
        ``"bt"``/``"bt-dc"``: balanced truncation / residualisation to ``order`` states;
        ``"qss"``: the nonlinear quasi-steady-state plant (:func:`qss_plant`) and its
        linearisation.
    split, fast, order
        Exactly one for ``spa`` and ``qss``: a split name (:func:`plant_splits`), a list of fast
        states or coordinates, or the reduced order (fast states from participation factors,
        :func:`reduction.suggest_fast`). ``bt``/``bt-dc`` take ``order``.
    coordinates : mapping, optional
        Linear fast coordinates named in ``fast`` (``{"eta": {"v": 1.0, "xv": -277.0}}``).
    op : OperatingPoint, optional
        Default: the plant's operating point.
    dt : float, optional
        Reduce the zero-order-hold discretisation at ``dt`` [s] instead (``spa``, ``bt``,
        ``bt-dc``; residualisation then uses the discrete ``I - A22`` form).
    unstable : {"error", "keep"}
        ``bt``/``bt-dc`` with unstable or integrating modes: refuse, or keep them and reduce the
        stable part (:func:`reduction.balanced_reduction`).
    manifold : {"quasi-steady", "corrected", "invariant"}
        ``spa``: where the fast coordinates are put (:func:`reduction.residualize`). ``qss``
        takes the quasi-steady manifold only (see :mod:`reduction.qss`).
    scaled : bool
        ``bt``/``bt-dc``: balance the model with its inputs and outputs in the plant's typical
        scales (``plant.input_scale``, ``plant.output_scale``; see
        :func:`reduction.balanced_reduction`), so that no output counts by its unit. The
        reduced model is in physical units either way. ``False`` balances in physical units.

    Returns
    -------
    PlantReduction
        Every ``spa``/``qss`` model's states are a subset of the plant's state names, in order.

    Raises
    ------
    OptionError
        An unknown method, split or state; a fast set holding every state; a ``dt`` with
        ``qss``; an unstable plant for ``bt`` without ``unstable="keep"``.
    PlantError
        No attracting quasi-steady state at the operating point (``qss``).
    """
    plant = _check_plant(plant)
    if method not in METHODS:
        raise OptionError(f"unknown method {method!r}; use one of {', '.join(METHODS)}")
    op = _check_op(plant, op)
    if not isinstance(scaled, bool):
        raise OptionError(f"scaled={scaled!r} must be True or False")
    if not scaled and method not in ("bt", "bt-dc"):
        raise OptionError(f"scaled=False applies to bt and bt-dc; {method} does not depend on the channels' units")
    full = plant.linearize(op)
    if dt is not None:
        if method == "qss":
            raise OptionError("qss reduces the continuous-time plant; drop dt (discretise its linearisation instead)")
        full = discretize(full, dt)
    if method in ("bt", "bt-dc"):
        if split is not None or fast is not None or coordinates:
            raise OptionError(f"{method} takes order=R, not a split or fast states")
        if manifold != "quasi-steady":
            raise OptionError(f"manifold={manifold!r} applies to spa, not {method}")
        if order is None:
            raise OptionError(f"{method} needs order=R (the number of states to keep)")
        scales = {"input_scales": plant.input_scale, "output_scales": plant.output_scale} if scaled else {}
        red = balanced_reduction(
            full, order, method="truncate" if method == "bt" else "residualize", unstable=unstable, **scales
        )
        return PlantReduction(plant, method, None, op, full, red.sys, red)
    fast_t, coords, slow, _ = _fast_set(plant, full, split, fast, order, op, coordinates)
    if method == "spa":
        red = residualize(full, fast_t, coordinates=coords or None, slow=slow, manifold=manifold)
        return PlantReduction(plant, method, split, op, full, red.sys, red)
    if manifold != "quasi-steady":
        raise OptionError(
            f"qss puts the nonlinear plant's fast states on the quasi-steady manifold only, not {manifold!r}; "
            "use spa for the corrected and invariant manifolds of the linearisation"
        )
    if split is not None:
        q = qss_plant(plant, split, op=op)
    else:
        q = qss_plant(plant, fast=fast_t, coordinates=coords or None, op=op)
    return PlantReduction(plant, method, split, op, full, q.linearize(q.restrict(op.x), op.u), q.linear, q)


def qss_plant(
    plant: Plant,
    split: str | None = None,
    *,
    fast: Sequence[str] | None = None,
    coordinates: Mapping[str, Mapping[str, float]] | None = None,
    op: OperatingPoint | None = None,
    nonlinear_coordinates: bool = True,
    tol: float = 1e-8,
    jacobian: Literal["plant", "differences"] = "plant",
) -> QSSPlant:
    """The quasi-steady-state plant of a split (or of a list of fast states).

    Parameters
    ----------
    plant : Plant
    split : str, optional
        A split name (:func:`plant_splits`); or give ``fast`` (and ``coordinates``).
    fast, coordinates
        Fast states or linear coordinates, as for :class:`~reduction.qss.QSSPlant`.
    op : OperatingPoint, optional
    nonlinear_coordinates : bool
        Take the split's fast combinations that are rates of fast states as
        :class:`~reduction.qss.RateCoordinate` (PLANTS.md's nonlinear flow mismatch, the exact
        chain rule; see the module docstring); False keeps the linear tangents (PLANTS.md's
        ``dv/dt ~ (Kq/alpha) dxv/dt``), smoother where the spool crosses its null (see
        :mod:`reduction.qss`).
    tol, jacobian
        Passed to :class:`~reduction.qss.QSSPlant`.
    """
    plant = _check_plant(plant)
    op = _check_op(plant, op)
    if (split is None) == (fast is None):
        raise OptionError("give a split name or a fast list (one of them)")
    if split is not None:
        if coordinates:
            raise OptionError("coordinates come with the split; pass them only with a fast list")
        sp = _split(plant, split, op)
    else:
        if isinstance(fast, str):
            raise OptionError(f"fast must be a list of state names such as ['xf', 'vf'], got {fast!r}")
        sp = PlantSplit("custom", tuple(fast), (), dict(coordinates or {}), True)  # type: ignore[arg-type]
    coords: dict[str, Mapping[str, float] | RateCoordinate] = dict(sp.coordinates)
    if nonlinear_coordinates and sp.coordinates:
        coords.update(rate_coordinates(plant, sp, op))
    return QSSPlant(
        plant,
        sp.fast,
        coordinates=coords or None,
        slow=sp.slow or None,
        op=op,
        tol=tol,
        jacobian=jacobian,
        label=split if split is not None else ",".join(sp.fast),
    )
