"""Options and helpers shared by the subcommands: reading data, writing outputs, JSON on stdout."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from sysid.data import Experiment
from sysid.errors import DataError, OptionError, OutputExistsError
from sysid.io import dataset_paths, dumps_json, is_sidecar, load_experiment, parse_sample_range

__all__ = [
    "add_data_args",
    "load_data",
    "add_output_args",
    "check_output",
    "emit_json",
    "progress",
    "parse_samples",
    "parse_floats",
    "Formatter",
]


class Formatter(argparse.RawDescriptionHelpFormatter):
    """Keeps the examples in the epilog as written."""


def seed(text: str) -> int:
    """argparse type of ``--seed``: an integer >= 0 (numpy's generators refuse negative seeds)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"{value} is negative; give a seed >= 0")
    return value


def parse_samples(text: str | None) -> slice | None:
    """``"START:STOP"`` (0-based, STOP exclusive, either may be empty) -> slice."""
    return None if text is None else parse_sample_range(text, "--samples")


def parse_floats(text: str, option: str, n: int | None = None) -> list[float]:
    """A comma-separated list of numbers; with ``n``, a single value is repeated ``n`` times."""
    try:
        vals = [float(s) for s in text.split(",") if s.strip()]
    except ValueError:
        raise OptionError(f"{option} {text!r} must be a number or a comma-separated list of numbers") from None
    if not vals:
        raise OptionError(f"{option} is empty")
    if n is not None:
        if len(vals) == 1:
            vals = vals * n
        elif len(vals) != n:
            raise OptionError(f"{option} has {len(vals)} values but {n} are needed (or give one for all)")
    return vals


def add_data_args(p: argparse.ArgumentParser, name: str = "data", help: str | None = None) -> None:
    """Positional data file plus the reader options every data-reading command accepts."""
    p.add_argument(
        name,
        metavar=name.upper(),
        help=help
        or "dataset (NAME.csv + NAME.json), or a plain .csv, .mat, .npz or DaISy .dat file "
        "(then give --inputs/--outputs)",
    )
    g = p.add_argument_group("reading plain files")
    g.add_argument(
        "--inputs", metavar="A,B",
        help="input columns (names, or CHANNEL=COLUMN to read a channel from a column of another name; 0-based "
        "indices for .dat)",
    )  # fmt: skip
    g.add_argument("--outputs", metavar="C,D", help="output columns (as --inputs)")
    g.add_argument("--dt", type=float, metavar="S", help="sample time [s] when the file has no time column")
    g.add_argument("--samples", metavar="START:STOP", help="use only these rows (0-based, STOP exclusive)")


def load_data(args: argparse.Namespace, name: str = "data") -> Experiment:
    """Read the data file named by :func:`add_data_args`' options."""
    path = getattr(args, name)
    if path is None:
        raise OptionError(f"no {name.upper()} file given")
    return load_experiment(
        path,
        inputs=args.inputs,
        outputs=args.outputs,
        dt=args.dt,
        samples=parse_samples(args.samples),
    )


def add_output_args(p: argparse.ArgumentParser, *, required: bool = True, what: str = "output file") -> None:
    """``-o/--output`` and ``--force``."""
    p.add_argument("-o", "--output", required=required, metavar="FILE", help=what)
    p.add_argument("--force", action="store_true", help="overwrite existing output files")


#: the argument names under which the commands take input files
INPUT_ARGS = ("data", "val", "model", "source")


def _input_files(args: argparse.Namespace | None) -> set[Path]:
    """The files a command reads (a dataset ``NAME`` is its ``NAME.csv`` and ``NAME.json``)."""
    out: set[Path] = set()
    for name in INPUT_ARGS:
        v = getattr(args, name, None) if args is not None else None
        if isinstance(v, str) and v:
            out.add(Path(v).resolve())
            if name in ("data", "val"):  # a dataset NAME is its CSV and its sidecar (not a model beside it)
                csv_path, json_path = dataset_paths(Path(v))
                out.update(q.resolve() for q in (csv_path,) if q.exists())
                if is_sidecar(json_path):
                    out.add(json_path.resolve())
    return out


def check_output(path: str | Path, force: bool, *extra: str | Path, args: argparse.Namespace | None = None) -> None:
    """Refuse early, before any work: an output that is a directory, exists without ``--force``,
    has no folder, or is one of the command's own input files (``args``; even with ``--force``)."""
    reads = _input_files(args)
    for p in (path, *extra):
        if p is None:
            continue
        p = Path(p)
        if p.is_dir():
            raise OutputExistsError(f"{p} is a directory; give a file name")
        if p.resolve() in reads:
            raise OutputExistsError(f"{p} is an input of this command; write the output to another file")
        if p.exists() and not force:
            raise OutputExistsError(f"{p} exists; pass --force to replace it")
        if not p.parent.is_dir():
            raise DataError(f"folder {p.parent} does not exist; create it first")


def emit_json(obj: Any) -> None:
    """Machine-readable result on stdout (deterministic key order)."""
    sys.stdout.write(dumps_json(obj))


def progress(msg: str) -> None:
    """A progress line on stderr (stdout is kept for results)."""
    print(msg, file=sys.stderr, flush=True)


def jsonable(obj: Any) -> Any:
    """Round-trip through the workbench's JSON encoder (numpy -> plain types)."""
    return json.loads(dumps_json(obj))
