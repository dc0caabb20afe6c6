"""Input validation shared by the closed-loop modules (private)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import control
import numpy as np
from numpy.typing import ArrayLike, NDArray

from sysid.errors import DimensionError, OptionError
from sysid.models import _mat

Array = NDArray[np.float64]


def number(name: str, value: Any, *, lo: float = -math.inf, lo_open: bool = False, finite: bool = True) -> float:
    """A real number ``value`` checked against a lower bound; :class:`OptionError` otherwise."""
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise OptionError(f"{name}={value!r} must be a number")
    v = float(value)
    if math.isnan(v) or (finite and not math.isfinite(v)):
        raise OptionError(f"{name}={value!r} must be a finite number")
    if v < lo or (lo_open and v == lo):
        rel = ">" if lo_open else ">="
        raise OptionError(f"{name}={value!r} must be {rel} {lo:g}")
    return v


def items(name: str, value: Any, what: str, *, n: int | None = None, min_len: int = 0) -> tuple[Any, ...]:
    """The items of a sequence option (``n`` of them, or at least ``min_len``); a string, a
    scalar or a wrong length is an :class:`OptionError` saying it must be ``what``."""
    if (
        isinstance(value, str)
        or not isinstance(value, Sequence | np.ndarray)
        or (n is not None and len(value) != n)
        or len(value) < min_len
    ):
        raise OptionError(f"{name}={value!r} must be {what}")
    return tuple(value)


def choice(name: str, value: Any, options: Sequence[str]) -> str:
    """``value`` among ``options``; :class:`OptionError` listing them otherwise."""
    if value not in options:
        raise OptionError(f"unknown {name} {value!r}; use one of {', '.join(map(repr, options))}")
    return str(value)


def names(
    kind: str, given: Sequence[str] | str | None, known: Sequence[str], default: Sequence[str]
) -> tuple[str, ...]:
    """Channel names picked from ``known`` (``default`` when not given); unknown names are errors."""
    if given is None:
        return tuple(default)
    picked = (given,) if isinstance(given, str) else tuple(given)
    if not picked:
        raise OptionError(f"no {kind} given; choose from {', '.join(known)}")
    for n in picked:
        if not isinstance(n, str) or n not in known:
            raise OptionError(f"unknown {kind} {n!r}; the model's are {', '.join(known)}")
    if len(set(picked)) != len(picked):
        raise OptionError(f"{kind}s {list(picked)} name a channel twice")
    return picked


def matrix(name: str, a: ArrayLike, shape: tuple[int, int]) -> Array:
    """A finite float64 matrix of exactly ``shape`` (read-only copy; :func:`sysid.models._mat`)."""
    if a is None:
        raise DimensionError(f"{name} is missing; give a {shape[0]}x{shape[1]} matrix")
    return _mat(name, a, shape)


def vector(name: str, a: ArrayLike | None, n: int, *, default: float = 0.0) -> Array:
    """A finite float64 vector of length ``n`` (``default`` everywhere when None; read-only)."""
    arr = np.full(n, default, dtype=np.float64) if a is None else np.array(a, dtype=np.float64, copy=True).ravel()
    if arr.shape != (n,):
        raise DimensionError(f"{name} has {arr.size} entries but should have {n}")
    if not np.all(np.isfinite(arr)):
        raise DimensionError(f"{name} has non-finite entries")
    arr.setflags(write=False)
    return arr


def limits(name: str, a: ArrayLike | None, n: int) -> Array:
    """``(n, 2)`` array of ``[low, high]`` with ``low < high`` (infinite bounds allowed; read-only)."""
    if a is None:
        arr = np.tile([-np.inf, np.inf], (n, 1))
    else:
        arr = np.array(a, dtype=np.float64, copy=True)
        if arr.shape == (2,) and n == 1:
            arr = arr.reshape(1, 2)
        if arr.shape != (n, 2):
            raise DimensionError(f"{name} has shape {arr.shape} but should be ({n}, 2): [low, high] per driven input")
    if np.any(np.isnan(arr)) or not np.all(arr[:, 0] < arr[:, 1]):
        raise OptionError(f"{name} {arr.tolist()} must satisfy low < high for every input")
    arr.setflags(write=False)
    return arr


def sample_time(sys: control.StateSpace) -> float:
    """``dt`` of a StateSpace: 0 for continuous time; an unspecified discrete ``dt=True`` is an error."""
    dt = sys.dt
    if dt is True:
        raise OptionError("the model is discrete with an unspecified sample time (dt=True); give it dt in seconds")
    return 0.0 if dt is None else float(dt)


def poles_closed(name: str, p: ArrayLike) -> NDArray[np.complex128]:
    """A 1-D array of finite poles closed under complex conjugation."""
    try:
        arr = np.atleast_1d(np.asarray(p, dtype=np.complex128)).ravel()
    except (TypeError, ValueError):
        raise OptionError(f"{name} must be a non-empty list of finite poles") from None
    if arr.size == 0 or not np.all(np.isfinite(arr)):
        raise OptionError(f"{name} must be a non-empty list of finite poles")
    scale = max(1.0, float(np.max(np.abs(arr))))
    for z in arr[np.abs(arr.imag) > 1e-12 * scale]:
        if np.min(np.abs(arr - np.conj(z))) > 1e-9 * scale:
            raise OptionError(
                f"{name} has the complex pole {z:.6g} without its conjugate; give poles in conjugate pairs"
            )
    return arr
