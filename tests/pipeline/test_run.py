"""The workbench run: files, report contents, the record against the report, determinism, errors."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from sysid.cli import main
from sysid.errors import OptionError, OutputExistsError
from sysid.pipeline import RunConfig, run_workbench
from sysid.pipeline.report import SECTIONS


def test_writes_every_file(quick_run):
    code, folder = quick_run
    assert code in (0, 1)  # 1 only if a step failed; test_no_step_failed says which
    for name in ("report.json", "report.md", "workbench.rrd", "timing.json"):
        assert (folder / name).is_file(), name
    for plant in ("swashplate_pump", "bicycle"):
        assert sorted(p.name for p in (folder / plant / "datasets").glob("*.csv")) == [
            f"{plant}_multisine.csv", f"{plant}_prbs.csv", f"{plant}_steps.csv"]
        assert {p.name for p in (folder / plant / "models").glob("*.json")} == {"arx.json", "n4sid.json", "pem.json"}


def test_no_step_failed(quick_run):
    _, folder = quick_run
    report = json.loads((folder / "report.json").read_text())
    errors = {p: v["errors"] for p, v in report["plants"].items() if v["errors"]}
    assert not errors, errors
    assert report["run"]["failures"] == []


def test_report_holds_every_section(quick_run):
    _, folder = quick_run
    report = json.loads((folder / "report.json").read_text())
    assert set(report["plants"]) == {"swashplate_pump", "bicycle"}
    for p in report["plants"].values():
        assert set(SECTIONS) <= set(p)
    pump = report["plants"]["swashplate_pump"]
    ident = pump["identification"]
    for m in ("arx", "n4sid", "pem"):
        assert ident[m]["nx"] >= 1
        assert set(ident[m]["fit"]["multisine"]) == set(ident["outputs"])
    red = pump["reduction"]
    assert red["sp"]["kept"] == ["i", "theta", "omega"] and red["sp"]["n_reduced"] == 3
    assert red["bt"]["n_reduced"] == 3 and len(red["hsv"]) == 4
    # the invariant manifold keeps the full model's three slowest poles
    full = sorted(abs(complex(p["re"], p["im"])) for p in red["poles_full"])[:3]
    inv = sorted(abs(complex(p["re"], p["im"])) for p in red["sp_invariant"]["poles"])
    # exact to rounding; 1e-9 leaves the eigensolvers room
    assert red["sp_invariant"]["available"] and np.allclose(inv, full, rtol=1e-9)
    assert pump["estimation"]["ekf"]["nees"]["dof"] == 4
    cl = pump["closed_loop"]
    assert cl["loop"]["controlled"] == "theta"
    for m in ("identified", "reduced"):
        assert set(cl[m]["closed_loop_fit"]) == {"theta"} and isinstance(cl[m]["validated"], bool)
    assert report["plants"]["bicycle"]["study"]["available"] is True
    md = (folder / "report.md").read_text()
    assert "## swashplate_pump" in md and "| model | orders | record |" in md


def test_record_matches_the_report(quick_run, rrd_reader):
    _, folder = quick_run
    report = json.loads((folder / "report.json").read_text())
    data = rrd_reader.read_rrd(folder / "workbench.rrd")
    assert rrd_reader.verify(folder / "workbench.rrd")
    assert rrd_reader.recording_ids(folder / "workbench.rrd") == [("sysid_workbench", "q")]
    views = rrd_reader.blueprint_views(folder / "workbench.rrd")
    assert any("swashplate_pump" in str(v) for v in views)
    # the validation output series hold the multisine record's samples, one per sample
    n = json.loads((folder / "swashplate_pump" / "datasets" / "swashplate_pump_multisine.json").read_text())["N"]
    theta = data["/swashplate_pump/outputs/theta/measured"]
    assert theta["Scalars:scalars"].shape == (n,)
    # the Hankel singular values bar chart is the report's, in dB re the first
    hsv = np.asarray(report["plants"]["swashplate_pump"]["reduction"]["hsv"])
    bars = data["/swashplate_pump/hsv"]["BarChart:values"]
    np.testing.assert_allclose(bars, 20 * np.log10(hsv / hsv[0]), rtol=1e-6)
    # the step plot of the reduced models: the full model and the pump's two splits (PLANTS.md: the
    # pressure one valid, pressure and current not), the default on its invariant manifold too
    steps = {k.rsplit("/", 1)[1] for k in data if k.startswith("/swashplate_pump/reduction/steps/")}
    assert {"full", "pressure", "pressure_current", "pressure_invariant"} <= steps, steps
    # the closed-loop view holds the plant's and the model's responses
    assert "/swashplate_pump/closed_loop/theta/plant" in data and "/swashplate_pump/closed_loop/theta/model" in data
    # every report line of the run log is in the record's text log
    assert "/log" in data and len(data["/log"]["TextLog:text"]) >= 4


def test_report_is_deterministic(quick_run, tmp_path):
    """The same seed gives the same bytes, whether the plants run in two worker processes (the
    fixture's run, on 2 cores) or in this one (jobs=1). Both with one BLAS thread: the suite sets
    it, and a run sets it itself (next test); with two here, the identification figures differed
    in the 15th digit."""
    _, folder = quick_run
    r = run_workbench(RunConfig(plants=("swashplate_pump", "bicycle"), quick=True, out=tmp_path, name="q",
                                record=False, jobs=1))
    assert (r.folder / "report.json").read_bytes() == (folder / "report.json").read_bytes()
    for rec in ("prbs", "multisine", "steps"):
        a = folder / "swashplate_pump" / "datasets" / f"swashplate_pump_{rec}.csv"
        assert (r.folder / "swashplate_pump" / "datasets" / a.name).read_bytes() == a.read_bytes()


def test_existing_run_needs_force(quick_run, tmp_path):
    _, folder = quick_run
    with pytest.raises(OutputExistsError, match="--force"):
        run_workbench(RunConfig(plants=("bicycle",), quick=True, out=folder.parent, name="q"))
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "notes.txt").write_text("keep me")
    with pytest.raises(OutputExistsError, match="not an earlier run"):
        run_workbench(RunConfig(plants=("bicycle",), quick=True, out=tmp_path, name="mine", force=True))
    assert (tmp_path / "mine" / "notes.txt").read_text() == "keep me"


@pytest.mark.parametrize(
    "argv, match",
    [
        (["run", "--plants", "nope"], "unknown plant"),
        (["run", "--plants", ","], "no plants"),
        (["run", "--name", "../x"], "plain folder name"),
        (["run", "--name", ""], "run name '' must be a plain folder name"),
    ],
)
def test_bad_options(capsys, tmp_path, argv, match):
    code = main([*argv, "--out", str(tmp_path)])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and err[0].startswith("error: ") and match in err[0]
    assert list(tmp_path.iterdir()) == []


def test_unknown_plant_from_the_api():
    with pytest.raises(OptionError, match="unknown plant"):
        run_workbench(RunConfig(plants=("nope",)))


@pytest.mark.parametrize(
    "kw, match",
    [
        ({"plants": "bicycle"}, "must be a sequence of plant names"),
        ({"plants": ("bicycle", "bicycle")}, "named more than once"),
        ({"seed": -1}, "seed=-1 must be an integer >= 0"),
        ({"seed": "abc"}, "seed='abc' must be an integer"),
        ({"jobs": -1}, "jobs=-1 must be an integer >= 0"),
        ({"jobs": "2"}, "jobs='2' must be an integer"),
    ],
)
def test_bad_run_options_from_the_api_leave_no_folder(tmp_path, kw, match):
    cfg = {"plants": ("bicycle",), "quick": True, "out": tmp_path, "name": "x", **kw}
    with pytest.raises(OptionError, match=match):
        run_workbench(RunConfig(**cfg))
    assert list(tmp_path.iterdir()) == []


def test_out_below_a_file_is_one_line_error(capsys, tmp_path):
    (tmp_path / "afile").write_text("x")
    code = main(["run", "--plants", "bicycle", "--quick", "--out", str(tmp_path / "afile" / "sub")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "afile is a file, not a folder" in err[0]


def test_a_run_that_stops_midway_leaves_the_previous_run_in_place(tmp_path, monkeypatch):
    import sysid.pipeline as pl

    cfg = RunConfig(plants=("bicycle",), quick=True, out=tmp_path, name="r", jobs=1, record=False)
    run_workbench(cfg)
    before = (tmp_path / "r" / "report.json").read_bytes()

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(pl, "markdown_report", interrupted)
    with pytest.raises(KeyboardInterrupt):
        run_workbench(RunConfig(plants=("bicycle",), quick=True, out=tmp_path, name="r", jobs=1, record=False,
                                force=True, seed=3))  # fmt: skip
    assert (tmp_path / "r" / "report.json").read_bytes() == before  # --force replaces only a finished run
    monkeypatch.undo()
    r = run_workbench(RunConfig(plants=("bicycle",), quick=True, out=tmp_path, name="r", jobs=1, record=False,
                                force=True, seed=3))  # fmt: skip
    assert r.folder == tmp_path / "r" and json.loads((r.folder / "report.json").read_text())["run"]["seed"] == 3
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r"]  # the interrupted run's staging folder is gone


def test_a_run_of_the_same_name_finished_meanwhile_is_not_overwritten(tmp_path, monkeypatch):
    import sysid.pipeline as pl

    real = pl.markdown_report

    def another_run_finishes(*args, **kwargs):
        (tmp_path / "r").mkdir()
        (tmp_path / "r" / "report.json").write_text("{}")
        return real(*args, **kwargs)

    monkeypatch.setattr(pl, "markdown_report", another_run_finishes)
    with pytest.raises(OutputExistsError, match="written by another run while this one ran"):
        run_workbench(RunConfig(plants=("bicycle",), quick=True, out=tmp_path, name="r", jobs=1, record=False))
    assert (tmp_path / "r" / "report.json").read_text() == "{}"


def test_a_reduction_that_did_not_run_gives_its_reason():
    from sysid.pipeline.report import plant_markdown

    md = plant_markdown("bicycle", {"status": "ok", "reduction": {"available": False, "reason": "no split"}})
    assert "### Reduction\n\nNot run: no split" in md


def test_reduction_rows_of_a_plant_with_an_integrator_give_the_absolute_error():
    """||G||inf of a plant with an integrator is infinite: the row gives the absolute H-infinity
    error instead of a ratio (and no '|' that would split the markdown cell)."""
    from sysid.pipeline.report import plant_markdown

    row = {"n_reduced": 1, "n_full": 3, "kept": ["psi"], "freq_rel_error_pct": 26.0, "bandwidth_10pct": 6.4}
    red = {"sp": {**row, "hinf_error_rel": "nan", "hinf_error": 17.697}, "bt": {**row, "hinf_error_rel": 0.0771}}
    md = plant_markdown("rotary_vane", {"status": "ok", "reduction": red})
    sp, bt = (next(ln for ln in md.splitlines() if ln.startswith(f"| {k}")) for k in ("sp", "bt"))
    assert "an integrator or unstable mode" in sp and "H-inf error 17.6970" in sp and sp.count("|") == 7
    assert bt.endswith("| 0.0771 |")


def test_the_run_limits_blas_to_one_thread_in_its_own_process():
    """jobs=1 runs the plants in this process, whose BLAS started with the machine's threads; the
    run limits it to one (the thread count changes rounding) and restores it and the environment
    after. In a fresh interpreter without the thread variables that the suite's conftest sets."""
    code = (
        "import json, os, threadpoolctl\n"
        "from sysid.pipeline import _THREAD_VARS, _one_blas_thread\n"
        "def blas():\n"
        "    return [i['num_threads'] for i in threadpoolctl.threadpool_info() if i['user_api'] == 'blas']\n"
        "before = blas()\n"
        "with _one_blas_thread():\n"
        "    inside, env = blas(), [os.environ.get(v) for v in _THREAD_VARS]\n"
        "print(json.dumps([before, inside, env, blas(), [os.environ.get(v) for v in _THREAD_VARS]]))\n"
    )
    env = {k: v for k, v in os.environ.items() if not k.endswith("_NUM_THREADS")}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True).stdout
    before, inside, env_inside, after, env_after = json.loads(out)
    assert inside and all(n == 1 for n in inside) and env_inside == ["1", "1", "1"]
    assert after == before and env_after == [None, None, None]
