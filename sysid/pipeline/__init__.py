"""The workbench run (``sysid run``): every plant from rig data to validated models, in one record.

For each plant the run takes these steps, in order, each guarded so that a failure is reported
(in ``report.json`` and the exit status) without losing the other steps or plants:

1. :mod:`~sysid.pipeline.data` -- the standard records (estimation PRBS, validation multisine and
   steps) simulated through the rig sensors and saved as datasets;
2. :mod:`~sysid.pipeline.identify` -- ARX (structure search), N4SID (order selection), PEM;
3. :mod:`~sysid.pipeline.reduce` -- singular perturbation on physical states (the plant's
   recommended split) and balanced residualisation to the same order, of the plant's
   linearisation, compared with it; Bode data of full, reduced and identified models;
4. :mod:`~sysid.pipeline.curves` -- friction and leakage curves from the rig test protocols, with
   confidence intervals, against the plant's true parameters (rotary vane, servo-cylinder);
5. :mod:`~sysid.pipeline.estimate` -- the identified model's Kalman filter (NIS, whiteness) and
   an EKF (and UKF) on the nonlinear plant against the true states (NEES);
6. :mod:`~sysid.pipeline.closed_loop` -- the plant's loop designed on the identified and on the
   reduced model, run on the nonlinear plant, scored against the design model (the verdict);
7. :mod:`~sysid.pipeline.studies` -- the seed systems' studies: resistive against direct load
   emulation (load emulator) and dimensional similitude (bicycle);

It writes ``runs/<name>/``: ``report.json`` (every figure; the same seed and options give the
same bytes), ``report.md``, ``workbench.rrd``, ``timing.json`` (wall times), ``errors.log``
(tracebacks of failed steps, if any) and, per plant, its datasets and models.
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import json
import multiprocessing
import os
import pickle
import shutil
import time
import traceback
import warnings
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import threadpoolctl

from plants import get_plant, plant_names
from sysid._lti import check_int
from sysid._version import __version__
from sysid.data import thaw
from sysid.errors import OptionError, OutputExistsError
from sysid.io import atomic_write, dumps_json, file_in_the_way
from sysid.pipeline.closed_loop import run_closed_loop
from sysid.pipeline.context import PlantRun
from sysid.pipeline.curves import run_curves
from sysid.pipeline.data import run_data
from sysid.pipeline.estimate import run_estimation
from sysid.pipeline.identify import run_identification
from sysid.pipeline.reduce import run_reduction
from sysid.pipeline.report import SECTIONS, markdown_report, plant_markdown
from sysid.pipeline.studies import run_study

__all__ = ["RunConfig", "RunResult", "run_workbench", "DEFAULT_PLANTS", "STEPS"]

#: plants of the default run: the five PLANTS.md rigs and the two other seed systems (the 2-DOF
#: rotary-vane arm is an optional variant of the rotary vane, run with --plants all)
DEFAULT_PLANTS: tuple[str, ...] = (
    "servo_cylinder",
    "rotary_vane",
    "swashplate_pump",
    "quarter_car",
    "vapor_compression",
    "load_emulator",
    "bicycle",
)

Step = Callable[[PlantRun], dict]

#: (report section, step function, the sections it needs)
STEPS: tuple[tuple[str, Step, tuple[str, ...]], ...] = (
    ("data", run_data, ()),
    ("identification", run_identification, ("data",)),
    ("reduction", run_reduction, ()),
    ("curves", run_curves, ()),
    ("estimation", run_estimation, ("identification",)),
    ("closed_loop", run_closed_loop, ("data",)),
    ("study", run_study, ()),
)


@dataclass(frozen=True)
class RunConfig:
    """Options of a run (the ``sysid run`` flags); ``jobs`` worker processes (0: automatic)."""

    plants: tuple[str, ...] = DEFAULT_PLANTS
    quick: bool = False
    seed: int = 0
    out: Path = Path("runs")
    name: str | None = None
    force: bool = False
    record: bool = True
    jobs: int = 0


@dataclass(frozen=True)
class RunResult:
    """Where the run wrote its files, and whether every step of every plant succeeded."""

    folder: Path
    report: dict[str, Any]
    ok: bool
    record: Path | None = None
    failures: tuple[str, ...] = field(default_factory=tuple)


def _default_name() -> str:
    return time.strftime("%Y%m%d-%H%M%S")


def run_workbench(config: RunConfig, *, progress: Callable[[str], None] = lambda s: None) -> RunResult:
    """Run the workbench on the configured plants and write ``runs/<name>/``.

    Raises
    ------
    OptionError
        An unknown or repeated plant name, a seed or jobs that is not an integer >= 0, a bad run name.
    OutputExistsError
        The run folder exists and ``force`` is not set.
    """
    if isinstance(config.plants, str):
        raise OptionError(f"plants={config.plants!r} must be a sequence of plant names, e.g. ({config.plants!r},)")
    names = list(config.plants)
    available = set(plant_names())
    unknown = [n for n in names if n not in available]
    if unknown:
        raise OptionError(f"unknown plant(s) {unknown}; available: {', '.join(sorted(available))}")
    if not names:
        raise OptionError("no plants to run; give --plants NAME[,NAME...]")
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise OptionError(f"plant(s) {twice} named more than once; give each once")
    check_int("seed", config.seed, 0)
    jobs = _jobs(config.jobs, len(names))  # checked before the run folder is made
    name = _default_name() if config.name is None else config.name
    if not name or "/" in name or name.startswith("."):
        raise OptionError(f"run name {name!r} must be a plain folder name")
    out = Path(config.out)
    blocking = file_in_the_way(out)
    if blocking is not None:
        raise OptionError(f"--out {out}: {blocking} is a file, not a folder; give a folder for the runs")
    final = out / name
    if final.exists():
        if not config.force:
            raise OutputExistsError(f"{final} exists; pass --force to replace it, or another --name")
        if not final.is_dir() or (not (final / "report.json").is_file() and any(final.iterdir())):
            raise OutputExistsError(f"{final} is not an earlier run's folder (no report.json); choose another --name")
    # the run is written into a hidden staging folder of this process and moved into place when it
    # is complete: an interrupted or failing run leaves the previous one (and no half-written
    # folder) behind, and two runs of one name do not write into each other
    _clear_stale_stages(out, name)
    folder = out / f".{name}.partial-{os.getpid()}"
    if folder.exists():
        shutil.rmtree(folder)
    folder.mkdir(parents=True)
    t_start = time.perf_counter()
    tasks = [(pname, folder / pname, config.quick, config.seed) for pname in names]
    with _one_blas_thread():
        if jobs > 1:
            # plants are independent: one process each, two at a time on a 2-core machine (spawned,
            # so no BLAS or numba state is shared); results come back in the plants' order
            ctx_mp = multiprocessing.get_context("spawn")
            with concurrent.futures.ProcessPoolExecutor(max_workers=jobs, mp_context=ctx_mp) as pool:
                # the slowest plants first, so that the two workers finish together
                order = sorted(range(len(tasks)), key=lambda k: -_COST.get(tasks[k][0], 1.0))
                futures = {k: pool.submit(_run_plant, tasks[k], _picklable(progress)) for k in order}
                outcomes = [futures[k].result() for k in range(len(tasks))]
        else:
            outcomes = [_run_plant(t, progress) for t in tasks]
    runs: list[PlantRun] = []
    report: dict[str, Any] = {"run": {}, "plants": {}}
    failures: list[str] = []
    timing: dict[str, dict[str, float]] = {}
    tracebacks: list[str] = []
    for oc in outcomes:
        ctx = PlantRun(name=oc.name, plant=get_plant(oc.name), folder=folder / oc.name, quick=config.quick,
                       seed=config.seed, report=oc.report, signals=oc.signals, log=list(oc.log))
        runs.append(ctx)
        report["plants"][oc.name] = oc.report
        failures += list(oc.failures)
        timing[oc.name] = dict(oc.timing)
        tracebacks += list(oc.tracebacks)
    report["run"] = {
        "name": name,
        "version": __version__,
        "seed": config.seed,
        "quick": config.quick,
        "plants": names,
        "failures": failures,
    }
    # every figure goes to report.json (deterministic: same seed and options, same bytes); wall times
    # and tracebacks, which are not, go to timing.json and errors.log
    text = dumps_json(report)
    atomic_write(folder / "report.json", text, overwrite=True)
    timing["wall_time_s"] = round(time.perf_counter() - t_start, 2)  # type: ignore[assignment]
    atomic_write(folder / "timing.json", dumps_json(timing), overwrite=True)
    if tracebacks:
        atomic_write(folder / "errors.log", "\n".join(tracebacks), overwrite=True)
    report = json.loads(text)
    atomic_write(folder / "report.md", markdown_report(report, timing), overwrite=True)
    rrd = None
    if config.record:
        from sysid.pipeline.record import write_record

        progress("writing the Rerun record ...")
        log = [line for ctx in runs for line in ctx.log]
        summaries = {ctx.name: plant_markdown(ctx.name, report["plants"][ctx.name]) for ctx in runs}
        write_record(folder / "workbench.rrd", name, runs, summaries, log, overwrite=True)
        rrd = final / "workbench.rrd"
    _move_into_place(folder, final, config.force)
    return RunResult(folder=final, report=report, ok=not failures, record=rrd, failures=tuple(failures))


def _clear_stale_stages(out: Path, name: str) -> None:
    """Remove the staging folders of runs of ``name`` whose process is gone (interrupted runs)."""
    if not out.is_dir():
        return
    for stage in out.glob(f".{name}.partial-*"):
        try:
            pid = int(stage.name.rsplit("-", 1)[1])
            os.kill(pid, 0)  # raises when no such process
        except ProcessLookupError:
            shutil.rmtree(stage, ignore_errors=True)
        except (ValueError, PermissionError, OSError):
            continue  # not ours to judge (a live process of another user, or a foreign name)


def _move_into_place(stage: Path, final: Path, force: bool) -> None:
    """Replace ``final`` (an earlier run, with ``--force``) by the completed ``stage`` folder; the
    earlier run is removed only once the new one is in place."""
    old = final.with_name(f".{final.name}.old-{os.getpid()}")
    if old.exists():
        shutil.rmtree(old)
    if final.exists():
        if not force:
            raise OutputExistsError(
                f"{final} was written by another run while this one ran; this run's results are in {stage}"
            )
        final.rename(old)
    stage.rename(final)
    if old.exists():
        shutil.rmtree(old)


#: environment variables that set the BLAS and OpenMP thread counts
_THREAD_VARS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")
#: relative cost of each plant's steps (seconds measured on the 2-core machine): the scheduling order
_COST = {"swashplate_pump": 16.0, "rotary_vane": 13.0, "vapor_compression": 40.0, "load_emulator": 10.0,
         "servo_cylinder": 7.5, "quarter_car": 5.5, "bicycle": 1.5}


@contextlib.contextmanager
def _one_blas_thread() -> Iterator[None]:
    """One BLAS thread for the run, in this process and in the workers it spawns, unless the
    environment sets a count (:data:`_THREAD_VARS`).

    The count changes rounding: OpenBLAS's threaded kernels split sums differently, and
    :func:`sysid._lti.block_rows` sizes the QR blocks by it. With the machine's threads in this
    process, ``--jobs 1`` gave models 1e-15 apart from ``--jobs 2``'s, and a report that was not
    byte-identical. The workers read the variables when they start; this process's BLAS has
    started already, so threadpoolctl limits it.
    """
    env = {v: os.environ.get(v) for v in _THREAD_VARS}
    os.environ.update({v: "1" for v in _THREAD_VARS if env[v] is None})
    try:
        if all(v is None for v in env.values()):
            with threadpoolctl.threadpool_limits(limits=1):
                yield
        else:
            yield
    finally:
        for v, old in env.items():
            if old is None:
                os.environ.pop(v, None)


@dataclass(frozen=True)
class _Outcome:
    """What one plant's run hands back (picklable: it crosses a process boundary)."""

    name: str
    report: dict[str, Any]
    signals: dict[str, Any]
    log: tuple[tuple[str, str], ...]
    timing: dict[str, float]
    failures: tuple[str, ...]
    tracebacks: tuple[str, ...]


def _run_plant(task: tuple[str, Path, bool, int], progress: Callable[[str], None] | None) -> _Outcome:
    """Every step of one plant, in order; a failed step is reported and the others go on."""
    pname, pfolder, quick, seed = task
    say = progress or (lambda s: None)
    ctx = PlantRun(name=pname, plant=get_plant(pname), folder=pfolder, quick=quick, seed=seed)
    ctx.folder.mkdir(parents=True, exist_ok=True)
    errors: list[dict[str, str]] = []
    failures: list[str] = []
    tracebacks: list[str] = []
    timing: dict[str, float] = {}
    done: set[str] = set()
    t_plant = time.perf_counter()
    for section, step, needs in STEPS:
        missing = [n for n in needs if n not in done]
        if missing:
            errors.append({"step": section, "error": f"skipped: needs {', '.join(missing)}"})
            continue
        say(f"[{pname}] {section} ...")
        t0 = time.perf_counter()
        try:
            # warnings a step does not report itself go to the run log once each, not to a worker's
            # stderr (where they would print with a source path, out of order with the progress)
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                ctx.report[section] = step(ctx)
            for msg in dict.fromkeys(f"{w.category.__name__}: {w.message}" for w in caught):
                ctx.note("WARN", f"{section}: {msg}")
            done.add(section)
        except Exception as exc:  # a failed step is reported; the other steps and plants go on
            msg = f"{type(exc).__name__}: {exc}"
            errors.append({"step": section, "error": msg})
            tracebacks.append(f"{pname}/{section}\n{traceback.format_exc()}")
            ctx.note("ERROR", f"{section} failed: {msg}")
            failures.append(f"{pname}/{section}")
        timing[section] = round(time.perf_counter() - t0, 3)
    timing["total"] = round(time.perf_counter() - t_plant, 3)
    ctx.report["status"] = "ok" if not errors else "failed"
    ctx.report["errors"] = errors
    for sec in SECTIONS:
        ctx.report.setdefault(sec, {})
    report = json.loads(dumps_json(ctx.report))  # plain JSON types (it crosses a process boundary)
    return _Outcome(pname, report, thaw(ctx.signals), tuple(ctx.log), timing, tuple(failures), tuple(tracebacks))


def _jobs(jobs: int, n_plants: int) -> int:
    """Worker processes: ``jobs`` if given (>= 1), else as many as cores, at most 2 and one per plant."""
    jobs = check_int("jobs", jobs, 0)  # 0: automatic
    if jobs == 0:
        jobs = min(2, os.cpu_count() or 1)
    return max(1, min(jobs, n_plants))


def _picklable(fn: Callable[[str], None]) -> Callable[[str], None] | None:
    """``fn`` if it can be sent to a worker process (a module-level function), else None."""
    try:
        pickle.dumps(fn)
    except (pickle.PicklingError, AttributeError, TypeError):
        return None
    return fn


def plants_from_option(text: str | None) -> tuple[str, ...]:
    """``--plants a,b`` (or ``all`` for every registered plant) -> names."""
    if text is None:
        return DEFAULT_PLANTS
    if text.strip() == "all":
        return plant_names()
    return tuple(s.strip() for s in text.split(",") if s.strip())
