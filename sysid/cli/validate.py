"""``sysid validate MODEL.json --plant NAME --controller DESIGN``: closed-loop validation of a model.

A controller is designed on the model (the ``--controller`` table,
:data:`sysid.closedloop.designs.DESIGNS`), run on the nonlinear plant and on the model with the
same reference and sensor noise (the plant's rig sensors unless ``--ideal-sensors``), and scored.
The verdict ``validated`` needs a closed-loop fit of at least ``--threshold`` % on the controlled
output and a stable nonlinear loop. The report (``-o``) holds the figures, the controller and the
settings; ``--json`` prints the figures. Exit status 0 when validated, 1 when not, 2 on bad input.

The papers' designs (:mod:`sysid.closedloop.plant_designs`) run as the generic ones, except:

- ``flatness`` follows the smooth version of the reference (every step a 7th-order transition of
  half the shortest hold, :meth:`sysid.closedloop.flatness.FlatnessLaw.for_reference`); the
  figures add ``feedforward_share``;
- ``skyhook`` is run over a periodic road (``--duration`` seconds of a +/- ``--amplitude`` m/s
  road-velocity multisine, default 24 s and 2 cm/s; the reference is unused): the closed-loop fit
  compares the plant's deflection with the model's under the same road, and the figures add the
  emulated damper's ``transmissibility`` against the ideal inertial damper;
- ``skyhook-mpc`` runs the same way, with the car's physics identified grey-box from the rig's
  records (``--set seed=N``) as the law's model: the model loop is that identified car under the
  same road and noise. The model file gives only the sample time. Its state comes from a
  Kalman filter told the rig's sensors. It reaches 15 Hz with ``--ideal-sensors`` and 12.5 Hz
  with the rig's sensors (:mod:`sysid.closedloop.skyhook_mpc`).

For a plant with a closed-loop case (:data:`sysid.closedloop.cases.CASES`) whose loop is the one
asked for, the nonlinear loop starts in the steady state that holds the controlled output at the
reference's first level (:func:`sysid.closedloop.cases.start_state`).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
from pathlib import Path
from typing import Any

import numpy as np

from sysid.cli._common import Formatter, add_output_args, check_output, emit_json, progress, seed
from sysid.closedloop import (
    DESIGNS,
    REFERENCE_KINDS,
    Controller,
    DesignRequest,
    Reference,
    check_channels,
    closed_loop,
    score,
    simulate_model,
    validate,
)
from sysid.closedloop.cases import CASES, LoopCase, start_state
from sysid.closedloop.skyhook import emulation_run, road_multisine, transmissibility
from sysid.errors import OptionError
from sysid.io import write_json
from sysid.models import IdentifiedModel, load_model

REPORT_FORMAT = "sysid-closedloop/1"

EXAMPLE = """examples:
  sysid validate servo.json --plant servo_cylinder --controller pid --controlled x -o servo_pid.json
  sysid validate servo.json --plant servo_cylinder --controller lqg --controlled x --reference prbs \\
      --duration 4 --json -o r.json
  sysid validate pump.json --plant swashplate_pump --controller pole --controlled theta --input V \\
      --bandwidth 40 --threshold 85 -o pump_pole.json
  sysid validate vane.json --plant rotary_vane --controller flatness --input U --controlled psi \\
      --amplitude 0.2 --duration 4 -o vane_flat.json
  sysid validate car.json --plant quarter_car --controller skyhook --input i --controlled d -o sky.json
  sysid validate car.json --plant quarter_car --controller skyhook-mpc --input i --controlled d \\
      --ideal-sensors -o sky15.json
  sysid validate pump.json --plant swashplate_pump --controller pid-de --input V --controlled theta \\
      --set maxiter=4 -o pump_de.json

VALIDATED judges the model, not the controller: the model's closed loop predicts the nonlinear
plant's (closed-loop fit >= --threshold % on every controlled output) and the plant loop stays
stable. A validated loop may still overshoot or never settle (settling time inf); read those
figures for the controller. Exit status 0 when validated, 1 when not, 2 on bad input.
"""

#: reference step levels (multiples of the amplitude) of --reference steps
LEVELS = (0.0, 1.0, 0.0, -1.0)
#: an automatic --duration holds each level this many slowest closed-loop time constants
HOLD_TIME_CONSTANTS = 8.0
#: the longest run an automatic --duration may produce [samples]
MAX_AUTO_SAMPLES = 200_000


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "validate",
        help="design a controller on a model, run it on the nonlinear plant, judge the model",
        description="Design a controller on MODEL, close the loop around the nonlinear plant and around the model with "
        "the same reference and sensor noise, and score them: closed-loop fit, tracking, overshoot, settling, effort, "
        "saturation, stability, and the verdict 'validated'.",
        epilog=EXAMPLE,
        formatter_class=Formatter,
    )
    p.add_argument("model", metavar="MODEL", help="model file (sysid-model/1 JSON) identified on the plant's channels")
    p.add_argument("--plant", required=True, metavar="NAME", help="plant to run on ('sysid plants' lists them)")
    p.add_argument("--controller", required=True, choices=list(DESIGNS), help=" | ".join(DESIGNS))
    p.add_argument("--input", metavar="NAME", help="driven input (default: the model's only input)")
    p.add_argument("--controlled", metavar="NAME", help="controlled output (default: the model's only output)")
    p.add_argument("--measure", metavar="A,B", help="measured outputs (default: the controlled one; pole and lqg only)")
    g = p.add_argument_group("reference")
    g.add_argument("--reference", default="steps", choices=REFERENCE_KINDS, help="steps | sine | prbs (default steps)")
    g.add_argument(
        "--amplitude",
        type=float,
        metavar="A",
        help="reference deviation [output unit] (default: the plant's typical scale of that output)",
    )
    g.add_argument(
        "--duration",
        type=float,
        metavar="S",
        help=f"run length [s] (default: {len(LEVELS)} levels of {HOLD_TIME_CONSTANTS:g} slowest closed-loop "
        "time constants)",
    )
    g.add_argument("--hold", type=float, metavar="S", help="steps: time per level; prbs: clock period [s]")
    g.add_argument("--frequency", type=float, metavar="HZ", help="sine frequency (default: 4 periods per run)")
    g.add_argument("--seed", type=seed, default=0, help="seed of the sensor noise and the PRBS (default 0)")
    d = p.add_argument_group("design")
    d.add_argument("--bandwidth", type=float, metavar="W", help="pole: closed-loop bandwidth [rad/s]")
    d.add_argument("--phase-margin", type=float, default=60.0, metavar="DEG", help="pid: phase margin (default 60)")
    d.add_argument("--crossover", type=float, metavar="W", help="pid: gain crossover [rad/s]")
    d.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="a parameter of a plant-specific design (repeatable)",
    )
    p.add_argument("--threshold", type=float, default=90.0, metavar="PCT", help="closed-loop fit to reach (default 90)")
    p.add_argument("--ideal-sensors", action="store_true", help="no sensor noise (default: the plant's rig sensors)")
    p.add_argument("--json", action="store_true", help="print the figures as JSON on stdout")
    add_output_args(p, what="report file (JSON)")
    p.set_defaults(func=run)


def _positive(value: float | None, option: str) -> float | None:
    if value is not None and not (math.isfinite(value) and value > 0):
        raise OptionError(f"{option} {value:g} must be a positive number")
    return value


def _params(items: list[str]) -> dict[str, str]:
    out: dict[str, str] = {}
    for it in items:
        key, sep, val = it.partition("=")
        if not sep or not key.strip():
            raise OptionError(f"--set {it!r} must be KEY=VALUE")
        out[key.strip()] = val.strip()
    return out


def _channels(
    args: argparse.Namespace, model: IdentifiedModel
) -> tuple[tuple[str, ...], tuple[str, ...], tuple[str, ...]]:
    ins, outs = model.input_names, model.output_names

    def one(value: str | None, names: tuple[str, ...], option: str, kind: str) -> str:
        if value is None:
            if len(names) != 1:
                raise OptionError(f"the model has {len(names)} {kind}s ({', '.join(names)}); choose one with {option}")
            return names[0]
        if value not in names:
            raise OptionError(f"{option} {value!r} is not an {kind} of the model ({', '.join(names)})")
        return value

    drv = one(args.input, ins, "--input", "input")
    ctl = one(args.controlled, outs, "--controlled", "output")
    mea: tuple[str, ...] = (ctl,)
    if args.measure:
        mea = tuple(s.strip() for s in args.measure.split(",") if s.strip())
        bad = [m for m in mea if m not in outs]
        if bad or not mea:
            raise OptionError(f"--measure {args.measure!r} names outputs the model lacks ({', '.join(outs)})")
        if ctl not in mea:
            raise OptionError(f"--measure must include the controlled output {ctl!r}")
    return (drv,), mea, (ctl,)


def _auto_duration(model: IdentifiedModel, law: Any) -> float:
    """``len(LEVELS) * HOLD_TIME_CONSTANTS`` slowest time constants of the design loop."""
    if not isinstance(law, Controller):
        raise OptionError(
            f"the {law.kind if hasattr(law, 'kind') else 'chosen'} controller is not linear; give --duration"
        )
    poles = np.linalg.eigvals(np.asarray(closed_loop(model, law).A))
    z = np.abs(poles)
    z = z[(z > 1e-12) & (z < 1.0)]
    if z.size == 0:
        raise OptionError(
            "cannot choose a run length from the closed-loop poles (none is stable and nonzero); give --duration"
        )
    tau = float(np.max(-law.dt / np.log(z)))
    duration = len(LEVELS) * HOLD_TIME_CONSTANTS * tau
    if duration / law.dt > MAX_AUTO_SAMPLES:
        raise OptionError(
            f"the slowest closed-loop time constant ({tau:.4g} s) would need {duration / law.dt:.3g} samples; "
            "give --duration"
        )
    return max(duration, len(LEVELS) * 20 * law.dt)


def _print(args: argparse.Namespace, summary: dict[str, Any], law: Any, plant_name: str) -> None:
    verdict = "VALIDATED" if summary["validated"] else "NOT VALIDATED"
    ctl = list(summary["closed_loop_fit"])
    signal = "road multisine" if "transmissibility" in summary else args.reference
    print(
        f"{args.model} on {plant_name} with {args.controller} ({signal}, {summary['samples']} samples at "
        f"dt={summary['dt']:g} s): {verdict} -> {args.output}"
    )

    def f(v: float, spec: str = ".4g") -> str:
        return "-" if v is None or (isinstance(v, float) and math.isnan(v)) else format(v, spec)

    print(f"{'output':<12} {'fit %':>8} {'track rms':>10} {'overshoot %':>12} {'rise s':>8} {'settle s':>9}")
    s = summary
    for o in ctl:
        print(
            f"{o:<12} {f(s['closed_loop_fit'][o], '.2f'):>8} {f(s['tracking_rms'][o]):>10} "
            f"{f(s['overshoot'][o], '.3g'):>12} {f(s['rise_time'][o]):>8} {f(s['settling_time'][o]):>9}"
        )
    for i in s["control_effort"]:
        print(
            f"input {i}: effort rms {f(s['control_effort'][i])}, saturated {100 * s['saturation'][i]:.1f} % "
            f"of the time, command fit {f(s['command_fit'][i], '.2f')} %"
        )
    if "feedforward_share" in s:
        print(f"feedforward share of the command: {s['feedforward_share']:.2f} %")
    if "transmissibility" in s:
        t = s["transmissibility"]
        print(
            f"emulated damper: within 10 % of the ideal up to {t['band_10pct']:.3g} Hz; largest error to 15 Hz "
            f"{100 * t['max_error_15Hz']:.3g} %"
        )
    for r in summary["reasons"]:
        print(f"  - {r}")


def _case(plant: Any, inputs: tuple[str, ...], controlled: tuple[str, ...]) -> LoopCase | None:
    """The plant's closed-loop case when it is the loop asked for (its start state then applies)."""
    if plant.name not in CASES:
        return None
    case = CASES[plant.name]
    return case if (case.input,) == inputs and (case.controlled,) == controlled else None


def _skyhook_run(
    args: argparse.Namespace, model: IdentifiedModel, plant: Any, law: Any, sensors: Any
) -> tuple[Any, dict[str, Any], dict[str, Any]]:
    """The emulation over a periodic road: plant and model loops scored, and the transmissibility."""
    duration = 24.0 if args.duration is None else args.duration
    amplitude = 0.02 if args.amplitude is None else args.amplitude
    period = 4.0 if args.hold is None else args.hold
    periods = int(round(duration / period))
    if periods < 2:
        raise OptionError(f"--duration {duration:g} s must hold at least two road periods of {period:g} s (--hold)")
    road = road_multisine(dt=law.dt, period=period, periods=periods, amplitude=amplitude, seed=args.seed)
    progress(f"running the emulation on {plant.name} over a {road.N * road.dt:.4g} s road ...")
    prun = emulation_run(plant, law, road, sensors=sensors, seed=args.seed)
    if law.kind == "skyhook-mpc":
        # the model the law was designed on is the identified car itself: the same road, noise and law
        from plants.quarter_car import QuarterCar

        mrun = dataclasses.replace(emulation_run(QuarterCar(law.params), law, road, sensors=sensors, seed=args.seed),
                                   system="model")  # fmt: skip
        poles = None
    else:
        dist = {k: v for k, v in road.disturbance()[0].items() if k in model.input_names}
        at = {k: v for k, v in road.disturbance()[1].items() if k in dist}
        mrun = simulate_model(model, law, np.full((road.N, 1), float(law.r0[0])), disturbance=dist,
                              disturbance_at_samples=at or None, sensors=sensors, seed=args.seed,
                              input_limits=plant.input_limits[[plant.index("input", "i")]])  # fmt: skip
        poles = np.linalg.eigvals(np.asarray(closed_loop(model, law).A))
    res = score(prun, mrun, threshold=args.threshold, design_poles=poles, controller=law)
    extra: dict[str, Any] = {}
    if prun.completed:
        tr = transmissibility(prun, road, plant, zeta=float(law.design.get("zeta", 0.7)))
        extra["transmissibility"] = {**tr.summary(), "max_error_15Hz": tr.max_error(15.0)}
    desc = {"kind": "road multisine", "duration": road.N * road.dt, "amplitude": amplitude, "period": period,
            "f_max": float(road.lines[-1]), "seed": args.seed}  # fmt: skip
    return res, extra, desc


def _check_reference_range(plant: Any, output: str, amplitude: float) -> None:
    """Refuse reference steps that would take the controlled output outside its physical range
    (the output's limits, else those of the state of the same name) about the operating point."""
    ch = plant.outputs[plant.index("output", output)]
    lo, hi = ch.limits
    if not (math.isfinite(lo) or math.isfinite(hi)) and output in plant.state_names:
        lo, hi = plant.states[plant.index("state", output)].limits
    if not (math.isfinite(lo) or math.isfinite(hi)):
        return
    y0 = float(plant.operating_point().y[plant.index("output", output)])
    reach = amplitude * float(np.max(np.abs(LEVELS)))
    if y0 + reach > hi or y0 - reach < lo:
        raise OptionError(
            f"--amplitude {amplitude:g} takes {output} to {y0 - reach:.4g}..{y0 + reach:.4g} {ch.unit}, outside its "
            f"range [{lo:g}, {hi:g}]; give a smaller amplitude"
        )


def run(args: argparse.Namespace) -> int:
    from plants import get_plant

    check_output(args.output, args.force, args=args)
    for v, o in (
        (args.amplitude, "--amplitude"),
        (args.duration, "--duration"),
        (args.hold, "--hold"),
        (args.frequency, "--frequency"),
        (args.bandwidth, "--bandwidth"),
        (args.crossover, "--crossover"),
    ):
        _positive(v, o)
    if not (0 < args.phase_margin <= 90):
        raise OptionError(f"--phase-margin {args.phase_margin:g} must be in (0, 90] degrees")
    if not (math.isfinite(args.threshold) and 0.0 <= args.threshold <= 100.0):
        raise OptionError(f"--threshold {args.threshold:g} must be a fit in percent, 0 to 100")
    params = _params(args.set)
    plant = get_plant(args.plant)
    model = load_model(Path(args.model))
    if model.dt <= 0:
        raise OptionError(
            f"{args.model} is a continuous-time model; validate a discrete model (its dt is the controller's)"
        )
    check_channels(model, plant)
    inputs, measured, controlled = _channels(args, model)
    if args.amplitude is not None and args.controller != "skyhook":
        _check_reference_range(plant, controlled[0], args.amplitude)  # before the design work
    iu = [plant.input_names.index(n) for n in inputs]
    request = DesignRequest(
        inputs=inputs,
        measured=measured,
        controlled=controlled,
        u_limits=plant.input_limits[iu],
        bandwidth=args.bandwidth,
        phase_margin=args.phase_margin,
        crossover=args.crossover,
        params=params,
    )
    progress(f"designing {args.controller} on {args.model} ...")
    law = DESIGNS[args.controller](model, plant, request)
    rd = plant.rig_defaults
    sensors = None if args.ideal_sensors or rd is None else dict(rd.sensors)
    if getattr(law, "kind", "") in ("skyhook", "skyhook-mpc"):
        res, extra, ref_desc = _skyhook_run(args, model, plant, law, sensors)
    else:
        case = _case(plant, inputs, controlled)
        if args.duration is not None:
            duration = args.duration
        elif isinstance(law, Controller):
            duration = _auto_duration(model, law)
        elif case is not None:
            duration = case.duration
        else:
            duration = _auto_duration(model, law)  # refuses: a nonlinear law needs --duration
        amplitude = args.amplitude
        if amplitude is None:
            amplitude = plant.outputs[plant.index("output", controlled[0])].scale
        reference = Reference(
            args.reference, duration, amplitude, hold=args.hold, levels=LEVELS, frequency=args.frequency,
            seed=args.seed,
        )  # fmt: skip
        ref: Any = reference
        if hasattr(law, "for_reference"):
            law, ref = law.for_reference(reference)
        x0 = None if case is None else start_state(plant, float(law.r0[0]), case)
        progress(f"closing the loop around {plant.name} and the model ({duration:.4g} s) ...")
        res = validate(model, plant, law, ref, sensors=sensors, seed=args.seed, threshold=args.threshold, x0=x0)
        extra = law.figures(res.plant) if hasattr(law, "figures") else {}
        ref_desc = reference.describe()
    summary = {**res.summary(), **extra}
    report = {
        "format": REPORT_FORMAT,
        "model": str(args.model),
        "plant": plant.name,
        "design": args.controller,
        "reference": ref_desc,
        "sensors": "ideal"
        if sensors is None
        else {
            k: {"noise_std": s.noise_std, "resolution": s.resolution, "bias": s.bias, "drift": s.drift}
            for k, s in sensors.items()
        },
        "controller": law.describe(),
        **summary,
    }
    write_json(args.output, report, overwrite=args.force)
    if args.json:
        emit_json({"report": str(args.output), "plant": plant.name, "design": args.controller, **summary})
    else:
        _print(args, summary, law, plant.name)
    return 0 if res.validated else 1
