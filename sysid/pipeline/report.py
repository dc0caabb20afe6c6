"""``report.json`` (every figure) and ``report.md`` (the tables a person reads)."""

from __future__ import annotations

import math
from typing import Any

__all__ = ["SECTIONS", "markdown_report", "summary_rows"]

#: the sections of each plant's report, in order
SECTIONS: tuple[str, ...] = ("identification", "reduction", "curves", "estimation", "closed_loop", "study")


def _num(v: Any, digits: int = 1) -> str:
    """A figure from report.json: a float, or one of the strings "nan", "inf", "-inf"."""
    return f"{v:.{digits}f}" if isinstance(v, int | float) else str(v)


def _hinf_cell(r: dict[str, Any]) -> str:
    """``||G - Gr||inf / ||G||inf``, or the absolute error where ``||G||inf`` is infinite."""
    rel = r["hinf_error_rel"]
    if isinstance(rel, int | float) and math.isfinite(rel):
        return _num(rel, 4)
    if "hinf_error" in r:
        # no pipes: the cell is in a markdown table
        return f"- (G has an integrator or unstable mode, so an infinite norm; H-inf error {_num(r['hinf_error'], 4)})"
    return _num(rel, 4)


def _fmt(v: Any, digits: int = 1) -> str:
    if isinstance(v, bool) or v is None:
        return "-" if v is None else ("yes" if v else "**no**")
    if isinstance(v, float):
        return f"{v:.{digits}f}"
    return str(v)


def summary_rows(report: dict[str, Any]) -> list[dict[str, str]]:
    """One row per plant: status, identified orders, worst validation fits, reduction, verdicts."""
    rows = []
    for name, p in report["plants"].items():
        ident = p.get("identification", {})
        red = p.get("reduction", {})
        cl = p.get("closed_loop", {})
        est = p.get("estimation", {})
        rows.append(
            {
                "plant": name,
                "status": p.get("status", "?"),
                "arx": _model_cell(ident.get("arx")),
                "n4sid": _model_cell(ident.get("n4sid")),
                "pem": _model_cell(ident.get("pem")),
                "reduction": _reduction_cell(red),
                "estimation": _estimation_cell(est),
                "closed loop": _closed_loop_cell(cl),
            }
        )
    return rows


def _orders(m: dict[str, Any]) -> str:
    """``na/nb/nk`` of an ARX model (its state dimension says little), else ``nx``."""
    o = m.get("orders", {})
    if all(k in o for k in ("na", "nb", "nk")):
        return f"na={o['na']} nb={o['nb']} nk={o['nk']}"
    return f"nx={m['nx']}"


def _model_cell(m: dict[str, Any] | None) -> str:
    if not m:
        return "-"
    return f"{_orders(m)}, {_num(m['fit']['min'])} %"


def _valid_to(bandwidth: Any) -> str:
    """The frequency up to which the reduced model's response is within 10 % [Hz], as text."""
    if not isinstance(bandwidth, int | float) or math.isnan(bandwidth):
        return "-"
    if math.isinf(bandwidth):
        return "whole grid"
    return f"{bandwidth / (2 * math.pi):.3g} Hz"


def _reduction_cell(r: dict[str, Any]) -> str:
    """States, the largest frequency-response error in the band, and where the error first
    exceeds 10 % (a lightly damped mode that the reduction shifts a little gives a large peak
    error beside a wide valid band: the quarter car's tyre mode)."""
    sp = r.get("sp")
    if not sp:
        return "-"
    return (f"{sp['n_full']}->{sp['n_reduced']}, {_num(sp['freq_rel_error_pct'])} % FRF, "
            f"10 % to {_valid_to(sp.get('bandwidth_10pct'))}")


def _estimation_cell(e: dict[str, Any]) -> str:
    """``KF NIS mean/dof`` of the identified model's filter and ``NEES mean/dof`` of the plant
    filters, each marked ``ok`` or ``inconsistent`` by its time-averaged 95 % test, with the share
    of samples inside the per-sample band for the plant filters."""
    parts = []
    for name, key in (("kf", "nis"), ("ekf", "nees"), ("ukf", "nees")):
        t = e.get(name, {}).get(key)
        if not t:
            continue
        verdict = "ok" if t.get("passed") else "inconsistent"
        extra = f", {100 * t['fraction_inside']:.0f} % of samples in band" if key == "nees" else ""
        parts.append(f"{name.upper()} {key.upper()} {_num(t['mean'])}/{t['dof']} {verdict}{extra}")
    return "; ".join(parts) or "-"


def _closed_loop_cell(c: dict[str, Any]) -> str:
    verdicts = [v for v in c.values() if isinstance(v, dict) and "validated" in v]
    if not verdicts:
        return "-"
    ok = sum(bool(v["validated"]) for v in verdicts)
    return f"{ok}/{len(verdicts)} validated"


def _table(rows: list[dict[str, str]]) -> str:
    if not rows:
        return ""
    keys = list(rows[0])
    out = ["| " + " | ".join(keys) + " |", "|" + "---|" * len(keys)]
    out += ["| " + " | ".join(r[k] for k in keys) + " |" for r in rows]
    return "\n".join(out)


def plant_markdown(name: str, p: dict[str, Any]) -> str:
    """The section of one plant: data, identification fits per output, reduction, curves, estimation, loops."""
    lines = [f"## {name}", ""]
    if p.get("status") != "ok":
        lines += [f"**{p.get('status')}**", ""]
        for e in p.get("errors", []):
            lines.append(f"- {e['step']}: {e['error']}")
        lines.append("")
    ident = p.get("identification")
    if ident:
        lines += ["### Identification (validation fit %, simulation, initial state estimated)", ""]
        outs = ident["outputs"]
        rows = []
        for m in ("arx", "n4sid", "pem"):
            if m not in ident:
                continue
            for rec in ("multisine", "steps"):
                fit = ident[m]["fit"][rec]
                rows.append({"model": m, "orders": _orders(ident[m]), "record": rec,
                             **{o: _num(fit[o]) for o in outs}})
        lines += [_table(rows), ""]
        res = ident.get("resid")
        if res:
            white = ", ".join(f"{o}: {'white' if w else 'not white'}" for o, w in res["white"].items())
            lines += [f"Residuals of {res['model']} on the {res['record']} record (99 % level): {white}.", ""]
    red = p.get("reduction")
    if red and "sp" not in red and isinstance(red.get("reason"), str):
        lines += ["### Reduction", "", f"Not run: {red['reason']}", ""]
    elif red:
        band = red.get("band_rad_s")
        note = ""
        if isinstance(band, int | float):
            note = (f" (frequency-response error up to {band / (2 * math.pi):.3g} Hz, a decade below the slowest "
                    "removed mode; inputs and outputs in their typical scales)")
        lines += [f"### Reduction{note}", ""]
        rows = []
        for key, r in red.items():
            if isinstance(r, dict) and "n_reduced" in r:
                # the balanced row says which balanced method ran (bt-dc, or bt where DC matching failed)
                method = f"{r['method']} (scaled)" if key == "bt" and "method" in r else key
                rows.append({"method": method, "states kept": ", ".join(r["kept"]),
                             "n": f"{r['n_full']}->{r['n_reduced']}",
                             "FRF error % (band)": _num(r["freq_rel_error_pct"], 2),
                             "within 10 % up to": _valid_to(r.get("bandwidth_10pct")),
                             "H-inf error / H-inf": _hinf_cell(r)})
        lines += [_table(rows), ""]
        inv = red.get("sp_invariant")
        if isinstance(inv, dict) and not inv.get("available", True):
            lines += [f"No invariant slow manifold for this split: {inv.get('reason', '')}", ""]
    for section in ("curves", "estimation", "closed_loop", "study"):
        sec = p.get(section)
        if sec:
            body = _curves_table(sec) if section == "curves" and sec.get("available") else _section_table(sec)
            if body:
                lines += [f"### {section.replace('_', ' ').capitalize()}", "", body, ""]
    return "\n".join(lines)


def _curves_table(sec: dict[str, Any]) -> str:
    """Friction and leakage fits: each parameter with its 95 % interval and the rig's true value."""
    rows = []
    for curve, fit in sec.items():
        if not (isinstance(fit, dict) and isinstance(fit.get("params"), dict)):
            continue
        ci, true, cov = fit.get("ci95", {}), fit.get("true", {}), fit.get("ci_covers_truth", {})
        for name, v in fit["params"].items():
            if name not in ci:
                continue  # a fixed parameter
            lo, hi = ci[name]
            rows.append({"curve": f"{curve} ({fit.get('model', '')})", "parameter": name, "estimate": _figure(v),
                         "95 % interval": f"[{_figure(lo)}, {_figure(hi)}]",
                         "true": _figure(true.get(name)), "inside": _fmt(cov.get(name))})  # fmt: skip
    return _table(rows) if rows else _section_table(sec)


def _figure(x: Any) -> str:
    """A number for a table: 4 significant digits (a leakage residual of 2.9e-9 m^3/s is not 0.000)."""
    if isinstance(x, bool) or x is None or not isinstance(x, int | float):
        return _fmt(x)
    return f"{x:.4g}"


def _section_table(sec: dict[str, Any]) -> str:
    """One row per item of a section: its scalar figures, and the scalar figures one level down
    (``closed_loop_fit[x]=99.1``, ``nees[mean]=5.8``); a section that did not run gives its reason."""
    if isinstance(sec.get("reason"), str) and not any(isinstance(v, dict) for v in sec.values()):
        return f"Not run: {sec['reason']}"
    rows = []
    for key, v in sec.items():
        if not isinstance(v, dict):
            continue
        parts = []
        for k, x in v.items():
            if isinstance(x, int | float | bool | str) or x is None:
                parts.append(f"{k}={_figure(x)}")
            elif isinstance(x, dict):
                parts += [f"{k}[{n}]={_figure(y)}" for n, y in x.items() if isinstance(y, int | float | str)]
        rows.append({"item": key, "figures": ", ".join(parts)})
    return _table(rows)


#: what the summary table's columns mean (printed under it)
LEGEND = """\
Columns: **status**: *ok* when every step ran (not a verdict on the figures beside it). **arx,
n4sid, pem**: model orders and the worst validation fit (MATLAB's fit %, simulation with the initial
state estimated) over the plant's outputs and its two validation records (multisine, steps).
**reduction**: the plant's default singular-perturbation split, states full -> reduced, the largest
relative frequency-response error in the band (inputs and outputs in their typical scales) and the
frequency up to which that error stays below 10 %; each plant's section adds balanced reduction to
the same order (*bt-dc (scaled)*: balanced residualisation of the model in those scales).
**estimation**: the mean NIS (identified model's Kalman filter, validation record) or NEES (EKF/UKF
on the plant, against the true states) over its degrees of freedom, *ok* when the time-averaged
statistic is inside its 95 % chi-square band (the samples' correlation counted as fewer effective
samples). The share of samples inside the per-sample band is shown but decides nothing, and an
EKF/UKF's verdict is its NEES test (its NIS is listed too). **closed loop**: controllers designed on
an identified model (an N4SID model of the loop's own input-output channel, order `model_order`, not
the multi-output model of the identification columns) and on the reduced model; *validated* when the
model's closed loop predicts the nonlinear plant's with a fit of at least the threshold (90 %) on
every controlled output and the plant loop stays stable (it scores the model, not the controller's
performance)."""


def markdown_report(report: dict[str, Any], timing: dict[str, Any] | None = None) -> str:
    """The whole ``report.md`` (with the wall time when ``timing`` is given)."""
    run = report["run"]
    wall = f" in {timing['wall_time_s']:.1f} s" if timing and "wall_time_s" in timing else ""
    lines = [
        f"# Workbench run {run['name']}",
        "",
        f"sysid-workbench {run['version']}, seed {run['seed']}{', quick' if run['quick'] else ''}; "
        f"{len(report['plants'])} plants{wall}.",
        "",
        _table(summary_rows(report)),
        "",
        LEGEND,
        "",
    ]
    for name, p in report["plants"].items():
        lines.append(plant_markdown(name, p))
    return "\n".join(lines) + "\n"
