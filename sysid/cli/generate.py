"""``sysid generate PLANT``: run a rig experiment on a plant and write it as a dataset."""

from __future__ import annotations

import argparse
from dataclasses import replace
from typing import Any

from plants import get_plant
from plants.base import Plant
from plants.rig import SIGNALS, Excitation, RigDefaults, Sensor, excitation_signal, experiment, rig_test_method
from sysid._lti import constant_channels
from sysid.cli._common import Formatter, add_output_args, check_output, emit_json, parse_floats, progress, seed
from sysid.errors import OptionError
from sysid.io import dataset_paths, write_dataset

EXAMPLE = """examples:
  sysid generate servo_cylinder --signal prbs --duration 10 --dt 0.001 --amplitude i=0.002 --seed 1 -o servo_prbs
  sysid generate vapor_compression --signal multisine --duration 600 --dt 1 --snr 40 -o vcc_ms
  sysid generate rotary_vane --test friction -o vane_friction
"""


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "generate",
        help="simulate a rig experiment and write it as a dataset",
        description="Excite a plant about its operating point, simulate it, measure it through its sensor "
        "models and write NAME.csv + NAME.json (with the true states and full provenance). Defaults come from the "
        "plant's rig settings (sysid plants NAME --json, 'rig').",
        epilog=EXAMPLE,
        formatter_class=Formatter,
    )
    p.add_argument("plant", metavar="PLANT", help="plant name (see 'sysid plants')")
    p.add_argument("--signal", default=None, help=f"excitation: {'|'.join(SIGNALS)} (default prbs)")
    p.add_argument("--test", choices=None, metavar="friction|leakage", help="run a rig test protocol instead")
    p.add_argument("--duration", type=float, help="record length [s] (default: the plant's)")
    p.add_argument("--dt", type=float, help="sample time [s] (default: the plant's)")
    p.add_argument("--amplitude", action="append", metavar="NAME=A", help="amplitude per input, repeatable; "
                   "a bare number scales every default-excited input's amplitude to that value")
    p.add_argument("--clock", type=float, help="PRBS clock period / shortest step hold [s]")
    p.add_argument("--band", metavar="LO,HI", help="multisine band as fractions of Nyquist")
    p.add_argument("--freq", metavar="F1[,F2]", help="sine frequencies, or chirp start,end [Hz]")
    p.add_argument("--snr", type=float, metavar="DB", help="white sensor noise at this SNR on every output")
    p.add_argument("--ideal-sensors", action="store_true", help="no sensor noise or quantisation")
    p.add_argument("--seed", type=seed, default=0, help="random seed (default 0)")
    p.add_argument("--json", action="store_true", help="print a summary as JSON on stdout")
    add_output_args(p, what="output dataset NAME (writes NAME.csv and NAME.json)")
    p.set_defaults(func=run)


def _amplitudes(plant: Plant, rd: RigDefaults, items: list[str] | None) -> dict[str, float]:
    amp = dict(rd.amplitude)
    for item in items or []:
        name, sep, val = item.partition("=")
        if not sep:
            (v,) = parse_floats(item, "--amplitude", 1)
            if len(amp) != 1:
                raise OptionError(f"{plant.name} has several excited inputs; give --amplitude NAME=VALUE for each")
            amp = {next(iter(amp)): v}
            continue
        plant.index("input", name.strip())
        (amp[name.strip()],) = parse_floats(val, f"--amplitude {name}", 1)
    return amp


#: the longest record ``generate`` simulates [samples]: about 8 GB while simulating
MAX_SAMPLES = 5_000_000


def build(args: argparse.Namespace) -> tuple[Plant, Excitation, dict[str, Sensor], RigDefaults]:
    """Plant, excitation and sensors from the options and the plant's rig defaults."""
    plant = get_plant(args.plant)
    rd: RigDefaults | None = plant.rig_defaults
    if rd is None:
        raise OptionError(f"{plant.name} has no rig defaults; give --duration, --dt and --amplitude")
    signal = args.signal or "prbs"
    if signal not in SIGNALS:
        raise OptionError(f"unknown signal {signal!r}; use one of {', '.join(SIGNALS)}")
    if args.duration is not None and not args.duration > 0:
        raise OptionError(f"--duration {args.duration} must be positive (seconds)")
    if args.dt is not None and not args.dt > 0:
        raise OptionError(f"--dt {args.dt} must be positive (seconds)")
    freqs: tuple[float, ...] = ()
    if args.freq:
        freqs = tuple(parse_floats(args.freq, "--freq"))
    elif signal in ("sine", "chirp"):
        raise OptionError(f"a {signal} needs --freq ({'F1[,F2,...]' if signal == 'sine' else 'F0,F1'} in Hz)")
    exc = Excitation(
        kind=signal,
        duration=args.duration if args.duration is not None else rd.duration,
        dt=args.dt if args.dt is not None else rd.dt,
        amplitude=_amplitudes(plant, rd, args.amplitude),
        clock=args.clock
        if args.clock is not None
        else {n: max(rd.clock_of(n), args.dt or rd.dt) for n in rd.amplitude},
        band=tuple(parse_floats(args.band, "--band", 2)) if args.band else None,  # type: ignore[arg-type]
        freqs=freqs,
        order=rd.order,
        seed=args.seed,
    )
    if exc.N > MAX_SAMPLES:
        raise OptionError(
            f"{exc.duration:g} s at dt={exc.dt:g} s is {exc.N:,} samples, more than the {MAX_SAMPLES:,} a record "
            "may hold (about 1.6 kB of memory each while simulating); shorten --duration or raise --dt"
        )
    sensors = dict(rd.sensors)
    if args.ideal_sensors and args.snr is not None:
        raise OptionError("--snr sets the sensors' noise and --ideal-sensors removes it; give one of them")
    if args.ideal_sensors:
        sensors = {}
    elif args.snr is not None:
        sensors = {n: replace(sensors.get(n, Sensor()), noise_std=0.0, snr_db=args.snr) for n in plant.output_names}
    return plant, exc, sensors, rd


def run(args: argparse.Namespace) -> int:
    csv_path, json_path = dataset_paths(args.output)
    check_output(csv_path, args.force, json_path)
    if args.test is not None:
        given = [f"--{k.replace('_', '-')}" for k in ("signal", "duration", "dt", "amplitude", "clock", "band", "freq",
                                                      "snr") if getattr(args, k) is not None]  # fmt: skip
        if args.ideal_sensors:
            given.append("--ideal-sensors")
        if given:
            verb = "does" if len(given) == 1 else "do"
            raise OptionError(
                f"--test runs the plant's own {args.test} protocol; {', '.join(given)} {verb} not apply: leave them out"
            )
        plant = get_plant(args.plant)
        method = rig_test_method(plant, args.test)
        progress(f"running the {args.test} test on {plant.name} ...")
        exp = method(seed=args.seed)
    else:
        plant, exc, sensors, rd = build(args)
        u0 = rd.operating_input(plant) if rd.u0 else None
        U = excitation_signal(plant, exc, u0)  # amplitude and input-limit errors before any progress line
        excited = [n for n in exc.amplitude if exc.amplitude[n] > 0]
        flat = [excited[j] for j in constant_channels([U[:, [plant.index("input", n) for n in excited]]])]
        if flat:
            raise OptionError(
                f"the {exc.kind} leaves {', '.join(flat)} constant over the {exc.N} samples (a clock or hold as "
                "long as the record, or a 0 Hz sine): nothing to identify from; lengthen --duration, shorten "
                "--clock or raise --freq"
            )
        progress(f"simulating {plant.name}: {exc.kind}, {exc.duration:g} s at dt={exc.dt:g} s ...")
        exp = experiment(plant, exc, u0=u0, sensors=sensors, centering=dict(rd.centering) or None)
    write_dataset(exp, args.output, overwrite=args.force)
    summary: dict[str, Any] = {"csv": str(csv_path), "json": str(json_path), "N": exp.N, "dt": exp.dt,
                               "plant": plant.name, "outputs": list(exp.output_names)}
    if args.json:
        emit_json(summary)
    else:
        progress(f"wrote {csv_path} and {json_path} ({exp.N} samples)")
    return 0
