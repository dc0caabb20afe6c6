"""``sysid identify DATA --method ...``: identify a linear model (ARX, subspace, prediction error)."""

from __future__ import annotations

import argparse
import warnings
from typing import Any

import numpy as np

from sysid.cli._common import (
    Formatter,
    add_data_args,
    add_output_args,
    check_output,
    emit_json,
    load_data,
    parse_samples,
    progress,
)
from sysid.errors import IdentifiabilityWarning, OptionError, StabilityWarning
from sysid.io import load_experiment

EXAMPLE = """examples:
  sysid identify datasets/servo_cylinder_prbs --method n4sid --order auto -o servo.json
  sysid identify train.csv --inputs u --outputs y --dt 0.01 --method arx --na 2 --nb 2 --nk 1 -o arx.json
  sysid identify datasets/real/daisy/dryer.dat --inputs 0 --outputs 1 --dt 0.08 \\
      --samples 0:500 --val datasets/real/daisy/dryer.dat --val-samples 500:1000 \\
      --method pem --json -o dryer.json

Without --na/--nb/--nk, ARX orders come from delayest + arxstruc (na, nb in 1..10) and the
--criterion (default bic). Subspace orders: --order auto (default) picks by --criterion (bic)
among --orders (default 1..10), and warns when it picks the largest candidate.

--method n4sid, moesp and cva name the subspace weighting (the API's subspace.n4sid() defaults
to weighting="moesp"; pass weighting="n4sid" for the CLI's --method n4sid).
"""

METHODS = ("arx", "n4sid", "moesp", "cva", "pem")
CRITERIA = ("bic", "aic", "fpe", "val", "val_loss", "gap")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "identify",
        help="identify a linear model (ARX, N4SID/MOESP/CVA, PEM) and write it as model JSON",
        description="Identify a linear state-space model from input-output data and write it as model JSON.",
        epilog=EXAMPLE,
        formatter_class=Formatter,
    )
    add_data_args(p)
    p.add_argument("--method", choices=METHODS, default="n4sid", help="identification method (default n4sid)")
    p.add_argument("--order", default="auto", help="state order N, or 'auto' (subspace and pem; default auto)")
    p.add_argument(
        "--orders", metavar="A..B", help="candidate orders of --order auto: 'A..B' or a list '2,4,6' (default 1..10)"
    )
    p.add_argument("--na", help="ARX A orders: N, or a matrix 'a,b;c,d' (ny x ny)")
    p.add_argument("--nb", help="ARX B orders: N, or a matrix (ny x nu)")
    p.add_argument("--nk", help="ARX delays: N, or a matrix (ny x nu)")
    p.add_argument("--arx-method", choices=("ls", "iv", "iv4"), help="ARX estimator (--method arx; default ls)")
    p.add_argument("--criterion", choices=CRITERIA, default=None, help="order-selection rule (default bic)")
    p.add_argument(
        "--horizon", metavar="P[,F]", help="subspace past (and future) horizon (n4sid, moesp, cva; pem's start)"
    )
    p.add_argument("--weighting", choices=("moesp", "cva", "n4sid"), help="subspace weighting for --method pem's start")
    p.add_argument(
        "--focus", choices=("simulation", "prediction"), help="pem criterion (--method pem; default simulation)"
    )
    p.add_argument(
        "--offset", choices=("mean", "none", "linear"), default="mean", help="operating point (default mean)"
    )
    p.add_argument(
        "--feedthrough", action="store_true", help="estimate a direct feedthrough D (not arx: there give --nk 0)"
    )
    p.add_argument(
        "--stable", action="store_true", help="enforce a stable subspace model (n4sid, moesp, cva; pem's start is)"
    )
    p.add_argument("--val", metavar="VALDATA", help="validation data (read with the same --inputs/--outputs/--dt)")
    p.add_argument("--val-samples", metavar="START:STOP", help="rows of VALDATA to use (with --val; default all)")
    p.add_argument("--json", action="store_true", help="print the result summary as JSON on stdout")
    add_output_args(p, what="output model file (JSON)")
    p.set_defaults(func=run)


def parse_orders(text: str | None, option: str) -> Any:
    """``"2"`` -> 2, ``"2,1;0,2"`` -> [[2, 1], [0, 2]]."""
    if text is None:
        return None
    try:
        rows = [[int(v) for v in r.split(",") if v.strip()] for r in text.split(";") if r.strip()]
    except ValueError:
        raise OptionError(f"{option} {text!r} must be an integer or a matrix like '2,1;0,2'") from None
    if not rows or any(not r for r in rows):
        raise OptionError(f"{option} {text!r} is empty")
    if len(rows) == 1 and len(rows[0]) == 1:
        return rows[0][0]
    if len({len(r) for r in rows}) != 1:
        raise OptionError(f"{option} {text!r} has rows of different lengths")
    return rows


def _order(text: str) -> int | str:
    if text == "auto":
        return "auto"
    try:
        v = int(text)
    except ValueError:
        raise OptionError(f"--order {text!r} must be a positive integer or 'auto'") from None
    if v < 1:
        raise OptionError(f"--order {v} must be >= 1")
    return v


def _candidates(text: str | None) -> list[int] | None:
    """``"2..12"`` -> [2, ..., 12], ``"2,4,6"`` -> [2, 4, 6]."""
    if text is None:
        return None
    try:
        if ".." in text:
            lo, hi = (int(v) for v in text.split(".."))
            vals = list(range(lo, hi + 1))
        else:
            vals = [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise OptionError(f"--orders {text!r} must be a range 'A..B' or a list like '2,4,6' of integers") from None
    if not vals or min(vals) < 1:
        raise OptionError(f"--orders {text!r} must hold positive orders (a range 'A..B' with 1 <= A <= B)")
    return sorted(set(vals))


def _horizon(text: str | None) -> Any:
    if text is None:
        return None
    try:
        vals = [int(v) for v in text.split(",")]
    except ValueError:
        raise OptionError(f"--horizon {text!r} must be P or P,F with integers") from None
    if len(vals) == 1:
        return vals[0]
    if len(vals) == 2:
        return (vals[0], vals[1])
    raise OptionError(f"--horizon {text!r} must be P or P,F")


def summary(model: Any, path: str, extra: dict[str, Any] | None = None) -> dict[str, Any]:
    """What ``--json`` prints about an identified model."""
    prov = model.provenance
    d = {
        "model": path,
        "method": model.method,
        "orders": model.orders,
        "nx": model.nx,
        "inputs": list(model.input_names),
        "outputs": list(model.output_names),
        "dt": model.dt,
        "fit": model.fit,
        "stable": bool(prov.get("stable", model.is_stable())),
        "spectral_radius": prov.get("spectral_radius"),
        "poles": [[float(p.real), float(p.imag)] for p in model.poles],
        "warnings": list(prov.get("warnings", [])),
    }
    if "order_selection" in prov:
        d["order_selection"] = prov["order_selection"]
    if extra:
        d.update(extra)
    return d


def _check_applicable(args: argparse.Namespace, order: int | str) -> None:
    """Refuse an option the user gave that the chosen method would ignore (argparse defaults of
    ``None``/``False`` are "not given")."""
    m = args.method
    if args.val_samples is not None and args.val is None:
        raise OptionError("--val-samples selects rows of the validation data; give --val VALDATA too, or leave it out")
    if args.arx_method is not None and m != "arx":
        raise OptionError(f"--arx-method applies to --method arx only; leave it out with --method {m}")
    if args.focus is not None and m != "pem":
        raise OptionError(f"--focus applies to --method pem only; leave it out with --method {m}")
    if args.weighting is not None and m != "pem":
        fix = "leave it out with --method arx" if m == "arx" else f"--method {m} is itself the weighting, leave it out"
        raise OptionError(f"--weighting applies to --method pem only (the weighting of its subspace start); {fix}")
    if m == "arx":
        subspace = "the subspace methods (n4sid, moesp, cva, pem)"
        if args.horizon is not None:
            raise OptionError(f"--horizon applies to {subspace}; leave it out with --method arx")
        if args.stable:
            raise OptionError("--stable applies to n4sid, moesp and cva; leave it out with --method arx")
        if args.feedthrough:
            raise OptionError(f"--feedthrough applies to {subspace}; for --method arx give --nk 0 instead")
        if args.criterion is not None and any(v is not None for v in (args.na, args.nb, args.nk)):
            raise OptionError(
                "--criterion picks the ARX orders of the structure search; leave it out with --na/--nb/--nk given"
            )
    elif args.criterion is not None and order != "auto":
        raise OptionError(f"--criterion picks the order of --order auto; leave it out with --order {order}")
    if args.orders is not None and (m == "arx" or order != "auto"):
        why = "with --method arx (its search is na, nb in 1..10)" if m == "arx" else f"with --order {order}"
        raise OptionError(f"--orders lists the candidates of --order auto; leave it out {why}")


def run(args: argparse.Namespace) -> int:
    from sysid import arx as arx_mod
    from sysid import pem as pem_mod
    from sysid import subspace
    from sysid.models import save_model

    check_output(args.output, args.force, args=args)
    order = _order(args.order)
    na, nb, nk = parse_orders(args.na, "--na"), parse_orders(args.nb, "--nb"), parse_orders(args.nk, "--nk")
    horizon = _horizon(args.horizon)
    crit = args.criterion
    if args.method != "arx" and any(v is not None for v in (na, nb, nk)):
        raise OptionError("--na/--nb/--nk apply to --method arx only")
    if args.method == "arx" and args.order != "auto":
        raise OptionError("--order applies to subspace methods; give ARX orders with --na/--nb/--nk")
    if args.method == "arx" and crit == "gap":
        raise OptionError("--criterion gap applies to subspace methods; use bic, aic, fpe, val or val_loss for arx")
    if args.method != "arx" and crit in ("fpe", "val_loss"):
        raise OptionError(f"--criterion {crit} applies to --method arx; use bic, aic, val or gap")
    if crit in ("val", "val_loss") and args.val is None:
        raise OptionError(f"--criterion {crit} needs validation data (--val)")
    _check_applicable(args, order)
    exp = load_data(args)
    val = None
    if args.val is not None:
        val = load_experiment(
            args.val, inputs=args.inputs, outputs=args.outputs, dt=args.dt, samples=parse_samples(args.val_samples)
        )
    extra: dict[str, Any] = {}
    with warnings.catch_warnings():
        # reported below from the model's provenance, once, whatever the warning filters
        warnings.simplefilter("ignore", StabilityWarning)
        # printed below as the order search's note (provenance["subspace"]["note"])
        warnings.filterwarnings("ignore", "the order search picked its largest", IdentifiabilityWarning)
        if args.method == "arx":
            if na is None and nb is None and nk is None:
                progress("arx: delays by delayest, orders by arxstruc (na, nb in 1..10)")
                nk_m = arx_mod.delayest(exp, offset=args.offset)
                table = arx_mod.arxstruc(exp, val, nk=nk_m, offset=args.offset)
                a, b, _ = arx_mod.selstruc(table, crit or "bic")
                na, nb, nk = a, b, nk_m
                extra["structure_search"] = {
                    "criterion": crit or "bic",
                    "na": a,
                    "nb": b,
                    "nk": np.asarray(nk_m).tolist(),
                }
            elif na is None or nb is None:
                raise OptionError("give both --na and --nb (and optionally --nk), or none of them for a search")
            res = arx_mod.arx(
                exp, na, nb, 1 if nk is None else nk, method=args.arx_method or "ls", offset=args.offset, val=val
            )
            model = res.model
            extra["arx"] = {"loss": res.loss, "aic": res.aic, "bic": res.bic, "fpe": res.fpe}
        else:
            weighting = args.method if args.method != "pem" else (args.weighting or "moesp")
            progress(f"{weighting}: subspace identification, order {order}")
            model = subspace.n4sid(
                exp,
                order,
                weighting=weighting,
                horizon=horizon,
                orders=_candidates(args.orders),
                criterion=crit or "bic",
                val=val,
                feedthrough=args.feedthrough,
                stable=args.stable or args.method == "pem",
                offset=args.offset,
            )
            if "note" in model.provenance["subspace"]:
                progress(f"note: {model.provenance['subspace']['note']}")  # the order search was capped
            if args.method == "pem":
                focus = args.focus or "simulation"
                progress(f"pem: {focus}-error refinement of the order-{model.nx} model")
                model = pem_mod.pem(exp, model, focus=focus, feedthrough=args.feedthrough, val=val)
    for msg in model.provenance.get("warnings", []):
        progress(f"warning: {msg}")
    save_model(model, args.output, overwrite=args.force)
    if args.json:
        emit_json(summary(model, str(args.output), extra))
    else:
        fits = ", ".join(f"{k} {v:.2f} %" for k, v in model.fit.get("estimation", {}).items())
        print(f"{args.output}: {model.method} model, nx={model.nx}, estimation fit {fits}")
        if "validation" in model.fit:
            vf = ", ".join(f"{k} {v:.2f} %" for k, v in model.fit["validation"].items())
            print(f"validation fit {vf}")
        if not model.provenance.get("stable", True):
            print("the model is UNSTABLE")
    return 0
