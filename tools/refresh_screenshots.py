"""Regenerate ``docs/screenshots/*.png``: one image per sub-tab of each plant of a quick workbench run.

Usage::

    python tools/refresh_screenshots.py            # sysid run --quick, then sysid view --screenshot
    python tools/refresh_screenshots.py --synthetic  # the synthetic two-plant record of tests/viz

Steps: ``sysid run --quick --name screenshots`` into a temporary folder (or, with ``--synthetic`` or
when this checkout has no ``sysid run`` yet, the synthetic record that ``tests/viz/conftest.py``
builds), then ``sysid view RUN --screenshot TMP/workbench.png``; the window image of each page
(a plant's sub-tab; every page but the run log) is saved, losslessly recompressed, as
``docs/screenshots/<plant>_<step>.png``.
PNGs of plants that are no longer in the run are removed. Needs a Vulkan driver (software is
enough: ``apt-get install mesa-vulkan-drivers libvulkan1``). Run it when the layout changes and
commit the images; README.md links them.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import shutil
import sys
import tempfile
from contextlib import redirect_stdout
from io import StringIO
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_OUT = ROOT / "docs" / "screenshots"
NOT_PLANTS = {"log"}  # tabs of the workbench layout that are not a plant


def _cli(argv: list[str]) -> tuple[int, str]:
    from sysid.cli import main

    buf = StringIO()
    with redirect_stdout(buf):
        code = main(argv)
    return code, buf.getvalue()


def _record(work: Path, *, synthetic: bool, seed: int) -> Path:
    from sysid.cli import COMMANDS

    if not synthetic and "run" in COMMANDS:
        print("sysid run --quick --name screenshots ...", file=sys.stderr)
        code, _ = _cli(["run", "--quick", "--name", "screenshots", "--out", str(work), "--seed", str(seed)])
        if code not in (0, 1):  # 1: a plant failed a verdict; its tab is still worth showing
            raise SystemExit(f"sysid run failed with exit status {code}")
        return work / "screenshots"
    if not synthetic:
        print("this checkout has no 'sysid run' yet: using the synthetic record of tests/viz", file=sys.stderr)
    spec = importlib.util.spec_from_file_location("_viz_conftest", ROOT / "tests" / "viz" / "conftest.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # dataclasses look their module up there
    spec.loader.exec_module(mod)
    path = work / "synthetic" / "workbench.rrd"
    path.parent.mkdir(parents=True)
    mod.build_record(path, seed=seed)
    return path.parent


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT, help="folder of the PNGs (default docs/screenshots)")
    ap.add_argument("--synthetic", action="store_true", help="render the synthetic test record, not a run")
    ap.add_argument("--seed", type=int, default=0, help="seed of the run (default 0)")
    ap.add_argument("--keep", type=Path, metavar="DIR", help="also keep the run and every screenshot in DIR")
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    from PIL import Image

    with tempfile.TemporaryDirectory(prefix="sysid-screenshots-") as tmp:
        work = Path(tmp)
        run = _record(work, synthetic=args.synthetic, seed=args.seed)
        shots = work / "shots"
        shots.mkdir()
        print(f"sysid view {run} --screenshot ...", file=sys.stderr)
        code, out = _cli(["view", str(run), "--screenshot", str(shots / "workbench.png"), "--json"])
        if code == 2:
            raise SystemExit("sysid view could not render the record (see the error above)")
        report = json.loads(out)
        if report["errors"]:
            print(f"warning: {len(report['errors'])} view(s) reported render errors", file=sys.stderr)
        written = []
        for page in report["pages"]:
            if not page["name"] or page["name"] in NOT_PLANTS:
                continue
            dest = args.out / f"{Path(page['path']).name.removeprefix('workbench_')}"
            with Image.open(page["path"]) as im:
                im.save(dest, optimize=True)
            written.append(dest)
        for stale in sorted(set(args.out.glob("*.png")) - set(written)):
            stale.unlink()
            print(f"removed {stale.relative_to(ROOT) if stale.is_relative_to(ROOT) else stale}", file=sys.stderr)
        if args.keep:
            shutil.copytree(work, args.keep, dirs_exist_ok=True)
    for dest in written:
        rel = dest.relative_to(ROOT) if dest.is_relative_to(ROOT) else dest
        print(f"![{dest.stem}]({rel})")
    return 1 if report["errors"] else 0


if __name__ == "__main__":
    sys.exit(main())
