"""Read-only arrays for the frozen result objects (DESIGN.md sec. 3: frozen all the way down).

A ``frozen=True`` dataclass stops attribute assignment but not ``result.A[0, 0] = 0``; these
helpers close that gap. :func:`lock_fields` is called from the results' ``__post_init__``; it
locks the arrays the result was built from, so it is for arrays the library made (a result's own
copies), not for arrays a caller passed in. :func:`frozen_statespace` copies a
:class:`control.StateSpace` before locking it, since models usually come from the caller.
"""

from __future__ import annotations

import copy
import dataclasses
from typing import Any

import control
import numpy as np

__all__ = ["lock", "lock_fields", "frozen_statespace"]


def lock(value: Any) -> Any:
    """Make ``value`` read-only in place if it is an ndarray (or a tuple/list of them); return it."""
    if isinstance(value, np.ndarray):
        value.setflags(write=False)
    elif isinstance(value, tuple | list):
        for v in value:
            lock(v)
    return value


def lock_fields(obj: Any) -> None:
    """Lock every ndarray field of the dataclass instance ``obj`` (and arrays in tuple fields)."""
    for f in dataclasses.fields(obj):
        lock(getattr(obj, f.name))


def frozen_statespace(sys: control.StateSpace) -> control.StateSpace:
    """A copy of ``sys`` whose ``A, B, C, D`` are read-only (names and ``dt`` kept)."""
    if all(not getattr(sys, n).flags.writeable for n in "ABCD"):
        return sys
    out = copy.deepcopy(sys)
    for n in "ABCD":
        getattr(out, n).setflags(write=False)
    return out
