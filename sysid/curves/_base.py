"""What every curve model shares: parameters by name, units, evaluation, a JSON form.

A curve model is a small frozen dataclass whose fields are its parameters (SI units) plus the units
of its abscissa and ordinate (``units = (x_unit, y_unit)``). It evaluates numpy-vectorised
(``model(x)`` or ``model.evaluate(x)``), has a derivative ``dy/dx`` (``model.derivative(x)``) and
turns into a plain dict (``model.to_dict()``) that :func:`model_from_dict` reads back.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from sysid.errors import DataError, FileFormatError, OptionError

__all__ = ["CurveModel", "model_from_dict", "register_model", "as_abscissa", "check_units", "check_flag"]

#: name -> builder from a model dict (filled by the model modules through :func:`register_model`)
_REGISTRY: dict[str, Callable[[Mapping[str, Any]], CurveModel]] = {}


def register_model(name: str, builder: Callable[[Mapping[str, Any]], CurveModel]) -> None:
    """Make ``model_from_dict`` understand the model ``name``."""
    _REGISTRY[name] = builder


def check_units(units: Any, what: str = "units") -> tuple[str, str]:
    """``(x unit, y unit)``: a pair of strings (a bare string such as ``"Pa"`` is refused)."""
    if isinstance(units, str) or not isinstance(units, tuple | list) or len(units) != 2 or not all(
        isinstance(u, str) for u in units
    ):
        raise OptionError(f"{what} must be a pair of strings (x unit, y unit), e.g. ('Pa', 'm^3/s'); got {units!r}")
    return (units[0], units[1])


def check_flag(name: str, value: Any) -> bool:
    """A True/False option (a string such as ``"no"`` is refused, not taken as true)."""
    if not isinstance(value, bool | np.bool_):
        raise OptionError(f"{name}={value!r} must be True or False")
    return bool(value)


def as_abscissa(x: ArrayLike, what: str = "x") -> NDArray[np.float64]:
    """``x`` as a float array (any shape), refusing non-numeric, complex or non-finite values."""
    if np.iscomplexobj(x):
        raise DataError(f"{what} is complex; pass real values")
    try:
        arr = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError):
        raise DataError(f"{what} is not numeric; pass a float array") from None
    if not np.all(np.isfinite(arr)):
        raise DataError(f"{what} has {int(np.sum(~np.isfinite(arr)))} non-finite values; remove them first")
    return arr


def check_params(model: CurveModel) -> None:
    """Every parameter of a model must be a finite float (called from ``__post_init__``)."""
    for name in model.param_names:
        value = getattr(model, name)
        if isinstance(value, bool) or not isinstance(value, int | float | np.floating | np.integer):
            raise OptionError(f"{model.name} parameter {name}={value!r} is not a number")
        if not math.isfinite(float(value)):
            raise OptionError(f"{model.name} parameter {name}={value!r} is not finite")
        object.__setattr__(model, name, float(value))
    object.__setattr__(model, "units", check_units(model.units, f"{model.name}: units"))


class CurveModel:
    """Mixin of the curve models (no fields of its own; the dataclasses supply them).

    Subclasses define ``name``, ``kind``, ``param_names``, ``units``, ``_param_unit(name)``,
    ``evaluate`` and ``derivative``.
    """

    __slots__ = ()
    name: ClassVar[str]
    kind: ClassVar[str]  # "friction" or "leakage"
    param_names: tuple[str, ...]
    units: tuple[str, str]

    @property
    def params(self) -> dict[str, float]:
        """Parameters by name, in the model's order."""
        return {n: float(getattr(self, n)) for n in self.param_names}

    @property
    def vector(self) -> NDArray[np.float64]:
        """Parameters as a vector in ``param_names`` order."""
        return np.array([getattr(self, n) for n in self.param_names], dtype=np.float64)

    def with_params(self, **changes: float) -> CurveModel:
        """A copy with some parameters changed (by name)."""
        import dataclasses

        unknown = set(changes) - set(self.param_names)
        if unknown:
            raise OptionError(f"unknown parameter(s) {sorted(unknown)} of {self.name}; it has {self.param_names}")
        return dataclasses.replace(self, **changes)  # type: ignore[type-var]

    def param_units(self) -> dict[str, str]:
        """Unit of each parameter, built from ``units``."""
        return {n: self._param_unit(n) for n in self.param_names}

    def _param_unit(self, name: str) -> str:  # pragma: no cover - every model overrides it
        raise NotImplementedError

    def evaluate(self, x: ArrayLike) -> NDArray[np.float64]:  # pragma: no cover - overridden
        raise NotImplementedError

    def derivative(self, x: ArrayLike) -> NDArray[np.float64]:  # pragma: no cover - overridden
        raise NotImplementedError

    def __call__(self, x: ArrayLike) -> NDArray[np.float64]:
        return self.evaluate(x)

    def _extra_dict(self) -> dict[str, Any]:
        """Settings beyond the parameters (powers of a polynomial, ...) for :meth:`to_dict`."""
        return {}

    def to_dict(self) -> dict[str, Any]:
        """``{"name", "kind", "params", "param_units", "units": {"x", "y"}, ...}``, JSON-ready."""
        return {
            "name": self.name,
            "kind": self.kind,
            "params": self.params,
            "param_units": self.param_units(),
            "units": {"x": self.units[0], "y": self.units[1]},
            **self._extra_dict(),
        }


def model_from_dict(d: Mapping[str, Any]) -> CurveModel:
    """Rebuild a curve model from :meth:`CurveModel.to_dict`'s output.

    Raises
    ------
    FileFormatError
        An unknown model name or missing parameters.
    """
    if not isinstance(d, Mapping) or "name" not in d:
        raise FileFormatError("a curve model entry must be an object with a 'name'")
    builder = _REGISTRY.get(str(d["name"]))
    if builder is None:
        raise FileFormatError(f"unknown curve model {d['name']!r}; known: {', '.join(sorted(_REGISTRY))}")
    try:
        return builder(d)
    except (KeyError, TypeError) as exc:
        raise FileFormatError(
            f"curve model {d['name']!r} entry is incomplete ({exc}); regenerate the file"
        ) from None


def units_from_dict(d: Mapping[str, Any], default: tuple[str, str]) -> tuple[str, str]:
    """``(x_unit, y_unit)`` from a model dict's ``units`` entry."""
    u = d.get("units")
    if u is None:
        return default
    return (str(u["x"]), str(u["y"]))
