"""Step 3: reduction of the plant's linearisation — singular perturbation on physical states
(the plant's recommended split, on its quasi-steady and, where it exists, its invariant slow
manifold) beside balanced residualisation to the same order — and the frequency responses of
full, reduced and identified models.
"""

from __future__ import annotations

from typing import Any

import control
import numpy as np

import reduction
from reduction.plants import plant_splits
from sysid.errors import OptionError, SolverError
from sysid.models import statespace
from sysid.pipeline.context import PlantRun
from sysid.pipeline.identify import excited_inputs

__all__ = ["run_reduction"]

def _figures(cmp: reduction.Comparison, w_max: float) -> dict[str, Any]:
    return {
        "freq_rel_error_pct": 100 * cmp.max_rel_error(w_max),
        # nan when ||G||inf is infinite (an integrator, unstable modes): then the absolute error
        "hinf_error_rel": cmp.hinf_error / cmp.hinf_full if 0 < cmp.hinf_full < float("inf") else float("nan"),
        "hinf_error": cmp.hinf_error,
        "bandwidth_10pct": cmp.bandwidth,
        "step_max_error_pct": {o: float(np.max(cmp.step_max_error_pct[k])) for k, o in enumerate(cmp.output_names)},
        "step_nrmse_fit": {o: float(np.max(cmp.step_nrmse_fit[k])) for k, o in enumerate(cmp.output_names)},
    }


def run_reduction(ctx: PlantRun) -> dict[str, Any]:
    """Reduce the linearisation at the operating point; compare; keep the Bode data for the record."""
    plant = ctx.plant
    rd = plant.rig_defaults
    ins = excited_inputs(ctx)
    op = plant.operating_point() if not rd.u0 else plant.operating_point(rd.operating_input(plant))
    full_all = plant.linearize(op)
    cols = [plant.index("input", n) for n in ins]  # the excited inputs only
    full = statespace(full_all.A, np.asarray(full_all.B)[:, cols], full_all.C, np.asarray(full_all.D)[:, cols], 0,
                      input_names=ins, output_names=full_all.output_labels, state_names=full_all.state_labels,
                      name=plant.name)
    if plant.default_split is None and not plant.fast_states:
        reason = f"{plant.name} has no fast/slow split ({plant.nx} states, one time scale)"
        return {"available": False, "reason": reason}
    split_name = plant.default_split or "fast_states"
    split = plant.split()
    coords = plant.fast_coordinates(op=op)
    sp = reduction.residualize(full, split.fast, coordinates=coords or None)
    order = sp.sys.nstates
    # compare in the plant's own scales (each input and output divided by its typical variation),
    # so that no output is weighed by its unit (Pa against m), and over the band the reduction is
    # meant for: a decade below the slowest removed (boundary-layer) mode
    su = plant.input_scale[cols]
    sy = plant.output_scale
    fast = sp.timescale.fast_rate if sp.timescale is not None else 0.0
    w_max = min(0.1 * fast if fast > 0 else np.inf, np.pi / rd.dt)
    grid = np.logspace(np.log10(w_max) - 3, np.log10(w_max) + 1, 400)
    # balanced reduction of the scaled model, the one it is scored on: Hankel singular values
    # depend on the input and output units, so balancing in physical units would weigh a pressure
    # in Pa against a position in m; its HSVs and a-priori bound then refer to the scaled model too
    scales = {"input_scales": su, "output_scales": sy}
    try:
        bt = reduction.balanced_reduction(full, order, method="residualize", unstable="keep", **scales)
    except SolverError:
        # DC-matching needs an invertible A22 of the balanced realisation; plain truncation does not
        bt = reduction.balanced_reduction(full, order, method="truncate", unstable="keep", **scales)
    cmps: dict[str, reduction.Comparison] = {}

    def row(key: str, red: reduction.Reduction, **extra: Any) -> dict[str, Any]:
        """A reduction's line of the report: its states, poles and comparison with the full model."""
        cmps[key] = reduction.compare(full, red.sys, omega=grid, **scales)
        return {"n_full": full.nstates, "n_reduced": red.order, "kept": list(red.kept), **extra,
                "poles": _poles(red.sys), **_figures(cmps[key], w_max)}  # fmt: skip

    report: dict[str, Any] = {
        "operating_point": op.as_dict(),
        "poles_full": _poles(full),
        "split": split_name,
        "band_rad_s": w_max,
        "scales": {"inputs": dict(zip(ins, su.tolist(), strict=True)),
                   "outputs": dict(zip(plant.output_names, sy.tolist(), strict=True))},
        "sp": row("sp", sp, removed=list(sp.removed), epsilon=getattr(sp.timescale, "epsilon", None)),
        "bt": row("bt", bt, method=bt.method, error_bound=bt.error_bound),
    }
    # the same split on its invariant slow manifold (the full model's slow poles exactly), where
    # the time scales allow one (reduction.singular_perturbation)
    spi = None
    try:
        spi = reduction.residualize(full, split.fast, coordinates=coords or None, manifold="invariant")
    except SolverError as e:
        report["sp_invariant"] = {"available": False, "reason": str(e)}
    else:
        report["sp_invariant"] = {"available": True, **row("sp_invariant", spi)}
    ctx.signals["steps"] = _split_steps(ctx, full, op, split_name, sp, spi, float(su[0]), float(cmps["sp"].t[-1]))
    ctx.models["sp"] = sp  # type: ignore[assignment]
    ctx.models["bt"] = bt  # type: ignore[assignment]
    hsv = np.asarray(bt.hsv, dtype=float)
    report["hsv"] = hsv.tolist()
    ctx.signals["hsv"] = hsv
    level = "INFO" if report["sp"]["freq_rel_error_pct"] <= 10.0 else "WARN"  # the 10 % of the band's definition
    ctx.note(level, f"SP ({split_name}) {full.nstates}->{order} states kept {', '.join(sp.kept)}: "
             f"FRF error {report['sp']['freq_rel_error_pct']:.2f} % below {w_max / 2 / np.pi:.3g} Hz "
             "(outputs in their typical scales)")
    # Bode of the first excited input to the first output: full, SP, BT and the identified N4SID model
    w = np.logspace(np.log10(w_max) - 4, np.log10(np.pi / rd.dt), 300)
    G = {
        "full": reduction.freqresp(full, w)[:, 0, 0],
        "reduced": reduction.freqresp(sp.sys, w)[:, 0, 0],
        "bt": reduction.freqresp(bt.sys, w)[:, 0, 0],
    }
    ident = ctx.models.get("n4sid")
    if ident is not None:
        G["identified"] = reduction.freqresp(ident.sys, w)[:, 0, 0]
    ctx.signals["bode"] = {"w": w, "G": G, "input": ins[0], "output": plant.output_names[0]}
    return report


def _split_steps(ctx: PlantRun, full: Any, op: Any, default: str, reduced: Any, invariant: Any, step: float,
                 t_final: float) -> dict[str, Any]:
    """Step of the first excited input (one typical variation, ``step``) on the first output: the
    full linearisation, the default split (``reduced``, the Bode plot's), every other named split
    of the plant on its quasi-steady manifold, and the default split on its invariant one
    (PLANTS.md's splits side by side: e.g. the superheat jump that makes the vapour-compression
    walls-only split fail). Deviations from the operating point."""
    t = np.linspace(0.0, t_final, 400)
    u = np.zeros((full.ninputs, t.size))
    u[0] = step
    models: dict[str, Any] = {default: reduced.sys}
    for name, sp in plant_splits(ctx.plant, op).items():
        if name == default or set(sp.fast) == set(reduced.removed):
            continue  # the default split, already shown
        try:
            models[name] = reduction.residualize(full, sp.fast, coordinates=sp.coordinates or None,
                                                 slow=sp.slow or None).sys
        except (OptionError, SolverError) as e:  # a split that does not residualise here: say so
            ctx.note("WARN", f"split {name} left out of the step plot: {e}")
    if invariant is not None:
        models[f"{default} invariant"] = invariant.sys
    y = {"full": np.asarray(control.forced_response(full, T=t, U=u, squeeze=False).outputs)[0]}
    for name, m in models.items():
        y[name] = np.asarray(control.forced_response(m, T=t, U=u, squeeze=False).outputs)[0]
    plant = ctx.plant
    return {"t": t, "y": y, "default": default, "input": full.input_labels[0], "output": full.output_labels[0],
            "unit": plant.output_units[0], "input_unit": plant.input_units[plant.index("input", full.input_labels[0])],
            "step": step}


def _poles(sys: Any) -> list[dict[str, float]]:
    p = np.linalg.eigvals(np.asarray(sys.A)) if sys.nstates else np.zeros(0)
    p = p[np.lexsort((p.imag, np.abs(p)))]
    return [{"re": float(z.real), "im": float(z.imag)} for z in p]
