"""Read-only arrays for the frozen result objects (DESIGN.md sec. 3: frozen all the way down).

A ``frozen=True`` dataclass stops attribute assignment but not ``result.A[0, 0] = 0``; these
helpers close that gap. :func:`lock_fields` is called from the results' ``__post_init__``: a
writable array field is replaced by a read-only copy, so a result built from a caller's arrays
(the result classes are public) never locks the caller's own arrays, and arrays that are already
read-only are kept as they are. :func:`frozen_statespace` does the same for a
:class:`control.StateSpace`.
"""

from __future__ import annotations

import copy
import dataclasses
from typing import Any

import control
import numpy as np

__all__ = ["lock", "readonly", "lock_fields", "frozen_statespace"]


def lock(value: Any) -> Any:
    """Make ``value`` read-only in place if it is an ndarray (or a tuple/list of them); return it."""
    if isinstance(value, np.ndarray):
        value.setflags(write=False)
    elif isinstance(value, tuple | list):
        for v in value:
            lock(v)
    return value


def readonly(a: Any, dtype: Any = np.float64) -> np.ndarray:
    """A read-only copy of ``a`` as ``dtype``."""
    return lock(np.array(a, dtype=dtype, copy=True))


def _read_only(value: Any) -> Any:
    """``value`` with every writable ndarray in it (itself, or the items of a tuple or list)
    replaced by a read-only copy; other values unchanged."""
    if isinstance(value, np.ndarray):
        if not value.flags.writeable:
            return value
        return readonly(value, value.dtype)
    if isinstance(value, tuple | list) and any(isinstance(v, np.ndarray) for v in value):
        return tuple(_read_only(v) for v in value)
    return value


def lock_fields(obj: Any) -> None:
    """Make every ndarray field of the frozen dataclass ``obj`` (and arrays in tuple fields)
    read-only: a writable one is replaced by a read-only copy (see the module docstring)."""
    for f in dataclasses.fields(obj):
        v = getattr(obj, f.name)
        new = _read_only(v)
        if new is not v:
            object.__setattr__(obj, f.name, new)


def frozen_statespace(sys: control.StateSpace) -> control.StateSpace:
    """A copy of ``sys`` whose ``A, B, C, D`` are read-only (names and ``dt`` kept)."""
    if all(not getattr(sys, n).flags.writeable for n in "ABCD"):
        return sys
    out = copy.deepcopy(sys)
    for n in "ABCD":
        getattr(out, n).setflags(write=False)
    return out
