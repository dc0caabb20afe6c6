"""``sysid fit friction|leakage|idim DATA``: fit friction or leakage curves, or identify inertia and
friction from dynamic data (IDIM-LS), and write the result as ``sysid-curvefit/1`` JSON.

Column names. Friction and leakage data are tables of points: a dataset (``NAME.csv`` +
``NAME.json``), a plain CSV with a header, a ``.mat`` or an ``.npz``. Without ``--velocity/--torque``
(``--pressure/--flow``) the first column found among these conventional names is used:

- velocity: ``velocity, omega, w, v``; torque: ``torque, M_F, force, F, tau``;
- pressure: ``pressure, p, dp``; flow: ``flow, Q, Q_LI, Q_L``.

Rig test protocols. A dataset written by a plant's friction or leakage protocol (``sysid generate
PLANT --test friction|leakage``: ``rotary_vane`` columns ``velocity, torque`` and ``pressure,
flow``; ``servo_cylinder`` ``velocity, force`` and ``pressure, flow``; the summary or the full time
record) is read as its holds: the holds that are off the static curve are dropped and listed on
stderr - limit-cycle (stick-slip) holds, unsteady holds and holds inside the simulated sign-smoothing
band (``sysid.curves.rigdata``). ``--all-points`` keeps them.

IDIM data are time series (a dataset, or a ``.csv``/``.mat``/``.npz`` with a time vector or ``--dt``).
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import math
from pathlib import Path
from typing import Any

import numpy as np

from sysid.cli._common import Formatter, add_output_args, check_output, emit_json, parse_samples, progress, seed
from sysid.curves import fit_friction, fit_leakage, poly_powers, select_model
from sysid.curves.fileio import curvefit_to_dict, save_curvefit
from sysid.curves.result import CurveFit
from sysid.curves.rigdata import is_protocol_record, protocol_columns, protocol_points
from sysid.errors import DataError, FileFormatError, OptionError
from sysid.io import dataset_paths, load_arrays, load_experiment, read_dataset

EXAMPLE = """examples:
  sysid fit friction rig_friction.csv --model stribeck -o friction.json
  sysid generate rotary_vane --test friction -o vane_friction && sysid fit friction vane_friction -o fr.json
  sysid fit friction servo_friction --model coulomb-viscous --fix M_off=0 -o servo_fr.json
  sysid fit friction runs.csv --velocity omega --torque M_F --model asymmetric --json -o fr.json
  sysid fit leakage locked_rotor.csv --model poly --degree 3 --monotone -o leak.json
  sysid fit leakage locked_rotor.csv --degree auto --select bic -o leak.json
  sysid fit idim datasets/real/emps/DATA_EMPS.mat --position qm --torque vir --torque-gain 35.15065188 \\
      --validate datasets/real/emps/DATA_EMPS_PULSES.mat --json -o emps_idim.json
"""

DESCRIPTION = (
    "Fit friction or leakage curves to rig-test points, or identify inertia and friction from a\n"
    "dynamic record (IDIM-LS); write the result as sysid-curvefit/1 JSON.\n\n"
    + (__doc__ or "").split("\n\n", 1)[1].replace("``", "")
)
VELOCITY_NAMES = ("velocity", "omega", "w", "v")
TORQUE_NAMES = ("torque", "M_F", "force", "F", "tau")
PRESSURE_NAMES = ("pressure", "p", "dp")
FLOW_NAMES = ("flow", "Q", "Q_LI", "Q_L")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "fit",
        help="fit friction/leakage curves or identify inertia and friction (IDIM-LS)",
        description=DESCRIPTION,
        epilog=EXAMPLE,
        formatter_class=Formatter,
    )
    kinds = p.add_subparsers(dest="kind", metavar="KIND")
    kinds.required = True

    fr = kinds.add_parser(
        "friction",
        help="friction curve from constant-velocity runs",
        epilog=EXAMPLE,
        formatter_class=Formatter,
    )
    _data_args(fr)
    fr.add_argument(
        "--model",
        default="stribeck",
        choices=["stribeck", "coulomb-viscous", "asymmetric", "asymmetric-coulomb-viscous"],
        help="friction curve (default stribeck)",
    )
    fr.add_argument(
        "--velocity", metavar="COL", help=f"velocity column (default: first of {', '.join(VELOCITY_NAMES)})"
    )
    fr.add_argument(
        "--torque", metavar="COL", help=f"torque/force column (default: first of {', '.join(TORQUE_NAMES)})"
    )
    fr.add_argument("--delta", help="Stribeck exponent: a number (default 1) or 'free'")
    fr.add_argument("--fix", action="append", default=[], metavar="NAME=VALUE", help="hold a parameter fixed")
    fr.add_argument(
        "--loss",
        default="linear",
        choices=["linear", "soft_l1", "huber", "cauchy", "arctan"],
        help="least squares or a robust loss (default linear)",
    )
    fr.add_argument("--f-scale", type=float, help="residual scale of a robust loss (default from the MAD)")
    fr.add_argument("--starts", type=int, default=3, help="number of starts (default 3)")
    _protocol_args(fr)
    _common_fit_args(fr)
    fr.set_defaults(func=run_friction)

    lk = kinds.add_parser(
        "leakage", help="leakage curve from locked-rotor runs", epilog=EXAMPLE, formatter_class=Formatter
    )
    _data_args(lk)
    lk.add_argument(
        "--model", default="poly", choices=["poly", "laminar", "orifice"], help="leakage law (default poly)"
    )
    lk.add_argument(
        "--pressure", metavar="COL", help=f"pressure column (default: first of {', '.join(PRESSURE_NAMES)})"
    )
    lk.add_argument("--flow", metavar="COL", help=f"flow column (default: first of {', '.join(FLOW_NAMES)})")
    lk.add_argument("--degree", default="3", help="polynomial degree 1..7, or 'auto' (see --select); default 3")
    lk.add_argument("--no-odd", dest="odd", action="store_false", help="allow even powers (default: odd polynomial)")
    lk.add_argument("--intercept", action="store_true", help="allow Q(0) != 0 (with --no-odd)")
    lk.add_argument("--monotone", action="store_true", help="constrain dQ/dp >= 0 over the data (cvxpy)")
    lk.add_argument("--select", default="bic", choices=["aic", "bic", "cv"], help="criterion for --degree auto")
    lk.add_argument("--folds", type=int, default=5, help="cross-validation folds for --select cv (default 5)")
    _protocol_args(lk)
    _common_fit_args(lk)
    lk.set_defaults(func=run_leakage)

    idm = kinds.add_parser(
        "idim",
        help="inertia and friction from dynamic data (IDIM-LS)",
        epilog=EXAMPLE,
        formatter_class=Formatter,
    )
    _data_args(idm)
    idm.add_argument("--position", required=True, metavar="COL", help="position column [m or rad]")
    idm.add_argument(
        "--torque",
        required=True,
        metavar="COL",
        help="force/torque column (or the command, with --torque-gain)",
    )
    idm.add_argument(
        "--torque-gain",
        type=float,
        default=1.0,
        metavar="G",
        help="force = G x torque column (EMPS: gtau = 35.15065188 N/V); default 1",
    )
    idm.add_argument("--asymmetric", action="store_true", help="separate viscous and Coulomb terms per direction")
    idm.add_argument("--dt", type=float, metavar="S", help="sample time [s] when the file has no time vector")
    idm.add_argument("--cutoff", type=float, default=100.0, help="Butterworth cut-off [Hz] (default 100)")
    idm.add_argument("--filter-order", type=int, default=4, help="Butterworth order (default 4)")
    idm.add_argument("--decimation", type=int, default=10, help="decimation factor (default 10)")
    idm.add_argument("--border", type=int, default=49, help="samples dropped at the start (default 49)")
    idm.add_argument(
        "--std-method",
        default="residual",
        choices=["residual", "matlab"],
        help="residual std ||r||/sqrt(N-p) (default), or MATLAB std(r) as Main_EMPS.m",
    )
    idm.add_argument("--validate", metavar="DATA2", help="cross-validate on another record (same columns)")
    idm.add_argument("--rotary", action="store_true", help="rotary axis: units rad and N m (default m and N)")
    idm.add_argument("--json", action="store_true", help="print the result as JSON on stdout")
    add_output_args(idm, what="output FIT.json (sysid-curvefit/1)")
    idm.set_defaults(func=run_idim)


def _data_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("data", metavar="DATA", help="dataset (NAME.csv + NAME.json), or a plain .csv, .mat or .npz")
    p.add_argument("--samples", metavar="START:STOP", help="use only these rows (0-based, STOP exclusive)")


def _protocol_args(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--all-points",
        action="store_true",
        help="with a rig-protocol dataset, keep the limit-cycle, unsteady and smoothing-band holds too",
    )


def _common_fit_args(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--bound",
        action="append",
        default=[],
        metavar="NAME=LO:HI",
        help="bound a parameter (either side may be empty), e.g. q1=0: or c_H=0.01:1",
    )
    p.add_argument("--ci", default="jacobian", choices=["jacobian", "bootstrap"], help="interval method")
    p.add_argument("--n-boot", type=int, default=500, help="bootstrap replicates (default 500)")
    p.add_argument("--seed", type=seed, default=0, help="seed of the bootstrap / cross-validation folds")
    p.add_argument("--json", action="store_true", help="print the result as JSON on stdout")
    add_output_args(p, what="output FIT.json (sysid-curvefit/1)")


# --------------------------------------------------------------------------------------------------
# reading
# --------------------------------------------------------------------------------------------------
def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _is_dataset(path: Path) -> bool:
    """``NAME.json``, or ``NAME`` / ``NAME.csv`` with its ``NAME.json`` sidecar: a workbench dataset."""
    ext = path.suffix.lower()
    return ext == ".json" or (ext in (".csv", "") and dataset_paths(path)[1].is_file())


def _table(path: Path) -> tuple[dict[str, np.ndarray], dict[str, str]]:
    """All columns (and their units) of a table of points."""
    from sysid.io import parse_csv_table  # the dataset reader's CSV parser (header + float table)

    ext = path.suffix.lower()
    if _is_dataset(path):
        exp = read_dataset(path)
        cols: dict[str, np.ndarray] = {"t": exp.t}
        units: dict[str, str] = {}
        for names, us, arr in (
            (exp.input_names, exp.input_units, exp.u),
            (exp.output_names, exp.output_units, exp.y),
            (exp.state_names, exp.state_units, exp.x_true),
        ):
            for j, (n, u) in enumerate(zip(names, us, strict=True)):
                cols[n], units[n] = arr[:, j], u
        return cols, units
    if not path.is_file():
        raise DataError(f"{path} does not exist")
    if ext == ".csv":
        try:
            text = path.read_text(encoding="utf-8-sig")
        except UnicodeDecodeError:
            raise FileFormatError(f"{path} is not UTF-8 text") from None
        header, table = parse_csv_table(text, path)
        return {h: table[:, j] for j, h in enumerate(header)}, {}
    if ext in (".mat", ".npz"):
        cols = {}
        for k, v in load_arrays(path).items():
            a = np.asarray(v)
            if not k.startswith("__") and np.issubdtype(a.dtype, np.number) and a.ndim <= 2 and a.size > 1:
                if a.ndim == 1 or 1 in a.shape:
                    cols[k] = a.astype(np.float64).ravel()
        return cols, {}
    raise FileFormatError(f"{path}: unknown file type {ext!r}; use a dataset, .csv, .mat or .npz file")


def _pick(
    cols: dict[str, np.ndarray], given: str | None, defaults: tuple[str, ...], what: str, opt: str, path: Path
) -> str:
    if given is not None:
        if given not in cols:
            raise DataError(f"{path} has no column {given!r} for {opt}; its columns are {', '.join(cols)}")
        return given
    for name in defaults:
        if name in cols:
            return name
    raise DataError(
        f"{path} has no {what} column (looked for {', '.join(defaults)}); name it with {opt} COL "
        f"(its columns are {', '.join(cols)})"
    )


def _points(args: argparse.Namespace, kind: str, x_opt: str, y_opt: str, x_names, y_names, x_what, y_what):  # noqa: ANN001, ANN202
    path = Path(args.data)
    protocol = _protocol_record(path)
    if protocol is not None:
        return _protocol_points(args, protocol, kind, x_opt, y_opt, path)
    cols, units = _table(path)
    xc = _pick(cols, getattr(args, x_opt), x_names, x_what, f"--{x_opt}", path)
    yc = _pick(cols, getattr(args, y_opt), y_names, y_what, f"--{y_opt}", path)
    x, y = cols[xc], cols[yc]
    if x.shape != y.shape:
        raise DataError(f"{path}: columns {xc!r} and {yc!r} have different lengths ({x.size}, {y.size})")
    sl = parse_samples(args.samples)
    if sl is not None:
        x, y = x[sl], y[sl]
    prov = {"data": str(path), "columns": {x_opt: xc, y_opt: yc}, "samples": args.samples}
    if path.is_file():
        prov["sha256"] = _sha256(path)
    return x, y, (units.get(xc, ""), units.get(yc, "")), prov


def _protocol_record(path: Path):  # noqa: ANN202
    """The Experiment of a rig-protocol dataset (``meta["protocol"]``), else None."""
    if not _is_dataset(path):
        return None
    exp = read_dataset(path)
    return exp if is_protocol_record(exp) else None


def _protocol_points(args: argparse.Namespace, exp, kind: str, x_opt: str, y_opt: str, path: Path):  # noqa: ANN001, ANN202
    """The holds of a friction or leakage protocol dataset, the off-curve ones dropped (rigdata)."""
    protocol = exp.meta["protocol"]
    if protocol != kind:
        raise DataError(f"{path} is a {protocol} test record; fit it with 'sysid fit {protocol}'")
    columns = protocol_columns(exp)
    for opt, col in zip((x_opt, y_opt), columns, strict=True):
        given = getattr(args, opt)
        if given is not None and given != col:
            raise OptionError(
                f"{path} is a {exp.meta['plant']['name']} {protocol} protocol record whose points are "
                f"({columns[0]}, {columns[1]}); drop --{opt} {given}"
            )
    pts = protocol_points(exp, keep="all" if args.all_points else "steady")
    keep = np.ones(pts.x.size, dtype=bool)
    sl = parse_samples(args.samples)
    if sl is not None:  # --samples selects holds (summary rows), before the steadiness screen
        keep = np.isin(pts.index, np.arange(pts.n_holds)[sl])
    if pts.excluded:
        reasons: dict[str, int] = {}
        for e in pts.excluded:
            key = str(e["reason"]).split(":")[0]
            reasons[key] = reasons.get(key, 0) + 1
        progress(
            f"{path}: {pts.plant} {protocol} protocol, kept {int(keep.sum())} of {pts.n_holds} holds; dropped "
            + ", ".join(f"{n} {r}" for r, n in reasons.items())
            + " (--all-points keeps them)"
        )
    for note in pts.notes:
        progress(f"{path}: {note}")
    csv_path, _ = dataset_paths(path)
    prov: dict[str, Any] = {
        "data": str(path),
        "columns": {x_opt: pts.columns[0], y_opt: pts.columns[1]},
        "samples": args.samples,
        "protocol": {**pts.summary(), "kept": [int(i) for i in pts.index[keep]]},
    }
    if csv_path.is_file():
        prov["sha256"] = _sha256(csv_path)
    return pts.x[keep], pts.y[keep], pts.units, prov


def _parse_pairs(items: list[str], opt: str) -> dict[str, str]:
    out = {}
    for item in items:
        name, sep, value = item.partition("=")
        if not sep or not name.strip():
            raise OptionError(f"{opt} {item!r} must be NAME=VALUE")
        out[name.strip()] = value.strip()
    return out


def _bounds(items: list[str]) -> dict[str, tuple[float | None, float | None]]:
    out = {}
    for name, spec in _parse_pairs(items, "--bound").items():
        lo, sep, hi = spec.partition(":")
        try:
            if not sep:
                raise ValueError
            out[name] = (float(lo) if lo.strip() else None, float(hi) if hi.strip() else None)
        except ValueError:
            raise OptionError(
                f"--bound {name}={spec!r} must be NAME=LO:HI with numbers (either may be empty)"
            ) from None
    return out


def _units(found: tuple[str, str], default: tuple[str, str]) -> tuple[str, str]:
    return (found[0] or default[0], found[1] or default[1])


# --------------------------------------------------------------------------------------------------
# output
# --------------------------------------------------------------------------------------------------
def _report(fit: CurveFit, args: argparse.Namespace, extra: dict[str, Any] | None = None) -> int:
    save_curvefit(fit, args.output, overwrite=args.force)
    if args.json:
        emit_json({**curvefit_to_dict(fit), "output": str(args.output), **(extra or {})})
        return 0
    units = dict(fit.info.get("param_units", {})) or fit.model.param_units()
    print(f"{fit.kind} fit: {fit.model.name}, {fit.method}, n={fit.n}, dof={fit.dof}")
    print(f"{'parameter':<10} {'estimate':>14} {'std':>12} {'95 % interval':>31}  unit")
    for k, v in fit.params.items():
        if k in fit.std:
            lo, hi = fit.ci95[k]
            print(f"{k:<10} {v:>14.6g} {fit.std[k]:>12.4g} [{lo:>14.6g}, {hi:>14.6g}]  {units.get(k, '')}")
        else:
            print(f"{k:<10} {v:>14.6g} {'(fixed)':>12}")
    print(f"residual rms {fit.residual_rms:.4g}, AIC {fit.aic:.5g}, BIC {fit.bic:.5g}")
    for k, v in (extra or {}).items():
        print(f"{k}: {v}")
    print(f"wrote {args.output}")
    return 0


def _fixed(items: list[str]) -> dict[str, float]:
    out = {}
    for name, value in _parse_pairs(items, "--fix").items():
        try:
            out[name] = float(value)
        except ValueError:
            raise OptionError(f"--fix {name}={value!r} must be a number") from None
    return out


def run_friction(args: argparse.Namespace) -> int:
    check_output(args.output, args.force, args=args)
    w, y, units, prov = _points(
        args, "friction", "velocity", "torque", VELOCITY_NAMES, TORQUE_NAMES, "velocity", "torque"
    )
    delta: float | str | None = None
    if args.delta is not None:
        if args.delta == "free":
            delta = "free"
        else:
            try:
                delta = float(args.delta)
            except ValueError:
                raise OptionError(f"--delta {args.delta!r} must be a number or 'free'") from None
    fit = fit_friction(
        w,
        y,
        model=args.model,
        delta=delta,
        fixed=_fixed(args.fix),
        bounds=_bounds(args.bound),
        loss=args.loss,
        f_scale=args.f_scale,
        n_starts=args.starts,
        ci=args.ci,
        n_boot=args.n_boot,
        seed=args.seed,
        units=_units(units, ("rad/s", "N m")),
    )
    return _report(dataclasses.replace(fit, provenance=prov), args)


def run_leakage(args: argparse.Namespace) -> int:
    check_output(args.output, args.force, args=args)
    p, q, units, prov = _points(args, "leakage", "pressure", "flow", PRESSURE_NAMES, FLOW_NAMES, "pressure", "flow")
    opts: dict[str, Any] = dict(
        model=args.model,
        monotone=args.monotone,
        bounds=_bounds(args.bound),
        ci=args.ci,
        n_boot=args.n_boot,
        seed=args.seed,
        units=_units(units, ("Pa", "m^3/s")),
    )
    if args.model == "poly":
        opts.update(odd=args.odd, zero_at_zero=not args.intercept)
        if args.intercept and args.odd:
            raise OptionError("--intercept needs --no-odd (an odd polynomial is zero at zero)")
    elif args.degree != "3" or not args.odd or args.intercept:
        raise OptionError(f"--degree, --no-odd and --intercept apply to --model poly only, not to {args.model}")
    if args.model == "poly" and args.degree == "auto":
        degrees = [d for d in range(1, 8) if not args.odd or d % 2]
        levels = np.unique(np.abs(p[p != 0]) if args.odd else p).size
        degrees = [d for d in degrees if len(poly_powers(d, odd=args.odd, zero_at_zero=not args.intercept)) < levels]
        if not degrees:
            raise DataError(f"{levels} pressure levels are too few for any polynomial; measure more levels")
        if args.ci == "bootstrap":
            progress(f"fitting {len(degrees)} candidate degrees, each with {args.n_boot} bootstrap replicates")
        cands = {f"degree {d}": (lambda x, y, d=d: fit_leakage(x, y, degree=d, **opts)) for d in degrees}
        sel = select_model(p, q, cands, criterion=args.select, folds=args.folds, seed=args.seed)
        info = {
            **sel.fit.info,
            "selection": {"criterion": sel.criterion, "scores": dict(sel.scores), "best": sel.best},
        }
        fit = dataclasses.replace(sel.fit, info=info)
    else:
        try:
            degree = int(args.degree)
        except ValueError:
            raise OptionError(f"--degree {args.degree!r} must be an integer 1..7 or 'auto'") from None
        fit = fit_leakage(p, q, **({"degree": degree} if args.model == "poly" else {}), **opts)
    return _report(dataclasses.replace(fit, provenance=prov), args)


def _series(
    path_str: str, args: argparse.Namespace, samples: slice | None
) -> tuple[np.ndarray, np.ndarray, float, dict[str, Any]]:
    """Position, force (gain applied) and sample time of one IDIM record."""
    path = Path(path_str)
    if _is_dataset(path):
        exp = load_experiment(path, dt=args.dt, samples=samples)
        names = exp.input_names + exp.output_names + exp.state_names
        cols = np.concatenate([exp.u, exp.y] + ([exp.x_true] if exp.x_true is not None else []), axis=1)
        for c, opt in ((args.position, "--position"), (args.torque, "--torque")):
            if c not in names:
                raise DataError(f"{path} has no channel {c!r} for {opt}; its channels are {', '.join(names)}")
        q, u = cols[:, names.index(args.position)], cols[:, names.index(args.torque)]
    else:
        exp = load_experiment(path, inputs=[args.torque], outputs=[args.position], dt=args.dt, samples=samples)
        q, u = exp.y[:, 0], exp.u[:, 0]
    if not math.isfinite(args.torque_gain) or args.torque_gain == 0:
        raise OptionError(f"--torque-gain {args.torque_gain!r} must be a finite non-zero number")
    prov = {
        "data": str(path),
        "columns": {"position": args.position, "torque": args.torque},
        "torque_gain": args.torque_gain,
        "dt": exp.dt,
        "samples": None if samples is None else [samples.start, samples.stop],
    }
    if path.is_file():
        prov["sha256"] = _sha256(path)
    return q, args.torque_gain * u, exp.dt, prov


def run_idim(args: argparse.Namespace) -> int:
    from sysid.idim import idim_ls, idim_validate

    check_output(args.output, args.force, args=args)
    q, tau, dt, prov = _series(args.data, args, parse_samples(args.samples))
    val = _series(args.validate, args, None) if args.validate else None
    opts = dict(cutoff=args.cutoff, filter_order=args.filter_order, decimation=args.decimation, border=args.border)
    res = idim_ls(
        q,
        tau,
        dt,
        model="asymmetric" if args.asymmetric else "symmetric",
        std_method=args.std_method,
        units=("rad", "N m") if args.rotary else ("m", "N"),
        **opts,
    )
    extra: dict[str, Any] = {"relative_error_percent": res.relative_error}
    info = dict(res.fit.info)
    if val is not None:
        cv = idim_validate(res, val[0], val[1], val[2])
        extra["validation_relative_error_percent"] = cv.relative_error
        info["validation"] = {"data": val[3], "relative_error_percent": cv.relative_error}
    fit = dataclasses.replace(res.fit, info=info, provenance=prov)
    return _report(fit, args, extra)
