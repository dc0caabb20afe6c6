"""The Rerun record of a run: each plant's signals mapped onto the entity layout of
:mod:`sysid.viz.rerun_log` (which is the only module that talks to rerun)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from sysid.pipeline.context import PlantRun
from sysid.viz.rerun_log import Curve, PlantLayout, Recorder, workbench_blueprint

__all__ = ["write_record", "layout_of"]


def layout_of(ctx: PlantRun) -> PlantLayout:
    """The tab of one plant: which views exist follows from what the run produced."""
    s = ctx.signals
    panels = ["summary"]
    if "resid" in s:
        panels.append("residuals")
    if "hsv" in s:
        panels.append("hsv")
    if "bode" in s:
        panels.append("bode")
    if "steps" in s:
        panels.append("steps")
    if "curves" in s:
        panels.append("curves")
    val = s.get("validation", {})
    est = s.get("estimation", {})
    cl = s.get("closed_loop", {})
    return PlantLayout(
        name=ctx.name,
        outputs=tuple(val.get("names", ())),
        inputs=tuple(s.get("inputs", {}).get("names", ())),
        states=tuple(est.get("states", ())),
        closed_loop=tuple(cl.get("names", ())),
        panels=tuple(panels),
    )


def write_record(path: Path, run_name: str, runs: list[PlantRun], summary_md: dict[str, str],
                 log: list[tuple[str, str]], *, overwrite: bool) -> None:
    """Write ``workbench.rrd`` for all plants of the run."""
    bp = workbench_blueprint([layout_of(c) for c in runs])
    with Recorder(path, recording_id=run_name, blueprint=bp, overwrite=overwrite) as rec:
        for ctx in runs:
            _log_plant(rec, ctx, summary_md.get(ctx.name, ""))
        rec.text_log("log", log)


def _log_plant(rec: Recorder, ctx: PlantRun, summary: str) -> None:
    p = ctx.name
    s = ctx.signals
    rec.markdown(f"{p}/summary", summary)
    if "inputs" in s:
        i = s["inputs"]
        for j, n in enumerate(i["names"]):
            rec.series(f"{p}/inputs/{n}", i["t"], i["u"][:, j], name=n, role="data")
    if "validation" in s:
        v = s["validation"]
        for j, n in enumerate(v["names"]):
            rec.series(f"{p}/outputs/{n}/measured", v["t"], v["y"][:, j], name="measured")
            for m, yhat in v["models"].items():
                rec.series(f"{p}/outputs/{n}/{m}", v["t"], yhat[:, j], name=m)
    if "resid" in s:
        r = s["resid"]
        curves = [Curve(r["lags"].astype(float), r["ree"][:, k, k], f"r_ee {o}", role=f"auto{k}", kind="points")
                  for k, o in enumerate(r["outputs"])]
        rec.plot2d(f"{p}/residuals", curves, xlabel="lag [samples]", ylabel="normalised autocorrelation",
                   hlines=[r["bound_ee"], -r["bound_ee"]], title="residual whiteness (99 % bounds)")
    if "hsv" in s:
        # in dB relative to the largest: the first value would otherwise hide the rest
        hsv = np.asarray(s["hsv"], dtype=float)
        rec.bar_chart(f"{p}/hsv", 20 * np.log10(np.maximum(hsv / hsv[0], 1e-16)))
    if "bode" in s:
        b = s["bode"]
        mag = [Curve(b["w"], 20 * np.log10(np.maximum(np.abs(g), 1e-300)), name, role=name)
               for name, g in b["G"].items()]
        ph = [Curve(b["w"], np.unwrap(np.angle(g)) * 180 / np.pi, name, role=name) for name, g in b["G"].items()]
        label = f"{b['output']} / {b['input']}"
        rec.plot2d(f"{p}/bode/magnitude", mag, xlabel="frequency [rad/s]", ylabel="magnitude [dB]", logx=True,
                   title=label)
        rec.plot2d(f"{p}/bode/phase", ph, xlabel="frequency [rad/s]", ylabel="phase [deg]", logx=True, title=label)
    if "steps" in s:
        st = s["steps"]
        roles = iter(("split1", "split2", "split3"))
        curves = [
            Curve(st["t"], y, name, role="full" if name == "full" else "reduced" if name == st["default"]
                  else "invariant" if name.endswith(" invariant") else next(roles, name))
            for name, y in st["y"].items()
        ]
        unit = "" if st["input_unit"] in ("", "1") else f" {st['input_unit']}"
        rec.plot2d(f"{p}/reduction/steps", curves, xlabel="time [s]",
                   ylabel=f"change in {st['output']} [{st['unit'] or '1'}]",
                   title=f"step of {st['step']:.3g}{unit} in {st['input']}: full and the splits")
    if "curves" in s:
        for kind, c in s["curves"].items():
            rec.plot2d(f"{p}/curves/{kind}", _curve_plot(c), xlabel=c["xlabel"], ylabel=c["ylabel"],
                       title=c.get("title", kind))
    if "estimation" in s:
        e = s["estimation"]
        for j, n in enumerate(e["states"]):
            if e.get("x_true") is not None:
                rec.series(f"{p}/estimation/{n}/true", e["t"], e["x_true"][:, j], name="true")
            rec.measurements(f"{p}/estimation/{n}/estimate", e["t"], e["x_est"][:, j], e["var"][:, j],
                             name=e.get("filter", "estimate"), unit=e["units"][j])
    if "closed_loop" in s:
        c = s["closed_loop"]
        for j, n in enumerate(c["names"]):
            rec.series(f"{p}/closed_loop/{n}/reference", c["t"], c["r"][:, j], name="reference")
            rec.series(f"{p}/closed_loop/{n}/plant", c["t"], c["y_plant"][:, j], name="plant")
            rec.series(f"{p}/closed_loop/{n}/model", c["t"], c["y_model"][:, j], name="model")


def _curve_plot(c: dict[str, Any]) -> list[Curve]:
    out = [Curve(np.asarray(c["x"]), np.asarray(c["y"]), "data", role="data", kind="points")]
    xs = np.asarray(c["x_fit"])
    out.append(Curve(xs, np.asarray(c["y_fit"]), "fit", role="fit", band=np.asarray(c["band"])))
    if "y_true" in c:
        out.append(Curve(xs, np.asarray(c["y_true"]), "true", role="true"))
    return out
