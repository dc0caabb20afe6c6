"""Benchmark runner.

Every module ``bench/bench_<area>.py`` defines ``BENCHMARKS``, a list of functions
``fn(quick: bool) -> list[Row]``. A function times a workbench routine *and its baseline in the same
run* (these machines are noisy, so only ratios measured side by side mean anything) and returns
rows. The runner collects them, writes ``bench/results.json`` and replaces the table between the
markers in ``bench/README.md``.

Run: ``python -m bench`` (all), ``python -m bench --quick`` (smaller sizes), ``python -m bench --only
identification`` (modules whose name contains the word).
"""

from __future__ import annotations

import argparse
import importlib
import json
import platform
import resource
import sys
import time
import tracemalloc
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
BEGIN, END = "<!-- bench:begin -->", "<!-- bench:end -->"


@dataclass(frozen=True)
class Row:
    """One measured figure.

    ``value`` is in ``unit``; ``baseline`` (same unit) and ``ratio`` (value / baseline) come from
    the same run; ``goal`` says what the issue asked for (e.g. ``"<= 1.5x"``) and ``met`` whether
    the figure meets it.
    """

    area: str
    name: str
    value: float
    unit: str
    baseline: str = ""
    ratio: float | None = None
    goal: str = ""
    met: bool | None = None
    note: str = ""


def best_time(fn: Callable[[], Any], *, repeat: int = 5, min_time: float = 0.2) -> float:
    """Best wall time [s] of ``fn()`` over ``repeat`` rounds (each round loops to at least ``min_time``)."""
    fn()  # warm-up (imports, JIT compilation, caches)
    return min(_mean_time(fn, min_time) for _ in range(repeat))


def _mean_time(fn: Callable[[], Any], min_time: float) -> float:
    """Mean wall time [s] of ``fn()`` called in a loop for at least ``min_time`` seconds."""
    n, t0 = 0, time.perf_counter()
    while True:
        fn()
        n += 1
        el = time.perf_counter() - t0
        if el >= min_time:
            return el / n


def paired_times(
    fn: Callable[[], Any], base: Callable[[], Any], *, rounds: int = 9, min_time: float = 0.1
) -> tuple[float, float, float]:
    """``(t_fn, t_base, ratio)``: the two timed in alternating rounds (each round loops to at least
    ``min_time``), their best round means [s], and the median of the per-round ratios ``fn / base``.

    Interleaving puts both under the same machine load round by round, so a burst of background
    work changes one round's pair, not the ratio of two measurements taken seconds apart.
    """
    fn()
    base()
    pairs = [(_mean_time(fn, min_time), _mean_time(base, min_time)) for _ in range(rounds)]
    ratios = sorted(a / b for a, b in pairs)
    return min(a for a, _ in pairs), min(b for _, b in pairs), ratios[len(ratios) // 2]


def peak_memory(fn: Callable[[], Any]) -> float:
    """Peak Python-heap allocation [MiB] of ``fn()`` (tracemalloc; numpy buffers are traced)."""
    tracemalloc.start()
    try:
        fn()
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    return peak / 2**20


def max_rss_mib() -> float:
    """Peak resident set size of this process [MiB]."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def _modules(only: list[str] | None) -> list[str]:
    names = sorted(p.stem for p in HERE.glob("bench_*.py"))
    if only:
        names = [n for n in names if any(o in n for o in only)]
    return names


def _table(rows: list[dict[str, Any]]) -> str:
    lines = [
        "| area | benchmark | value | baseline (same run) | ratio | goal | met | note |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        ratio = "" if r["ratio"] is None else f"{r['ratio']:.3g}x"
        met = "" if r["met"] is None else ("yes" if r["met"] else "**no**")
        lines.append(
            f"| {r['area']} | {r['name']} | {r['value']:.4g} {r['unit']} | {r['baseline']} | {ratio} | "
            f"{r['goal']} | {met} | {r['note']} |"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench", description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="smaller problem sizes (a smoke run)")
    ap.add_argument("--only", nargs="*", help="run only modules whose name contains one of these words")
    ap.add_argument("--no-write", action="store_true", help="print the table, do not rewrite bench/README.md")
    a = ap.parse_args(argv)
    rows: list[dict[str, Any]] = []
    for mod_name in _modules(a.only):
        mod = importlib.import_module(f"bench.{mod_name}")
        for fn in mod.BENCHMARKS:
            print(f"[bench] {mod_name}.{fn.__name__} ...", file=sys.stderr, flush=True)
            t0 = time.perf_counter()
            for r in fn(a.quick):
                rows.append({**asdict(r), "module": mod_name})
            print(f"[bench]   done in {time.perf_counter() - t0:.1f} s", file=sys.stderr, flush=True)
    table = _table(rows)
    print(table)
    if a.no_write or a.only:
        # a partial run merges into the stored results instead of replacing them
        if a.no_write:
            return 0
    results_path = HERE / "results.json"
    old = json.loads(results_path.read_text()) if results_path.exists() and a.only else {"rows": []}
    done = {r["module"] for r in rows}
    merged = [r for r in old.get("rows", []) if r.get("module") not in done] + rows
    info = {
        "machine": f"{platform.machine()}, {platform.processor() or 'cpu'}, Python {platform.python_version()}",
        "quick": a.quick,
        "date": time.strftime("%Y-%m-%d"),
    }
    results_path.write_text(json.dumps({"info": info, "rows": merged}, indent=2, sort_keys=True) + "\n")
    readme = HERE / "README.md"
    text = readme.read_text() if readme.exists() else f"# Benchmarks\n\n{BEGIN}\n{END}\n"
    block = f"{BEGIN}\nMeasured {info['date']} on {info['machine']}{' (--quick)' if a.quick else ''}.\n\n"
    block += _table(merged) + f"\n{END}"
    if BEGIN in text and END in text:
        text = text[: text.index(BEGIN)] + block + text[text.index(END) + len(END) :]
    else:
        text += "\n" + block + "\n"
    readme.write_text(text)
    return 0
