"""Bad input found by an audit of the command line (one line of error, exit 2, no output file),
and the persistent-excitation check behind two of the cases."""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from sysid import _lti
from sysid.cli import main
from sysid.data import Experiment
from sysid.errors import DataError, IdentificationError
from sysid.io import write_dataset

DATASETS = Path(__file__).resolve().parents[2] / "datasets"


def run(capsys, argv):
    code = main(argv)
    out, err = capsys.readouterr()
    return code, out, err


def _one_error(err: str, match: str) -> None:
    lines = [ln for ln in err.strip().splitlines() if ln.startswith("error:")]
    assert len(lines) == 1 and match in lines[0], err
    assert "Traceback" not in err


@pytest.fixture
def sine(tmp_path):
    t = np.arange(2000) * 0.01
    u = np.sin(2 * np.pi * 1.3 * t)
    y = np.convolve(u, 0.1 * 0.9 ** np.arange(50))[: t.size]
    write_dataset(Experiment(u[:, None], y[:, None], 0.01, input_names=["u"], output_names=["y"]), tmp_path / "sine")
    return tmp_path / "sine"


@pytest.fixture(scope="module")
def servo_model(tmp_path_factory):
    """An order-4 N4SID model of the servo cylinder's position from its shipped PRBS record."""
    model = tmp_path_factory.mktemp("model") / "servo.json"
    assert main(["identify", str(DATASETS / "servo_cylinder_prbs"), "--inputs", "i", "--outputs", "x", "--order", "4",
                 "-o", str(model)]) == 0  # fmt: skip
    return model


def test_excitation_order_of_standard_signals():
    rng = np.random.default_rng(0)
    t = np.arange(4000)
    one = np.sin(0.3 * t)[:, None]
    three = (np.sin(0.3 * t) + np.sin(0.7 * t) + np.sin(1.9 * t))[:, None]
    assert _lti.excitation_order([one], 6) == 2
    assert _lti.excitation_order([three], 8) == 6
    assert _lti.excitation_order([rng.standard_normal((4000, 2))], 10) == 10
    with pytest.raises(IdentificationError, match="order 2 only"):
        _lti.check_excitation_order([one], 3, "nb=3")


@pytest.mark.parametrize(
    "extra, match",
    [
        (["--order", "8"], "persistently exciting of order 2 only"),
        (["--method", "arx", "--na", "6", "--nb", "6", "--nk", "1"], "nb=6 needs order 6"),
    ],
)
def test_identify_refuses_too_little_excitation(capsys, sine, tmp_path, extra, match):
    out = tmp_path / "m.json"
    code, _, err = run(capsys, ["identify", str(sine), "--inputs", "u", "--outputs", "y", *extra, "-o", str(out)])
    assert code == 2 and not out.exists()
    _one_error(err, match)


def test_a_sine_still_identifies_a_second_order_model(capsys, sine, tmp_path):
    out = tmp_path / "m.json"
    code, _, err = run(capsys, ["identify", str(sine), "--inputs", "u", "--outputs", "y", "--order", "2",
                                "-o", str(out)])  # fmt: skip
    assert code == 0 and out.exists(), err


def test_truncated_mat_file(capsys, tmp_path):
    (tmp_path / "junk.mat").write_text("notamat\n")
    code, _, err = run(capsys, ["info", str(tmp_path / "junk.mat"), "--inputs", "u", "--outputs", "y", "--dt", "1"])
    assert code == 2
    _one_error(err, "not a readable MATLAB file")


def test_negative_seed(capsys, tmp_path):
    code, _, err = run(capsys, ["generate", "servo_cylinder", "--seed", "-3", "--duration", "0.1",
                                "-o", str(tmp_path / "g")])  # fmt: skip
    assert code == 2 and not list(tmp_path.iterdir())
    _one_error(err, "-3 is negative")


def test_memory_error_is_a_one_line_error(capsys, tmp_path):
    code, _, err = run(capsys, ["signal", "gaussian", "--n", "100000000000", "--dt", "0.01",
                                "-o", str(tmp_path / "s")])  # fmt: skip
    assert code == 2 and not list(tmp_path.iterdir())
    _one_error(err, "not enough memory")


def test_idim_on_a_record_without_motion(capsys, tmp_path):
    t = np.arange(400) * 1e-3
    q = np.zeros_like(t)
    tau = np.random.default_rng(1).standard_normal(t.size)
    write_dataset(Experiment(tau[:, None], q[:, None], 1e-3, input_names=["tau"], output_names=["q"]),
                  tmp_path / "still")  # fmt: skip
    out = tmp_path / "f.json"
    code, _, err = run(capsys, ["fit", "idim", str(tmp_path / "still"), "--position", "q", "--torque", "tau",
                                "-o", str(out)])  # fmt: skip
    assert code == 2 and not out.exists()
    _one_error(err, "does not excite every term")


def test_run_out_is_a_file(capsys, tmp_path):
    (tmp_path / "afile").write_text("x")
    code, _, err = run(capsys, ["run", "--quick", "--plants", "bicycle", "--out", str(tmp_path / "afile")])
    assert code == 2
    _one_error(err, "is a file, not a folder")


def test_datasets_writes_nothing_when_one_file_exists(capsys, tmp_path):
    for ext in (".csv", ".json"):
        shutil.copy(DATASETS / f"bicycle_steps{ext}", tmp_path)
    before = sorted(p.name for p in tmp_path.iterdir())
    code, _, err = run(capsys, ["datasets", "--plants", "bicycle", "--out", str(tmp_path)])
    assert code == 2 and sorted(p.name for p in tmp_path.iterdir()) == before
    _one_error(err, "pass --force")


@pytest.mark.parametrize(
    "extra, match",
    [
        (["--threshold", "500"], "0 to 100"),
        (["--threshold", "-5"], "0 to 100"),
        (["--amplitude", "1e6"], "outside its range"),
    ],
)
def test_validate_checks_the_threshold_and_the_reference_range(capsys, tmp_path, servo_model, extra, match):
    out = tmp_path / "v.json"
    args = ["validate", str(servo_model), "--plant", "servo_cylinder", "--controller", "pid", *extra, "-o", str(out)]
    code, _, err = run(capsys, args)
    assert code == 2 and not out.exists()
    _one_error(err, match)


@pytest.mark.parametrize(
    "extra, match",
    [
        (["--test", "leakage", "--duration", "-1"], "--duration does not apply"),
        (["--test", "leakage", "--signal", "prbs", "--dt", "0.01"], "--signal, --dt do not apply"),
    ],
)
def test_generate_refuses_options_a_rig_test_ignores(capsys, tmp_path, extra, match):
    code, _, err = run(capsys, ["generate", "rotary_vane", *extra, "-o", str(tmp_path / "g")])
    assert code == 2 and not list(tmp_path.iterdir())
    _one_error(err, match)


def test_resid_refuses_a_constant_input(capsys, tmp_path, servo_model):
    t = np.arange(500) * 1e-3
    x = 1e-3 * np.sin(2 * np.pi * t)
    write_dataset(Experiment(np.full((500, 1), 0.01), x[:, None], 1e-3, input_names=["i"], output_names=["x"]),
                  tmp_path / "const")  # fmt: skip
    code, _, err = run(capsys, ["resid", str(servo_model), str(tmp_path / "const")])
    assert code == 2
    _one_error(err, "is constant over the record")


# ---------------------------------------------------------------------------------------------
# a second audit: inputs that gave wrong results silently, a traceback or an exhausted machine
# ---------------------------------------------------------------------------------------------
def _plain_csv(path, header="t,u,y", n=300):
    t = np.arange(n) * 0.01
    u = np.sin(3 * t) + np.random.default_rng(0).standard_normal(n)
    y = np.convolve(u, [0.0, 0.5, 0.3])[:n]
    np.savetxt(path, np.c_[t, u, y], delimiter=",", header=header, comments="")
    return path


def test_a_closed_output_pipe_ends_quietly():
    """The reader of stdout is gone before the command writes (as after `| head -1` on long
    output): one quiet exit with 141, no BrokenPipeError traceback. The read end is closed
    before the child starts, so its first write fails whatever the output's size (a pipe that
    is still open takes the few kB of these tables without complaint)."""
    import os
    import subprocess
    import sys

    r, w = os.pipe()
    os.close(r)
    try:
        proc = subprocess.run([sys.executable, "-m", "sysid", "plants", "vapor_compression", "--linearize"],
                              stdout=w, stderr=subprocess.PIPE, timeout=120)  # fmt: skip
    finally:
        os.close(w)
    err = proc.stderr.decode()
    assert proc.returncode == 141 and "Traceback" not in err and "BrokenPipe" not in err, (proc.returncode, err)


def test_duplicate_and_numeric_headers_are_refused(capsys, tmp_path):
    dup = _plain_csv(tmp_path / "dup.csv", header="t,y,y")
    code, _, err = run(capsys, ["info", str(dup), "--inputs", "y", "--outputs", "t"])
    assert code == 2
    _one_error(err, "has 2 columns named 'y' (columns 1, 2)")
    bare = tmp_path / "bare.csv"
    bare.write_text("0,1,2\n0.1,2,3\n0.2,3,5\n")
    code, _, err = run(capsys, ["info", str(bare), "--inputs", "1", "--outputs", "2", "--dt", "0.1"])
    assert code == 2
    _one_error(err, "starts with a row of numbers, not column names")


def test_a_model_saved_beside_its_plain_csv_leaves_the_csv_readable(capsys, tmp_path):
    data = _plain_csv(tmp_path / "train.csv")
    code, _, _ = run(capsys, ["identify", str(data), "--inputs", "u", "--outputs", "y", "--method", "arx", "-o",
                              str(tmp_path / "train.json")])  # fmt: skip
    assert code == 0
    code, _, err = run(capsys, ["compare", str(tmp_path / "train.json"), str(data), "--inputs", "u",
                                "--outputs", "y"])  # fmt: skip
    assert code == 0, err
    # the model beside the CSV is not an input of the next identify: --force replaces it
    code, _, err = run(capsys, ["identify", str(data), "--inputs", "u", "--outputs", "y", "--method", "arx", "-o",
                                str(tmp_path / "train.json"), "--force"])  # fmt: skip
    assert code == 0, err


def test_an_output_that_is_the_commands_input_is_refused_even_with_force(capsys, sine):
    before = {p: p.read_bytes() for p in (sine.with_suffix(".csv"), sine.with_suffix(".json"))}
    for out in (".json", ".csv"):
        code, _, err = run(capsys, ["identify", str(sine), "--method", "arx", "-o", str(sine.with_suffix(out)),
                                    "--force"])  # fmt: skip
        assert code == 2
        _one_error(err, "is an input of this command")
    assert {p: p.read_bytes() for p in before} == before
    code, _, err = run(capsys, ["identify", str(sine), "--method", "arx", "-o", str(sine.parent)])
    _one_error(err, "is a directory")


def test_dt_that_contradicts_a_mat_files_time_vector_is_refused(capsys, tmp_path):
    import scipy.io

    t = np.arange(200) * 0.01
    scipy.io.savemat(tmp_path / "r.mat", {"t": t, "u": np.sin(t), "y": np.cos(t)})
    code, _, err = run(capsys, ["info", str(tmp_path / "r.mat"), "--inputs", "u", "--outputs", "y", "--dt", "0.02"])
    assert code == 2
    _one_error(err, "differs from dt=0.02 s; leave --dt out")
    scipy.io.savemat(tmp_path / "s.mat", {"Ts": 0.01, "u": np.sin(t), "y": np.cos(t)})
    code, _, err = run(capsys, ["info", str(tmp_path / "s.mat"), "--inputs", "u", "--outputs", "y", "--dt", "0.02"])
    _one_error(err, "its Ts gives a sample time of 0.01 s, not dt=0.02 s")
    assert run(capsys, ["info", str(tmp_path / "s.mat"), "--inputs", "u", "--outputs", "y", "--dt", "0.01"])[0] == 0


def test_an_impossible_noise_covariance_in_a_model_file_is_refused(capsys, tmp_path, sine):
    import json

    assert run(capsys, ["identify", str(sine), "--method", "arx", "-o", str(tmp_path / "m.json")])[0] == 0
    d = json.loads((tmp_path / "m.json").read_text())
    d["noise_cov"] = [[-1.0]]
    (tmp_path / "bad.json").write_text(json.dumps(d))
    code, _, err = run(capsys, ["compare", str(tmp_path / "bad.json"), str(sine)])
    assert code == 2
    _one_error(err, "bad.json: noise_cov is not a covariance")


@pytest.mark.parametrize(
    "argv, match",
    [
        (["--duration", "0.5", "--dt", "1e-8"], "50,000,000 samples, more than the 5,000,000"),
        (["--duration", "1", "--signal", "prbs", "--band", "0,0.2"], "band applies to a multisine, not a prbs"),
        (["--duration", "1", "--signal", "prbs", "--freq", "5"], "freqs apply to a sine or a chirp"),
        (["--duration", "1", "--signal", "sine", "--freq", "0"], "leaves i constant over the 1000 samples"),
    ],
)
def test_generate_refuses_records_without_excitation_or_memory(capsys, tmp_path, argv, match):
    code, _, err = run(capsys, ["generate", "servo_cylinder", *argv, "-o", str(tmp_path / "g")])
    assert code == 2
    _one_error(err, match)
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize(
    "argv, match",
    [
        (["sine", "--freq", "0"], "the sine is constant over its 100 samples"),
        (["prbs", "--clock", "1000"], "the prbs is constant"),
        (["steps", "--hold", "500,600"], "the steps is constant"),
        (["gaussian", "--clock", "5"], "--clock applies to prbs, not to a gaussian"),
        (["gaussian", "--tones", "5"], "--tones applies to multisine, not to a gaussian"),
        (["rbs", "--method", "linear"], "--method applies to chirp, not to a rbs"),
    ],
)
def test_signal_refuses_constant_signals_and_foreign_options(capsys, tmp_path, argv, match):
    code, _, err = run(capsys, ["signal", *argv, "--n", "100", "--dt", "0.01", "-o", str(tmp_path / "s")])
    assert code == 2
    _one_error(err, match)
    assert not list(tmp_path.iterdir())


def test_plants_json_has_the_rig_settings_generate_help_points_to(capsys):
    import json

    code, out, _ = run(capsys, ["plants", "servo_cylinder", "--json"])
    assert code == 0
    rig = json.loads(out)["rig"]
    assert rig["dt"] == 1e-3 and rig["amplitude"] == {"i": 2e-3} and rig["clock"] == 5e-3
    assert rig["centering"] == {"i": ["x", 0.1]}


def test_plants_text_lists_splits_scales_and_the_centring_loop(capsys):
    """What --split, the scaled comparisons and the records' closed loop refer to, without --json."""
    code, out, _ = run(capsys, ["plants", "vapor_compression"])
    assert code == 0
    assert "splits (sysid reduce NAME --method spa --split SPLIT):" in out
    assert "  SP6 (default): slow Le1, Twe1, Twe2, Twc1, Twc2, Twc3; fast Pe, he2, Lc1, Pc, hc3" in out
    assert "  SP5-walls" in out and "typical +/-" in out
    assert "centring loop" not in out  # the VCC is open loop
    code, out, _ = run(capsys, ["plants", "servo_cylinder"])
    assert "closed loop: a centring loop i -= 0.1 * (x - x0)" in out and "R3 (not recommended)" in out


def test_a_repeated_warning_prints_once(capsys):
    from sysid.cli import _warning_printer

    show = _warning_printer()
    for _ in range(300):
        show(UserWarning("matrix is ill-conditioned"), UserWarning, "f.py", 1)
    show(UserWarning("another"), UserWarning, "f.py", 2)
    assert capsys.readouterr().err.splitlines() == ["warning: matrix is ill-conditioned", "warning: another"]


def test_small_cli_mends(capsys, tmp_path):
    code, _, err = run(capsys, ["plants", "--linearize"])
    assert code == 2
    _one_error(err, "--linearize needs a plant name")
    (tmp_path / "ct.csv").write_text("t,u,y\n0,1,2\n0,2,3\n0,3,4\n")
    code, _, err = run(capsys, ["info", str(tmp_path / "ct.csv"), "--inputs", "u", "--outputs", "y"])
    assert code == 2
    _one_error(err, "the time column does not increase at row 1")
    # inputs near 1e160 overflowed the RMS used by the excitation check (order 0 reported)
    u = np.random.default_rng(0).standard_normal((2000, 1))
    assert _lti.excitation_order([1e160 * u], 8) == _lti.excitation_order([u], 8) == 8


def test_plain_csv_messages_name_the_file_and_the_row(capsys, tmp_path):
    (tmp_path / "inf.csv").write_text("t,u,y\n0,1,2\n0.1,inf,3\n0.2,3,4\n")
    code, _, err = run(capsys, ["info", str(tmp_path / "inf.csv"), "--inputs", "u", "--outputs", "y"])
    assert code == 2
    _one_error(err, "inf.csv column 'u' has an empty, NaN or infinite value at data row 2")
    assert "--samples START:STOP" in err  # and how to get past it
    (tmp_path / "semi.csv").write_text("t;u;y\n0;1;2\n0.1;2;3\n")
    code, _, err = run(capsys, ["info", str(tmp_path / "semi.csv"), "--inputs", "u", "--outputs", "y"])
    assert code == 2
    _one_error(err, "semi.csv is separated by ';', not ','")
    _plain_csv(tmp_path / "plain.csv")
    code, _, err = run(capsys, ["info", str(tmp_path / "plain"), "--inputs", "u", "--outputs", "y"])
    assert code == 2
    _one_error(err, "plain.csv has no sidecar plain.json; give")


def test_a_given_dt_that_agrees_with_the_file_is_used_as_given(tmp_path):
    from sysid.io import load_experiment

    t = 1000.0 + np.arange(100) * 0.001
    np.savez(tmp_path / "r.npz", t=t, u=np.sin(t), y=np.cos(t))
    e = load_experiment(tmp_path / "r.npz", inputs="u", outputs="y", dt=0.001)
    assert e.dt == 0.001 and e.t0 == 1000.0


def test_a_tiny_asymmetry_of_noise_cov_is_rounding_not_an_error():
    from sysid.models import IdentifiedModel, statespace

    G = statespace(np.eye(2) * 0.5, np.ones((2, 1)), np.eye(2), np.zeros((2, 1)), 1.0)
    m = IdentifiedModel(sys=G, noise_cov=[[1.0, 1e-12], [1.0000001e-12, 1.0]])
    assert m.noise_cov[0, 1] == 1e-12


def test_datasets_check_elsewhere_points_to_the_shipped_set(capsys, tmp_path, monkeypatch):
    """Outside the repository, ``--check`` names the shipped folder instead of only "generate them here"."""
    from pathlib import Path

    monkeypatch.chdir(tmp_path)
    code, _, err = run(capsys, ["datasets", "--check"])
    assert code == 2
    shipped = Path(__file__).resolve().parents[2] / "datasets"
    _one_error(err, f"to check the shipped set, give --out {shipped}")
    assert not list(tmp_path.iterdir())


def test_an_unknown_option_points_to_the_commands_own_help(capsys):
    code, _, err = run(capsys, ["plants", "--bogus"])
    assert code == 2
    _one_error(err, "unrecognized arguments: --bogus (see 'sysid plants --help')")


def test_channels_can_be_read_from_columns_of_other_names(capsys, tmp_path):
    """A benchmark's estimation and test columns in one file (cascaded tanks: uEst, uVal, ..., Ts on
    the first row only): identify on one pair, score on the other under the model's channel names."""
    from sysid.io import load_experiment

    src = Path(__file__).resolve().parents[2] / "datasets" / "real" / "cascaded_tanks" / "dataBenchmark.csv"
    e = load_experiment(src, inputs="u=uVal", outputs="y=yVal")
    a = np.genfromtxt(src, delimiter=",", names=True)
    assert e.input_names == ("u",) and e.output_names == ("y",) and e.dt == 4.0  # the Ts column
    np.testing.assert_array_equal(e.u[:, 0], a["uVal"])
    assert e.meta["renamed"] == {"u": "uVal", "y": "yVal"}
    model = tmp_path / "ct.json"
    assert run(capsys, ["identify", str(src), "--inputs", "u=uEst", "--outputs", "y=yEst", "-o", str(model)])[0] == 0
    code, out, _ = run(capsys, ["compare", str(model), str(src), "--inputs", "u=uVal", "--outputs", "y=yVal"])
    fit = float(re.search(r"^y\s+(-?\d+\.\d+)", out, re.M).group(1))
    assert code == 0 and 60.0 < fit < 75.0, out  # measured 65.0 % (nx = 3, the tanks overflow)
    for spec, match in (("u=", "must be NAME or CHANNEL=COLUMN"), ("u=uEst,u=uVal", "are given twice")):
        code, _, err = run(capsys, ["info", str(src), "--inputs", spec, "--outputs", "y=yVal"])
        assert code == 2
        _one_error(err, match)
    with pytest.raises(DataError, match="its Ts column gives a sample time of 4 s, not dt=1 s"):
        load_experiment(src, inputs="u=uVal", outputs="y=yVal", dt=1.0)
