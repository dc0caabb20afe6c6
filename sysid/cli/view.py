"""``sysid view RUN``: open a run's Rerun record in the viewer, or render it headless to PNGs."""

from __future__ import annotations

import argparse

from sysid.cli._common import Formatter, emit_json, progress

EXAMPLE = """examples:
  sysid run --name demo && sysid view runs/demo   # open runs/demo/workbench.rrd in the Rerun viewer
  sysid view runs/demo --screenshot /tmp/wb.png
  sysid view identify.rrd --screenshot /tmp/id.png --force --json

RUN is a run folder written by 'sysid run' (it holds workbench.rrd; 'sysid run' prints its name
as 'open the record with: sysid view runs/NAME') or any .rrd file. The viewer
serves on 127.0.0.1 only. Without a display (DISPLAY/WAYLAND_DISPLAY unset) the command says so
and prints the command that opens the record on a desktop.

--screenshot OUT.png renders the record headless (software Vulkan is enough: Debian/Ubuntu
package mesa-vulkan-drivers) with the time cursor at the end, and writes OUT.png (the window as
the record opens), OUT_<tab>.png (the window showing each tab) and OUT_<tab>__<view>.png (each
view alone). Exit status 1 when a view reports a render error (listed on stderr), 2 on bad input
or when the viewer cannot run.
"""


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "view",
        help="open a run's Rerun record, or render it headless to PNG screenshots",
        description="Open a workbench record (runs/NAME or an .rrd file) in the Rerun viewer, "
        "or render it headless and save screenshots of the window, each tab and each view.",
        epilog=EXAMPLE,
        formatter_class=Formatter,
    )
    p.add_argument("run", metavar="RUN", help="run folder (runs/NAME, holding workbench.rrd) or an .rrd file")
    p.add_argument("--screenshot", metavar="OUT.png", help="render headless and write OUT.png and OUT_*.png")
    p.add_argument(
        "--port",
        type=int,
        metavar="P",
        help="port of the viewer's server on 127.0.0.1 (default: 9876 for the viewer, a free one for --screenshot)",
    )
    p.add_argument(
        "--timeout", type=float, default=180.0, metavar="S", help="longest time for a headless render [s] (default 180)"
    )
    p.add_argument("--force", action="store_true", help="overwrite existing screenshot files")
    p.add_argument("--json", action="store_true", help="with --screenshot: print the files and view reports as JSON")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from sysid.errors import OptionError
    from sysid.viz import viewer

    record = viewer.resolve_record(args.run)
    if args.screenshot is None:
        if args.json:
            raise OptionError("--json describes a headless render; add --screenshot OUT.png")
        return 0 if viewer.open_viewer(record, port=args.port) == 0 else 1
    out = viewer.check_screenshot_args(args.screenshot, port=args.port, timeout=args.timeout, overwrite=args.force)
    progress(f"rendering {record} headless ...")
    shots = viewer.screenshot(record, out, port=args.port, timeout=args.timeout, overwrite=args.force)
    for page in shots.pages:
        if not page.settled:
            progress(f"warning: tab {page.name or '(window)'!r} was still changing when its wait ran out")
    for v in shots.views:
        for w in v.warnings:
            progress(f"warning: {v.page + ' / ' if v.page else ''}{v.name}: {w}")
    for line in shots.errors:
        progress(f"render error: {line}")
    if args.json:
        emit_json(shots.to_dict())
    else:
        n_views = len(shots.views)
        print(
            f"{len(shots.files)} PNG files ({len(shots.pages)} tabs, {n_views} views) from {record} "
            f"in {shots.seconds:.1f} s (viewer {shots.viewer_version}, {shots.adapter})"
        )
        for f in shots.files:
            print(f"  {f}")
    return 1 if shots.errors else 0
