"""``sysid datasets``: (re)generate the shipped datasets and their manifest, or check them byte for byte."""

from __future__ import annotations

import argparse
import hashlib
import shlex
import tempfile
from pathlib import Path

from plants import get_plant
from plants.standard import standard_experiment, standard_records
from sysid.cli._common import Formatter, check_output, emit_json, progress
from sysid.errors import DataError, FileFormatError, OptionError
from sysid.io import dumps_json, file_in_the_way, read_json, write_dataset, write_json

EXAMPLE = """examples:
  sysid datasets --check              # the files, and a fresh regeneration, against datasets/MANIFEST.json
  sysid datasets --force              # regenerate datasets/ in place (byte-identical when nothing changed)
  sysid datasets --plants servo_cylinder --out /tmp/ds   # the folder is created if missing
"""

MANIFEST = "MANIFEST.json"
DEFAULT_OUT = "datasets"


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "datasets",
        help="regenerate or check the shipped datasets (datasets/MANIFEST.json)",
        description="Simulate every plant's standard records (estimation PRBS, validation multisine and steps) "
        "with fixed seeds and write them with a manifest of sha256 hashes.",
        epilog=EXAMPLE,
        formatter_class=Formatter,
    )
    p.add_argument("--out", default=DEFAULT_OUT, help="folder, created if missing (default datasets)")
    p.add_argument("--plants", metavar="A,B",
                   help="these plants (default: the seven of sysid run; 'all' for every registered plant)")
    p.add_argument("--check", action="store_true",
                   help="compare the files, and a regeneration into a temporary folder, with the manifest")
    p.add_argument("--force", action="store_true", help="overwrite existing files")
    p.add_argument("--json", action="store_true", help="print the manifest (or the check) as JSON")
    p.set_defaults(func=run)


def _sha(p: Path) -> str:
    return hashlib.sha256(p.read_bytes()).hexdigest()


def _record_files(names: list[str]) -> set[str]:
    """The file names of the standard records of these plants (exact names, not prefixes)."""
    out = set()
    for name in names:
        plant = get_plant(name)
        if plant.rig_defaults is not None:
            for rec in standard_records(plant):
                out |= {f"{rec.filename}.csv", f"{rec.filename}.json"}
    return out


def _manifest_files(path: Path) -> dict[str, str]:
    m = read_json(path, what="dataset manifest")
    files = m.get("files")
    if m.get("format") != "sysid-manifest/1" or not isinstance(files, dict):
        raise FileFormatError(f"{path} is not a sysid-manifest/1 file with a 'files' table; regenerate it")
    return {str(k): str(v) for k, v in files.items()}


def generate(out: Path, names: list[str], *, overwrite: bool) -> dict[str, str]:
    """Write the standard records of ``names`` into ``out``; return {file name: sha256}."""
    files: dict[str, str] = {}
    for name in names:
        plant = get_plant(name)
        if plant.rig_defaults is None:
            continue
        for rec in standard_records(plant):
            progress(f"  {rec.filename}: {rec.excitation.kind}, {rec.excitation.duration:g} s ...")
            exp = standard_experiment(plant, rec.record)
            for p in write_dataset(exp, out / rec.filename, overwrite=overwrite):
                files[p.name] = _sha(p)
    return files


def command(plants: str | None, out: str, force: bool) -> str:
    """The command line that writes these datasets, as the manifest records it: the options in a
    fixed order, defaults left out (the default invocation is exactly ``sysid datasets --force``,
    what the shipped manifest says), paths as given, so the same arguments give the same bytes."""
    parts = ["sysid", "datasets"]
    if plants is not None:
        parts += ["--plants", plants]
    if str(Path(out)) != DEFAULT_OUT:
        parts += ["--out", out]
    if force:
        parts.append("--force")
    return " ".join(shlex.quote(a) for a in parts)


def _plants_text(text: str | None, names: list[str]) -> str | None:
    """``--plants`` as recorded: ``all``, or the names (spaces and empty items dropped)."""
    if text is None:
        return None
    return "all" if text.strip() == "all" else ",".join(names)


def run(args: argparse.Namespace) -> int:
    from sysid.pipeline import plants_from_option

    names = list(plants_from_option(args.plants))
    if args.plants:
        for n in names:
            get_plant(n)  # unknown names fail here, before any work
    out = Path(args.out)
    plants = _plants_text(args.plants, names)
    if out.exists() and not out.is_dir():
        raise OptionError(f"--out {args.out} is a file; give a folder (it is created if missing)")
    if args.check:
        man_path = out / MANIFEST
        if not man_path.is_file():
            # --force in the hint only when there are record files it would replace
            force = out.is_dir() and any((out / f).exists() for f in _record_files(names))
            shipped = Path(__file__).resolve().parents[2] / DEFAULT_OUT
            hint = f"generate the datasets first ({command(plants, args.out, force)})"
            if (shipped / MANIFEST).is_file() and shipped.resolve() != out.resolve():
                hint = f"to check the shipped set, give --out {shipped}; to make one here, {hint}"
            raise DataError(f"{man_path} does not exist; {hint}")
        files = _manifest_files(man_path)
        want = {k: v for k, v in files.items() if k in _record_files(names)}
        # the files on disk against the manifest, then a fresh regeneration against it
        on_disk = {k: _sha(out / k) if (out / k).is_file() else "missing" for k in want}
        with tempfile.TemporaryDirectory() as tmp:
            got = generate(Path(tmp), names, overwrite=True)
        changed = sorted(k for k in want if on_disk[k] != want[k])
        diff = sorted(k for k in set(want) | set(got) if want.get(k) != got.get(k))
        result = {"checked": len(got), "mismatched": diff, "changed_on_disk": changed}
        if args.json:
            emit_json(result)
        else:
            if changed:
                progress(f"{len(changed)} file(s) in {out} differ from {man_path}: {', '.join(changed)}")
            if diff:
                progress(f"{len(diff)} regenerated file(s) differ from {man_path}: {', '.join(diff)}")
            if not changed and not diff:
                progress(f"all {len(got)} files match {man_path} and regenerate byte for byte")
        return 1 if (diff or changed) else 0
    man_path = out / MANIFEST
    mine = _record_files(names)
    if out.is_dir():
        # the manifest and every file this would write, checked before the first is written (no
        # partial output)
        check_output(man_path, args.force, *(out / f for f in sorted(mine)))
    else:
        # a new folder, as sysid run --out makes one; a file on the way there is refused first
        blocking = file_in_the_way(out.parent)
        if blocking is not None:
            raise OptionError(f"--out {args.out}: {blocking} is a file, not a folder; give another --out")
        try:
            out.mkdir(parents=True)
        except OSError as exc:
            raise OptionError(
                f"--out {args.out}: cannot create the folder ({exc.strerror}); give another --out"
            ) from None
    files = generate(out, names, overwrite=args.force)
    old = _manifest_files(man_path) if man_path.exists() else {}
    keep = {k: v for k, v in old.items() if k not in mine}
    manifest = {
        "format": "sysid-manifest/1",
        "command": command(plants, args.out, args.force),
        "files": dict(sorted({**keep, **files}.items())),
    }
    write_json(man_path, manifest, overwrite=True)
    if args.json:
        print(dumps_json(manifest), end="")
    else:
        progress(f"wrote {len(files)} files and {man_path}")
    return 0
