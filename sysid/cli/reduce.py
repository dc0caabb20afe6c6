"""``sysid reduce SOURCE``: reduce a linear model or a plant and compare it with the full one.

SOURCE is a model file (``sysid-model/1`` JSON, written by ``sysid identify`` or by ``sysid reduce``
itself) or a plant name (``sysid plants``), linearised at its operating point. Methods:

- ``spa``: singular perturbation on physical states: ``--fast`` names the fast states (or
  coordinates defined with ``--coord NAME=EXPR``), ``--split NAME`` takes one of the plant's
  splits (PLANTS.md; ``sysid plants NAME`` lists them), or ``--order R`` keeps the R states that
  participate least in the fastest modes (:func:`reduction.suggest_fast`);
- ``bt``: balanced truncation to ``--order R``;
- ``bt-dc``: balanced residualisation (DC-matching) to ``--order R``;
- ``qss`` (plants): the nonlinear quasi-steady-state plant of ``--split``, ``--fast`` or
  ``--order`` (:class:`reduction.qss.QSSPlant`); the model file is its linearisation, and the
  report adds the nonlinear comparison: full and reduced plants simulated on the plant's rig
  PRBS (rig amplitudes, clock and sample time; ``--duration``).

The reduced model keeps the inputs, outputs, units, operating point ``(u0, y0)`` and ``dt`` of the
full one (``--dt`` reduces a plant's zero-order-hold discretisation); its initial state is the
reduced image of the full one. The comparison (step, PRBS, frequency response, H-infinity error,
10 % bandwidth) is printed, or written as JSON with ``--json``.
"""

from __future__ import annotations

import argparse
import math
import re
import time
from pathlib import Path
from typing import Any, get_args

import numpy as np

from reduction import Manifold, Reduction, balanced_reduction, compare, residualize, suggest_fast
from reduction.compare import Comparison
from sysid.cli._common import Formatter, add_output_args, check_output, emit_json, parse_floats, progress
from sysid.errors import OptionError
from sysid.models import IdentifiedModel, load_model, save_model

METHODS = ("spa", "bt", "bt-dc", "qss")
MANIFOLDS = get_args(Manifold)

EXAMPLE = """examples:
  sysid reduce servo_cylinder --method spa --fast xf,vf -o servo_r4.json    (a plant, linearised)
  sysid reduce servo_cylinder --method spa --fast xf,vf,eta,pL --coord "eta=v-8.99*xv" -o servo_r2.json
  sysid reduce servo_cylinder --method spa --split R2 -o servo_r2.json
  sysid reduce servo.json --method spa --order 4 -o servo_r4.json   (a model file; fast states by participation)
  sysid reduce vcc.json --method bt-dc --order 5 --output-scales 1,1e4,2e4,0.3,0.3 -o vcc_bt5.json
  sysid reduce vcc.json --method bt --order 5 --t-final 600 --json -o vcc_bt5.json
  sysid reduce vapor_compression --method spa --split SP6 --dt 1 -o vcc_sp6.json   (discrete time)
  sysid reduce vapor_compression --method spa --split SP6 --manifold invariant -o vcc_sp6i.json
  sysid reduce swashplate_pump --method qss --split pressure --duration 2 -o pump_qss.json
"""

_NUM = r"(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?"
_TERM = re.compile(rf"\s*([+-])?\s*(?:({_NUM})\s*\*\s*)?([A-Za-z_][A-Za-z0-9_.]*)(?:\s*\*\s*({_NUM}))?\s*")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "reduce",
        help="reduce a linear model or a plant (singular perturbation, balanced truncation, nonlinear QSS)",
        description="Reduce a linear model, or a plant linearised at its operating point, by singular "
        "perturbation on named states or a plant's split (spa), balanced truncation (bt) or balanced "
        "residualisation (bt-dc); or build a plant's nonlinear quasi-steady-state model (qss). Print how the "
        "reduced model compares with the full one (qss: also the nonlinear plants on the rig PRBS).",
        epilog=EXAMPLE,
        formatter_class=Formatter,
    )
    p.add_argument("source", metavar="SOURCE", help="model file (sysid-model/1 JSON) or plant name (sysid plants)")
    p.add_argument("--method", required=True, choices=METHODS, help="spa | bt | bt-dc | qss (plants)")
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument("--order", type=int, metavar="R", help="states of the reduced model")
    g.add_argument("--fast", metavar="A,B", help="spa, qss: fast states or coordinates, comma-separated")
    g.add_argument("--split", metavar="NAME", help="spa, qss (plants): one of the plant's splits (PLANTS.md)")
    p.add_argument(
        "--coord",
        action="append",
        default=[],
        metavar="NAME=EXPR",
        help="spa: a fast coordinate as a linear combination of states, e.g. 'eta=v-8.99*xv' (repeatable)",
    )
    p.add_argument("--slow", metavar="A,B", help="spa: the kept states, when --coord makes the default ambiguous")
    p.add_argument(
        "--max-cond", type=float, help="spa on a model file: largest accepted cond(A22) (default 1e10)"
    )
    p.add_argument(
        "--input-scales",
        metavar="A,B",
        help="bt, bt-dc on a model file: a typical size of each input, in its units, to balance in (default: "
        "the units themselves, as MATLAB's balred; a plant balances in its typical scales)",
    )
    p.add_argument("--output-scales", metavar="A,B", help="bt, bt-dc on a model file: a typical size of each output")
    p.add_argument(
        "--manifold",
        choices=MANIFOLDS,
        default="quasi-steady",
        help="spa: the slow manifold of the fast coordinates: quasi-steady (dx_f/dt = 0, the classical "
        "reduction), corrected (one Riccati step further, O(epsilon^2)) or invariant (the exact slow manifold: "
        "the full model's slow poles)",
    )
    p.add_argument(
        "--keep-unstable",
        action="store_true",
        help="bt, bt-dc: reduce the stable part and keep unstable modes (otherwise they are refused)",
    )
    p.add_argument("--t-final", type=float, metavar="S", help="step window [s] of the comparison (default: automatic)")
    p.add_argument(
        "--dt", type=float, metavar="S", help="plants: reduce the zero-order-hold discretisation at this sample time"
    )
    p.add_argument(
        "--duration",
        type=float,
        metavar="S",
        help="qss: length [s] of the rig PRBS of the nonlinear comparison (default: the rig's record)",
    )
    p.add_argument("--json", action="store_true", help="print the reduction and comparison as JSON on stdout")
    add_output_args(p, what="reduced model file (JSON)")
    p.set_defaults(func=run)


def parse_coord(text: str) -> tuple[str, dict[str, float]]:
    """``"eta=v-8.99*xv"`` -> ``("eta", {"v": 1.0, "xv": -8.99})``."""
    name, sep, expr = text.partition("=")
    name = name.strip()
    if not sep or not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_.]*", name) or not expr.strip():
        raise OptionError(f"--coord {text!r} must be NAME=EXPR, e.g. 'eta=v-8.99*xv'")
    combo: dict[str, float] = {}
    pos = 0
    first = True
    while pos < len(expr):
        m = _TERM.match(expr, pos)
        if m is None or m.end() == pos or (not first and m.group(1) is None):
            raise OptionError(
                f"--coord {text!r}: cannot read {expr[pos:]!r}; write terms like 'v', '-8.99*xv', '+2e-3*pL'"
            )
        sign = -1.0 if m.group(1) == "-" else 1.0
        coef = float(m.group(2) or 1.0) * float(m.group(4) or 1.0)
        state = m.group(3)
        combo[state] = combo.get(state, 0.0) + sign * coef
        pos = m.end()
        first = False
    return name, combo


def _coords(texts: list[str]) -> dict[str, dict[str, float]] | None:
    """The ``--coord`` definitions by name; a name defined twice is refused."""
    out: dict[str, dict[str, float]] = {}
    for text in texts:
        name, combo = parse_coord(text)
        if name in out:
            raise OptionError(f"--coord defines {name!r} twice; define each coordinate once")
        out[name] = combo
    return out or None


def _scales(args: argparse.Namespace, sys: Any) -> tuple[list[float] | None, list[float] | None]:
    """``--input-scales``, ``--output-scales``: one positive number per channel each, or None."""
    out: list[list[float] | None] = []
    for text, option, n in ((args.input_scales, "--input-scales", int(sys.ninputs)),
                            (args.output_scales, "--output-scales", int(sys.noutputs))):  # fmt: skip
        vals = None if text is None else parse_floats(text, option)
        if vals is not None and (len(vals) != n or not all(math.isfinite(v) and v > 0 for v in vals)):
            raise OptionError(f"{option} {text!r} must be {n} positive numbers, one per channel, in its units")
        out.append(vals)
    return out[0], out[1]


def _names(text: str, option: str) -> list[str]:
    out = [s.strip() for s in text.split(",") if s.strip()]
    if not out:
        raise OptionError(f"{option} is empty; give comma-separated state names")
    return out


def _load_source(text: str) -> IdentifiedModel | Any:
    """The model to reduce: a model file, or a plant (``plants.base.Plant``) by registry name."""
    from plants import plant_names

    if text in plant_names():
        from plants import get_plant

        return get_plant(text)
    path = Path(text)
    if path.is_dir():
        raise OptionError(f"SOURCE {text!r} is a folder; give a model file (MODEL.json) or a plant name")
    if path.suffix.lower() in (".csv", ".npz", ".mat", ".dat"):
        raise OptionError(
            f"SOURCE {text!r} is a data file; identify a model from it first (sysid identify {text} ... -o MODEL.json)"
        )
    if path.suffix.lower() == ".json" or path.exists():
        return load_model(path)
    raise OptionError(
        f"SOURCE {text!r} is neither a model file nor a plant; give a sysid-model/1 JSON file (MODEL.json) "
        f"or one of the plants {', '.join(plant_names())}"
    )


def _reduce(
    args: argparse.Namespace, model: IdentifiedModel, scales: tuple[list[float] | None, list[float] | None]
) -> tuple[Reduction, dict[str, Any]]:
    sys = model.sys
    extra: dict[str, Any] = {}
    plant_only = [
        o for o, v in (("--split", args.split), ("--dt", args.dt), ("--duration", args.duration)) if v is not None
    ]
    if args.method == "qss" or plant_only:
        what = "--method qss" if args.method == "qss" else ", ".join(plant_only)
        raise OptionError(f"{what} needs a plant as SOURCE (sysid plants lists them), not a model file")
    spa_only = [
        o
        for o, v in (
            ("--coord", args.coord),
            ("--slow", args.slow),
            ("--manifold", args.manifold != "quasi-steady"),
            ("--max-cond", args.max_cond is not None),
        )
        if v
    ]
    bt_only = [o for o, v in (("--input-scales", args.input_scales), ("--output-scales", args.output_scales)) if v]
    if args.keep_unstable and args.method == "spa":
        raise OptionError("--keep-unstable only applies to bt and bt-dc")
    if args.method == "spa":
        if bt_only:
            verb = "applies" if len(bt_only) == 1 else "apply"
            raise OptionError(f"{', '.join(bt_only)} only {verb} to bt and bt-dc; spa needs no channel scales")
        coords = _coords(args.coord)
        if args.fast is not None:
            fast = _names(args.fast, "--fast")
        else:
            if coords:
                raise OptionError("--coord needs --fast to list the fast coordinates")
            n = int(sys.nstates)
            if not (1 <= args.order < n):
                raise OptionError(f"--order {args.order} must be in 1..{n - 1} for spa (the model has {n} states)")
            sug = suggest_fast(sys, n - args.order)
            fast = list(sug.fast)
            extra["suggested_fast"] = {"fast": list(sug.fast), "gap": sug.gap}
        slow = _names(args.slow, "--slow") if args.slow else None
        max_cond = 1e10 if args.max_cond is None else args.max_cond
        red = residualize(sys, fast, coordinates=coords, slow=slow, max_cond=max_cond, manifold=args.manifold)
    else:
        if spa_only or args.fast is not None:
            given = spa_only + (["--fast"] if args.fast is not None else [])
            verb = "applies" if len(given) == 1 else "apply"
            raise OptionError(f"{', '.join(given)} only {verb} to --method spa; {args.method} takes --order R")
        red = balanced_reduction(
            sys,
            args.order,
            method="truncate" if args.method == "bt" else "residualize",
            unstable="keep" if args.keep_unstable else "error",
            input_scales=scales[0],
            output_scales=scales[1],
        )
    return red, extra


def _reduce_plant(args: argparse.Namespace, plant: Any) -> tuple[Any, dict[str, Any]]:
    """Linearise and reduce a plant (``reduction.plants.reduce_plant``); the extra figures of the report."""
    from reduction.plants import reduce_plant

    extra: dict[str, Any] = {}
    if args.keep_unstable and args.method in ("spa", "qss"):
        raise OptionError("--keep-unstable only applies to bt and bt-dc")
    if args.method != "qss" and args.duration is not None:
        raise OptionError("--duration only applies to --method qss (the nonlinear comparison)")
    if args.dt is not None and not (math.isfinite(args.dt) and args.dt > 0):
        raise OptionError(f"--dt {args.dt} must be a positive sample time in seconds")
    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
        raise OptionError(f"--duration {args.duration} must be a positive number of seconds")
    for o, v in (("--max-cond", args.max_cond), ("--input-scales", args.input_scales),
                 ("--output-scales", args.output_scales)):  # fmt: skip
        if v is not None:
            raise OptionError(f"{o} is for model files; a plant is balanced in its typical scales")
    coords = _coords(args.coord)
    if args.method in ("bt", "bt-dc"):
        if args.manifold != "quasi-steady":
            raise OptionError(f"--manifold only applies to spa; {args.method} takes --order R")
        given = [o for o, v in (("--split", args.split), ("--fast", args.fast), ("--coord", args.coord)) if v]
        if given or args.slow:
            given = given or ["--slow"]
            verb = "applies" if len(given) == 1 else "apply"
            raise OptionError(f"{', '.join(given)} only {verb} to spa and qss; {args.method} takes --order R")
        return (
            reduce_plant(
                plant,
                method=args.method,
                order=args.order,
                dt=args.dt,
                unstable="keep" if args.keep_unstable else "error",
            ),
            extra,
        )
    if args.slow:
        raise OptionError("--slow is for model files; a plant's --split says which states are kept")
    if coords and args.fast is None:
        raise OptionError("--coord needs --fast to list the fast coordinates")
    fast = _names(args.fast, "--fast") if args.fast is not None else None
    if args.order is not None and not (1 <= args.order < plant.nx):
        raise OptionError(f"--order {args.order} must be in 1..{plant.nx - 1} for {args.method} ({plant.nx} states)")
    pr = reduce_plant(
        plant,
        method=args.method,
        split=args.split,
        fast=fast,
        order=args.order,
        coordinates=coords,
        dt=args.dt,
        manifold=args.manifold,
    )
    if args.order is not None:
        extra["suggested_fast"] = {"fast": list(pr.reduction.removed), "gap": None}
    if args.method == "qss":
        extra["nonlinear"] = _nonlinear_comparison(plant, pr.qss, args.duration)
    return pr, extra


def _nonlinear_comparison(plant: Any, qss: Any, duration: float | None) -> dict[str, Any]:
    """Full and QSS plants on the rig PRBS (rig amplitudes, clock, sample time): errors per output.

    Open loop from the operating point: the rig's centring loops are left out, so that both plants
    see the same input record.
    """
    from plants.rig import Excitation, excitation_signal

    rd = plant.rig_defaults
    op = plant.operating_point()
    T = float(duration if duration is not None else rd.duration)
    exc = Excitation("prbs", T, rd.dt, dict(rd.amplitude), clock=rd.clock, order=rd.order, seed=0)
    U = excitation_signal(plant, exc, op.u)
    progress(f"simulating {plant.name} and its quasi-steady-state plant for {T:g} s ...")
    # two samples of each first: the wall times then leave out loading the compiled code (on a
    # new machine, compiling it: seconds, once)
    plant.outputs_of(plant.simulate(op.x, U[:2], rd.dt)[:-1], U[:2])
    qss.outputs_of(qss.simulate(qss.restrict(op.x), U[:2], rd.dt)[:-1], U[:2])
    t0 = time.perf_counter()
    Y = plant.outputs_of(plant.simulate(op.x, U, rd.dt)[:-1], U)
    t1 = time.perf_counter()
    Yr = qss.outputs_of(qss.simulate(qss.restrict(op.x), U, rd.dt)[:-1], U)
    t2 = time.perf_counter()
    e = Y - Yr
    rng = np.ptp(Y, axis=0)
    dev = np.linalg.norm(Y - Y.mean(axis=0), axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        max_pct = np.where(rng > 0, 100.0 * np.abs(e).max(axis=0) / rng, np.nan)
        fit = np.where(dev > 0, np.linalg.norm(e, axis=0) / dev, np.nan)
        pp = np.where(rng > 0, np.sqrt(np.mean(e**2, axis=0)) / rng, np.nan)

    def per(a: np.ndarray) -> dict[str, float]:
        return {n: float(v) for n, v in zip(plant.output_names, a, strict=True)}

    return {
        "signal": exc.describe(),
        "max_error_pct": per(max_pct),
        "nrmse_fit": per(fit),
        "nrmse_pp": per(pp),
        "wall_time_full_s": t1 - t0,
        "wall_time_reduced_s": t2 - t1,
        "integrator_full": plant.integrator.describe(),
        "integrator_reduced": qss.integrator.describe(),
    }


def _plant_model(
    plant: Any, pr: Any, args: argparse.Namespace, cmp: Comparison, extra: dict[str, Any]
) -> IdentifiedModel:
    """The reduced model of a plant: deviations from the operating point, x0 = 0."""
    red = pr.reduction
    prov = {
        "source": f"plant:{plant.name}",
        "plant": plant.provenance(),
        "operating_point": pr.op.as_dict(),
        "split": pr.split,
        "reduction": {**red.summary(), "method": pr.method},
        "comparison": cmp.summary(),
        **({"nonlinear": extra["nonlinear"]} if "nonlinear" in extra else {}),
    }
    return IdentifiedModel(
        sys=pr.sys,
        x0=np.zeros(int(pr.sys.nstates)),
        u0=pr.op.u,
        y0=pr.op.y,
        input_units=plant.input_units,
        output_units=plant.output_units,
        method=f"reduce-{pr.method}",
        orders={"nx": int(pr.sys.nstates), "nx_full": plant.nx},
        provenance=prov,
    )


def _reduced_model(
    model: IdentifiedModel, red: Reduction, args: argparse.Namespace, cmp: Comparison
) -> IdentifiedModel:
    prov = {
        "source": str(args.source),
        "source_method": model.method,
        "reduction": red.summary(),
        "comparison": cmp.summary(),
        "dropped": "K and noise_cov of the full model (an innovations model does not survive reduction)",
    }
    return IdentifiedModel(
        sys=red.sys,
        x0=np.asarray(red.restrict) @ np.asarray(model.x0),
        u0=model.u0,
        y0=model.y0,
        input_units=model.input_units,
        output_units=model.output_units,
        method=f"reduce-{red.method}",
        orders={"nx": red.order, "nx_full": red.full_order},
        provenance=prov,
    )


def _is_scaled(cmp: Comparison) -> bool:
    return bool(np.any(cmp.input_scales != 1.0) or np.any(cmp.output_scales != 1.0))


def _fmt(v: float, spec: str = ".3g") -> str:
    return "-" if not np.isfinite(v) else format(v, spec)


def _print(args: argparse.Namespace, model: IdentifiedModel, red: Reduction, cmp: Comparison, method: str) -> None:
    dt = model.dt
    kind = f"discrete, dt={dt:g} s" if dt > 0 else "continuous"
    print(f"{args.source}: {red.full_order} -> {red.order} states by {method} ({kind}) -> {args.output}")
    print(f"kept:    {', '.join(red.kept)}")
    print(f"removed: {', '.join(red.removed) or '-'}")
    if red.method == "spa" and red.timescale is not None:
        ts = red.timescale
        print(f"manifold: {red.manifold}")
        print(
            f"time scales: slowest fast mode {ts.fast_rate:.4g} rad/s, "
            f"fastest slow mode {ts.slow_rate:.4g} rad/s, "
            f"epsilon {ts.epsilon:.3g}{'  (not separated: epsilon >= 1)' if ts.epsilon >= 1 else ''}; "
            f"cond {red.cond:.3g}"
        )
    else:
        hsv = ", ".join(f"{h:.4g}" for h in red.hsv[: min(len(red.hsv), 12)])
        of = " (inputs and outputs in the plant's typical scales)" if _is_scaled(cmp) else ""
        print(f"hankel singular values{of}: {hsv}{' ...' if len(red.hsv) > 12 else ''}")
        print(
            f"a-priori bound 2*sum(removed hsv) = {red.error_bound:.4g}"
            + (f"; {red.n_unstable} unstable mode(s) kept" if red.n_unstable else "")
        )
    units = dict(zip(model.output_names, model.output_units, strict=True))
    print(
        f"step window {cmp.t[-1]:.4g} s, PRBS {cmp.t_prbs[-1]:.4g} s; errors per output (step: worst input; "
        "max: max abs error in % of the full response's range; nrmse: ||y - yr|| / ||y - mean y||, 0 is exact; "
        "nrmse_pp: RMS error / range)"
    )
    print(
        f"{'output':<14} {'unit':<6} {'step max %':>10} {'nrmse':>8} {'nrmse_pp':>8} {'prbs max %':>10} "
        f"{'nrmse':>8} {'nrmse_pp':>8}"
    )
    for i, o in enumerate(model.output_names):
        with np.errstate(all="ignore"):
            sm = np.nanmax(cmp.step_max_error_pct[i]) if np.any(np.isfinite(cmp.step_max_error_pct[i])) else np.nan
            sf = np.nanmax(cmp.step_nrmse_fit[i]) if np.any(np.isfinite(cmp.step_nrmse_fit[i])) else np.nan
            sp = np.nanmax(cmp.step_nrmse_pp[i]) if np.any(np.isfinite(cmp.step_nrmse_pp[i])) else np.nan
        print(
            f"{o:<14} {units[o] or '-':<6} {_fmt(sm, '.3f'):>10} {_fmt(sf, '.4f'):>8} {_fmt(sp, '.4f'):>8} "
            f"{_fmt(cmp.prbs_max_error_pct[i], '.3f'):>10} {_fmt(cmp.prbs_nrmse_fit[i], '.4f'):>8} "
            f"{_fmt(cmp.prbs_nrmse_pp[i], '.4f'):>8}"
        )
    rel = cmp.hinf_error / cmp.hinf_full if cmp.hinf_full > 0 else np.nan
    bw = (
        "beyond the grid"
        if not np.isfinite(cmp.bandwidth)
        else f"{cmp.bandwidth:.4g} rad/s ({cmp.bandwidth / (2 * np.pi):.4g} Hz)"
    )
    if _is_scaled(cmp):
        where = (
            "the scales given (--input-scales, --output-scales; 1 for a channel not given)"
            if args.input_scales or args.output_scales
            else "the plant's typical scales (sysid plants NAME lists them)"
        )
        print(f"frequency domain with inputs and outputs in {where}:")
    of_g = (
        f"{_fmt(100 * rel, '.3g')} % of ||G||inf"
        if math.isfinite(cmp.hinf_full)
        else "||G||inf is infinite: unstable or marginal modes"
    )
    print(
        f"H-inf error {cmp.hinf_error:.4g} ({of_g}, "
        f"at {cmp.hinf_error_omega:.4g} rad/s, {cmp.hinf_method}); "
        f"peak relative error {100 * cmp.peak_rel_error:.3g} % at {cmp.peak_rel_error_omega:.4g} rad/s"
    )
    print(f"relative error < {100 * cmp.rel_tol:g} % up to {bw}")


def run(args: argparse.Namespace) -> int:
    check_output(args.output, args.force, args=args)
    if args.t_final is not None and not (np.isfinite(args.t_final) and args.t_final > 0):
        raise OptionError(f"--t-final {args.t_final} must be a positive number of seconds")
    source = _load_source(args.source)
    if isinstance(source, IdentifiedModel):
        model = source
        # parsed once, for the balancing and the comparison (spa refuses them in _reduce)
        scales = _scales(args, model.sys) if args.method in ("bt", "bt-dc") else (None, None)
        red, extra = _reduce(args, model, scales)
        progress(f"comparing {red.full_order}- and {red.order}-state models ...")
        # in the scales the model was balanced in, when given (as for a plant below)
        cmp = compare(model.sys, red.sys, t_final=args.t_final, input_scales=scales[0], output_scales=scales[1])
        reduced = _reduced_model(model, red, args, cmp)
        units = model.output_units
        summary = red.summary()
    else:
        pr, extra = _reduce_plant(args, source)
        red = pr.reduction
        progress(f"comparing {source.nx}- and {int(pr.sys.nstates)}-state models ...")
        # in the plant's typical scales, as bt/bt-dc balance it: no output counts by its unit
        cmp = compare(pr.full, pr.sys, t_final=args.t_final, input_scales=source.input_scale,
                      output_scales=source.output_scale)  # fmt: skip
        reduced = _plant_model(source, pr, args, cmp, extra)
        model = IdentifiedModel(sys=pr.full, output_units=source.output_units, input_units=source.input_units)
        units = source.output_units
        summary = {**red.summary(), "method": pr.method}
    save_model(reduced, args.output, overwrite=args.force)
    if args.json:
        emit_json(
            {
                "source": str(args.source),
                "output": str(args.output),
                "reduction": summary,
                "comparison": cmp.summary(),
                **{k: v for k, v in extra.items()},
            }
        )
    else:
        if "suggested_fast" in extra:
            s = extra["suggested_fast"]
            gap = f" (rate gap {s['gap']:.3g})" if s["gap"] is not None else ""
            print(f"fast states from participation factors: {', '.join(s['fast'])}{gap}")
        _print(args, model, red, cmp, reduced.method.removeprefix("reduce-"))
        if "nonlinear" in extra:
            _print_nonlinear(extra["nonlinear"], units, model.output_names)
    return 0


def _print_nonlinear(nl: dict[str, Any], units: tuple[str, ...], outputs: tuple[str, ...]) -> None:
    sig = nl["signal"]
    print(
        f"nonlinear: quasi-steady-state plant against the full plant on the rig PRBS ({sig['duration']:g} s at "
        f"{sig['dt']:g} s, seed {sig['seed']}); wall time full {nl['wall_time_full_s']:.3g} s, reduced "
        f"{nl['wall_time_reduced_s']:.3g} s (compiled code loaded first)"
    )
    print(f"{'output':<14} {'unit':<6} {'max %':>10} {'nrmse':>8} {'nrmse_pp':>8}")
    for o, u in zip(outputs, units, strict=True):
        print(
            f"{o:<14} {u or '-':<6} {_fmt(nl['max_error_pct'][o], '.3f'):>10} "
            f"{_fmt(nl['nrmse_fit'][o], '.4f'):>8} {_fmt(nl['nrmse_pp'][o], '.4f'):>8}"
        )
