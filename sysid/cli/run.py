"""``sysid run``: the whole workbench on every plant (the main job); no arguments needed."""

from __future__ import annotations

import argparse
import sys

from sysid.cli._common import Formatter, emit_json, progress, seed
from sysid.pipeline import RunConfig, plants_from_option, run_workbench
from sysid.pipeline.report import summary_rows

EXAMPLE = """examples:
  sysid run                                   # every plant, written to runs/<timestamp>/
  sysid run --quick --name smoke              # shorter records: about a third of the time
  sysid run --plants servo_cylinder,rotary_vane --seed 3 --out /tmp/runs
"""


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "run",
        help="run the whole workbench (data, identification, reduction, ...) on every plant",
        description="Generate rig data, identify, reduce, fit curves, estimate and validate in closed loop, "
        "for every plant; write runs/<name>/ with report.json, report.md, the datasets and models, and "
        "workbench.rrd (open it with 'sysid view').",
        epilog=EXAMPLE,
        formatter_class=Formatter,
    )
    p.add_argument(
        "--plants",
        metavar="A,B",
        help="plants to run (default: the five rig plants and the two other seed systems; 'all' adds the vane arm)",
    )
    p.add_argument("--quick", action="store_true", help="shorter records and smaller searches")
    p.add_argument("--seed", type=seed, default=0, help="seed offset for every record (default 0)")
    p.add_argument("--out", default="runs", help="parent folder of the run (default runs)")
    p.add_argument("--name", help="run folder name (default: a timestamp)")
    p.add_argument("--force", action="store_true", help="replace an existing run folder")
    p.add_argument("--no-record", action="store_true", help="do not write workbench.rrd")
    p.add_argument(
        "--jobs", type=int, default=0, help="worker processes, one plant each (0, the default: automatic, up to 2)"
    )
    p.add_argument("--json", action="store_true", help="print report.json on stdout")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    config = RunConfig(
        plants=plants_from_option(args.plants),
        quick=args.quick,
        seed=args.seed,
        out=args.out,
        name=args.name,
        force=args.force,
        record=not args.no_record,
        jobs=args.jobs,
    )
    result = run_workbench(config, progress=progress)
    if args.json:
        emit_json(result.report)
    else:
        rows = summary_rows(result.report)
        keys = list(rows[0]) if rows else []
        widths = {k: max(len(k), *(len(r[k]) for r in rows)) for k in keys}
        print("  ".join(k.ljust(widths[k]) for k in keys))
        for r in rows:
            print("  ".join(r[k].ljust(widths[k]) for k in keys))
        print(f"\nwrote {result.folder}/ (report.json, report.md{', workbench.rrd' if result.record else ''})")
        if result.record:
            print(f"open the record with:  sysid view {result.folder}")
    if not result.ok:
        print(f"error: {len(result.failures)} step(s) failed: {', '.join(result.failures)} (see report.md)",
              file=sys.stderr)
        return 1
    return 0
