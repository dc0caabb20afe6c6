"""The command line edge: one-line errors with exit status 2, no traceback, no output file; --json; --help."""

from __future__ import annotations

import json

import numpy as np
import pytest
import scipy.io

from sysid.cli import COMMANDS, build_parser, main
from sysid.data import Experiment
from sysid.io import write_dataset


def run(capsys, argv):
    code = main(argv)
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture
def files(tmp_path):
    """A directory with a good dataset and a set of broken inputs."""
    t = np.arange(50) * 0.1
    good = Experiment(np.sin(t)[:, None], np.cos(t)[:, None], 0.1, input_names=["a"], output_names=["b"])
    write_dataset(good, tmp_path / "good")
    rows = "".join(f"{k * 0.1},{'nan' if k == 3 else k},{k}\n" for k in range(10))
    (tmp_path / "nan.csv").write_text("t,a,b\n" + rows)
    (tmp_path / "ragged.csv").write_text("t,a,b\n0,1,2\n0.1,1\n0.2,3,4\n")
    (tmp_path / "plain.csv").write_text("t,a,b\n" + "".join(f"{k * 0.1},{k},{k}\n" for k in range(10)))
    (tmp_path / "nonuniform.csv").write_text("t,a,b\n0,1,2\n0.1,1,2\n0.3,3,4\n0.4,3,4\n")
    scipy.io.savemat(tmp_path / "wide.mat", {"u": np.zeros((2, 500)), "y": np.zeros((1, 500)), "fs": 10.0})
    write_dataset(good, tmp_path / "trunc")
    side = tmp_path / "trunc.json"
    side.write_text(side.read_text()[:-30])
    (tmp_path / "exists.csv").write_text("x")
    return tmp_path


CASES = [
    ("nan", ["info", "{d}/nan.csv", "--inputs", "a", "--outputs", "b"], "NaN"),
    ("ragged", ["info", "{d}/ragged.csv", "--inputs", "a", "--outputs", "b"], "fields but the header has"),
    ("unknown column", ["info", "{d}/plain.csv", "--inputs", "zz", "--outputs", "b"], "no column 'zz'"),
    ("non-uniform time", ["info", "{d}/nonuniform.csv", "--inputs", "a", "--outputs", "b"], "non-uniform"),
    ("(ny, N) array", ["info", "{d}/wide.mat", "--inputs", "u", "--outputs", "y"], "time-first"),
    ("dt <= 0", ["signal", "prbs", "--n", "100", "--dt", "0", "-o", "{d}/out"], "positive"),
    ("dt < 0 on read", ["info", "{d}/plain.csv", "--inputs", "a", "--outputs", "b", "--dt", "-1"], "dt"),
    ("unknown signal", ["signal", "wobble", "--n", "100", "--dt", "0.1", "-o", "{d}/out"], "unknown signal kind"),
    ("existing output", ["signal", "prbs", "--n", "100", "--dt", "0.1", "-o", "{d}/exists"], "--force"),
    ("truncated sidecar", ["info", "{d}/trunc"], "not valid JSON"),
    ("missing file", ["info", "{d}/nope.csv"], "does not exist"),
    ("unknown option", ["info", "{d}/good", "--bogus"], "unrecognized arguments"),
    ("unknown command", ["frobnicate"], "invalid choice"),
    ("bad samples", ["info", "{d}/good", "--samples", "x:y"], "START:STOP"),
]


@pytest.mark.parametrize("name, argv, match", CASES, ids=[c[0] for c in CASES])
def test_bad_input_gives_one_error_line_and_exit_2(capsys, files, name, argv, match):
    argv = [a.format(d=files) for a in argv]
    before = sorted(p.name for p in files.iterdir())
    code, out, err = run(capsys, argv)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    assert match in lines[0]
    assert "Traceback" not in err
    assert sorted(p.name for p in files.iterdir()) == before  # nothing written or left behind


def test_info_text_and_json(capsys, files):
    code, out, err = run(capsys, ["info", str(files / "good")])
    assert code == 0 and "N=50" in out and "dt=0.1" in out
    code, out, err = run(capsys, ["info", str(files / "good"), "--json"])
    d = json.loads(out)
    assert d["N"] == 50 and [c["name"] for c in d["channels"]] == ["a", "b"]
    assert d["channels"][1]["max"] == pytest.approx(1.0)


def test_signal_writes_a_dataset_deterministically(capsys, tmp_path):
    argv = ["signal", "multisine", "--n", "1024", "--dt", "0.01", "--nu", "2", "--band", "0,0.5", "--tones", "16",
            "--names", "p,q", "--unit", "V"]
    assert main(argv + ["-o", str(tmp_path / "a")]) == 0
    assert main(argv + ["-o", str(tmp_path / "b")]) == 0
    assert (tmp_path / "a.csv").read_bytes() == (tmp_path / "b.csv").read_bytes()
    code, out, _ = run(capsys, ["info", str(tmp_path / "a"), "--json"])
    d = json.loads(out)
    assert [c["name"] for c in d["channels"]] == ["p", "q"] and d["channels"][0]["unit"] == "V"
    assert main(argv + ["-o", str(tmp_path / "a"), "--force"]) == 0


def test_version(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    assert "sysid-workbench" in capsys.readouterr().out


def test_every_subcommand_has_help_with_an_example():
    parser = build_parser()
    sub = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
    assert set(COMMANDS) <= set(sub.choices)
    for name, p in sub.choices.items():
        text = p.format_help()
        assert "example" in text and f"sysid {name}" in text, name


def test_datasets_out_is_a_folder_created_if_missing_and_the_manifest_records_the_command(capsys, tmp_path):
    from sysid.cli.datasets import MANIFEST, command

    # the default invocation records what the shipped manifest says (tests/plants/test_shipped_datasets.py)
    assert command(None, "datasets", True) == command(None, "./datasets", True) == "sysid datasets --force"
    out = tmp_path / "new" / "ds"
    argv = ["datasets", "--plants", "swashplate_pump", "--out", str(out)]
    code, _, err = run(capsys, argv)
    assert code == 0, err
    first = (out / MANIFEST).read_bytes()
    assert json.loads(first)["command"] == f"sysid datasets --plants swashplate_pump --out {out}"
    assert len(list(out.glob("swashplate_pump_*.csv"))) == 3
    # the same arguments give the same bytes; --force is recorded when given
    code, _, err = run(capsys, [*argv, "--force"])
    assert code == 0, err
    assert json.loads((out / MANIFEST).read_text())["command"].endswith(f"--out {out} --force")
    code, _, err = run(capsys, argv)  # existing files: refused without --force, nothing changed
    assert code == 2 and "--force" in err and err.count("error:") == 1
    assert run(capsys, ["datasets", "--check", "--plants", "swashplate_pump", "--out", str(out)])[0] == 0


def test_datasets_bad_out(capsys, tmp_path):
    (tmp_path / "a_file").write_text("x")
    cases = [
        (["--out", "{d}/a_file"], "--out {d}/a_file is a file; give a folder"),
        (["--out", "{d}/a_file/sub"], "is a file, not a folder"),
        (["--check", "--out", "{d}/a_file"], "--out {d}/a_file is a file; give a folder"),
        # the --check hint repeats --out and --plants; no --force when there is nothing to replace
        (["--check", "--out", "{d}/missing"],
         "generate the datasets first (sysid datasets --plants swashplate_pump --out {d}/missing)"),
    ]
    for argv, match in cases:
        argv = ["datasets", "--plants", "swashplate_pump", *(a.format(d=tmp_path) for a in argv)]
        code, out, err = run(capsys, argv)
        lines = err.strip().splitlines()
        assert code == 2 and len(lines) == 1 and lines[0].startswith("error: ") and out == "", err
        assert match.format(d=tmp_path) in lines[0], lines[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a_file"] and (tmp_path / "a_file").read_text() == "x"
