"""Identification recipes: how to identify each rig plant, and the tools they need.

A :class:`Recipe` is the set of choices a control engineer makes before running ARX, N4SID and
PEM on a plant's records: the model order (or the range the order selection searches and its
criterion), the subspace horizons and weighting, a direct feedthrough, the offset handling,
which outputs are integrators, and how the prediction-error refinement is run. :data:`RECIPES`
holds one per rig plant, with the reasons (measured figures) in :attr:`Recipe.reason`;
:func:`identify` runs a recipe on an estimation record and returns the three models, each
scored on raw data as :func:`sysid.metrics.compare` scores them.

Integrating outputs
-------------------
An output that integrates (the vane angle ``psi``, the servo position ``x``) is a poor target for
a model identified on the output itself: a pole at or next to ``z = 1`` is estimated with an error
that the simulation integrates over the whole record, and the operating point ``(u0, y0)`` taken
as the record means is not an equilibrium (the angle has none). The recipe identifies instead the
backward difference ``d_j(t) = (y_j(t) - y_j(t-1)) / dt`` -- the mean rate over the sample
interval, a stable output -- and integrates the model's rate exactly afterwards, the pole at
``z = 1`` fixed rather than estimated (Ljung, *System Identification*, 2nd ed., 1999, sec. 14.1,
"drifts and detrending": difference the data of an integrating system and integrate the model).

With the rate model ``x(t+1) = A x + B (u - u0) + K e``, ``d = C x + D (u - u0) + e`` and the
integrator state ``z(t) = y_j(t-1) - y0_j``, the model of the raw output is (:func:`integrate`)

    y_j(t) = y0_j + z(t) + dt (C_j x(t) + D_j (u(t) - u0) + b(t)),    z(t+1) = z(t) + dt (C_j x + D_j (u - u0) + b)

where ``b`` is an optional constant rate bias (``drift=True``, ``b(t+1) = b(t)``): the rate error of
the record, such as the velocity that a flow-gain asymmetry adds in proportion to the input's
amplitude (the servo-cylinder's ``sqrt(Ps - pL)`` against ``sqrt(Ps + pL)``), which no linear model
of the input can predict. Its value is an initial state, estimated on each record with the
others, the integrating-disturbance model of offset-free estimation (Pannocchia & Rawlings,
"Disturbance models for offset-free model-predictive control", AIChE J. 49(2), 426-437, 2003).
Outputs that are not integrated may still depend on the integrated levels -- the servo's
force on its position through the load spring (``F = k x + ...``), which a model of the rates
cannot represent. With ``coupling=True`` that dependence, ``y_O(t) += L (y_J(t) - y0_J) + c``, is
fitted on the estimation records, ``y_J(t)`` the integrated outputs of the model's simulation,
by alternating linear least squares in ``(L, c)`` and in the records' initial states (the servo:
``L = 1.6e4 N/m`` against the spring rate ``k = 1.60e4 N/m``). The rate model itself is not
refitted: it has already taken from the coupled outputs what its states can explain of the level.
The operating input is moved to where the identified rate is zero,
``u0' = u0 - G_J(1)^+ mean(d_J)`` (``G(1)`` the steady-state gain, ``+`` the pseudo-inverse), so
that the integrator is at rest at ``u0'``; the other outputs' ``y0`` move by ``G(1) (u0' - u0)``.
The innovations keep their meaning: ``e_{y_j} = dt e_{d_j}``, so ``K`` is scaled by ``1/dt`` in the
rate columns and the integrator states get the unit gain (``z(t+1) = y_j(t) - y0_j`` after the
update), and the rate rows and columns of the noise covariance are scaled by ``dt``. The rate
bias is constant in simulation; in the innovations form it is a random walk that the one-step
predictor forgets over the length ``N`` of the estimation record (gain ``1 / (N dt)`` from the
integrated output's innovation, predictor pole ``1 - 1/N``), so that the predictor and a Kalman
filter built on the model are stable.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, Literal, get_args

import numpy as np
from numpy.typing import NDArray

from sysid import _lti, metrics, pem, subspace
from sysid import arx as arx_mod
from sysid._lti import Offset
from sysid.data import Experiment, as_experiments, thaw
from sysid.errors import DataError, OptionError, SysIdWarning
from sysid.models import IdentifiedModel, statespace

#: largest number of alternating sweeps of the level-coupling least squares
COUPLING_SWEEPS = 50

__all__ = [
    "Recipe",
    "RECIPES",
    "DEFAULT_RECIPE",
    "recipe_for",
    "difference",
    "integrate",
    "identify",
    "RecipeModels",
]


@dataclass(frozen=True)
class Recipe:
    """How to identify one plant (see the module docstring).

    Attributes
    ----------
    order : int or "auto"
        N4SID (and PEM) model order; ``"auto"``: picked by ``criterion`` among ``orders``. With
        integrating outputs it is the order of the rate model (the model has one more state per
        integrating output, two with ``drift``).
    orders : (int, int)
        Smallest and largest order the N4SID order selection considers (inclusive).
    criterion : {"bic", "aic", "val", "gap"}
        N4SID order-selection rule (:func:`sysid.subspace.n4sid`).
    weighting : {"moesp", "cva", "n4sid"}
    horizon : int, (int, int) or None
        N4SID past/future horizons (``None``: chosen from the data).
    feedthrough : bool
        Estimate a direct feedthrough ``D`` (and ARX terms at lag 0): for outputs that are
        algebraic functions of an input, as the air outlet temperatures of a heat exchanger of
        its air flow.
    offset : {"mean", "linear", "none"}
        Operating-point handling of every method.
    integrating : tuple of str
        Outputs modelled through their backward difference and integrated (module docstring).
    drift : bool
        With ``integrating``: a constant rate bias per integrating output, estimated per record.
    coupling : bool
        With ``integrating``: the other outputs depend on the integrated levels (a spring force
        on a position), fitted by least squares after the integration.
    arx_orders : (int, int)
        ARX structure grid ``na = nb`` in this range (inclusive), scored by ``arx_criterion``.
    arx_criterion : {"aic", "bic", "fpe"}
    pem_focus : {"simulation", "prediction"}
    pem_iterations, pem_restarts : int
        :func:`sysid.pem.pem`'s ``max_iter`` and ``restarts``.
    reason : str
        Why these choices (measured figures).
    """

    order: int | Literal["auto"] = "auto"
    orders: tuple[int, int] = (1, 10)
    criterion: subspace.Criterion = "bic"
    weighting: subspace.Weighting = "moesp"
    horizon: int | tuple[int, int] | None = None
    feedthrough: bool = False
    offset: Offset = "mean"
    integrating: tuple[str, ...] = ()
    drift: bool = False
    coupling: bool = False
    arx_orders: tuple[int, int] = (1, 5)
    arx_criterion: Literal["aic", "bic", "fpe"] = "bic"
    pem_focus: pem.Focus = "simulation"
    pem_iterations: int = 100
    pem_restarts: int = 3
    reason: str = ""

    def __post_init__(self) -> None:
        if not (
            self.order == "auto"
            or (isinstance(self.order, int) and not isinstance(self.order, bool) and self.order >= 1)
        ):
            raise OptionError(f"recipe order={self.order!r} must be a positive integer or 'auto'")
        for name in ("orders", "arx_orders"):
            lo, hi = getattr(self, name)
            if not (isinstance(lo, int) and isinstance(hi, int) and 1 <= lo <= hi):
                raise OptionError(f"recipe {name}={getattr(self, name)!r} must be (lo, hi) with 1 <= lo <= hi")
        if self.arx_criterion not in ("aic", "bic", "fpe"):
            raise OptionError(f"recipe arx_criterion={self.arx_criterion!r} must be 'aic', 'bic' or 'fpe'")
        choices = {
            "criterion": subspace.CRITERIA,
            "weighting": subspace.WEIGHTINGS,
            "offset": get_args(_lti.Offset),
            "pem_focus": get_args(pem.Focus),
        }
        for name, allowed in choices.items():
            if getattr(self, name) not in allowed:
                raise OptionError(f"recipe {name}={getattr(self, name)!r} must be one of {', '.join(allowed)}")
        for name in ("feedthrough", "drift", "coupling"):
            if not isinstance(getattr(self, name), bool):
                raise OptionError(f"recipe {name}={getattr(self, name)!r} must be True or False")
        if isinstance(self.integrating, str) or not all(isinstance(n, str) for n in self.integrating):
            raise OptionError(f"recipe integrating={self.integrating!r} must be a tuple of output names")
        object.__setattr__(self, "integrating", tuple(self.integrating))
        if (self.drift or self.coupling) and not self.integrating:
            raise OptionError("recipe drift=True or coupling=True needs integrating outputs")
        _lti.check_int("pem_iterations", self.pem_iterations, 1)
        _lti.check_int("pem_restarts", self.pem_restarts, 1)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary (stored in the models' provenance and the run report)."""
        return {
            "order": self.order,
            "orders": list(self.orders),
            "criterion": self.criterion,
            "weighting": self.weighting,
            "horizon": self.horizon if self.horizon is None or isinstance(self.horizon, int) else list(self.horizon),
            "feedthrough": self.feedthrough,
            "offset": self.offset,
            "integrating": list(self.integrating),
            "drift": self.drift,
            "coupling": self.coupling,
            "arx_orders": list(self.arx_orders),
            "arx_criterion": self.arx_criterion,
            "pem_focus": self.pem_focus,
            "pem_iterations": self.pem_iterations,
            "pem_restarts": self.pem_restarts,
            "reason": self.reason,
        }


#: the recipe of a plant that has none in :data:`RECIPES` (the toolbox defaults)
DEFAULT_RECIPE = Recipe(reason="toolbox defaults: N4SID order by BIC in 1..10, PEM on the simulation error")

#: plant registry name -> recipe. Figures: validation fits [%] of the N4SID model on the multisine
#: and steps records of the shipped datasets (``plants.standard``), simulation, initial state
#: estimated; "noise-free" fits are against the outputs without sensor noise.
RECIPES: Mapping[str, Recipe] = MappingProxyType(
    {
        "servo_cylinder": Recipe(
            order=3,
            integrating=("x",),
            drift=True,
            coupling=True,
            reason=(
                "x integrates the valve flow (creep pole -0.0038/s, |z| = 1 - 4e-6): identified on x it "
                "drifts (x fit -24 % on the multisine, 61 % on the steps); as the rate of x with the pole "
                "at z = 1 fixed, a rate bias and the force's spring coupling (L = 1.64e4 N/m, k = 1.60e4 "
                "N/m): x 18 % / 94 %, F 32 % / 53 %, v 44 % / 76 %. Order 3 = the slow states of the R4 "
                "reduction without x (v, pL, xv). Coulomb friction (120 N, reversing at every PRBS "
                "switch) bounds F and v: the best 4th-order linear model fitted to the multisine record "
                "itself reaches F 59 %, v 63 %; without friction a 4th-order N4SID model reaches F 85 %. The "
                "multisine x is dominated by the flow-gain asymmetry's drift, which no linear model "
                "of the input has."
            ),
        ),
        "rotary_vane": Recipe(
            order=3,
            integrating=("psi",),
            drift=True,
            reason=(
                "psi is the integral of omega (no equilibrium): identified on psi the fit is -143 % "
                "(multisine); as the rate of psi with the pole at z = 1 fixed and a rate bias: psi "
                "99 % / 98 %, omega 82 % / 88 %, p 48 % / 37 %. The pressure is dominated by the "
                "Stribeck friction torque (M_C + M_H = 100 N m = 0.67 MPa at every reversal of omega): "
                "the best linear model fitted to each validation record itself reaches p 51 % / 41 %. "
                "Order 3: the hydraulic mode (omega, p) and one friction lag; BIC picks 7 on the "
                "friction residuals (same fits, PEM 8x slower) and an unstable 8 on the quick records."
            ),
        ),
        "swashplate_pump": Recipe(
            order="auto",
            reason=(
                "BIC over orders 1..10 picks 9 on the rig's +/-6 V record: theta 88 % / 81 %, P 90 % / "
                "82 %, Q_out 85 % / 81 % (multisine / steps; noise ceilings 91-100 %). At PLANTS.md's "
                "+/-2 V it picked 3 and fitted theta 64 % / 45 %: Coulomb friction (0.36 N m, a dead "
                "band of +/-4.9 mrad against theta's +/-21 mrad) dominated, and the best linear model "
                "fitted to the steps record itself reached 63 % (without friction 94-97 %); hence the "
                "rig's +/-6 V (plants/swashplate_pump.py)."
            ),
        ),
        "quarter_car": Recipe(
            order=6,
            integrating=("d",),
            drift=True,
            coupling=True,
            pem_iterations=40,
            pem_restarts=1,
            reason=(
                "the deflection integrates the valve flow (creep pole -0.0033/s): identified on d, "
                "PEM moves the creep pole to 0.99988 and d falls to 35 % on the multisine; as the "
                "rate of d with the pole at z = 1 fixed, a rate bias and the spring coupling of "
                "a_s, a_u, tyre and F to d, N4SID gives 85-97 % and PEM 92-98 % on every output. "
                "Order 6, the plant's, for the rate model; PEM converges within 40 evaluations on one "
                "chart (the figures of 3 charts x 100 to 0.1 point)."
            ),
        ),
        "bicycle": Recipe(
            order=2,
            feedthrough=True,
            reason=(
                "the lateral acceleration is algebraic in the steering angle (front tyre force, "
                "D = 102 m/s^2 per rad): without D a_y fits -9 % / 16 %, with it 91 % / 92 % (at "
                "the gyro and accelerometer noise ceilings); order 2, the single-track model's "
                "(v, r). v fits 29 % / 12 %: its speed-over-ground sensor (0.02 m/s against v's "
                "deviations of 0.028 / 0.023 m/s) allows no more; noise-free 99 % / 97 %."
            ),
        ),
        "vapor_compression": Recipe(
            order=5,
            feedthrough=True,
            reason=(
                "the air outlet temperatures are algebraic in the air flows (dT_air_e/dm_ae = 7.8 K "
                "s/kg, dT_air_c/dm_ac = -2.7 K s/kg, 50 % and 40 % of their PRBS variation): without "
                "D the 5th-order model fits T_air_e 63 %, T_air_c 59 % noise-free; with D 94 % / 95 %. "
                "Order 5: the article's and the SP5* reduction's (balanced truncation of the "
                "linearisation to 5 states fits 91-97 % noise-free). Measured: 89-95 % on every output "
                "of both validation records, within 1-4 points of the sensors' noise ceilings (1 Hz "
                "means of a 1 kHz acquisition). With per-reading noise (0.05 K thermocouples, 1.5 kPa on "
                "Pc) the sensors alone would cap T_air_c at 69 % / 61 % and Pc at 77 % / 75 %."
            ),
        ),
    }
)


def recipe_for(plant: str) -> Recipe:
    """The recipe of a plant (:data:`DEFAULT_RECIPE` for one that has none)."""
    if not isinstance(plant, str):
        raise OptionError(f"plant must be a registry name (str), got {type(plant).__name__}")
    return RECIPES.get(plant, DEFAULT_RECIPE)


# ---------------------------------------------------------------------------------------------
# integrating outputs
# ---------------------------------------------------------------------------------------------
def _indices(names: Sequence[str], available: Sequence[str], what: str) -> list[int]:
    if isinstance(names, str):
        names = [names]
    out = []
    for n in names:
        if n not in available:
            raise DataError(f"{what} {n!r} is not an output; outputs are {list(available)}")
        out.append(list(available).index(n))
    if len(set(out)) != len(out):
        raise OptionError(f"{what} {list(names)} names an output twice")
    return out


def difference(data: Experiment | Sequence[Experiment], outputs: Sequence[str]) -> list[Experiment]:
    """Replace integrating outputs by their backward difference ``(y(t) - y(t-1)) / dt``.

    Parameters
    ----------
    data : Experiment or sequence of Experiment
    outputs : sequence of str
        Output names to difference (their unit becomes ``unit/s``).

    Returns
    -------
    list of Experiment
        One per record, one sample shorter (the first sample has no difference); inputs and the
        other outputs are the samples ``1 .. N-1``. The operation is recorded in
        ``meta["history"]``.
    """
    exps = as_experiments(data)
    idx = _indices(outputs, exps[0].output_names, "integrating output")
    out = []
    for e in exps:
        if e.N < 3:
            raise DataError(f"a record of {e.N} samples is too short to difference; give at least 3")
        y = np.array(e.y[1:], dtype=float)
        y[:, idx] = np.diff(e.y[:, idx], axis=0) / e.dt
        units = list(e.output_units)
        for j in idx:
            units[j] = f"{units[j]}/s" if units[j] else "1/s"
        meta = thaw(e.meta)
        meta["history"] = [*meta.get("history", []), {"op": "difference", "outputs": [e.output_names[j] for j in idx]}]
        out.append(
            e.replace(
                u=e.u[1:],
                y=y,
                t0=e.t0 + e.dt,
                output_units=units,
                meta=meta,
                x_true=None if e.x_true is None else e.x_true[1:],
            )
        )
    return out


def integrate(
    model: IdentifiedModel,
    outputs: Sequence[str],
    data: Experiment | Sequence[Experiment],
    *,
    drift: bool = False,
    coupling: bool = False,
    val: Experiment | Sequence[Experiment] | None = None,
) -> IdentifiedModel:
    """The model of the raw outputs from a model of their differences (module docstring).

    Parameters
    ----------
    model : IdentifiedModel
        Identified on :func:`difference` records of ``data`` (its ``outputs`` are rates).
    outputs : sequence of str
        The differenced outputs, to integrate.
    data : Experiment or sequence of Experiment
        The raw estimation records: the operating level ``y0`` of the integrated outputs (their
        mean), the stored initial state and the estimation fit.
    drift : bool
        Add a constant rate-bias state per integrated output.
    coupling : bool
        Let the other outputs depend on the levels of the integrated ones (module docstring).
    val : Experiment or sequence of Experiment, optional
        Raw validation records for ``fit["validation"]``.

    Returns
    -------
    IdentifiedModel
        States ``x1..xn`` of the rate model, then ``<name>_int`` (and ``<name>_rate_bias``) per
        integrated output; ``orders = {"nx": ..., "rate_order": n}``; ``provenance["integrating"]``
        holds the outputs, the drift flag, the shift of the operating input and whether the rate
        model is stable. Fits are on the raw records, as :func:`sysid.metrics.compare` gives them.
    """
    if not isinstance(model, IdentifiedModel):
        raise OptionError(f"model must be an IdentifiedModel, got {type(model).__name__}")
    exps = as_experiments(data)
    J = _indices(outputs, model.output_names, "integrating output")
    if tuple(exps[0].output_names) != tuple(model.output_names) or tuple(exps[0].input_names) != tuple(
        model.input_names
    ):
        raise DataError(
            f"data have channels {list(exps[0].input_names)} -> {list(exps[0].output_names)} but the model "
            f"{list(model.input_names)} -> {list(model.output_names)}; give the raw records of the model's channels"
        )
    A, B, C, D = model.A, model.B, model.C, model.D
    K, Lam = np.asarray(model.K), np.asarray(model.noise_cov)
    n, ny, nu, m = model.nx, model.ny, model.nu, len(J)
    dt = model.dt
    O = [i for i in range(ny) if i not in J]
    # the operating input where the identified rates are zero: G_J(1) du = -y0_J
    try:
        G1 = C @ np.linalg.solve(np.eye(n) - A, B) + D if n else D.copy()
    except np.linalg.LinAlgError:
        G1 = None
    y0 = np.array(model.y0, dtype=float)
    if G1 is not None and np.all(np.isfinite(G1)):
        du = np.linalg.lstsq(G1[J], -y0[J], rcond=1e-10)[0]
    else:
        du = np.zeros(nu)
    u0 = np.asarray(model.u0) + du
    y0 = y0 + (G1 @ du if G1 is not None else 0.0)
    N_tot = sum(e.N for e in exps)
    y0[J] = sum(_lti.colwise(np.sum, e.y[:, J]) for e in exps) / N_tot
    # augmented matrices: states [x, z, (b)]
    nb = m if drift else 0
    na = n + m + nb
    Aa = np.zeros((na, na))
    Aa[:n, :n] = A
    Aa[n : n + m, :n] = dt * C[J]
    Aa[n : n + m, n : n + m] = np.eye(m)
    Ba = np.zeros((na, nu))
    Ba[:n] = B
    Ba[n : n + m] = dt * D[J]
    Ca = np.zeros((ny, na))
    Ca[O, :n] = C[O]
    Ca[J, :n] = dt * C[J]
    Ca[J, n : n + m] = np.eye(m)
    Da = D.copy()
    Da[J] = dt * D[J]
    if drift:
        Aa[n : n + m, n + m :] = dt * np.eye(m)
        Aa[n + m :, n + m :] = np.eye(m)
        Ca[J, n + m :] = dt * np.eye(m)
    # innovations: e_y = S e_d with S = dt on the integrated outputs
    s = np.ones(ny)
    s[J] = dt
    Ka = np.zeros((na, ny))
    Ka[:n] = K / s[None, :]
    Ka[n + np.arange(m), J] = 1.0
    if drift:
        # the rate bias as a random walk the predictor forgets over one estimation record:
        # b(t+1) = b(t) + e_y(t) / (N dt), a predictor pole at 1 - 1/N (module docstring)
        Ka[n + m + np.arange(m), J] = 1.0 / (max(e.N for e in exps) * dt)
    Lama = Lam * np.outer(s, s)
    names = [f"x{i + 1}" for i in range(n)] + [f"{model.output_names[j]}_int" for j in J]
    names += [f"{model.output_names[j]}_rate_bias" for j in J] if drift else []
    sys = statespace(
        Aa, Ba, Ca, Da, dt, input_names=model.input_names, output_names=model.output_names, state_names=names
    )
    units = list(exps[0].output_units)  # the raw records' (the rate model's carry a "/s")
    info = {
        "outputs": [model.output_names[j] for j in J],
        "drift": bool(drift),
        "u0_shift": du.tolist(),
        "rate_model_stable": model.is_stable(),
        "rate_model_fit": thaw(model.fit),
    }
    out = IdentifiedModel(
        sys=sys,
        K=Ka,
        noise_cov=Lama,
        u0=u0,
        y0=y0,
        input_units=model.input_units,
        output_units=tuple(units),
        method=model.method,
        orders={**thaw(model.orders), "nx": na, "rate_order": n},
        fit={},
        provenance={**thaw(model.provenance), "integrating": info},
    )
    if coupling and O:
        L, c = _level_coupling(out, exps, O, J)
        # y_O += L (yhat_J - y0_J) + c: the integrated outputs' rows, weighted by L
        Ca[O] += L @ Ca[J]
        Da[O] += L @ Da[J]
        y0[O] += c
        info["coupling"] = {
            model.output_names[o]: dict(zip(info["outputs"], L[k].tolist(), strict=True)) for k, o in enumerate(O)
        }
        sys = statespace(
            Aa, Ba, Ca, Da, dt, input_names=model.input_names, output_names=model.output_names, state_names=names
        )
        out = out.replace(sys=sys, y0=y0, provenance={**thaw(out.provenance), "integrating": info})
    est = metrics.compare(out, exps)
    fit: dict[str, Any] = {
        "kind": "simulation, initial state estimated",
        "estimation": dict(zip(out.output_names, est.pooled_fit.tolist(), strict=True)),
        "estimation_rmse": dict(zip(out.output_names, est.pooled_rmse.tolist(), strict=True)),
    }
    if val is not None:
        cmp = metrics.compare(out, val)
        fit["validation"] = dict(zip(out.output_names, cmp.pooled_fit.tolist(), strict=True))
        fit["validation_rmse"] = dict(zip(out.output_names, cmp.pooled_rmse.tolist(), strict=True))
    # the rate model's stability record and initial states do not describe the integrated model
    prov = {
        **thaw(out.provenance),
        "stable": False,
        "spectral_radius": _lti.spectral_radius(Aa),
        "x0_per_experiment": est.x0.tolist(),
    }
    return out.replace(x0=est.x0[0], fit=fit, provenance=prov)


def _level_coupling(
    model: IdentifiedModel, exps: Sequence[Experiment], O: list[int], J: list[int]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Least-squares coupling ``L`` (len(O), len(J)) and offset ``c`` of the other outputs to the
    levels of the integrated ones, ``y_O(t) = yhat_O(t) + L (yhat_J(t) - y0_J) + c`` with ``yhat``
    the model's simulation, jointly with the initial states of the records.

    The criterion (compare's: squared errors weighted by ``1 / std`` of each output) is linear in
    ``(L, c)`` for given initial states and in the initial states for given ``(L, c)``: it is
    minimised by alternating the two linear least-squares problems (block coordinate descent,
    each sweep lowers it), from ``L = 0``, until ``L`` changes by less than 1e-10 relative (at most
    :data:`COUPLING_SWEEPS` sweeps). The simulation from rest and the free responses ``C A^t`` of
    every record are computed once: ``yhat = yhat(0) + Phi x0`` (memory O(N ny nx)).
    """
    A, B, C, D = model.A, model.B, model.C, model.D
    n = A.shape[0]
    rec = _lti.Recursion(A)
    data = []
    for e in exps:
        u, y = e.u - model.u0, e.y - model.y0
        yh0 = _lti.simulate(A, B, C, D, u, rec=rec)[0]
        Phi = np.empty((e.N, C.shape[0], n))
        for t0, X in _lti._free_blocks(A, e.N, rec):
            b = X.shape[2]
            Phi[t0 : t0 + b] = np.tensordot(C, X, axes=1).transpose(2, 0, 1)
            last = t0 + b
        Phi[last:] = 0.0  # decayed below DECAY_RTOL of its peak
        data.append((y, yh0, Phi, _lti.output_weights(y)))
    L = np.zeros((len(O), len(J)))
    c = np.zeros(len(O))
    for _ in range(COUPLING_SWEEPS):
        rows_l, rows_r = [], []
        for y, yh0, Phi, w in data:
            # the coupled model's simulation is affine in x0: yhat0_c + Phi_c x0
            yc, Pc = yh0.copy(), Phi.copy()
            yc[:, O] += yh0[:, J] @ L.T + c
            Pc[:, O] += np.einsum("kj,tjn->tkn", L, Phi[:, J])
            x0 = _lti.lsq((Pc * w[None, :, None]).reshape(-1, n), ((y - yc) * w).reshape(-1))
            yh = yh0 + Phi @ x0
            rows_l.append(yh[:, J])
            rows_r.append(y[:, O] - yh[:, O])
        lev = np.concatenate(rows_l)
        theta = _lti.lsq(np.hstack([lev, np.ones((lev.shape[0], 1))]), np.concatenate(rows_r))
        L_new, c = theta[: len(J)].T, theta[len(J)]
        done = np.max(np.abs(L_new - L)) <= 1e-10 * max(float(np.max(np.abs(L_new))), np.finfo(float).tiny)
        L = L_new
        if done:
            break
    return L, c


# ---------------------------------------------------------------------------------------------
# running a recipe
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True, eq=False)
class RecipeModels:
    """The three models of a recipe and how they were got.

    Attributes
    ----------
    recipe : Recipe
    arx, n4sid, pem : IdentifiedModel
        On the raw channels of the estimation record (integrating outputs integrated).
    arx_orders : (int, int, int)
        ``(na, nb, nk)`` picked by the structure search.
    arx_structures : ARXStructures
    warnings : mapping method -> tuple of str
        The workbench warnings (:class:`~sysid.errors.SysIdWarning`) each method raised.
    """

    recipe: Recipe
    arx: IdentifiedModel
    n4sid: IdentifiedModel
    pem: IdentifiedModel
    arx_orders: tuple[int, int, int]
    arx_structures: Any
    warnings: Mapping[str, tuple[str, ...]] = field(default_factory=dict)


def _caught(fn: Any, *args: Any, **kw: Any) -> tuple[Any, tuple[str, ...]]:
    """Call ``fn``, collecting (not showing) the workbench warnings it raises."""
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always", SysIdWarning)
        out = fn(*args, **kw)
    return out, tuple(f"{type(x.message).__name__}: {x.message}" for x in w if issubclass(x.category, SysIdWarning))


def identify(
    data: Experiment | Sequence[Experiment],
    recipe: Recipe,
    *,
    val: Experiment | Sequence[Experiment] | None = None,
    quick: bool = False,
) -> RecipeModels:
    """Run a recipe: ARX by structure search, N4SID, PEM refinement of the N4SID model.

    Parameters
    ----------
    data : Experiment or sequence of Experiment
        Raw estimation records with the channels to model.
    recipe : Recipe
    val : Experiment or sequence of Experiment, optional
        Raw validation records: scored into every model's ``fit["validation"]`` and, with
        ``recipe.criterion == "val"``, used by the order selection.
    quick : bool
        Smaller searches: ARX grid up to ``na = nb = 3``, N4SID orders up to 8, PEM with 30
        evaluations and one chart.

    Returns
    -------
    RecipeModels
        The warnings each method raised are collected in it (not shown).
    """
    if not isinstance(recipe, Recipe):
        raise OptionError(f"recipe must be a sysid.recipes.Recipe, got {type(recipe).__name__}")
    exps = as_experiments(data)
    vals = None if val is None else as_experiments(val)
    integ = recipe.integrating
    est = difference(exps, integ) if integ else exps
    vest = None if vals is None else (difference(vals, integ) if integ else vals)

    def finish(model: IdentifiedModel) -> IdentifiedModel:
        model = (
            integrate(model, integ, exps, drift=recipe.drift, coupling=recipe.coupling, val=vals) if integ else model
        )
        return model.replace(provenance={**thaw(model.provenance), "recipe": recipe.to_dict()})

    # ARX: na = nb over the grid, one delay (0 with a feedthrough), scored as MATLAB's selstruc
    lo, hi = recipe.arx_orders
    grid = range(lo, max(lo, min(hi, 3) if quick else hi) + 1)
    nk = 0 if recipe.feedthrough else 1
    structs, w_s = _caught(arx_mod.arxstruc, est, na=grid, nb=grid, nk=nk, offset=recipe.offset)
    na, nb, nk_ = arx_mod.selstruc(structs, recipe.arx_criterion)
    res, w_a = _caught(arx_mod.arx, est, na, nb, nk_, offset=recipe.offset, val=vest)
    arx_model, w_ai = _caught(finish, res.model)

    # N4SID
    kw: dict[str, Any] = {
        "weighting": recipe.weighting,
        "horizon": recipe.horizon,
        "feedthrough": recipe.feedthrough,
        "offset": recipe.offset,
        "val": vest,
    }
    if recipe.order == "auto":
        olo, ohi = recipe.orders
        kw.update(orders=range(olo, max(olo, min(ohi, 8) if quick else ohi) + 1), criterion=recipe.criterion)
    m, w_n = _caught(subspace.n4sid, est, recipe.order, **kw)

    # PEM from the N4SID model (a stable one: the simulation error of an unstable start diverges)
    start = m if m.is_stable() or recipe.pem_focus == "prediction" else None
    w_p: tuple[str, ...] = ()
    if start is None:
        start, w_p = _caught(subspace.n4sid, est, m.nx, **{**kw, "stable": True, "orders": None})
    p, w_p2 = _caught(
        pem.pem,
        est,
        start,
        focus=recipe.pem_focus,
        feedthrough=recipe.feedthrough,
        max_iter=30 if quick else recipe.pem_iterations,
        restarts=1 if quick else recipe.pem_restarts,
        val=vest,
    )
    n4_model, w_ni = _caught(finish, m)
    pem_model, w_pi = _caught(finish, p)
    return RecipeModels(
        recipe=recipe,
        arx=arx_model,
        n4sid=n4_model,
        pem=pem_model,
        arx_orders=(int(na), int(nb), int(nk_)),
        arx_structures=structs,
        warnings={"arx": w_s + w_a + w_ai, "n4sid": w_n + w_ni, "pem": w_p + w_p2 + w_pi},
    )
