"""Step 2: identification — ARX by structure search, N4SID, PEM refinement, by the plant's recipe.

Every model is estimated on the PRBS record as the plant's :class:`~sysid.recipes.Recipe` says
(order or order range, feedthrough, integrating outputs identified through their rates) and
scored on the two validation records (multisine and steps) by simulation fit (MATLAB's
``compare``, initial state estimated) and by the residual tests (``resid``) on the multisine
record. Only the inputs the rig excites are used (a load torque held at zero carries no
information).
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np

from plants import rig
from sysid import metrics, recipes
from sysid.data import Experiment, select
from sysid.errors import SysIdWarning
from sysid.models import IdentifiedModel, save_model
from sysid.pipeline.context import PlantRun

__all__ = ["run_identification", "excited_inputs"]

VALIDATION = ("multisine", "steps")


def excited_inputs(ctx: PlantRun) -> list[str]:
    """The inputs with a positive rig amplitude, in the plant's order."""
    return rig.excited_inputs(ctx.plant, ctx.plant.rig_defaults.amplitude)


def _records(ctx: PlantRun) -> tuple[Experiment, list[Experiment]]:
    ins = excited_inputs(ctx)
    est = select(ctx.data["prbs"], inputs=ins, states=[])
    val = [select(ctx.data[r], inputs=ins, states=[]) for r in VALIDATION]
    return est, val


def _score(model: IdentifiedModel, val: list[Experiment]) -> dict[str, Any]:
    """Simulation fit per validation record and output, and the worst output's fit."""
    out: dict[str, Any] = {}
    for name, exp in zip(VALIDATION, val, strict=True):
        c = metrics.compare(model, exp)
        out[name] = dict(zip(c.output_names, np.round(c.fit[0], 3).tolist(), strict=True))
    out["min"] = float(min(min(v.values()) for k, v in out.items() if k in VALIDATION))
    return out


def _stable(model: IdentifiedModel) -> bool:
    """Stability of the identified dynamics: for a model with integrated outputs, of its rate
    model (the poles at z = 1 are there by design)."""
    info = model.provenance.get("integrating")
    return bool(info["rate_model_stable"]) if info else model.is_stable()


def run_identification(ctx: PlantRun) -> dict[str, Any]:
    """Identify ARX, N4SID and PEM models by the plant's recipe; save them; return the figures."""
    est, val = _records(ctx)
    recipe = recipes.recipe_for(ctx.name)
    report: dict[str, Any] = {
        "inputs": list(est.input_names),
        "outputs": list(est.output_names),
        "recipe": recipe.to_dict(),
    }
    folder = ctx.folder / "models"
    folder.mkdir(parents=True, exist_ok=True)
    with warnings.catch_warnings():
        # the recipe collects the workbench warnings per method; they go into the report
        warnings.simplefilter("ignore", SysIdWarning)
        res = recipes.identify(est, recipe, val=val, quick=ctx.quick)
    ctx.models["arx"], ctx.models["n4sid"], ctx.models["pem"] = res.arx, res.n4sid, res.pem
    na, nb, nk = res.arx_orders
    integ = list(recipe.integrating)
    def summary(method: str, **extra: Any) -> dict[str, Any]:
        m = getattr(res, method)
        return {**extra, "nx": m.nx, "fit": _score(m, val), "stable": _stable(m), "integrating": integ,
                "warnings": list(res.warnings[method])}  # fmt: skip

    report["arx"] = summary("arx", orders={"na": na, "nb": nb, "nk": nk})
    sel = res.n4sid.provenance.get("order_selection", {})
    report["n4sid"] = {**summary("n4sid"), "order_selection": _selection_summary(sel)}
    report["pem"] = {**summary("pem"), "cost": res.pem.provenance.get("pem", {})}

    for name in ("arx", "n4sid", "pem"):
        save_model(ctx.models[name], folder / f"{name}.json", overwrite=True)
        fit = report[name]["fit"]["min"]
        # a worst fit below 50 % (an error norm above half the output's variation) is flagged
        level = "INFO" if fit >= 50.0 else "WARN"
        ctx.note(level, f"{name} (nx={ctx.models[name].nx}) worst validation fit {fit:.1f} %")
        for w in report[name]["warnings"]:
            ctx.note("WARN", f"{name}: {w}")

    # residual tests of the innovations models on the multisine record
    r = metrics.resid(ctx.models["n4sid"], val[0])
    report["resid"] = {
        "model": "n4sid",
        "record": "multisine",
        "white": dict(zip(r.output_names, r.white.tolist(), strict=True)),
        "whiteness_p": dict(zip(r.output_names, np.round(r.whiteness_p, 4).tolist(), strict=True)),
        "independent": {
            o: dict(zip(r.input_names, r.independent[i].tolist(), strict=True)) for i, o in enumerate(r.output_names)
        },
        "bound_ee": r.bound_ee,
    }
    ctx.signals["validation"] = _validation_signals(ctx, val[0])
    ctx.signals["resid"] = {
        "lags": r.lags,
        "ree": r.ree,
        "reu": r.reu,
        "bound_ee": r.bound_ee,
        "bound_eu": r.bound_eu,
        "outputs": r.output_names,
        "inputs": r.input_names,
    }
    return report


def _selection_summary(sel: Any) -> dict[str, Any]:
    """The order-selection record in plain types (singular values, criteria, the rule's pick)."""
    if not sel:
        return {}
    d = sel.to_dict() if hasattr(sel, "to_dict") else dict(sel)
    return d


def _validation_signals(ctx: PlantRun, exp: Experiment) -> dict[str, Any]:
    """Measured validation outputs and every model's simulation, for the record."""
    sims = {}
    span = np.ptp(exp.y, axis=0) + np.abs(exp.y).max(axis=0)
    for name, model in ctx.models.items():
        c = metrics.compare(model, exp)
        yhat = c.yhat[0]
        # a diverging simulation (an unstable model) would flatten every other series of the plot
        if np.all(np.isfinite(yhat)) and np.all(np.abs(yhat - exp.y.mean(axis=0)) <= 10 * span):
            sims[name] = yhat
        else:
            ctx.note("WARN", f"{name}: simulation diverges on the validation record; not drawn")
    return {"t": exp.t, "y": exp.y, "names": exp.output_names, "units": exp.output_units, "models": sims}
