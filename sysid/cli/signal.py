"""``sysid signal KIND``: write an excitation signal as a dataset (inputs only)."""

from __future__ import annotations

import argparse

from sysid import signals
from sysid._lti import constant_channels
from sysid.cli._common import Formatter, add_output_args, check_output, emit_json, parse_floats, seed
from sysid.data import Experiment
from sysid.errors import OptionError
from sysid.io import write_dataset

EXAMPLE = """examples:
  sysid signal prbs --n 4095 --dt 0.001 --clock 5 --levels=-0.002,0.002 --nu 1 -o prbs_i
  sysid signal multisine --n 4096 --dt 0.01 --band 0,0.2 --tones 32 --nu 2 -o ms
  sysid signal steps --n 2000 --dt 0.1 --levels 0,1 --hold 20,100 --seed 3 -o stairs
  sysid signal chirp --n 10000 --dt 0.001 --f0 0.5 --f1 50 -o sweep
"""


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "signal",
        help="write an excitation signal (PRBS, multisine, ...) as a dataset",
        description="Write an excitation signal as a dataset NAME.csv + NAME.json with input channels only.",
        epilog=EXAMPLE,
        formatter_class=Formatter,
    )
    p.add_argument("kind", metavar="KIND", help=f"one of: {', '.join(signals.SIGNAL_KINDS)}")
    p.add_argument("--n", type=int, required=True, help="number of samples")
    p.add_argument("--dt", type=float, required=True, help="sample time [s]")
    p.add_argument("--nu", type=int, default=1, help="number of channels (default 1)")
    p.add_argument("--names", metavar="A,B", help="channel names (default u1, u2, ...)")
    p.add_argument("--unit", default="", help="unit of the channels")
    p.add_argument("--seed", type=seed, default=0, help="random seed (default 0)")
    p.add_argument("--levels", metavar="LO,HI", default="-1,1", help="levels or bounds (default -1,1)")
    p.add_argument("--band", metavar="LO,HI", help="band as fractions of Nyquist (gaussian, multisine, prbs)")
    p.add_argument("--order", type=int, help="prbs: register length")
    p.add_argument("--clock", type=int, help="prbs: samples per bit (default 1)")
    p.add_argument("--channels", help="prbs: shifted|independent; multisine: zippered|random-phase")
    p.add_argument("--p-switch", type=float, help="rbs: switching probability (default 0.5)")
    p.add_argument("--hold", metavar="MIN,MAX", help="steps: hold time bounds [samples] (default 10,100)")
    p.add_argument("--tones", type=int, help="multisine: number of tones per channel")
    p.add_argument("--periods", type=int, help="multisine: periods in the record (default 1)")
    p.add_argument("--phase", help="multisine: schroeder|random|min-crest (default min-crest)")
    p.add_argument("--freq", metavar="F1,F2", help="sine: frequencies [Hz]")
    p.add_argument("--f0", type=float, help="chirp: start frequency [Hz]")
    p.add_argument("--f1", type=float, help="chirp: end frequency [Hz]")
    p.add_argument("--method", help="chirp: linear|logarithmic|quadratic (default linear)")
    p.add_argument("--json", action="store_true", help="print what was written as JSON on stdout")
    add_output_args(p, what="output dataset NAME (writes NAME.csv and NAME.json)")
    p.set_defaults(func=run)


#: the options that belong to some kinds only (given for another: refused)
OWN = {
    "order": ("prbs",), "clock": ("prbs",), "channels": ("prbs", "multisine"), "p_switch": ("rbs",),
    "hold": ("steps",), "tones": ("multisine",), "periods": ("multisine",), "phase": ("multisine",),
    "freq": ("sine",), "f0": ("chirp",), "f1": ("chirp",), "method": ("chirp",),
    "band": ("prbs", "gaussian", "multisine"),
}  # fmt: skip
#: their defaults where they apply
DEFAULTS = {"clock": 1, "p_switch": 0.5, "hold": "10,100", "periods": 1, "phase": "min-crest", "method": "linear"}


def make_signal(args: argparse.Namespace):
    """The (N, nu) array the options describe, and the settings to record in the dataset."""
    kind = args.kind
    if kind not in signals.SIGNAL_KINDS:
        raise OptionError(f"unknown signal kind {kind!r}; use one of {', '.join(signals.SIGNAL_KINDS)}")
    given = [o for o, kinds in OWN.items() if getattr(args, o) is not None and kind not in kinds]
    if given:
        o = given[0]
        raise OptionError(f"--{o.replace('_', '-')} applies to {' and '.join(OWN[o])}, not to a {kind}; leave it out")
    args = argparse.Namespace(**{**vars(args), **{o: v for o, v in DEFAULTS.items() if getattr(args, o) is None}})
    lo, hi = parse_floats(args.levels, "--levels", 2)
    band = tuple(parse_floats(args.band, "--band", 2)) if args.band else None
    N, nu = args.n, args.nu
    settings: dict = {"kind": kind, "N": N, "nu": nu, "dt": args.dt}
    if kind == "prbs":
        ch = args.channels or "shifted"
        x = signals.prbs(N, nu, order=args.order, clock=args.clock, band=band, levels=(lo, hi), channels=ch,
                         seed=args.seed)
        settings.update(order=args.order, clock=args.clock, band=band, levels=[lo, hi], channels=ch, seed=args.seed)
    elif kind == "rbs":
        x = signals.rbs(N, nu, p_switch=args.p_switch, levels=(lo, hi), seed=args.seed)
        settings.update(p_switch=args.p_switch, levels=[lo, hi], seed=args.seed)
    elif kind == "gaussian":
        b = band or (0.0, 1.0)
        x = signals.gaussian(N, nu, band=b, std=(hi - lo) / 2, mean=(hi + lo) / 2, seed=args.seed)
        settings.update(band=b, mean=(hi + lo) / 2, std=(hi - lo) / 2, seed=args.seed)
    elif kind == "steps":
        hold = tuple(int(v) for v in parse_floats(args.hold, "--hold", 2))
        x = signals.steps(N, nu, levels=(lo, hi), hold=hold, seed=args.seed)
        settings.update(levels=[lo, hi], hold=list(hold), seed=args.seed)
    elif kind == "sine":
        if not args.freq:
            raise OptionError("a sine needs --freq F1[,F2,...] in Hz")
        if nu != 1:
            raise OptionError("a sine has one channel; use --nu 1 (or a multisine for several)")
        f = parse_floats(args.freq, "--freq")
        x = signals.sine(N, args.dt, f, amplitudes=(hi - lo) / 2 / len(f), offset=(hi + lo) / 2)
        settings.update(freqs=f, levels=[lo, hi])
    elif kind == "multisine":
        b = band or (0.0, 1.0)
        ch = args.channels or "zippered"
        x = signals.multisine(N, nu, band=b, n_tones=args.tones, periods=args.periods, phase=args.phase,
                              amplitude=(hi - lo) / 2, channels=ch, seed=args.seed) + (hi + lo) / 2
        settings.update(band=b, tones=args.tones, periods=args.periods, phase=args.phase, channels=ch,
                        levels=[lo, hi], seed=args.seed)
    else:  # chirp
        if args.f0 is None or args.f1 is None:
            raise OptionError("a chirp needs --f0 and --f1 in Hz")
        if nu != 1:
            raise OptionError("a chirp has one channel; use --nu 1")
        x = signals.chirp(N, args.dt, args.f0, args.f1, method=args.method, amplitude=(hi - lo) / 2,
                          offset=(hi + lo) / 2)
        settings.update(f0=args.f0, f1=args.f1, method=args.method, levels=[lo, hi])
    flat = constant_channels([x])
    if flat:
        raise OptionError(
            f"the {kind} is constant over its {N} samples (channel {flat[0]}: a clock or hold longer than the "
            "record, a 0 Hz sine or equal levels); shorten the clock or hold, raise --n or the frequency"
        )
    return x, settings


def run(args: argparse.Namespace) -> int:
    from sysid.io import dataset_paths

    csv_path, json_path = dataset_paths(args.output)
    check_output(csv_path, args.force, json_path)
    x, settings = make_signal(args)
    names = [s.strip() for s in args.names.split(",")] if args.names else None
    exp = Experiment(
        u=x,
        y=x[:, :0],
        dt=args.dt,
        input_names=names,
        input_units=[args.unit] * x.shape[1],
        meta={"signal": settings},
    )
    write_dataset(exp, args.output, overwrite=args.force)
    if args.json:
        emit_json({"csv": str(csv_path), "json": str(json_path), "N": exp.N, "signal": settings})
    return 0
