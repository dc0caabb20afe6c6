"""``sysid validate``: a validated run, a failed verdict (exit 1), the error table (exit 2)."""

from __future__ import annotations

import json

import numpy as np
import pytest

import plants
from sysid.cli import main
from sysid.models import IdentifiedModel, save_model, statespace


@pytest.fixture
def with_toy(monkeypatch, toy):
    """Make the toy plant available to the command line as ``cltoy``."""
    original = plants.plant_class

    def plant_class(name):
        return type(toy) if name == "cltoy" else original(name)

    monkeypatch.setattr(plants, "plant_class", plant_class)
    return toy


@pytest.fixture
def files(tmp_path, toy_model, poor_model):
    good = save_model(toy_model, tmp_path / "toy.json")
    poor = save_model(poor_model, tmp_path / "poor.json")
    other = IdentifiedModel(
        sys=statespace(
            toy_model.A,
            toy_model.B,
            toy_model.C,
            toy_model.D,
            toy_model.dt,
            input_names=["Q"],
            output_names=["x", "Fs"],
        ),
        u0=toy_model.u0,
        y0=toy_model.y0,
    )
    wrong = save_model(other, tmp_path / "wrong.json")
    return {"good": str(good), "poor": str(poor), "wrong": str(wrong), "out": str(tmp_path / "report.json")}


@pytest.mark.parametrize("design", ["pid", "pole", "lqg"])
def test_validated_run(with_toy, files, capsys, design):
    code = main(
        [
            "validate",
            files["good"],
            "--plant",
            "cltoy",
            "--controller",
            design,
            "--controlled",
            "x",
            "--json",
            "-o",
            files["out"],
        ]
    )
    out = json.loads(capsys.readouterr().out)
    assert code == 0
    assert out["validated"] is True and out["stable"] is True
    for key in ("closed_loop_fit", "tracking_rms", "overshoot", "settling_time"):
        assert set(out[key]) == {"x"}
    # the default amplitude is the plant's typical scale of x (2 cm); fits measured 98-99 %
    assert out["closed_loop_fit"]["x"] >= 90.0
    report = json.loads(open(files["out"]).read())
    assert report["format"] == "sysid-closedloop/1" and report["plant"] == "cltoy" and report["design"] == design
    assert report["reference"]["amplitude"] == 0.02 and report["controller"]["inputs"] == ["F"]


def test_failed_verdict_exits_1_and_prints_the_table(with_toy, files, capsys):
    code = main(
        ["validate", files["poor"], "--plant", "cltoy", "--controller", "pole", "--controlled", "x", "-o", files["out"]]
    )
    out = capsys.readouterr().out
    assert code == 1
    assert "NOT VALIDATED" in out and "closed-loop fit" in out
    assert json.loads(open(files["out"]).read())["validated"] is False


def test_reference_options(with_toy, files, capsys):
    code = main(
        [
            "validate",
            files["good"],
            "--plant",
            "cltoy",
            "--controller",
            "pole",
            "--controlled",
            "x",
            "--reference",
            "prbs",
            "--duration",
            "6",
            "--hold",
            "0.5",
            "--amplitude",
            "0.01",
            "--seed",
            "4",
            "--json",
            "-o",
            files["out"],
        ]
    )
    out = json.loads(capsys.readouterr().out)
    assert code == 0 and out["samples"] == 300


@pytest.mark.parametrize(
    "args, match",
    [
        (["--plant", "nope"], "unknown plant 'nope'"),
        (["--model", "wrong"], "model/plant channel mismatch"),
        (["--controlled", "v"], "--controlled 'v' is not an output of the model"),
        ([], "the model has 2 outputs"),
        (["--controlled", "x", "--duration", "-1"], "--duration -1 must be a positive number"),
        (["--controlled", "x", "--phase-margin", "100"], "--phase-margin 100"),
        (["--controlled", "x", "--controller", "bogus"], "invalid choice: 'bogus'"),
        (["--controlled", "x", "--reference", "ramp"], "invalid choice: 'ramp'"),
        (["--controlled", "x", "--set", "gain"], "--set 'gain' must be KEY=VALUE"),
        (["--controlled", "x", "--set", "gain=2"], r"does not take the parameter\(s\) \['gain'\]"),
        (["--controlled", "x", "--measure", "x,q"], "--measure 'x,q' names outputs the model lacks"),
        (["--controlled", "x", "--measure", "Fs"], "--measure must include the controlled output"),
        (["--controlled", "x", "--seed", "-3"], "--seed: -3 is negative"),
        (["--controlled", "x", "--model", "missing"], "does not exist"),
        (["--controlled", "x", "--exists"], "exists; pass --force"),
        (["--controlled", "x", "--controller", "pid", "--crossover", "500"], "Nyquist"),
    ],
)
def test_errors(with_toy, files, capsys, tmp_path, args, match):
    args = list(args)
    model = files["good"]
    plant, controller = "cltoy", "pole"
    if "--model" in args:
        i = args.index("--model")
        model = files.get(args[i + 1], str(tmp_path / "missing.json"))
        del args[i : i + 2]
    if "--plant" in args:
        i = args.index("--plant")
        plant = args[i + 1]
        del args[i : i + 2]
    if "--controller" in args:
        i = args.index("--controller")
        controller = args[i + 1]
        del args[i : i + 2]
    out = tmp_path / "report.json"
    if "--exists" in args:
        args.remove("--exists")
        out = tmp_path / "exists.json"
        out.write_text("{}")
    code = main(["validate", model, "--plant", plant, "--controller", controller, *args, "-o", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    errors = [e for e in err if e.startswith("error:")]
    assert len(errors) == 1, err
    import re

    assert re.search(match, errors[0]), errors[0]
    if out.name == "report.json":
        assert not out.exists()
    else:
        assert out.read_text() == "{}"


def test_help_has_an_example(capsys):
    with pytest.raises(SystemExit):
        main(["validate", "--help"])
    assert "sysid validate servo.json" in capsys.readouterr().out


def test_designs_table_is_extensible(with_toy, files, capsys, monkeypatch, toy_model):
    """A design registered at run time is offered by --controller (how phase-2 designs plug in)."""
    from sysid.cli import build_parser
    from sysid.closedloop import DESIGNS, Design, PIDGains, pid

    monkeypatch.setitem(
        DESIGNS,
        "p-only",
        Design(
            "p-only",
            "a proportional controller",
            lambda m, p, q: pid(m, PIDGains(float(q.params["kp"])), controlled="x"),
            plants=("cltoy",),
            params=("kp",),
        ),
    )
    assert "p-only" in build_parser()._subparsers._group_actions[0].choices["validate"].format_help()
    code = main(
        [
            "validate",
            files["good"],
            "--plant",
            "cltoy",
            "--controller",
            "p-only",
            "--controlled",
            "x",
            "--set",
            "kp=20",
            "--duration",
            "8",
            "--json",
            "-o",
            files["out"],
        ]
    )
    out = json.loads(capsys.readouterr().out)
    # a P controller leaves an offset: the loops agree on it but tracking is poor
    assert code in (0, 1) and np.isfinite(out["closed_loop_fit"]["x"])
    assert out["tracking_rms"]["x"] > 1e-3
