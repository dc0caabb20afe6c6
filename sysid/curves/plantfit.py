"""Plants built with fitted friction and leakage curves in place of the true ones (issue 6, item 4).

The plants' parameter sets already express the fitted curve families exactly, so building a plant
with fitted curves is ``plant.params.replace(...)`` from the fit; no plant hook is needed for them.
The laws in the plants and the fitted families that map onto them without approximation:

**Rotary vane** (``rotary_vane`` and its blocked variant ``rotary_vane_blocked``; PLANTS.md
section 2, paper eq. 10)::

    M_F(w) = M_off + f_V w + tanh(w / w_eps) (M_C + M_H exp(-|w| / c_H))
    Q_LI(p) = q1 p + q3 p^3

- friction ``stribeck`` with ``delta = 1`` (the paper's form): ``M_off, f_V, M_C, M_H, c_H``;
- ``coulomb-viscous``: ``M_off, f_V, M_C`` and ``M_H = 0`` (``c_H`` then has no effect and is kept);
- ``asymmetric`` / ``asymmetric-coulomb-viscous`` when the viscous slope (and hump height and
  velocity) are the same in both directions: the two Coulomb levels become
  ``M_off = (M_C_pos - M_C_neg)/2`` and ``M_C = (M_C_pos + M_C_neg)/2`` (the curve for ``w > 0`` is
  ``M_off + M_C + ...``, for ``w < 0`` it is ``M_off - M_C - ...``);
- leakage ``laminar`` (``q3 = 0``) or ``poly`` whose only non-zero coefficients are ``q1`` and ``q3``.

**Servo-cylinder** (``servo_cylinder``; PLANTS.md section 1, eq. 2.1)::

    F_f(v) = b v + Ff tanh(v / v_eps)            (no offset, no Stribeck hump)
    Q_L(pL) = Ctm pL,  Ctm = beta A / alpha      (cross-port leakage; beta = 4 Ctm beta_e / Vt)

- friction ``coulomb-viscous`` with ``M_off = 0`` (fit with ``fixed={"M_off": 0.0}``, CLI
  ``--fix M_off=0``): ``b = f_V``, ``Ff = M_C``; a Stribeck or asymmetric fit that reduces to it;
- leakage ``laminar`` or ``poly`` of power 1 only: ``beta = q1 alpha / A``. The operating current,
  which holds the preload against the leakage, follows the new ``beta``.

A :class:`~sysid.curves.friction.Smoothed` curve also sets the plant's smoothing velocity
(``w_eps`` / ``v_eps``); a curve with the exact ``sign`` keeps the plant's own smoothing, which
only rounds the curve within a few ``w_eps`` of rest (PLANTS.md section 0).

Refused, with a :class:`~sysid.errors.PlantError` that names the refit that maps: a free Stribeck
exponent ``delta != 1`` and a genuinely asymmetric curve on the rotary vane, leakage polynomials of
degree 5 or 7 or with even powers, the orifice law, and, on the servo, a friction offset or a
Stribeck hump. These need a plant hook (the rotary vane's kernel evaluates the fixed law
``plants._friction.stribeck`` / ``leakage`` from its parameter vector): a ``delta`` field and
separate ``*_pos``/``*_neg`` fields in ``RotaryVaneParams`` with the matching compiled law, and
``q5, q7`` leakage fields, each of which defaults to the current law.

Layering: this module builds plants, so it belongs with the upper layer (as ``sysid.closedloop``);
``sysid.curves`` itself does not import it, and nothing here imports Rerun.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from types import MappingProxyType
from typing import Any

from plants.base import Plant
from sysid.curves._base import CurveModel
from sysid.curves.friction import (
    AsymmetricCoulombViscous,
    AsymmetricStribeck,
    CoulombViscous,
    Smoothed,
    Stribeck,
)
from sysid.curves.leakage import LaminarLeakage, OrificeLeakage, PolynomialLeakage
from sysid.curves.result import CurveFit
from sysid.errors import OptionError, PlantError

__all__ = ["plant_with_fitted_curves", "fitted_parameters", "SUPPORTED_PLANTS"]

#: plants whose parameters carry the fitted curve families, and the units their curves are in
SUPPORTED_PLANTS: Mapping[str, Mapping[str, tuple[str, str]]] = MappingProxyType({
    "rotary_vane": MappingProxyType({"friction": ("rad/s", "N m"), "leakage": ("Pa", "m^3/s")}),
    # the vane with its rotor held (plants.rotary_vane.RotaryVaneBlocked, the leakage rig test)
    "rotary_vane_blocked": MappingProxyType({"friction": ("rad/s", "N m"), "leakage": ("Pa", "m^3/s")}),
    "servo_cylinder": MappingProxyType({"friction": ("m/s", "N"), "leakage": ("Pa", "m^3/s")}),
})


def _model(curve: CurveFit | CurveModel | None, kind: str) -> CurveModel | None:
    """The curve model of a fit (or the model itself), checked to be of the right kind."""
    if curve is None:
        return None
    if isinstance(curve, CurveFit):
        if kind == "friction" and curve.kind not in ("friction", "idim"):
            raise OptionError(f"friction= got a {curve.kind} fit; pass a friction (or IDIM) curve fit")
        if kind == "leakage" and curve.kind != "leakage":
            raise OptionError(f"leakage= got a {curve.kind} fit; pass a leakage curve fit")
        curve = curve.model
    if not isinstance(curve, CurveModel):
        raise OptionError(f"{kind}= must be a CurveFit or a curve model, got {type(curve).__name__}")
    if curve.kind != kind:
        raise OptionError(f"{kind}= got a {curve.kind} curve ({curve.name}); pass a {kind} curve")
    return curve


def _check_units(model: CurveModel, plant: str, kind: str) -> None:
    want = SUPPORTED_PLANTS[plant][kind]
    if tuple(model.units) != want:
        raise PlantError(
            f"the fitted {kind} curve is in {model.units[0]} -> {model.units[1]} but {plant} needs "
            f"{want[0]} -> {want[1]}; fit with units={want!r}"
        )


def _symmetric_stribeck(model: CurveModel) -> tuple[dict[str, float], float | None]:
    """``({M_off, f_V, M_C, M_H, c_H, delta}, w_eps)``: the friction curve as one symmetric Stribeck law.

    Exact for every symmetric family and for asymmetric curves whose slopes and humps agree in
    both directions; ``w_eps`` is the smoothing velocity of a :class:`Smoothed` curve (else None).
    """
    eps = None
    if isinstance(model, Smoothed):
        model, eps = model.base, model.w_eps
    if isinstance(model, Stribeck):
        return dict(model.params), eps
    if isinstance(model, CoulombViscous):
        return {
            "M_off": model.M_off,
            "f_V": model.f_V,
            "M_C": model.M_C,
            "M_H": 0.0,
            "c_H": math.nan,
            "delta": 1.0,
        }, eps
    if isinstance(model, AsymmetricStribeck | AsymmetricCoulombViscous):
        p = model.params
        pairs = [("f_V_pos", "f_V_neg")]
        hump = isinstance(model, AsymmetricStribeck) and (p["M_H_pos"] != 0.0 or p["M_H_neg"] != 0.0)
        if hump:
            pairs += [("M_H_pos", "M_H_neg"), ("c_H_pos", "c_H_neg")]
        differ = [f"{a}={p[a]:.6g} vs {b}={p[b]:.6g}" for a, b in pairs if p[a] != p[b]]
        if differ:
            raise PlantError(
                f"the asymmetric friction curve differs between the directions ({'; '.join(differ)}) and the "
                "plant's friction law is symmetric up to an offset; refit with a symmetric model (stribeck or "
                "coulomb-viscous), or give the plant per-direction friction fields (a plant hook)"
            )
        return {
            "M_off": 0.5 * (p["M_C_pos"] - p["M_C_neg"]),
            "f_V": p["f_V_pos"],
            "M_C": 0.5 * (p["M_C_pos"] + p["M_C_neg"]),
            "M_H": p["M_H_pos"] if hump else 0.0,
            "c_H": p["c_H_pos"] if hump else math.nan,
            "delta": p.get("delta", 1.0) if hump else 1.0,
        }, eps
    raise PlantError(f"no plant law for the friction curve {model.name!r}")  # pragma: no cover - all kinds above


def _poly_coefficients(model: CurveModel) -> dict[int, float]:
    """``{power: coefficient}`` of a laminar or polynomial leakage law (refuses the orifice law)."""
    if isinstance(model, LaminarLeakage):
        return {1: model.q1}
    if isinstance(model, PolynomialLeakage):
        return {k: c for k, c in zip(model.powers, model.coefficients, strict=True) if c != 0.0}
    if isinstance(model, OrificeLeakage):
        raise PlantError(
            "the orifice leakage law K_or sign(p) sqrt|p| has no counterpart in the plant's polynomial leakage; "
            "refit with model='poly' or 'laminar'"
        )
    raise PlantError(f"no plant law for the leakage curve {model.name!r}")  # pragma: no cover


def _rotary_vane(fr: CurveModel | None, lk: CurveModel | None, plant: Plant) -> dict[str, float]:
    out: dict[str, float] = {}
    if fr is not None:
        s, eps = _symmetric_stribeck(fr)
        if s["M_H"] != 0.0 and s["delta"] != 1.0:
            raise PlantError(
                f"the plant's Stribeck term is M_H exp(-|w|/c_H) (delta = 1) but the fit has delta={s['delta']:.6g}; "
                "refit with delta=1 (the default; CLI without --delta), or add a delta field to the plant (a hook)"
            )
        out.update(M_off=s["M_off"], f_V=s["f_V"], M_C=s["M_C"], M_H=s["M_H"])
        if s["M_H"] != 0.0:
            out["c_H"] = s["c_H"]
        if eps is not None:
            out["w_eps"] = eps
    if lk is not None:
        c = _poly_coefficients(lk)
        extra = sorted(set(c) - {1, 3})
        if extra:
            raise PlantError(
                f"the plant's leakage is q1 p + q3 p^3 but the fitted polynomial has power(s) "
                f"{', '.join(map(str, extra))}; refit with degree 3 (odd; CLI --degree 3), or add q5/q7 leakage "
                "fields to the plant (a hook)"
            )
        out.update(q1=c.get(1, 0.0), q3=c.get(3, 0.0))
    return out


def _servo_cylinder(fr: CurveModel | None, lk: CurveModel | None, plant: Plant) -> dict[str, float]:
    out: dict[str, float] = {}
    p = plant.params
    if fr is not None:
        s, eps = _symmetric_stribeck(fr)
        if s["M_off"] != 0.0:
            raise PlantError(
                "the servo-cylinder's friction b v + Ff sgn(v) has no offset but the fit has "
                f"M_off={s['M_off']:.6g} N; refit with the offset fixed at 0 "
                "(fixed={'M_off': 0.0}; CLI --fix M_off=0)"
            )
        if s["M_H"] != 0.0:
            raise PlantError(
                f"the servo-cylinder's friction has no Stribeck hump but the fit has M_H={s['M_H']:.6g} N; "
                "refit with model='coulomb-viscous'"
            )
        out.update(b=s["f_V"], Ff=s["M_C"])
        if eps is not None:
            out["v_eps"] = eps
    if lk is not None:
        c = _poly_coefficients(lk)
        extra = sorted(set(c) - {1})
        if extra:
            raise PlantError(
                f"the servo-cylinder's cross-port leakage is laminar (Ctm pL) but the fitted law has power(s) "
                f"{', '.join(map(str, extra))}; refit with model='laminar'"
            )
        # Ctm = beta A / alpha (PLANTS.md section 1, "consistency check"), so beta = Ctm alpha / A
        out["beta"] = c.get(1, 0.0) * p.alpha / p.A
    return out


_MAPPERS = {"rotary_vane": _rotary_vane, "rotary_vane_blocked": _rotary_vane, "servo_cylinder": _servo_cylinder}


def fitted_parameters(
    plant: Plant,
    *,
    friction: CurveFit | CurveModel | None = None,
    leakage: CurveFit | CurveModel | None = None,
) -> dict[str, float]:
    """The plant parameters that put the fitted curves into ``plant`` (module docstring).

    Parameters
    ----------
    plant : Plant
        A ``rotary_vane``, ``rotary_vane_blocked`` or ``servo_cylinder`` plant.
    friction : CurveFit or friction curve model, optional
        A friction (or IDIM) fit, or a friction curve; units ``rad/s, N m`` (rotary vane) or
        ``m/s, N`` (servo-cylinder).
    leakage : CurveFit or leakage curve model, optional
        A leakage fit or curve, units ``Pa, m^3/s``.

    Returns
    -------
    dict
        ``{parameter name: value}`` for ``plant.params.replace(...)``.

    Raises
    ------
    OptionError
        ``plant`` is not a plant, a curve of the wrong kind, neither curve given.
    PlantError
        A plant without fitted-curve support, wrong units, or a curve family the plant's law
        cannot express exactly (the message names the refit that maps).
    """
    if not isinstance(plant, Plant):
        raise OptionError(f"plant must be a plants.base.Plant, got {type(plant).__name__}")
    if plant.name not in _MAPPERS:
        raise PlantError(f"{plant.name} cannot take fitted curves; supported plants: {', '.join(SUPPORTED_PLANTS)}")
    fr, lk = _model(friction, "friction"), _model(leakage, "leakage")
    if fr is None and lk is None:
        raise OptionError("give a friction and/or a leakage curve to put into the plant")
    for m, kind in ((fr, "friction"), (lk, "leakage")):
        if m is not None:
            _check_units(m, plant.name, kind)
    return _MAPPERS[plant.name](fr, lk, plant)


def plant_with_fitted_curves(
    plant: Plant,
    *,
    friction: CurveFit | CurveModel | None = None,
    leakage: CurveFit | CurveModel | None = None,
) -> Plant:
    """A copy of ``plant`` with the fitted friction and/or leakage curves in place of its own.

    Parameters
    ----------
    plant : Plant
        A ``rotary_vane``, ``rotary_vane_blocked`` or ``servo_cylinder`` plant (its other
        parameters are kept).
    friction, leakage : CurveFit or curve model, optional
        The fitted curves (see :func:`fitted_parameters`); ``None`` keeps the plant's own.

    Returns
    -------
    Plant
        A new plant of the same class, ``type(plant)(plant.params.replace(...))``; its
        ``provenance()`` carries the fitted values.

    Raises
    ------
    OptionError, PlantError
        As :func:`fitted_parameters`; and the plant's own checks of the new parameters (for
        example a negative viscous coefficient on the servo-cylinder).

    Examples
    --------
    >>> from plants.rotary_vane import RotaryVane
    >>> from sysid.curves import Stribeck
    >>> vane = plant_with_fitted_curves(RotaryVane(), friction=Stribeck(3.1, 39.0, 61.0, 41.0, 0.16))
    >>> vane.params.M_C, vane.params.q1
    (61.0, 2e-12)
    """
    changes: dict[str, Any] = fitted_parameters(plant, friction=friction, leakage=leakage)
    return type(plant)(plant.params.replace(**changes))
