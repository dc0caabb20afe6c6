"""Dataset and model files, and the readers for what users already have."""

from __future__ import annotations

import json

import numpy as np
import pytest
import scipy.io

from sysid.data import Experiment
from sysid.errors import DataError, FileFormatError, OptionError, OutputExistsError
from sysid.io import dataset_paths, load_experiment, read_csv, read_dataset, write_dataset
from sysid.models import IdentifiedModel, load_model, load_statespace, save_model, statespace


def awkward_experiment(seed: int = 0) -> Experiment:
    """Values that a naive float format would not round-trip: tiny, huge, negative zero, subnormals."""
    rng = np.random.default_rng(seed)
    N = 300
    u = rng.standard_normal((N, 2)) * np.array([1e-300, 1e300])
    y = rng.standard_normal((N, 1)) / 3.0
    y[0, 0] = -0.0
    y[1, 0] = 5e-324
    x = rng.standard_normal((N, 2)) * 1e-7
    return Experiment(u, y, 1e-3 / 3.0, input_names=["i", "q"], output_names=["x"], input_units=["A", "m3/s"],
                      output_units=["m"], t0=-0.25, x_true=x, state_names=["x", "v"], state_units=["m", "m/s"],
                      meta={"plant": {"name": "demo", "k": 1.5}, "seed": 7, "note": "ünïcode"})


def test_round_trip_is_exact(tmp_path):
    e = awkward_experiment()
    csv_path, json_path = write_dataset(e, tmp_path / "rec")
    r = read_dataset(tmp_path / "rec.json")
    assert r.equals(e)
    assert np.array_equal(r.u, e.u) and np.array_equal(r.y, e.y) and np.array_equal(r.x_true, e.x_true)
    assert np.signbit(r.y[0, 0])  # -0.0 survives
    side = json.loads(json_path.read_text())
    assert side["format"] == "sysid-dataset/1"
    assert [c["name"] for c in side["states"]] == ["x", "v"]
    assert csv_path.read_text().splitlines()[0] == "t,i,q,x,x,v"


def test_same_experiment_gives_byte_identical_files(tmp_path):
    a = write_dataset(awkward_experiment(1), tmp_path / "a")
    b = write_dataset(awkward_experiment(1), tmp_path / "b")
    for pa, pb in zip(a, b, strict=True):
        assert pa.read_bytes() == pb.read_bytes()


def test_tampered_csv_is_rejected(tmp_path):
    csv_path, _ = write_dataset(awkward_experiment(), tmp_path / "rec")
    lines = csv_path.read_text().splitlines(keepends=True)
    lines[5] = lines[5].replace("e-", "e+", 1) if "e-" in lines[5] else lines[5][:-2] + "9\n"
    csv_path.write_text("".join(lines))
    with pytest.raises(FileFormatError, match="sha256"):
        read_dataset(tmp_path / "rec")


def test_truncated_sidecar_is_rejected(tmp_path):
    _, json_path = write_dataset(awkward_experiment(), tmp_path / "rec")
    json_path.write_text(json_path.read_text()[:40])
    with pytest.raises(FileFormatError, match="not valid JSON"):
        read_dataset(tmp_path / "rec")


def test_no_overwrite_without_force_and_nothing_written(tmp_path):
    e = awkward_experiment()
    write_dataset(e, tmp_path / "rec")
    before = (tmp_path / "rec.csv").read_bytes()
    with pytest.raises(OutputExistsError, match="--force"):
        write_dataset(awkward_experiment(2), tmp_path / "rec")
    assert (tmp_path / "rec.csv").read_bytes() == before
    write_dataset(awkward_experiment(2), tmp_path / "rec", overwrite=True)
    assert read_dataset(tmp_path / "rec").equals(awkward_experiment(2))
    # only the sidecar exists: still refused, and the CSV is not created
    (tmp_path / "only.json").write_text("{}")
    with pytest.raises(OutputExistsError):
        write_dataset(e, tmp_path / "only")
    assert not (tmp_path / "only.csv").exists()
    assert not list(tmp_path.glob(".*tmp"))  # no temporary files left behind


def test_dataset_paths():
    assert [p.name for p in dataset_paths("d/a")] == ["a.csv", "a.json"]
    assert [p.name for p in dataset_paths("d/a.csv")] == ["a.csv", "a.json"]
    assert [p.name for p in dataset_paths("d/a.b.json")] == ["a.b.csv", "a.b.json"]


def test_model_json_round_trip(tmp_path):
    sys = statespace(
        [[0.9, 0.1], [0.0, 0.7]], [[1.0], [0.5]], [[1.0, 0.0], [0.0, 2.0]], [[0.0], [0.1]], 0.01,
        input_names=["i"], output_names=["x", "F"], state_names=["a", "b"],
    )
    m = IdentifiedModel(sys, K=np.ones((2, 2)) * 0.1, noise_cov=np.eye(2) * 1e-4, x0=[0.1, -0.2], u0=[2.2e-5],
                        y0=[0.06, 1000.0], input_units=("A",), output_units=("m", "N"), method="n4sid",
                        orders={"nx": 2}, fit={"validation": {"x": 97.5}}, provenance={"data": "demo"})
    save_model(m, tmp_path / "m.json")
    d = json.loads((tmp_path / "m.json").read_text())
    for key in ("format", "dt", "A", "B", "C", "D", "K", "noise_cov", "x0", "u0", "y0", "input_names",
                "output_names", "state_names", "input_units", "output_units", "method", "orders", "fit",
                "provenance"):
        assert key in d
    s = load_statespace(tmp_path / "m.json")
    assert s.dt == 0.01
    assert s.input_labels == ["i"] and s.output_labels == ["x", "F"] and s.state_labels == ["a", "b"]
    np.testing.assert_array_equal(s.A, sys.A)
    m2 = load_model(tmp_path / "m.json")
    np.testing.assert_array_equal(m2.K, m.K)
    np.testing.assert_array_equal(m2.y0, m.y0)
    assert m2.output_units == ("m", "N") and m2.fit["validation"]["x"] == 97.5
    # continuous time: dt = 0
    save_model(statespace([[-1.0]], [[1.0]], [[1.0]], [[0.0]], 0), tmp_path / "c.json")
    assert load_statespace(tmp_path / "c.json").isctime()


def test_model_file_errors(tmp_path):
    (tmp_path / "bad.json").write_text('{"format": "other"}')
    with pytest.raises(FileFormatError, match="format"):
        load_model(tmp_path / "bad.json")
    (tmp_path / "shape.json").write_text(json.dumps({
        "format": "sysid-model/1", "dt": 0.1, "A": [[1, 2]], "B": [[1]], "C": [[1]], "D": [[0]],
        "input_names": ["u"], "output_names": ["y"]}))
    with pytest.raises(FileFormatError, match="inconsistent"):
        load_model(tmp_path / "shape.json")


@pytest.mark.parametrize(
    "field, names, match",
    [
        ("input_names", ["u", "u"], r"input name\(s\) \['u'\] appear more than once"),
        ("output_names", ["y", ""], "output names must be non-empty strings"),
        ("state_names", ["a", "a"], r"state name\(s\) \['a'\] appear more than once"),
        ("state_names", ["a"], "1 state names for 2 states"),
        ("state_names", ["a", 3], "state names must be non-empty strings, got 3"),
    ],
)
def test_model_file_with_repeated_or_empty_names_is_refused(tmp_path, field, names, match):
    """python-control merges repeated names into one signal: an 8-state model whose states are all
    called ``a`` reduced to "1 -> 3 states" before this check."""
    d = {"format": "sysid-model/1", "dt": 0.1, "A": [[0.5, 0.0], [0.0, 0.2]], "B": [[1, 0], [0, 1]],
         "C": [[1, 0], [0, 1]], "D": [[0, 0], [0, 0]], "input_names": ["u", "w"], "output_names": ["y", "z"],
         "state_names": ["a", "b"]}  # fmt: skip
    d[field] = names
    (tmp_path / "m.json").write_text(json.dumps(d))
    with pytest.raises(FileFormatError, match=match):
        load_model(tmp_path / "m.json")
    with pytest.raises(DataError, match=match):
        statespace(d["A"], d["B"], d["C"], d["D"], 0.1, input_names=d["input_names"],
                   output_names=d["output_names"], state_names=d["state_names"])  # fmt: skip


def test_plain_csv_reader(tmp_path):
    p = tmp_path / "plain.csv"
    t = np.arange(20) * 0.5
    rows = ["time,a,b,c"] + [f"{ti},{ti * 2},{-ti},{ti**2}" for ti in t]
    p.write_text("\n".join(rows) + "\n")
    e = read_csv(p, inputs="a", outputs=["c", "b"])
    assert e.dt == 0.5 and e.input_names == ("a",) and e.output_names == ("c", "b")
    np.testing.assert_array_equal(e.y[:, 0], t**2)
    e2 = load_experiment(p, inputs="a", outputs="b", samples=slice(5, 15))
    assert e2.N == 10 and e2.t0 == pytest.approx(2.5)


@pytest.mark.parametrize(
    "text, kw, exc, match",
    [
        ("t,a,b\n0,1,2\n1,2\n", {}, FileFormatError, "line 3 has 2 fields"),
        ("t,a,b\n0,1,2\n1,x,3\n", {}, FileFormatError, "non-numeric"),
        ("t,a,b\n0,1,2\n1,nan,3\n2,1,1\n", {}, DataError, "NaN"),
        ("t,a,b\n0,1,2\n1,1,3\n3,1,1\n", {}, DataError, "non-uniform"),
        ("t,a,b\n0,1,2\n1,1,3\n2,1,1\n", {"inputs": "zz"}, DataError, "no column 'zz'"),
        ("a,b\n1,2\n1,3\n", {}, OptionError, "--dt"),
        ("", {}, FileFormatError, "empty"),
    ],
)
def test_plain_csv_errors(tmp_path, text, kw, exc, match):
    p = tmp_path / "bad.csv"
    p.write_text(text)
    args = {"inputs": "a", "outputs": "b"}
    args.update(kw)
    with pytest.raises(exc, match=match):
        read_csv(p, **args)


def test_mat_npz_dat_readers(tmp_path):
    rng = np.random.default_rng(0)
    u, y = rng.standard_normal(100), rng.standard_normal(100)
    scipy.io.savemat(tmp_path / "d.mat", {"uu": u[None, :], "yy": y[:, None], "fs": 200.0})
    e = load_experiment(tmp_path / "d.mat", inputs="uu", outputs="yy")
    assert e.dt == 1 / 200 and np.array_equal(e.u[:, 0], u) and np.array_equal(e.y[:, 0], y)
    np.savez(tmp_path / "d.npz", u=u, y=y, t=np.arange(100) * 0.1)
    e = load_experiment(tmp_path / "d.npz", inputs="u", outputs="y")
    assert e.dt == pytest.approx(0.1)
    np.savetxt(tmp_path / "d.dat", np.column_stack([u, y, y]))
    e = load_experiment(tmp_path / "d.dat", inputs="0", outputs="1..2", dt=0.5)
    assert e.output_names == ("c1", "c2") and e.dt == 0.5
    with pytest.raises(OptionError, match="--dt"):
        load_experiment(tmp_path / "d.dat", inputs="0", outputs="1")
    with pytest.raises(DataError, match="no variable"):
        load_experiment(tmp_path / "d.mat", inputs="nope", outputs="yy")
    with pytest.raises(FileFormatError, match="unknown file type"):
        (tmp_path / "d.xyz").write_text("1")
        load_experiment(tmp_path / "d.xyz")


# (file, reader options, expected N, expected dt) from datasets/real/README.md
REAL = [
    ("emps/DATA_EMPS.mat", {"inputs": "vir", "outputs": "qm"}, 24841, 1e-3),
    ("emps/DATA_EMPS_PULSES.mat", {"inputs": "vir", "outputs": "qm"}, 24841, 1e-3),
    ("silverbox/SNLS80mV.mat", {"inputs": "V1", "outputs": "V2", "dt": 2**14 / 1e7}, 131072, 2**14 / 1e7),
    ("wiener_hammerstein/WienerHammerBenchMark.mat", {"inputs": "uBenchMark", "outputs": "yBenchMark"}, 188000,
     1 / 51200),
    ("cascaded_tanks/dataBenchmark.csv", {"inputs": "uEst", "outputs": "yEst", "dt": 4.0}, 1024, 4.0),
    ("cascaded_tanks/dataBenchmark.csv", {"inputs": "uVal", "outputs": "yVal", "dt": 4.0}, 1024, 4.0),
    ("daisy/dryer.dat", {"inputs": "0", "outputs": "1", "dt": 0.08}, 1000, 0.08),
    ("daisy/robot_arm.dat", {"inputs": "0", "outputs": "1", "dt": 1.0}, 1024, 1.0),
    ("daisy/flutter.dat", {"inputs": "0", "outputs": "1", "dt": 1.0}, 1024, 1.0),
    ("daisy/ballbeam.dat", {"inputs": "0", "outputs": "1", "dt": 0.1}, 1000, 0.1),
    ("daisy/CD_player_arm.dat", {"inputs": "0,1", "outputs": "2,3", "dt": 1.0}, 2048, 1.0),
    ("daisy/glassfurnace.dat", {"inputs": "1..3", "outputs": "4..9", "dt": 1.0}, 1247, 1.0),
    ("daisy/powerplant.dat", {"inputs": "1..5", "outputs": "6..8", "dt": 1228.8}, 200, 1228.8),
    ("daisy/evaporator.dat", {"inputs": "0..2", "outputs": "3..5", "dt": 1.0}, 6305, 1.0),
    ("daisy/dryer2.dat", {"inputs": "1..3", "outputs": "4..6", "dt": 10.0}, 867, 10.0),
    ("daisy/exchanger.dat", {"inputs": "1", "outputs": "2", "dt": 1.0}, 4000, 1.0),
    ("daisy/winding.dat", {"inputs": "0..4", "outputs": "5,6", "dt": 0.1}, 2500, 0.1),
    ("daisy/thermic_res_wall.dat", {"inputs": "0,1", "outputs": "2", "dt": 1.0}, 1680, 1.0),
    ("daisy/heating_system.dat", {"inputs": "1", "outputs": "2", "dt": 2.0}, 801, 2.0),
]


def test_every_real_file_is_covered(real_data):
    files = {str(p.relative_to(real_data)) for p in real_data.rglob("*") if p.suffix in (".mat", ".csv", ".dat")}
    assert files == {f for f, *_ in REAL}


@pytest.mark.parametrize("name, opts, N, dt", REAL, ids=[r[0] for r in REAL])
def test_real_datasets_load(real_data, name, opts, N, dt):
    e = load_experiment(real_data / name, **opts)
    assert e.N == N
    assert e.dt == pytest.approx(dt, rel=1e-6)  # EMPS: from its t vector, which is stored to ~1e-8 s
    assert np.all(np.isfinite(e.u)) and np.all(np.isfinite(e.y))


@pytest.mark.parametrize(
    "field, value, match",
    [("dt", "abc", "'dt'"), ("N", "x", "'N'"), ("t0", "q", "'t0'"), ("dt", -1.0, "positive sample time")],
)
def test_corrupted_sidecar_fields_are_named(tmp_path, field, value, match):
    _, json_path = write_dataset(awkward_experiment(), tmp_path / "rec")
    side = json.loads(json_path.read_text())
    side[field] = value
    json_path.write_text(json.dumps(side))
    with pytest.raises(FileFormatError, match=match):
        read_dataset(tmp_path / "rec")


def test_sample_range_beyond_the_record_is_refused(tmp_path):
    write_dataset(awkward_experiment(), tmp_path / "rec")
    with pytest.raises(OptionError, match="outside the record's 300 samples"):
        load_experiment(tmp_path / "rec", samples=slice(290, 5000))
    assert load_experiment(tmp_path / "rec", samples=slice(290, 300)).N == 10


def test_time_vector_must_match_the_channels(tmp_path):
    scipy.io.savemat(tmp_path / "t.mat", {"u": np.zeros(100), "y": np.zeros(100), "t": np.arange(50) * 0.1})
    with pytest.raises(DataError, match="time vector 't' has 50 samples"):
        load_experiment(tmp_path / "t.mat", inputs="u", outputs="y")


def test_model_with_non_finite_matrices_is_refused(tmp_path):
    good = statespace([[0.5]], [[1.0]], [[1.0]], [[0.0]], 0.1)
    d = IdentifiedModel(good).to_dict()
    d["A"] = [["nan"]]
    (tmp_path / "nan.json").write_text(json.dumps(d))
    with pytest.raises(FileFormatError, match="non-finite"):
        load_model(tmp_path / "nan.json")
    d["A"], d["dt"] = [[0.5]], "abc"
    (tmp_path / "dt.json").write_text(json.dumps(d))
    with pytest.raises(FileFormatError, match="dt='abc'"):
        load_model(tmp_path / "dt.json")
    with pytest.raises(DataError, match="dt is True"):
        IdentifiedModel(statespace([[0.5]], [[1.0]], [[1.0]], [[0.0]], True))


def test_sample_range_as_text_and_bad_range_types(tmp_path):
    write_dataset(awkward_experiment(), tmp_path / "rec")
    e = load_experiment(tmp_path / "rec", samples="10:20")
    assert e.N == 10 and e.u[0, 0] == load_experiment(tmp_path / "rec").u[10, 0]
    assert load_experiment(tmp_path / "rec", samples=":20").N == 20
    for bad in ((0, 100), "0-100", slice(0.5, 10), 7):
        with pytest.raises(OptionError, match="START:STOP|slice of integers"):
            load_experiment(tmp_path / "rec", samples=bad)


def test_save_model_refuses_result_objects_and_says_what_to_pass(tmp_path):
    from sysid.arx import arx

    rng = np.random.default_rng(0)
    a = arx(Experiment(u=rng.standard_normal((100, 1)), y=rng.standard_normal((100, 1)), dt=1.0), 1, 1, 1)
    with pytest.raises(OptionError, match="got ARXResult; pass its .model"):
        save_model(a, tmp_path / "m.json")
    with pytest.raises(OptionError, match="got str"):
        save_model("model", tmp_path / "m.json")
    assert not (tmp_path / "m.json").exists()
    save_model(a.model, tmp_path / "m.json")
