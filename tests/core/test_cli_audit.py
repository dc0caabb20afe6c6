"""Bad input found by an audit of the command line (one line of error, exit 2, no output file),
and the persistent-excitation check behind two of the cases."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from sysid import _lti
from sysid.cli import main
from sysid.data import Experiment
from sysid.errors import IdentificationError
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
