"""Files: the workbench's dataset and model formats, and readers for the files users already have.

Dataset format (``sysid-dataset/1``)
------------------------------------
A dataset ``NAME`` is two files:

- ``NAME.csv``: header ``t,<input names>,<output names>[,<state names>]``, one row per sample,
  floats written with :func:`repr` (the shortest string that reads back to the same float64), so a
  write/read round trip is exact.
- ``NAME.json``: ``{"format": "sysid-dataset/1", "dt", "t0", "N", "inputs": [{"name", "unit"}],
  "outputs": [...], "states": [...], "sha256": <hex digest of NAME.csv>, "meta": {...}}``.

The hash is checked on every read, so an edited or truncated CSV is refused.

Model format (``sysid-model/1``)
--------------------------------
JSON with ``A, B, C, D, K, noise_cov`` (nested lists), ``dt`` (0 for continuous time), ``x0``,
``u0``, ``y0`` (the model maps ``u - u0`` to ``y - y0``), names, units, ``method``, ``orders``,
``fit`` and ``provenance``. See :class:`sysid.models.IdentifiedModel`.

Other readers
-------------
:func:`load_experiment` dispatches on the extension: a dataset (``.json``, or ``.csv`` with its
sidecar), a plain CSV with a header, a MATLAB v5 ``.mat``, a whitespace-separated ``.dat``/``.txt``
(the DaISy format, columns by 0-based index) and ``.npz``.

Every write is atomic (a temporary file in the target folder, then :func:`os.replace`) and refuses
to overwrite an existing file unless ``overwrite=True``.
"""

from __future__ import annotations

import csv
import hashlib
import io as _io
import json
import math
import os
import tempfile
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from sysid._version import __version__
from sysid.data import Experiment, thaw
from sysid.errors import DataError, FileFormatError, OptionError, OutputExistsError

__all__ = [
    "DATASET_FORMAT",
    "MODEL_FORMAT",
    "atomic_write",
    "atomic_write_many",
    "dataset_paths",
    "file_in_the_way",
    "write_dataset",
    "read_dataset",
    "read_csv",
    "read_mat",
    "read_dat",
    "read_npz",
    "load_arrays",
    "load_experiment",
    "is_sidecar",
    "parse_csv_table",
    "to_jsonable",
    "write_json",
    "read_json",
]

DATASET_FORMAT = "sysid-dataset/1"
MODEL_FORMAT = "sysid-model/1"

#: relative tolerance on the spread of a time column's steps before it counts as non-uniform
TIME_UNIFORMITY_RTOL = 1e-3


def _read_umask() -> int:
    """The process umask (from /proc on Linux; elsewhere by setting and restoring it)."""
    try:
        with open("/proc/self/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except OSError:
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


_UMASK = _read_umask()


# --------------------------------------------------------------------------------------------
# atomic writes
# --------------------------------------------------------------------------------------------
def _check_target(path: Path, overwrite: bool) -> None:
    if path.exists() and not overwrite:
        raise OutputExistsError(f"{path} exists; pass --force (overwrite=True) to replace it")
    if path.is_dir():
        raise OutputExistsError(f"{path} is a directory; give a file name")
    if not path.parent.exists():
        raise DataError(f"folder {path.parent} does not exist; create it first")


def atomic_write_many(files: Mapping[str | os.PathLike[str], bytes | str], *, overwrite: bool = False) -> None:
    """Write several files so that either all appear complete or none is changed.

    Every target is checked first (no overwrite without ``overwrite=True``); each file is written
    to a temporary sibling, flushed to disk, and only then renamed into place.
    """
    targets = [(Path(p), data.encode() if isinstance(data, str) else data) for p, data in files.items()]
    for p, _ in targets:
        _check_target(p, overwrite)
    temps: list[tuple[str, Path]] = []
    try:
        for p, data in targets:
            fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", suffix=".tmp", dir=p.parent)
            temps.append((tmp, p))
            os.chmod(tmp, 0o666 & ~_UMASK)  # mkstemp makes 0600; give the file the usual permissions
            with os.fdopen(fd, "wb") as fh:
                fh.write(data)
                fh.flush()
                os.fsync(fh.fileno())
        for tmp, p in temps:
            os.replace(tmp, p)
    except BaseException:
        for tmp, _ in temps:
            if os.path.exists(tmp):
                os.unlink(tmp)
        raise


def atomic_write(path: str | os.PathLike[str], data: bytes | str, *, overwrite: bool = False) -> None:
    """Write one file atomically; refuse to replace an existing file unless ``overwrite``."""
    atomic_write_many({path: data}, overwrite=overwrite)


def to_jsonable(obj: Any) -> Any:
    """Convert numpy scalars/arrays, tuples and mappingproxies to plain JSON types.

    Non-finite floats are written as the strings ``"nan"``, ``"inf"``, ``"-inf"`` so that the
    output is strict JSON.
    """
    obj = thaw(obj) if isinstance(obj, Mapping | tuple) else obj
    if isinstance(obj, Mapping):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, np.bool_):
        return bool(obj)
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, float | np.floating):
        f = float(obj)
        if math.isfinite(f):
            return f
        return "nan" if math.isnan(f) else ("inf" if f > 0 else "-inf")
    if isinstance(obj, complex | np.complexfloating):
        return {"re": to_jsonable(obj.real), "im": to_jsonable(obj.imag)}
    if obj is None or isinstance(obj, bool | int | str):
        return obj
    if isinstance(obj, Path):
        return str(obj)
    raise DataError(f"cannot store a {type(obj).__name__} in JSON; convert it to numbers, strings or lists")


def dumps_json(obj: Any) -> str:
    """Deterministic JSON text (sorted keys, 2-space indent, trailing newline)."""
    return json.dumps(to_jsonable(obj), indent=2, sort_keys=True, allow_nan=False) + "\n"


def write_json(path: str | os.PathLike[str], obj: Any, *, overwrite: bool = False) -> None:
    """Write ``obj`` as deterministic JSON, atomically."""
    atomic_write(path, dumps_json(obj), overwrite=overwrite)


def read_json(path: str | os.PathLike[str], *, what: str = "JSON file") -> dict[str, Any]:
    """Read a JSON object; a missing, truncated or non-object file raises :class:`FileFormatError`."""
    p = Path(path)
    if not p.is_file():
        raise DataError(f"{what} {p} does not exist")
    try:
        obj = json.loads(p.read_text(encoding="utf-8"))
    except UnicodeDecodeError:
        raise FileFormatError(f"{what} {p} is not UTF-8 text") from None
    except json.JSONDecodeError as exc:
        raise FileFormatError(
            f"{what} {p} is not valid JSON (line {exc.lineno}, column {exc.colno}: {exc.msg}); "
            "the file is truncated or corrupted, regenerate it"
        ) from None
    if not isinstance(obj, dict):
        raise FileFormatError(f"{what} {p} holds a JSON {type(obj).__name__}, not an object")
    return obj


# --------------------------------------------------------------------------------------------
# the dataset format
# --------------------------------------------------------------------------------------------
def file_in_the_way(folder: str | os.PathLike[str]) -> Path | None:
    """The first of ``folder`` and its parents that exists but is not a folder (so ``folder``
    cannot be created), or None."""
    p = Path(folder)
    return next((q for q in (p, *p.parents) if q.exists() and not q.is_dir()), None)


def dataset_paths(path: str | os.PathLike[str]) -> tuple[Path, Path]:
    """``(NAME.csv, NAME.json)`` for ``NAME``, ``NAME.csv`` or ``NAME.json``."""
    p = Path(path)
    base = p.with_suffix("") if p.suffix.lower() in (".csv", ".json") else p
    return base.with_name(base.name + ".csv"), base.with_name(base.name + ".json")


def _csv_text(exp: Experiment) -> str:
    header = ["t", *exp.input_names, *exp.output_names, *exp.state_names]
    cols = [exp.t[:, None], exp.u, exp.y]
    if exp.x_true is not None:
        cols.append(exp.x_true)
    table = np.concatenate(cols, axis=1).tolist()
    out = _io.StringIO()
    out.write(",".join(header) + "\n")
    # repr(float) is the shortest string that round-trips to the same float64
    out.writelines(",".join(map(repr, row)) + "\n" for row in table)
    return out.getvalue()


def dataset_sidecar(exp: Experiment, csv_sha256: str) -> dict[str, Any]:
    """The JSON sidecar object of a dataset."""

    def chans(names: Sequence[str], units: Sequence[str]) -> list[dict[str, str]]:
        return [{"name": n, "unit": u} for n, u in zip(names, units, strict=True)]

    return {
        "format": DATASET_FORMAT,
        "dt": exp.dt,
        "t0": exp.t0,
        "N": exp.N,
        "inputs": chans(exp.input_names, exp.input_units),
        "outputs": chans(exp.output_names, exp.output_units),
        "states": chans(exp.state_names, exp.state_units),
        "sha256": csv_sha256,
        "meta": thaw(exp.meta),
        "sysid_version": __version__,
    }


def write_dataset(exp: Experiment, path: str | os.PathLike[str], *, overwrite: bool = False) -> tuple[Path, Path]:
    """Write ``exp`` as ``NAME.csv`` + ``NAME.json`` (atomically, both or neither).

    Parameters
    ----------
    exp : Experiment
    path : path-like
        ``NAME``, ``NAME.csv`` or ``NAME.json``.
    overwrite : bool
        Replace existing files.

    Returns
    -------
    (Path, Path)
        The CSV and JSON paths written.
    """
    csv_path, json_path = dataset_paths(path)
    text = _csv_text(exp).encode()
    sidecar = dataset_sidecar(exp, hashlib.sha256(text).hexdigest())
    atomic_write_many({csv_path: text, json_path: dumps_json(sidecar)}, overwrite=overwrite)
    return csv_path, json_path


def _channels(side: Mapping[str, Any], key: str, path: Path) -> tuple[list[str], list[str]]:
    chans = side.get(key, [])
    if not isinstance(chans, list) or not all(isinstance(c, dict) and "name" in c for c in chans):
        raise FileFormatError(f"{path}: '{key}' must be a list of {{'name', 'unit'}} objects")
    return [str(c["name"]) for c in chans], [str(c.get("unit", "")) for c in chans]


def _number(side: Mapping[str, Any], key: str, path: Path, default: float | None = None) -> float:
    """A numeric field of a sidecar, or :class:`FileFormatError` naming it."""
    v = side.get(key, default)
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise FileFormatError(f"{path}: field {key!r} is {v!r}, not a number; the sidecar is corrupted, regenerate it")
    return float(v)


def read_dataset(path: str | os.PathLike[str]) -> Experiment:
    """Read a ``sysid-dataset/1`` dataset, checking its format tag, hash, header and time column.

    Raises
    ------
    FileFormatError
        A missing or malformed sidecar, a CSV whose hash differs from the sidecar's (edited or
        truncated), a header that does not match the channels, a non-uniform time column.
    """
    csv_path, json_path = dataset_paths(path)
    side = read_json(json_path, what="dataset sidecar")
    if side.get("format") != DATASET_FORMAT:
        raise FileFormatError(f"{json_path} has format {side.get('format')!r}, expected {DATASET_FORMAT!r}")
    for key in ("dt", "sha256", "inputs", "outputs"):
        if key not in side:
            raise FileFormatError(f"{json_path} lacks the field {key!r}; the sidecar is incomplete")
    if not csv_path.is_file():
        raise DataError(f"{csv_path} does not exist (its sidecar {json_path} does)")
    raw = csv_path.read_bytes()
    digest = hashlib.sha256(raw).hexdigest()
    if digest != side["sha256"]:
        raise FileFormatError(
            f"{csv_path} does not match the sha256 in {json_path.name} (file edited or truncated); "
            "regenerate the dataset or restore the original file"
        )
    in_names, in_units = _channels(side, "inputs", json_path)
    out_names, out_units = _channels(side, "outputs", json_path)
    st_names, st_units = _channels(side, "states", json_path)
    header, table = parse_csv_table(raw.decode("utf-8"), csv_path)
    expected = ["t", *in_names, *out_names, *st_names]
    if header != expected:
        raise FileFormatError(f"{csv_path} header {header} does not match its sidecar's channels {expected}")
    dt = _number(side, "dt", json_path)
    t0 = _number(side, "t0", json_path, default=0.0)
    if not (math.isfinite(dt) and dt > 0):
        raise FileFormatError(f"{json_path}: dt={side['dt']!r} is not a positive sample time in seconds")
    n_in, n_out = len(in_names), len(out_names)
    if "N" in side and _number(side, "N", json_path) != table.shape[0]:
        raise FileFormatError(f"{csv_path} has {table.shape[0]} rows but its sidecar says N={side['N']}")
    _check_time(table[:, 0], dt, csv_path)
    x = table[:, 1 + n_in + n_out :] if st_names else None
    return Experiment(
        u=table[:, 1 : 1 + n_in],
        y=table[:, 1 + n_in : 1 + n_in + n_out],
        dt=dt,
        t0=t0,
        input_names=in_names,
        output_names=out_names,
        input_units=in_units,
        output_units=out_units,
        x_true=x,
        state_names=st_names,
        state_units=st_units,
        meta=side.get("meta", {}),
    )


# --------------------------------------------------------------------------------------------
# plain files
# --------------------------------------------------------------------------------------------
def parse_csv_table(text: str, path: Path) -> tuple[list[str], NDArray[np.float64]]:
    """Parse CSV text with a header row into ``(header, table)``.

    Empty trailing columns are dropped, empty cells become NaN (callers decide whether a column
    may hold them), ragged rows and non-numeric cells raise :class:`FileFormatError` naming the
    line. ``path`` is only used in messages.
    """
    rows = list(csv.reader(_io.StringIO(text)))
    rows = [r for r in rows if r and any(c.strip() for c in r)]
    if not rows:
        raise FileFormatError(f"{path} is empty")
    header = [h.strip() for h in rows[0]]
    if len(header) == 1 and ";" in header[0]:
        raise FileFormatError(
            f"{path} is separated by ';', not ','; save it as comma-separated CSV (with '.' as the decimal point)"
        )
    while header and header[-1] == "":
        header.pop()
    if not header:
        raise FileFormatError(f"{path} has no header row")
    if all(_is_float(h) for h in header):
        raise FileFormatError(
            f"{path} starts with a row of numbers, not column names; add a header row (e.g. t,u,y), or "
            "give a headerless table as a whitespace-separated .dat file"
        )
    ncol = len(header)
    data = np.empty((len(rows) - 1, ncol))
    for k, r in enumerate(rows[1:], start=2):
        cells = r[:ncol] if len(r) >= ncol and not any(c.strip() for c in r[ncol:]) else r
        if len(cells) != ncol:
            raise FileFormatError(f"{path} line {k} has {len(cells)} fields but the header has {ncol}; fix the row")
        try:
            data[k - 2] = [float(c) if c.strip() else math.nan for c in cells]
        except ValueError:
            bad = next(c for c in cells if not _is_float(c))
            raise FileFormatError(f"{path} line {k} has a non-numeric value {bad!r}") from None
    return header, data


def _is_float(s: str) -> bool:
    try:
        float(s)
    except ValueError:
        return False
    return True


def _check_time(t: NDArray[np.float64], dt: float | None, path: Path | str) -> float:
    """Check a time column is uniform (and matches ``dt`` if given); return its step."""
    if t.size < 2:
        raise DataError(f"{path} has fewer than 2 samples")
    if not np.all(np.isfinite(t)):
        raise DataError(f"{path} has non-finite values in its time column")
    steps = np.diff(t)
    step = (t[-1] - t[0]) / (t.size - 1)
    if np.any(steps <= 0):
        k = int(np.argmax(steps <= 0))
        raise DataError(
            f"{path}: the time column does not increase at row {k + 1} ({t[k]:.6g} s, then {t[k + 1]:.6g} s); "
            "sort the rows, or leave the time column out and give --dt"
        )
    if np.max(np.abs(steps - step)) > TIME_UNIFORMITY_RTOL * step:
        k = int(np.argmax(np.abs(steps - step)))
        raise DataError(
            f"{path} has a non-uniform time column (step {steps[k]:.6g} s at row {k + 1} against a mean "
            f"of {step:.6g} s); resample it to a uniform grid first"
        )
    if dt is not None and abs(step - dt) > TIME_UNIFORMITY_RTOL * dt:
        raise DataError(f"{path}: time column step {step:.6g} s differs from dt={dt:g} s; leave --dt out")
    return float(step)


def _split_names(names: Sequence[str] | str | None) -> list[str]:
    if names is None:
        return []
    if isinstance(names, str):
        return [s.strip() for s in names.split(",") if s.strip()]
    return [str(s) for s in names]


def _renames(ins: list[str], outs: list[str], path: Path) -> tuple[list[str], list[str], dict[str, str]]:
    """The input and output channels and the column each is read from: ``["u=uVal"], ["y"]`` ->
    ``["u"], ["y"], {"u": "uVal", "y": "y"}``.

    ``CHANNEL=COLUMN`` reads a channel from a column (or variable) of another name, so that a file
    whose columns are named otherwise than a model's channels (a benchmark's ``uVal`` beside its
    ``uEst``) can be scored against the model.
    """

    def split(items: list[str]) -> tuple[list[str], list[str]]:
        chans, srcs = [], []
        for it in items:
            name, eq, src = (x.strip() for x in it.partition("="))
            if eq and not (name and src):
                raise OptionError(f"{path}: channel {it!r} must be NAME or CHANNEL=COLUMN (e.g. u=uVal)")
            chans.append(name)
            srcs.append(src if eq else name)
        dup = sorted({c for c in chans if chans.count(c) > 1})
        if dup:
            raise OptionError(f"{path}: channel name(s) {dup} are given twice; each channel needs its own name")
        return chans, srcs

    (ci, si), (co, so) = split(ins), split(outs)
    return ci, co, dict(zip(ci + co, si + so, strict=True))


def _channel_units(units: Mapping[str, str] | None, src: Mapping[str, str]) -> dict[str, str] | None:
    """Units given by column, keyed by the channel read from that column."""
    return {c: units[s] for c, s in src.items() if s in units} if units else None


def parse_sample_range(text: str, what: str = "samples") -> slice:
    """``"START:STOP"`` (0-based, STOP exclusive, either may be empty) -> slice."""
    lo, sep, hi = text.partition(":")
    try:
        if not sep:
            raise ValueError
        return slice(int(lo) if lo.strip() else None, int(hi) if hi.strip() else None)
    except ValueError:
        raise OptionError(f"{what} {text!r} must be START:STOP with 0-based integers, e.g. 100:5000") from None


def _slice(samples: slice | str | None, n: int) -> slice:
    if samples is None:
        return slice(0, n)
    if isinstance(samples, str):
        samples = parse_sample_range(samples)
    if not isinstance(samples, slice) or not all(
        v is None or (isinstance(v, int | np.integer) and not isinstance(v, bool))
        for v in (samples.start, samples.stop, samples.step)
    ):
        raise OptionError(f"samples={samples!r} must be a slice of integers, e.g. slice(100, 5000), or '100:5000'")
    for v, what in ((samples.start, "start"), (samples.stop, "stop")):
        if v is not None and not (-n <= v <= n):
            raise OptionError(f"sample range {what} {v} is outside the record's {n} samples (0..{n})")
    start, stop, step = samples.indices(n)
    if step != 1:
        raise OptionError("a sample range must be contiguous (step 1)")
    if stop - start < 2:
        raise DataError(f"sample range {start}:{stop} holds fewer than 2 of the {n} samples")
    return slice(start, stop)


def _finish(
    columns: Mapping[str, NDArray[np.float64]],
    inputs: list[str],
    outputs: list[str],
    dt: float,
    t0: float,
    samples: slice | str | None,
    source: Path,
    units: Mapping[str, str] | None,
    meta: Mapping[str, Any] | None,
) -> Experiment:
    n = next(iter(columns.values())).shape[0] if columns else 0
    sl = _slice(samples, n)
    units = dict(units or {})
    u = np.column_stack([columns[c] for c in inputs]) if inputs else np.zeros((n, 0))
    y = np.column_stack([columns[c] for c in outputs]) if outputs else np.zeros((n, 0))
    m = {"source": {"file": source.name, "samples": [sl.start, sl.stop]}, **(meta or {})}
    return Experiment(
        u=u[sl],
        y=y[sl],
        dt=dt,
        t0=t0 + sl.start * dt,
        input_names=[c.replace(":", "_") for c in inputs],
        output_names=[c.replace(":", "_") for c in outputs],
        input_units=[units.get(c, "") for c in inputs],
        output_units=[units.get(c, "") for c in outputs],
        meta=m,
    )


def _need_channels(inputs: list[str], outputs: list[str], path: Path, how: str) -> None:
    if not inputs and not outputs:
        raise OptionError(f"{path}: say which columns are inputs and outputs ({how})")
    dup = {c for c in inputs + outputs if (inputs + outputs).count(c) > 1}
    if dup:
        raise OptionError(f"{path}: column(s) {sorted(dup)} given as more than one channel")


def read_csv(
    path: str | os.PathLike[str],
    *,
    inputs: Sequence[str] | str | None,
    outputs: Sequence[str] | str | None,
    dt: float | None = None,
    samples: slice | str | None = None,
    units: Mapping[str, str] | None = None,
) -> Experiment:
    """Read a plain CSV with a header row.

    Parameters
    ----------
    inputs, outputs : sequence of str or comma-separated str
        Column names for the inputs and outputs; ``CHANNEL=COLUMN`` reads a channel from a column
        of another name (``u=uVal``: the channel ``u`` from the column ``uVal``).
    dt : float, optional
        Sample time [s]. Without it, a ``t`` or ``time`` column gives it (checked uniform), or
        else the first value of a ``Ts`` or ``dt`` column.
    samples : slice or str, optional
        Keep only these rows (after the header).
    units : mapping, optional
        Unit per column name.
    """
    p = Path(path)
    if not p.is_file():
        raise DataError(f"{p} does not exist")
    ins, outs = _split_names(inputs), _split_names(outputs)
    _need_channels(ins, outs, p, "--inputs a,b --outputs c,d")
    ins, outs, src = _renames(ins, outs, p)
    used = set(src.values())
    try:
        text = p.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError:
        raise FileFormatError(f"{p} is not UTF-8 text") from None
    header, table = parse_csv_table(text, p)
    cols = {h: table[:, j] for j, h in enumerate(header)}
    for c in dict.fromkeys(src.values()):
        where = [j for j, h in enumerate(header) if h == c]
        if len(where) > 1:
            raise DataError(
                f"{p} has {len(where)} columns named {c!r} (columns {', '.join(map(str, where))}); rename them "
                "so that each channel has one"
            )
        if c not in cols:
            raise DataError(f"{p} has no column {c!r}; its columns are {', '.join(header)}")
        if not np.all(np.isfinite(cols[c])):
            k = int(np.argmax(~np.isfinite(cols[c])))
            raise DataError(
                f"{p} column {c!r} has an empty, NaN or infinite value at data row {k + 1} (counting from 1 after "
                "the header); fill it in, or keep the rows before or after it with --samples START:STOP"
            )
    tname = next((h for h in header if h.lower() in ("t", "time")), None)
    t0 = 0.0
    if tname is not None and tname not in used:
        t = cols[tname][_slice(samples, table.shape[0])]
        step = _check_time(t, dt, p)
        dt = step if dt is None else dt
        t0 = float(cols[tname][0])
    tsname = next((h for h in header if h in ("Ts", "dt")), None) if tname is None else None
    if tsname is not None and tsname not in used:
        # a sample-time column (a benchmark's Ts, often only on its first row), as a .mat's Ts scalar
        vals = cols[tsname][np.isfinite(cols[tsname])]
        if vals.size and vals[0] > 0:
            dt = _stated_dt(float(vals[0]), dt, p, f"{tsname} column")
    if dt is None:
        raise OptionError(f"{p} has no 't' or 'time' column; give the sample time with --dt")
    return _finish({c: cols[s] for c, s in src.items()}, ins, outs, float(dt), t0, samples, p,
                   _channel_units(units, src), {"source_format": "csv", **_renamed_meta(src)})  # fmt: skip


def _renamed_meta(src: Mapping[str, str]) -> dict[str, Any]:
    """Provenance of the channels read from columns of other names (none: empty)."""
    ren = {c: s for c, s in src.items() if c != s}
    return {"renamed": ren} if ren else {}


def _mat_vector(d: Mapping[str, Any], spec: str, path: Path) -> NDArray[np.float64]:
    name, _, col = spec.partition(":")
    if name not in d:
        avail = [k for k in d if not k.startswith("__")]
        raise DataError(f"{path} has no variable {name!r}; its variables are {', '.join(avail)}")
    a = np.asarray(d[name])
    if not np.issubdtype(a.dtype, np.number):
        raise DataError(f"{path} variable {name!r} is not numeric (dtype {a.dtype})")
    a = a.astype(np.float64)
    if a.ndim == 2 and 1 < a.shape[0] < a.shape[1]:
        raise DataError(
            f"{path} variable {name!r} has shape {a.shape}: channels along rows, but time-first (N, k) is "
            f"expected; save it transposed ({name}.') or store one vector per channel"
        )
    if col:
        if a.ndim != 2 or not col.isdigit() or int(col) >= a.shape[1]:
            raise DataError(f"{path}: {spec!r} asks for column {col} of a variable of shape {a.shape}")
        return a[:, int(col)]
    if a.ndim == 2 and 1 in a.shape:
        return a.ravel()  # a MATLAB vector: one channel, row or column alike
    if a.ndim == 1:
        return a
    raise DataError(
        f"{path} variable {name!r} has shape {a.shape}, not a vector; name one column as '{name}:J' (0-based)"
    )


def _stated_dt(step: float, dt: float | None, path: Path, what: str) -> float:
    """The sample time a file states (a ``Ts`` column or variable): used, or checked against a given ``dt``."""
    if dt is not None and abs(step - dt) > TIME_UNIFORMITY_RTOL * dt:
        raise DataError(f"{path}: its {what} gives a sample time of {step:.6g} s, not dt={dt:g} s; leave --dt out")
    return step if dt is None else float(dt)


def _dt_from_vars(d: Mapping[str, Any], path: Path, dt: float | None = None) -> tuple[float, float]:
    """Sample time from a ``t``/``time`` vector, or a ``Ts``/``dt`` or ``fs`` scalar in the file.

    A given ``dt`` is used where the file has none, and must agree with the file's otherwise.
    """
    for tname in ("t", "time"):
        if tname in d and np.asarray(d[tname]).size > 1:
            t = np.asarray(d[tname], dtype=np.float64).ravel()
            step = _check_time(t, dt, path)  # a given dt must agree; then it is used as given
            return (step if dt is None else float(dt)), float(t[0])
    for name, inv in (("Ts", False), ("dt", False), ("fs", True)):
        if name in d and np.asarray(d[name]).size == 1:
            v = float(np.asarray(d[name]).ravel()[0])
            if v > 0:
                return _stated_dt(1.0 / v if inv else v, dt, path, name), 0.0
    if dt is not None:
        return float(dt), 0.0
    raise OptionError(f"{path} holds no time vector or Ts/fs variable; give the sample time with --dt")


def _read_arrays(
    d: Mapping[str, Any],
    p: Path,
    inputs: Sequence[str] | str | None,
    outputs: Sequence[str] | str | None,
    dt: float | None,
    samples: slice | str | None,
    units: Mapping[str, str] | None,
    fmt: str,
) -> Experiment:
    ins, outs = _split_names(inputs), _split_names(outputs)
    _need_channels(ins, outs, p, "--inputs NAME --outputs NAME (variable names)")
    ins, outs, src = _renames(ins, outs, p)
    cols = {c: _mat_vector(d, s, p) for c, s in src.items()}
    lengths = {c: v.shape[0] for c, v in cols.items()}
    if len(set(lengths.values())) > 1:
        raise DataError(f"{p}: the variables have different lengths {lengths}; they must be equally long")
    t0 = 0.0
    n = next(iter(lengths.values()))
    for tname in ("t", "time"):
        if tname in d and np.asarray(d[tname]).size not in (1, n):
            raise DataError(f"{p}: the time vector {tname!r} has {np.asarray(d[tname]).size} samples but the channels "
                            f"have {n}; they must be equally long")
    dt, t0 = _dt_from_vars(d, p, dt)
    return _finish(cols, ins, outs, float(dt), t0, samples, p, _channel_units(units, src),
                   {"source_format": fmt, **_renamed_meta(src)})  # fmt: skip


def read_mat(
    path: str | os.PathLike[str],
    *,
    inputs: Sequence[str] | str | None,
    outputs: Sequence[str] | str | None,
    dt: float | None = None,
    samples: slice | str | None = None,
    units: Mapping[str, str] | None = None,
) -> Experiment:
    """Read a MATLAB v5/v7 ``.mat`` file (through :func:`scipy.io.loadmat`).

    Channels are variable names; a vector variable (row or column) is one channel, ``NAME:J`` is
    column ``J`` of a matrix. Without ``dt``, the sample time comes from a ``t``/``time`` vector, or
    a ``Ts``/``dt`` (seconds) or ``fs`` (Hz) scalar in the file.
    """
    p = Path(path)
    return _read_arrays(load_arrays(p, "mat"), p, inputs, outputs, dt, samples, units, "mat")


def read_npz(
    path: str | os.PathLike[str],
    *,
    inputs: Sequence[str] | str | None,
    outputs: Sequence[str] | str | None,
    dt: float | None = None,
    samples: slice | str | None = None,
    units: Mapping[str, str] | None = None,
) -> Experiment:
    """Read a numpy ``.npz`` archive; channels are array names, as for :func:`read_mat`."""
    p = Path(path)
    return _read_arrays(load_arrays(p, "npz"), p, inputs, outputs, dt, samples, units, "npz")


def load_arrays(path: str | os.PathLike[str], kind: str | None = None) -> dict[str, np.ndarray]:
    """The named arrays of a MATLAB v5/v7 ``.mat`` file (:func:`scipy.io.loadmat`, with its
    ``__header__`` entries) or a numpy ``.npz`` archive (no pickles); ``kind`` ``"mat"`` or
    ``"npz"``, by default from the extension. A file that cannot be read is a one-line
    :class:`~sysid.errors.FileFormatError`."""
    p = Path(path)
    if not p.is_file():
        raise DataError(f"{p} does not exist")
    if (kind or ("npz" if p.suffix.lower() == ".npz" else "mat")) == "npz":
        try:
            with np.load(p, allow_pickle=False) as z:
                return {k: z[k] for k in z.files}
        except (ValueError, OSError) as exc:
            raise FileFormatError(f"{p} is not a readable .npz archive ({exc})") from None
    import scipy.io

    try:
        return scipy.io.loadmat(p)
    except NotImplementedError:
        raise FileFormatError(f"{p} is a MATLAB v7.3 (HDF5) file; save it with save(..., '-v7')") from None
    except (ValueError, TypeError, OSError, scipy.io.matlab.MatReadError) as exc:
        raise FileFormatError(f"{p} is not a readable MATLAB file ({exc})") from None


def _indices(spec: Sequence[int] | Sequence[str] | str | None, what: str, path: Path) -> list[int]:
    items = _split_names(spec) if isinstance(spec, str) or spec is None else list(spec)
    out = []
    for s in items:
        s = str(s)
        if ".." in s:  # a range 'a..b', inclusive
            lo, hi = s.split("..", 1)
            if not (lo.isdigit() and hi.isdigit()):
                raise OptionError(f"{path}: {what} column range {s!r} must be 'A..B' with 0-based indices")
            out.extend(range(int(lo), int(hi) + 1))
        elif s.isdigit():
            out.append(int(s))
        else:
            raise OptionError(f"{path}: {what} column {s!r} is not a 0-based column index (a .dat file has no names)")
    return out


def read_dat(
    path: str | os.PathLike[str],
    *,
    inputs: Sequence[int] | str | None,
    outputs: Sequence[int] | str | None,
    dt: float | None = None,
    samples: slice | str | None = None,
    units: Mapping[str, str] | None = None,
) -> Experiment:
    """Read whitespace-separated numeric text (the DaISy format), columns by 0-based index.

    Parameters
    ----------
    inputs, outputs : sequence of int or str like ``"0,1"`` or ``"4..9"``
        0-based column indices. Channels are named ``c<index>``.
    dt : float
        Sample time [s]; required (DaISy files carry none).
    """
    p = Path(path)
    if not p.is_file():
        raise DataError(f"{p} does not exist")
    ins, outs = _indices(inputs, "input", p), _indices(outputs, "output", p)
    _need_channels([str(i) for i in ins], [str(o) for o in outs], p, "--inputs 0 --outputs 1 (column indices)")
    if dt is None:
        raise OptionError(f"{p}: a .dat file carries no sample time; give it with --dt")
    rows = []
    width = None
    with open(p, encoding="utf-8", errors="strict") as fh:
        for k, line in enumerate(fh, start=1):
            s = line.strip()
            if not s or s.startswith(("%", "#")):
                continue
            try:
                vals = [float(v) for v in s.split()]
            except ValueError:
                raise FileFormatError(f"{p} line {k} has a non-numeric value") from None
            if width is None:
                width = len(vals)
            elif len(vals) != width:
                raise FileFormatError(f"{p} line {k} has {len(vals)} columns but earlier lines have {width}")
            rows.append(vals)
    if not rows:
        raise FileFormatError(f"{p} holds no numeric rows")
    table = np.asarray(rows)
    for j in ins + outs:
        if j >= table.shape[1]:
            raise DataError(f"{p} has {table.shape[1]} columns (0..{table.shape[1] - 1}); column {j} does not exist")
    cols = {f"c{j}": table[:, j] for j in ins + outs}
    names_in, names_out = [f"c{j}" for j in ins], [f"c{j}" for j in outs]
    return _finish(cols, names_in, names_out, float(dt), 0.0, samples, p, units, {"source_format": "dat"})


def is_sidecar(json_path: Path) -> bool:
    """Whether ``json_path`` is a dataset sidecar: a model saved as ``NAME.json`` beside a plain
    ``NAME.csv`` (``sysid identify NAME.csv -o NAME.json``) leaves the CSV a plain CSV."""
    if not json_path.is_file():
        return False
    try:
        fmt = json.loads(json_path.read_text(encoding="utf-8")).get("format")
    except (OSError, ValueError, AttributeError):
        return True  # a damaged sidecar: read_dataset names the problem
    return fmt == DATASET_FORMAT or not (isinstance(fmt, str) and fmt.startswith("sysid-"))


def load_experiment(
    path: str | os.PathLike[str],
    *,
    inputs: Sequence[str] | str | None = None,
    outputs: Sequence[str] | str | None = None,
    dt: float | None = None,
    samples: slice | str | None = None,
    units: Mapping[str, str] | None = None,
) -> Experiment:
    """Read any supported file into an :class:`~sysid.data.Experiment`, by its extension.

    - ``.json``, or ``.csv`` with a ``.json`` sidecar: a workbench dataset (``inputs``/``outputs``
      then select channels by name, and ``samples`` a row range);
    - ``.csv`` without a sidecar: :func:`read_csv`;
    - ``.mat``: :func:`read_mat`; ``.npz``: :func:`read_npz`; ``.dat``/``.txt``: :func:`read_dat`.

    Parameters
    ----------
    path : str or path-like
    inputs, outputs : sequence of str or comma-separated str, optional
        Channels to use: names of a dataset's or CSV's columns, variable names of a ``.mat`` or
        ``.npz``, column indices of a ``.dat``. For a CSV, ``.mat`` or ``.npz``,
        ``CHANNEL=COLUMN`` names a channel read from a column or variable of another name.
    dt : float, optional
        Sample time [s] where the file has none (must agree with a dataset's).
    samples : slice or str, optional
        Rows to keep, ``slice(100, 5000)`` or ``"100:5000"`` (0-based, stop exclusive).
    units : mapping, optional
        Unit per channel name, where the file has none.

    Raises
    ------
    FileFormatError, DataError, OptionError
        An unreadable or malformed file, bad values, contradictory options.
    """
    from sysid import data as _data

    p = Path(path)
    ext = p.suffix.lower()
    csv_path, json_path = dataset_paths(p)
    if ext == ".json" or (ext in (".csv", "") and is_sidecar(json_path)):
        exp = read_dataset(p)
        if dt is not None and abs(dt - exp.dt) > 1e-12 * exp.dt:
            raise OptionError(f"{p} is a dataset with dt={exp.dt:g} s; --dt {dt:g} contradicts it (leave it out)")
        if inputs is not None or outputs is not None:
            exp = _data.select(
                exp,
                inputs=_split_names(inputs) if inputs is not None else None,
                outputs=_split_names(outputs) if outputs is not None else None,
            )
        if samples is not None:
            sl = _slice(samples, exp.N)
            exp = exp.replace(
                u=exp.u[sl],
                y=exp.y[sl],
                x_true=None if exp.x_true is None else exp.x_true[sl],
                t0=exp.t0 + sl.start * exp.dt,
            )
        return exp
    if ext == ".csv":
        return read_csv(p, inputs=inputs, outputs=outputs, dt=dt, samples=samples, units=units)
    if ext == ".mat":
        return read_mat(p, inputs=inputs, outputs=outputs, dt=dt, samples=samples, units=units)
    if ext == ".npz":
        return read_npz(p, inputs=inputs, outputs=outputs, dt=dt, samples=samples, units=units)
    if ext in (".dat", ".txt"):
        return read_dat(p, inputs=inputs, outputs=outputs, dt=dt, samples=samples, units=units)
    if not p.exists():
        if ext == "" and csv_path.is_file():
            raise DataError(
                f"{p} is not a dataset: {csv_path} has no sidecar {json_path.name}; give {csv_path} itself "
                "(a plain CSV, with --inputs and --outputs)"
            )
        raise DataError(f"{p} does not exist")
    raise FileFormatError(f"{p}: unknown file type {ext!r}; use a dataset, .csv, .mat, .npz or .dat file")
