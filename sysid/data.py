"""The data model: :class:`Experiment`, a uniformly sampled input/output record, and the functions
that transform it.

Orientation is time-first everywhere: ``u`` has shape ``(N, nu)``, ``y`` has shape ``(N, ny)`` and
the optional ground-truth states ``x_true`` have shape ``(N, nx)``. A sample ``k`` is taken at time
``t0 + k * dt``; the input ``u[k]`` is held (zero-order hold) over ``[t_k, t_{k+1})`` and ``y[k]``
is measured at ``t_k``.

An Experiment is validated once, when it is made, and is immutable afterwards: its arrays are
read-only copies. Transformations (:func:`detrend`, :func:`split`, :func:`select`,
:func:`resample`, :func:`concat`) return new Experiments and append a record of what they did to
``meta["history"]``. Several experiments are a ``list[Experiment]``; every estimator accepts one
Experiment or a sequence of them (see :func:`as_experiments`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from fractions import Fraction
from types import MappingProxyType
from typing import Any, Literal

import numpy as np
import scipy.signal
from numpy.typing import ArrayLike, NDArray

from sysid.errors import DataError, DimensionError, OptionError

__all__ = [
    "Experiment",
    "as_experiments",
    "check_compatible",
    "detrend",
    "split",
    "select",
    "resample",
    "concat",
]

RESERVED_NAMES = frozenset({"t", "time"})


def _freeze(value: Any) -> Any:
    """Return a read-only view of a nested mapping/sequence (dicts become mappingproxies, lists tuples)."""
    if isinstance(value, Mapping):
        return MappingProxyType({str(k): _freeze(v) for k, v in value.items()})
    if isinstance(value, list | tuple):
        return tuple(_freeze(v) for v in value)
    if isinstance(value, np.ndarray):
        return tuple(_freeze(v) for v in value.tolist()) if value.ndim else value.item()
    if isinstance(value, np.generic):
        return value.item()
    return value


def thaw(value: Any) -> Any:
    """Inverse of the internal freeze: mappingproxies become dicts and tuples lists (JSON-ready)."""
    if isinstance(value, Mapping):
        return {k: thaw(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [thaw(v) for v in value]
    return value


def _as_2d(name: str, a: ArrayLike | None, n_names: int | None) -> NDArray[np.float64]:
    """Validate one signal array and return a read-only float64 ``(N, n)`` copy.

    A 1-D array is one channel. A 2-D array must be time-first; where its first dimension matches
    the number of channel names and its second does not, the message says to transpose it.
    """
    if a is None:
        raise DataError(f"{name} is missing; pass an (N, n{name[0]}) array")
    if np.iscomplexobj(a):
        raise DataError(f"{name} is complex; pass real signals (split real and imaginary parts into channels)")
    try:
        arr = np.array(a, dtype=np.float64, copy=True)
    except (TypeError, ValueError) as exc:
        raise DataError(f"{name} is not numeric ({exc}); pass a float array of shape (N, n)") from None
    if arr.ndim == 1:
        arr = arr[:, None]
    elif arr.ndim != 2:
        raise DimensionError(f"{name} has {arr.ndim} dimensions (shape {arr.shape}) but should be (N, n)")
    N, n = arr.shape
    if n_names is not None and n != n_names:
        if N == n_names:
            raise DimensionError(
                f"{name} has shape {arr.shape} but should be (N, {n_names}); "
                "pass time-first arrays (transpose it)"
            )
        raise DimensionError(f"{name} has {n} columns but {n_names} channel names were given")
    if n_names is None and n > N and N > 0:
        raise DimensionError(
            f"{name} has shape {arr.shape}: more channels than samples; "
            "pass time-first arrays of shape (N, n) (transpose it)"
        )
    bad = ~np.isfinite(arr)
    if bad.any():
        k, j = np.argwhere(bad)[0]
        raise DataError(
            f"{name} has {int(bad.sum())} non-finite values (first at sample {k}, column {j}); "
            "remove or interpolate them before use"
        )
    arr.setflags(write=False)
    return arr


def _names(kind: str, given: Sequence[str] | None, n: int, default_prefix: str) -> tuple[str, ...]:
    if given is None or (len(given) == 0 and n > 0 and not isinstance(given, str)):
        return tuple(f"{default_prefix}{i + 1}" for i in range(n))
    if isinstance(given, str):
        given = [given]
    names = tuple(str(s) for s in given)
    if len(names) != n:
        raise DimensionError(f"{len(names)} {kind} names given for {n} {kind} channels")
    for s in names:
        if not s or s != s.strip() or "," in s:
            raise DataError(f"{kind} name {s!r} is empty, padded or contains a comma; use a plain identifier")
    return names


def _units(kind: str, given: Sequence[str] | None, n: int) -> tuple[str, ...]:
    if given is None:
        return ("",) * n
    if isinstance(given, str):
        given = [given]
    units = tuple(str(s) for s in given)
    if len(units) != n:
        raise DimensionError(f"{len(units)} {kind} units given for {n} {kind} channels; give one unit per column")
    return units


@dataclass(frozen=True, slots=True, eq=False)
class Experiment:
    """Uniformly sampled input/output record with names, units, sample time and provenance.

    Parameters
    ----------
    u : array_like, shape (N, nu)
        Inputs, time-first. A 1-D array is one input. ``nu`` may be 0 (an output-only record) when
        given as an ``(N, 0)`` array.
    y : array_like, shape (N, ny)
        Outputs, time-first. ``ny`` may be 0 (an excitation record with no response yet).
    dt : float
        Sample time [s], finite and > 0.
    input_names, output_names : sequence of str, optional
        Channel names, unique across inputs and outputs. Default ``u1, u2, ...`` and
        ``y1, y2, ...``.
    input_units, output_units : sequence of str, optional
        One unit per column (SI, e.g. ``"A"``, ``"m"``, ``"Pa"``). Default ``""``.
    t0 : float
        Time of the first sample [s].
    x_true : array_like, shape (N, nx), optional
        Ground-truth states of a simulated rig.
    state_names, state_units : sequence of str, optional
        Names and units of ``x_true``'s columns, unique among themselves (a state may share its
        name with the output that measures it).
    meta : mapping, optional
        Provenance (plant, parameters, signal, seed, sensor model, sha256, ``history``). Must be
        JSON-serialisable to be saved; it is stored read-only.

    Raises
    ------
    DataError
        Non-finite values, bad names, ``dt`` not finite and positive, too few samples.
    DimensionError
        Shapes that do not fit together, including ``(n, N)``-oriented arrays.

    Examples
    --------
    >>> import numpy as np
    >>> from sysid.data import Experiment
    >>> e = Experiment(u=np.zeros((100, 1)), y=np.ones((100, 2)), dt=0.01,
    ...                input_names=["i"], output_names=["x", "F"], input_units=["A"], output_units=["m", "N"])
    >>> e.N, e.nu, e.ny
    (100, 1, 2)
    """

    u: NDArray[np.float64]
    y: NDArray[np.float64]
    dt: float
    input_names: tuple[str, ...] = None  # type: ignore[assignment]
    output_names: tuple[str, ...] = None  # type: ignore[assignment]
    input_units: tuple[str, ...] = None  # type: ignore[assignment]
    output_units: tuple[str, ...] = None  # type: ignore[assignment]
    t0: float = 0.0
    x_true: NDArray[np.float64] | None = None
    state_names: tuple[str, ...] = ()
    state_units: tuple[str, ...] = ()
    meta: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        n_in = None if self.input_names is None else len(_listify(self.input_names))
        n_out = None if self.output_names is None else len(_listify(self.output_names))
        u = _as_2d("u", self.u, n_in)
        y = _as_2d("y", self.y, n_out)
        if u.shape[0] != y.shape[0]:
            raise DimensionError(
                f"u has {u.shape[0]} samples but y has {y.shape[0]}; inputs and outputs must be equally long"
            )
        N = u.shape[0]
        if N < 2:
            raise DataError(f"an experiment needs at least 2 samples, got {N}")
        if u.shape[1] + y.shape[1] == 0:
            raise DataError("an experiment needs at least one input or output channel")
        real = (int, float, np.integer, np.floating)
        if any(isinstance(v, bool) or not isinstance(v, real) for v in (self.dt, self.t0)):
            raise DataError(f"dt={self.dt!r} and t0={self.t0!r} must be numbers (seconds)")
        dt = float(self.dt)
        t0 = float(self.t0)
        if not (math.isfinite(dt) and dt > 0):
            raise DataError(f"dt={self.dt!r} is not a positive finite sample time; give dt in seconds, > 0")
        if not math.isfinite(t0):
            raise DataError(f"t0={self.t0!r} is not finite")
        in_names = _names("input", self.input_names, u.shape[1], "u")
        out_names = _names("output", self.output_names, y.shape[1], "y")
        set_(self, "u", u)
        set_(self, "y", y)
        set_(self, "dt", dt)
        set_(self, "t0", t0)
        set_(self, "input_names", in_names)
        set_(self, "output_names", out_names)
        set_(self, "input_units", _units("input", self.input_units, u.shape[1]))
        set_(self, "output_units", _units("output", self.output_units, y.shape[1]))
        if self.x_true is not None:
            x = _as_2d("x_true", self.x_true, len(self.state_names) if self.state_names else None)
            if x.shape[0] != N:
                raise DimensionError(f"x_true has {x.shape[0]} samples but u and y have {N}")
            st_names = _names("state", self.state_names or None, x.shape[1], "x")
            set_(self, "x_true", x)
            set_(self, "state_names", st_names)
            set_(self, "state_units", _units("state", self.state_units or None, x.shape[1]))
        else:
            if self.state_names:
                raise DataError("state_names given without x_true")
            set_(self, "state_names", ())
            set_(self, "state_units", ())
        # inputs and outputs share one namespace; ground-truth states have their own (an output
        # "x" may measure the state "x")
        for group, what in ((in_names + out_names, "inputs and outputs"), (self.state_names, "states")):
            seen: set[str] = set()
            for s in group:
                if s in seen:
                    raise DataError(f"channel name {s!r} is used twice; names must be unique across {what}")
                if s.lower() in RESERVED_NAMES:
                    raise DataError(f"channel name {s!r} is reserved for the time column; rename the channel")
                seen.add(s)
        if not isinstance(self.meta, Mapping):
            raise DataError(f"meta must be a mapping, got {type(self.meta).__name__}")
        set_(self, "meta", _freeze(self.meta))

    # -- derived quantities ------------------------------------------------------------------
    @property
    def N(self) -> int:
        """Number of samples."""
        return self.u.shape[0]

    @property
    def nu(self) -> int:
        """Number of inputs."""
        return self.u.shape[1]

    @property
    def ny(self) -> int:
        """Number of outputs."""
        return self.y.shape[1]

    @property
    def nx(self) -> int:
        """Number of ground-truth states (0 when there are none)."""
        return 0 if self.x_true is None else self.x_true.shape[1]

    @property
    def t(self) -> NDArray[np.float64]:
        """Sample times ``t0 + k*dt`` [s], shape (N,)."""
        return self.t0 + self.dt * np.arange(self.N)

    @property
    def duration(self) -> float:
        """``N * dt`` [s]."""
        return self.N * self.dt

    def __repr__(self) -> str:
        plant = self.meta.get("plant", {})
        pname = plant.get("name") if isinstance(plant, Mapping) else plant
        tail = f", plant={pname!r}" if pname else ""
        return (
            f"Experiment(N={self.N}, dt={self.dt:g}, inputs={list(self.input_names)}, "
            f"outputs={list(self.output_names)}, nx={self.nx}{tail})"
        )

    def equals(self, other: Experiment) -> bool:
        """Exact equality of arrays, sample time, names, units and meta."""
        return (
            isinstance(other, Experiment)
            and self.dt == other.dt
            and self.t0 == other.t0
            and self.input_names == other.input_names
            and self.output_names == other.output_names
            and self.input_units == other.input_units
            and self.output_units == other.output_units
            and self.state_names == other.state_names
            and self.state_units == other.state_units
            and np.array_equal(self.u, other.u)
            and np.array_equal(self.y, other.y)
            and (
                (self.x_true is None and other.x_true is None)
                or (self.x_true is not None and other.x_true is not None and np.array_equal(self.x_true, other.x_true))
            )
            and thaw(self.meta) == thaw(other.meta)
        )

    def replace(self, **changes: Any) -> Experiment:
        """Return a copy with some fields changed (validated again)."""
        fields = {
            "u": self.u,
            "y": self.y,
            "dt": self.dt,
            "input_names": self.input_names,
            "output_names": self.output_names,
            "input_units": self.input_units,
            "output_units": self.output_units,
            "t0": self.t0,
            "x_true": self.x_true,
            "state_names": self.state_names,
            "state_units": self.state_units,
            "meta": thaw(self.meta),
        }
        unknown = set(changes) - set(fields)
        if unknown:
            raise OptionError(f"unknown Experiment field(s) {sorted(unknown)}; fields are {sorted(fields)}")
        if "x_true" in changes and changes["x_true"] is None:
            fields["state_names"] = ()
            fields["state_units"] = ()
        fields.update(changes)
        return Experiment(**fields)


def _listify(names: Sequence[str] | str) -> list[str]:
    return [names] if isinstance(names, str) else list(names)


def _with_history(exp: Experiment, entry: Mapping[str, Any], **changes: Any) -> Experiment:
    meta = thaw(exp.meta)
    meta["history"] = [*meta.get("history", []), dict(entry)]
    return exp.replace(meta=meta, **changes)


def as_experiments(data: Experiment | Sequence[Experiment], *, same_channels: bool = True) -> list[Experiment]:
    """Return ``data`` as a non-empty list of Experiments, checked to be compatible.

    Parameters
    ----------
    data : Experiment or sequence of Experiment
    same_channels : bool
        Require equal channel names and sample times (what every estimator needs).

    Raises
    ------
    DataError
        An empty list, a non-Experiment element, or experiments with different channels or ``dt``.
    """
    if isinstance(data, Experiment):
        return [data]
    if isinstance(data, np.ndarray | str | bytes) or not isinstance(data, Sequence):
        raise DataError(f"expected an Experiment or a list of Experiments, got {type(data).__name__}")
    exps = list(data)
    if not exps:
        raise DataError("an empty list of experiments was given; pass at least one Experiment")
    for k, e in enumerate(exps):
        if not isinstance(e, Experiment):
            raise DataError(f"element {k} is a {type(e).__name__}, not an Experiment")
    if same_channels:
        check_compatible(exps)
    return exps


def check_compatible(exps: Sequence[Experiment]) -> None:
    """Raise :class:`DataError` unless all experiments share channel names and the sample time."""
    ref = exps[0]
    for k, e in enumerate(exps[1:], start=1):
        if e.input_names != ref.input_names or e.output_names != ref.output_names:
            raise DataError(
                f"experiment {k} has channels {list(e.input_names)} -> {list(e.output_names)} but experiment 0 has "
                f"{list(ref.input_names)} -> {list(ref.output_names)}; select the same channels in each"
            )
        if not math.isclose(e.dt, ref.dt, rel_tol=1e-9, abs_tol=0.0):
            raise DataError(
                f"experiment {k} has dt={e.dt:g} s but experiment 0 has dt={ref.dt:g} s; resample to a common dt"
            )


def detrend(
    exp: Experiment,
    kind: Literal["constant", "linear"] = "constant",
    *,
    channels: Literal["all", "inputs", "outputs"] = "all",
) -> Experiment:
    """Remove the mean (``"constant"``) or a least-squares line (``"linear"``) from each channel.

    The removed offsets (and slopes, per second) are recorded in ``meta["history"]`` so that a model
    identified on the result can be given its operating point.

    Parameters
    ----------
    exp : Experiment
    kind : {"constant", "linear"}
    channels : {"all", "inputs", "outputs"}
        Which signals to detrend. Ground-truth states are never changed.

    Returns
    -------
    Experiment
    """
    if kind not in ("constant", "linear"):
        raise OptionError(f"unknown detrend kind {kind!r}; use 'constant' or 'linear'")
    if channels not in ("all", "inputs", "outputs"):
        raise OptionError(f"unknown channels {channels!r}; use 'all', 'inputs' or 'outputs'")
    entry: dict[str, Any] = {"op": "detrend", "kind": kind, "channels": channels}
    changes: dict[str, Any] = {}
    tau = exp.t - exp.t0
    for key, arr, names in (("u", exp.u, exp.input_names), ("y", exp.y, exp.output_names)):
        if channels not in ("all", "inputs" if key == "u" else "outputs") or arr.shape[1] == 0:
            continue
        offset = arr.mean(axis=0)
        slope = np.zeros(arr.shape[1])
        if kind == "linear":
            # least-squares line a + b*(t - mean t) per column
            tc = tau - tau.mean()
            slope = tc @ (arr - offset) / (tc @ tc)
            trend = offset + np.outer(tc, slope)
            # report the line as value at t0 and slope
            offset = offset - slope * tau.mean()
        else:
            trend = np.broadcast_to(offset, arr.shape)
        changes[key] = arr - trend
        entry[f"{key}_offset"] = dict(zip(names, offset.tolist(), strict=True))
        if kind == "linear":
            entry[f"{key}_slope"] = dict(zip(names, slope.tolist(), strict=True))
    return _with_history(exp, entry, **changes)


def split(exp: Experiment, at: float | int) -> tuple[Experiment, Experiment]:
    """Split into two consecutive records.

    Parameters
    ----------
    exp : Experiment
        The record (ground-truth states are split with it).
    at : float or int
        A fraction in (0, 1) of the samples for the first part, or an integer sample index
        ``2 <= at <= N-2`` where the second part starts (each part keeps at least 2 samples).

    Returns
    -------
    (Experiment, Experiment)
        The second part starts at ``t0 + k*dt``.
    """
    N = exp.N
    if isinstance(at, bool):
        raise OptionError("split point must be a fraction in (0, 1) or an integer index")
    if isinstance(at, int | np.integer):
        k = int(at)
    elif isinstance(at, float):
        if not (0.0 < at < 1.0):
            raise OptionError(f"split fraction {at} is not in (0, 1); give a fraction or an integer index")
        k = int(round(at * N))
    else:
        raise OptionError(f"split point {at!r} must be a fraction in (0, 1) or an integer index")
    if not (2 <= k <= N - 2):
        raise DataError(f"split at sample {k} leaves a part with fewer than 2 of the {N} samples")
    parts = []
    for lo, hi in ((0, k), (k, N)):
        x = None if exp.x_true is None else exp.x_true[lo:hi]
        parts.append(
            _with_history(
                exp,
                {"op": "split", "start": lo, "stop": hi},
                u=exp.u[lo:hi],
                y=exp.y[lo:hi],
                x_true=x,
                t0=exp.t0 + lo * exp.dt,
            )
        )
    return parts[0], parts[1]


def _pick(kind: str, names: tuple[str, ...], wanted: Sequence[str] | str | None) -> list[int]:
    if wanted is None:
        return list(range(len(names)))
    wanted = _listify(wanted)
    idx = []
    for w in wanted:
        if w not in names:
            raise DataError(f"unknown {kind} {w!r}; available {kind}s: {', '.join(names) or '(none)'}")
        idx.append(names.index(w))
    return idx


def select(
    exp: Experiment,
    *,
    inputs: Sequence[str] | str | None = None,
    outputs: Sequence[str] | str | None = None,
    states: Sequence[str] | str | None = None,
) -> Experiment:
    """Keep only the named channels (``None`` keeps all of that kind; ``[]`` keeps none).

    Raises
    ------
    DataError
        A name that is not a channel of that kind (the message lists the available ones).
    """
    iu = _pick("input", exp.input_names, inputs)
    iy = _pick("output", exp.output_names, outputs)
    changes: dict[str, Any] = {
        "u": exp.u[:, iu],
        "y": exp.y[:, iy],
        "input_names": [exp.input_names[i] for i in iu],
        "output_names": [exp.output_names[i] for i in iy],
        "input_units": [exp.input_units[i] for i in iu],
        "output_units": [exp.output_units[i] for i in iy],
    }
    if exp.x_true is not None:
        ix = _pick("state", exp.state_names, states)
        if ix:
            changes.update(
                x_true=exp.x_true[:, ix],
                state_names=[exp.state_names[i] for i in ix],
                state_units=[exp.state_units[i] for i in ix],
            )
        else:
            changes.update(x_true=None)
    elif states:
        raise DataError("this experiment has no ground-truth states to select")
    entry = {
        "op": "select",
        "inputs": list(changes["input_names"]),
        "outputs": list(changes["output_names"]),
    }
    return _with_history(exp, entry, **changes)


def resample(exp: Experiment, dt: float, *, max_denominator: int = 100) -> Experiment:
    """Resample to a new sample time with an anti-aliasing filter.

    Uses polyphase filtering (:func:`scipy.signal.resample_poly`, a Kaiser-windowed FIR low-pass at
    the lower of the two Nyquist frequencies) for the rational factor ``dt_old/dt_new``, on inputs,
    outputs and ground-truth states alike.

    Parameters
    ----------
    exp : Experiment
    dt : float
        New sample time [s]; ``exp.dt / dt`` must be close to a fraction ``p/q`` with
        ``q <= max_denominator``.
    max_denominator : int
        Largest denominator ``q`` of the rational resampling factor ``p/q = exp.dt / dt``.

    Returns
    -------
    Experiment
        Sampled at ``dt`` (about ``N exp.dt / dt`` samples); ``exp`` itself when the factor is 1.

    Raises
    ------
    DataError
        A ``dt`` that is not positive and finite, a factor not close to such a fraction, or fewer
        than 2 samples left.
    """
    if isinstance(dt, bool) or not isinstance(dt, int | float | np.integer | np.floating) or not (
        math.isfinite(dt) and dt > 0
    ):
        raise DataError(f"dt={dt!r} is not a positive finite sample time")
    dt = float(dt)
    ratio = Fraction(exp.dt / dt).limit_denominator(max_denominator)
    if ratio == 0 or abs(float(ratio) - exp.dt / dt) > 1e-9 * exp.dt / dt:
        raise DataError(
            f"dt ratio {exp.dt}/{dt} is not a fraction with denominator <= {max_denominator}; choose a nearby dt"
        )
    up, down = ratio.numerator, ratio.denominator
    if up == down:
        return exp

    n_new = scipy.signal.resample_poly(np.zeros(exp.N), up, down).shape[0]

    def rs(a: NDArray[np.float64] | None) -> NDArray[np.float64] | None:
        if a is None:
            return None
        if a.shape[1] == 0:
            return np.zeros((n_new, 0))
        return scipy.signal.resample_poly(a, up, down, axis=0, padtype="line")

    u, y, x = rs(exp.u), rs(exp.y), rs(exp.x_true)
    if n_new < 2:
        raise DataError(f"resampling {exp.N} samples from dt={exp.dt} to dt={dt} leaves fewer than 2 samples")
    return _with_history(
        exp,
        {"op": "resample", "dt_from": exp.dt, "dt_to": float(dt), "up": up, "down": down},
        u=u,
        y=y,
        x_true=x,
        dt=float(dt),
    )


def concat(exps: Sequence[Experiment]) -> Experiment:
    """Join experiments with the same channels end to end in time (``t0`` of the first).

    Note that joining records creates a jump at each seam; for identification pass the list itself
    (estimators treat the records as separate experiments), and use ``concat`` for storage or plots.
    """
    exps = as_experiments(exps)
    first = exps[0]
    for k, e in enumerate(exps[1:], start=1):
        if e.input_units != first.input_units or e.output_units != first.output_units:
            raise DataError(f"experiment {k} has different units from experiment 0")
        if (e.x_true is None) != (first.x_true is None) or e.state_names != first.state_names:
            raise DataError(f"experiment {k} has different ground-truth states from experiment 0")
    x = None if first.x_true is None else np.concatenate([e.x_true for e in exps])  # type: ignore[misc]
    return _with_history(
        first,
        {"op": "concat", "lengths": [e.N for e in exps]},
        u=np.concatenate([e.u for e in exps]),
        y=np.concatenate([e.y for e in exps]),
        x_true=x,
    )
