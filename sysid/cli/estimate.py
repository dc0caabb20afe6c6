"""``sysid estimate DATA (--model MODEL.json | --plant NAME)``: filter a record, write the state estimates.

With ``--model`` the identified model's innovations gain and noise covariance define a Kalman filter
(the identification-to-estimator hand-off, :meth:`estimators.kalman.LinearGaussianModel.from_identified`);
``--q/--r`` replace that noise model with chosen variances. With ``--plant`` the filter runs on a rig
plant (:mod:`estimators.plants`): the EKF or UKF on the nonlinear plant integrated over each sample,
or the Kalman filter on its linearisation at the operating point. The measurement noise defaults to
the record's sensors and the input noise to its process disturbance (both in a simulated record's
provenance). The CSV holds, per sample, the time, every state's estimate and standard deviation
(named after the model's states), the innovation of every output and the normalised innovation
squared; a linearised plant's states are written as absolute values (operating point plus deviation).
"""

from __future__ import annotations

import argparse
import io
from typing import Any

import numpy as np

from sysid.cli._common import (
    Formatter,
    add_data_args,
    add_output_args,
    check_output,
    emit_json,
    load_data,
    parse_floats,
)
from sysid.errors import DataError, OptionError, SysIdError

EXAMPLE = """examples:
  sysid estimate datasets/servo_cylinder_multisine --model servo_n4sid.json -o servo_states.csv
  sysid estimate datasets/servo_cylinder_multisine --model servo_n4sid.json --filter ss --smooth --json -o states.csv
  sysid estimate rig.csv --inputs i --outputs x --model arx.json --q 1e-6 --r 1e-8 --p0 1e-2 -o est.csv
  sysid estimate datasets/rotary_vane_prbs --plant rotary_vane --filter ukf --input-noise 0.01,0 --smooth -o vane.csv
  sysid estimate datasets/rotary_vane_prbs --plant rotary_vane --filter ekf --input-noise 1e-4,0 -o est.csv
"""

MODEL_FILTERS = ("kf", "ss")
PLANT_FILTERS = ("ekf", "ukf", "kf", "ss")
NAMES = {
    "kf": "time-varying Kalman filter",
    "ss": "steady-state Kalman filter",
    "ekf": "extended Kalman filter",
    "ukf": "unscented Kalman filter",
}


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "estimate",
        help="estimate states with a Kalman filter (identified model or rig plant); write estimates and "
        "standard deviations",
        description=(
            "Run a Kalman filter over a record and write, per sample, each state's estimate and standard "
            "deviation, the innovations and the NIS. With --model, the identified model's Kalman gain and "
            "noise covariance define the filter unless --q and --r are given. With --plant, an EKF or UKF "
            "runs on the nonlinear plant (or a Kalman filter on its linearisation, --filter kf|ss); the "
            "measurement and input noise default to the record's sensors and disturbance. A consistency "
            "check (NIS against its chi-square band) is printed; a filter far outside its band prints a "
            "warning."
        ),
        epilog=EXAMPLE,
        formatter_class=Formatter,
    )
    add_data_args(p)
    src = p.add_argument_group("model").add_mutually_exclusive_group(required=True)
    src.add_argument("--model", metavar="MODEL.json", help="identified model file (sysid-model/1, discrete time)")
    src.add_argument("--plant", metavar="NAME", help="rig plant by name (see 'sysid plants')")
    p.add_argument(
        "--filter",
        choices=PLANT_FILTERS,
        default=None,
        help="kf: time-varying Kalman filter (default with --model); ss: steady-state (Riccati) gain; "
        "ekf: extended (default with --plant); ukf: unscented (--plant only)",
    )
    p.add_argument(
        "--q",
        metavar="V[,V..]",
        help="process noise variances, one for all states or one per state (with --model it replaces the "
        "model's noise model and needs --r; with --plant it is added to the input noise)",
    )
    p.add_argument(
        "--r",
        metavar="V[,V..]",
        help="measurement noise variances, one for all or one per output (default with --plant: the "
        "record's sensors, noise variance plus q^2/12 for a quantisation step q)",
    )
    p.add_argument(
        "--input-noise",
        metavar="V[,V..]",
        help="--plant: variances of a white noise held on each input, one for all or one per input "
        "(default: the record's process disturbance)",
    )
    p.add_argument(
        "--x0", metavar="V[,V..]", help="--plant: initial state (default: the steady state for the first input)"
    )
    p.add_argument(
        "--p0",
        metavar="V[,V..]",
        help="initial covariance diagonal (kf, ekf, ukf; default: the stationary covariance with --model, "
        "the squared state scales with --plant)",
    )
    p.add_argument(
        "--backend",
        choices=("fast", "filterpy"),
        default=None,
        help="fast (compiled) or filterpy (the reference implementation); default fast, and filterpy for an "
        "ekf on a plant that is not compiled (ukf: filterpy always)",
    )
    p.add_argument("--smooth", action="store_true", help="write RTS-smoothed estimates instead of filtered ones")
    p.add_argument(
        "--truth",
        action="store_true",
        help="compare with the dataset's true states (NEES); they must carry the model's state names and "
        "coordinates (a plant's states, for --plant)",
    )
    p.add_argument("--json", action="store_true", help="print the figures as JSON on stdout")
    add_output_args(p, what="estimates CSV: t, states, their standard deviations, innovations, nis")
    p.set_defaults(func=run)


def _csv(t: np.ndarray, cols: list[tuple[str, np.ndarray]]) -> str:
    names = ["t", *(n for n, _ in cols)]
    if len(set(names)) != len(names):
        dup = sorted({n for n in names if names.count(n) > 1})
        raise DataError(f"the estimates would have duplicate columns {dup}; rename the model's states or outputs")
    table = np.column_stack([t, *(c for _, c in cols)]).tolist()
    out = io.StringIO()
    out.write(",".join(names) + "\n")
    # repr(float) is the shortest string that reads back to the same float64
    out.writelines(",".join(map(repr, row)) + "\n" for row in table)
    return out.getvalue()


def _truth(exp: Any, state_names: tuple[str, ...]) -> np.ndarray:
    if exp.x_true is None:
        raise OptionError("--truth needs a dataset with true states; this one has none")
    missing = [s for s in state_names if s not in exp.state_names]
    if missing:
        raise DataError(
            f"the dataset's true states {list(exp.state_names)} lack the model's states {missing}; "
            "--truth compares states of the same name"
        )
    return np.asarray(exp.x_true[:, [exp.state_names.index(s) for s in state_names]])


def _check_options(args: argparse.Namespace) -> str:
    """The filter to run, after refusing option combinations that do not apply."""
    if args.model is not None:
        filt = args.filter or "kf"
        if filt not in MODEL_FILTERS:
            raise OptionError(
                f"--filter {filt} is an invalid choice with --model: an identified model is linear, so use "
                "--filter kf or ss (or --plant NAME for ekf/ukf)"
            )
        if (args.q is None) != (args.r is None):
            raise OptionError("--q and --r go together: they replace the model's noise model, so give both")
        for opt, val in (("--input-noise", args.input_noise), ("--x0", args.x0)):
            if val is not None:
                raise OptionError(f"{opt} applies to --plant; an identified model's noise is its K and noise_cov")
    else:
        filt = args.filter or "ekf"
    if args.p0 is not None and filt == "ss":
        raise OptionError(
            "--p0 applies to --filter kf, ekf and ukf; the steady-state filter starts at its steady covariance"
        )
    if args.backend is not None and filt == "ukf":
        raise OptionError("--backend applies to kf, ss and ekf; the UKF is filterpy's")
    return filt


def _model_filter(args: argparse.Namespace, exp: Any, filt: str) -> tuple[Any, dict[str, Any]]:
    from estimators.kalman import LinearGaussianModel, kalman_filter, steady_state_filter
    from sysid.models import load_model

    ident = load_model(args.model)
    if args.q is not None:
        model = LinearGaussianModel.from_statespace(
            ident,
            Q=np.diag(parse_floats(args.q, "--q", ident.nx)),
            R=np.diag(parse_floats(args.r, "--r", ident.ny)),
        )
    else:
        model = LinearGaussianModel.from_identified(ident)
    x_true = _truth(exp, model.state_names) if args.truth else None
    common: dict[str, Any] = {"backend": args.backend or "fast", "smooth": args.smooth, "x_true": x_true}
    if filt == "kf":
        P0 = None if args.p0 is None else np.diag(parse_floats(args.p0, "--p0", model.nx))
        res = kalman_filter(exp, model, P0=P0, **common)
    else:
        res = steady_state_filter(exp, model, **common)
    return res, {"model": str(args.model)}


def _plant_filter(args: argparse.Namespace, exp: Any, filt: str) -> tuple[Any, dict[str, Any], np.ndarray]:
    """Run the filter on a plant; returns the result, JSON extras and the offset added to the estimates."""
    from estimators.kalman import kalman_filter, steady_state_filter
    from estimators.nonlinear import extended_kalman_filter, unscented_kalman_filter
    from estimators.plants import plant_linear_model, plant_model, rig_noise
    from plants import get_plant

    plant = get_plant(args.plant)
    extra_out = [o for o in exp.output_names if o not in plant.output_names]
    if extra_out:
        raise DataError(
            f"the data's outputs {extra_out} are not outputs of {plant.name} ({', '.join(plant.output_names)}); "
            "select the measured plant outputs with --outputs, or rename them"
        )
    outputs = list(exp.output_names)
    missing_in = [i for i in plant.input_names if i not in exp.input_names]
    if missing_in:
        raise DataError(
            f"the data lack {plant.name}'s input(s) {missing_in} (the data have {list(exp.input_names)}); a "
            "plant filter needs every input the plant has"
        )
    noise = rig_noise(exp)
    R = np.diag(parse_floats(args.r, "--r", len(outputs))) if args.r is not None else noise.R(outputs)
    if args.input_noise is not None:
        var = parse_floats(args.input_noise, "--input-noise", plant.nu)
        if any(v < 0 for v in var):
            raise OptionError("--input-noise variances must be >= 0")
        disturbance = {n: float(np.sqrt(v)) for n, v in zip(plant.input_names, var, strict=True)}
    else:
        disturbance = dict(noise.disturbance)
    Q = None if args.q is None else np.diag(parse_floats(args.q, "--q", plant.nx))
    if Q is None and not any(s > 0 for s in disturbance.values()):
        raise OptionError(
            "no process noise: the record has no disturbance and neither --q nor --input-noise is given, so "
            "the filter would trust the model absolutely; give one of them"
        )
    uin = np.asarray(exp.u[0, [exp.input_names.index(n) for n in plant.input_names]], dtype=float)
    if args.x0 is not None:
        x0 = np.array(parse_floats(args.x0, "--x0", plant.nx))
    else:
        x0 = _initial_state(plant, uin)
    P0 = np.diag(parse_floats(args.p0, "--p0", plant.nx)) if args.p0 is not None else np.diag(plant.state_scale**2)
    x_true = _truth(exp, plant.state_names) if args.truth else None
    kw: dict[str, Any] = {"smooth": args.smooth}
    extras: dict[str, Any] = {
        "plant": plant.name,
        "measured": outputs,
        "R": np.diag(R).tolist(),
        "disturbance_std": disturbance,
        "notes": list(noise.notes),
    }
    if filt in ("kf", "ss"):
        op = plant.operating_point()
        model = plant_linear_model(plant, exp.dt, R=R, Q=Q, disturbance=disturbance, outputs=outputs, op=op)
        kw.update(backend=args.backend or "fast", x_true=None if x_true is None else x_true - op.x)
        if filt == "kf":
            res = kalman_filter(exp, model, x0=x0 - op.x, P0=P0, **kw)
        else:
            res = steady_state_filter(exp, model, x0=x0 - op.x, **kw)
        extras["operating_point"] = op.as_dict()
        return res, extras, op.x
    model = plant_model(plant, exp.dt, R=R, Q=Q, disturbance=disturbance, outputs=outputs)
    kw.update(x0=x0, P0=P0, x_true=x_true)
    if filt == "ekf":
        res = extended_kalman_filter(exp, model, backend=args.backend or "auto", **kw)
    else:
        res = unscented_kalman_filter(exp, model, **kw)
        extras["spd_repairs"] = res.spd_repairs
    return res, extras, np.zeros(plant.nx)


def _initial_state(plant: Any, uin: np.ndarray) -> np.ndarray:
    """The filter's prior mean: the steady state for the first input, or -- when that lies out of
    the plant's range, as on a near-integrating plant such as the servo-cylinder, where a small
    offset in the current moves the steady state a long way -- the plant's operating point."""
    from estimators.plants import plant_initial_state

    try:
        return plant_initial_state(plant, uin)
    except SysIdError:
        return plant.operating_point().x


def run(args: argparse.Namespace) -> int:
    from estimators.consistency import whiteness_test
    from sysid.io import atomic_write

    check_output(args.output, args.force, args=args)
    filt = _check_options(args)
    exp = load_data(args)
    if args.model is not None:
        res, extras = _model_filter(args, exp, filt)
        offset = np.zeros(res.nx)
    else:
        res, extras, offset = _plant_filter(args, exp, filt)
    which = "smoothed" if args.smooth else "filtered"
    x, sd = res.estimates(which) + offset, res.std(which)
    cols = [(s, x[:, i]) for i, s in enumerate(res.state_names)]
    cols += [(f"{s}_std", sd[:, i]) for i, s in enumerate(res.state_names)]
    cols += [(f"{o}_innovation", res.innovations[:, j]) for j, o in enumerate(res.output_names)]
    cols.append(("nis", res.nis))
    text = _csv(res.t, cols)
    atomic_write(args.output, text, overwrite=args.force)
    white = whiteness_test(res.innovations, res.S)
    if args.json:
        emit_json(
            {
                "output": str(args.output),
                "estimate": which,
                **extras,
                **res.summary(),
                "whiteness": white.summary(),
            }
        )
        return 0
    nt = res.nis_test
    print(
        f"wrote {args.output}: {res.N} samples, {which} estimates of {res.nx} states ({NAMES[res.kind]}, {res.backend})"
    )
    print(f"log-likelihood {res.loglik:.6g}")
    print(
        f"NIS mean {nt.mean:.4g}, {100 * nt.level:g} % band [{nt.band[0]:.4g}, {nt.band[1]:.4g}]: "
        f"{'consistent' if nt.passed else 'INCONSISTENT'}; {100 * nt.fraction_inside:.3g} % of samples "
        f"inside [{nt.sample_band[0]:.3g}, {nt.sample_band[1]:.3g}]"
    )
    print(
        f"innovation whiteness ({white.lags.size} lags): Ljung-Box p = "
        f"{', '.join(f'{p:.3g}' for p in white.p_value)}: {'white' if white.passed else 'NOT white'}"
    )
    if res.nees_test is not None:
        ne = res.nees_test
        print(
            f"NEES mean {ne.mean:.4g}, band [{ne.band[0]:.4g}, {ne.band[1]:.4g}]; "
            f"{100 * ne.fraction_inside:.3g} % of samples inside "
            f"[{ne.sample_band[0]:.3g}, {ne.sample_band[1]:.3g}]"
        )
    if res.spd_repairs:
        print(f"UKF covariance repairs (nearest positive definite): {res.spd_repairs}")
    return 0
