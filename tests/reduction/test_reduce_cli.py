"""``sysid reduce``: reduced model files (names, dt, operating point, units), --json, the coordinate
syntax, and bad input (one error line, exit 2, no output file)."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

from reduction import balanced_reduction, freqresp
from sysid.cli import COMMANDS, main
from sysid.cli.reduce import parse_coord
from sysid.errors import OptionError
from sysid.models import IdentifiedModel, load_model, save_model, statespace


def run(capsys, argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture
def files(tmp_path, mk):
    """A continuous servo-like model with operating point and units, a sampled one, an unstable one."""
    servo = mk.servo_like()
    m = IdentifiedModel(
        sys=servo,
        x0=[0.05, 0.0, 1e-5, 2e-6],
        u0=[0.01],
        y0=[0.05, 0.0],
        input_units=("A",),
        output_units=("m", "m/s"),
        method="linearize",
    )
    save_model(m, tmp_path / "servo.json")
    save_model(m.replace(sys=mk.discretize(servo, 1e-4)), tmp_path / "servo_d.json")
    A = np.array([[0.0, 1.0, 0.0], [0.0, -1.0, 1.0], [0.0, 0.0, -100.0]])
    integ = statespace(
        A,
        [[0.0], [0.0], [100.0]],
        [[1.0, 0.0, 0.0]],
        [[0.0]],
        0,
        input_names=["u"],
        output_names=["p"],
        state_names=["p", "v", "i"],
    )
    save_model(integ, tmp_path / "integ.json")
    d = json.loads((tmp_path / "servo.json").read_text())
    d["state_names"] = ["x"] * len(d["A"])  # python-control would merge them into one state
    (tmp_path / "dup.json").write_text(json.dumps(d))
    (tmp_path / "data.csv").write_text("t,u,y\n0,0,0\n")
    (tmp_path / "exists.json").write_text("{}")
    return tmp_path


def test_reduce_is_a_registered_command():
    assert "reduce" in COMMANDS


@pytest.mark.parametrize("source", ["servo.json", "servo_d.json"])
def test_spa_writes_a_model_with_physical_states_and_the_operating_point(capsys, files, source):
    out = files / "r.json"
    code, stdout, err = run(capsys, ["reduce", files / source, "--method", "spa", "--fast", "xf", "-o", out])
    assert code == 0, err
    full, red = load_model(files / source), load_model(out)
    assert red.state_names == ("x", "v", "xv")  # a subset of the original names, in order
    assert red.dt == full.dt
    assert red.input_names == ("i",) and red.output_names == ("x", "v")
    np.testing.assert_array_equal(red.u0, [0.01])
    np.testing.assert_array_equal(red.y0, [0.05, 0.0])
    assert red.input_units == ("A",) and red.output_units == ("m", "m/s")
    np.testing.assert_array_equal(red.x0, [0.05, 0.0, 1e-5])  # the kept states' values
    assert red.method == "reduce-spa" and red.orders["nx"] == 3 and red.orders["nx_full"] == 4
    assert list(red.provenance["reduction"]["removed"]) == ["xf"]
    assert "epsilon" in stdout and "H-inf error" in stdout and "x " in stdout


def test_spa_order_picks_fast_states_by_participation(capsys, files):
    out = files / "r.json"
    code, stdout, _ = run(capsys, ["reduce", files / "servo.json", "--method", "spa", "--order", "2", "-o", out])
    assert code == 0
    assert load_model(out).state_names == ("x", "v")
    assert "fast states from participation factors: xv, xf" in stdout


def test_coordinates_on_the_command_line(capsys, files, mk):
    out = files / "r.json"
    argv = [
        "reduce",
        files / "servo.json",
        "--method",
        "spa",
        "--fast",
        "xf,eta",
        "--coord",
        "eta=v-0.5*xv",
        "-o",
        out,
    ]
    code, _, err = run(capsys, argv)
    assert code == 0, err
    red = load_model(out)
    assert red.state_names == ("x", "xv")
    from reduction import residualize

    ref = residualize(mk.servo_like(), ["xf", "eta"], coordinates={"eta": {"v": 1.0, "xv": -0.5}}).sys
    w = np.logspace(-1, 3, 20)
    np.testing.assert_allclose(freqresp(red.sys, w), freqresp(ref, w), rtol=1e-12)  # JSON keeps repr precision


@pytest.mark.parametrize("source", ["servo.json", "servo_d.json"])
def test_spa_manifold_on_the_command_line(capsys, files, source):
    out = files / "inv.json"
    argv = ["reduce", files / source, "--method", "spa", "--fast", "xf", "--manifold", "invariant", "--json", "-o", out]
    code, stdout, _ = run(capsys, argv)
    assert code == 0 and json.loads(stdout)["reduction"]["manifold"] == "invariant"
    full, red = load_model(files / source), load_model(out)
    assert red.state_names == ("x", "v", "xv") and red.dt == full.dt
    p = np.linalg.eigvals(np.asarray(full.sys.A))
    slow = p[np.argsort(np.abs(p - 1.0) if full.dt else np.abs(p))][:3]  # all but the flapper
    np.testing.assert_allclose(
        np.sort_complex(np.linalg.eigvals(np.asarray(red.sys.A))), np.sort_complex(slow), rtol=1e-9
    )


@pytest.mark.parametrize("method, order", [("bt", 2), ("bt-dc", 3)])
def test_balanced_methods_and_json(capsys, files, method, order):
    out = files / "r.json"
    code, stdout, _ = run(
        capsys, ["reduce", files / "servo_d.json", "--method", method, "--order", order, "--json", "-o", out]
    )
    assert code == 0
    d = json.loads(stdout)
    assert d["reduction"]["method"] == method and d["reduction"]["order"] == order
    assert d["reduction"]["kept"] == [f"bt{i + 1}" for i in range(order)]
    assert d["comparison"]["frequency"]["hinf_error"] <= d["reduction"]["error_bound"] * (1 + 1e-9)
    red = load_model(out)
    assert red.dt == 1e-4 and red.state_names == tuple(f"bt{i + 1}" for i in range(order))
    assert set(d["comparison"]["step"]["max_error_pct"]) == {"x", "v"}


def test_channel_scales_for_balancing_a_model_file(capsys, files):
    """--input-scales/--output-scales balance a model file in typical sizes (the library's
    input_scales/output_scales), and the comparison is in the same scales."""
    out = files / "r.json"
    argv = ["reduce", files / "servo.json", "--method", "bt", "--order", "2", "--output-scales", "0.01,0.1"]
    code, stdout, err = run(capsys, [*argv, "--input-scales", "0.02", "--json", "-o", out])
    assert code == 0, err
    ref = balanced_reduction(load_model(files / "servo.json").sys, 2, input_scales=[0.02], output_scales=[0.01, 0.1])
    np.testing.assert_allclose(freqresp(load_model(out).sys, [1.0, 30.0]), freqresp(ref.sys, [1.0, 30.0]), rtol=1e-9)
    d = json.loads(stdout)
    assert d["reduction"]["hsv"] == pytest.approx(list(ref.hsv), rel=1e-9)
    assert d["comparison"]["scales"] == {"inputs": {"i": 0.02}, "outputs": {"x": 0.01, "v": 0.1}}
    unscaled = balanced_reduction(load_model(files / "servo.json").sys, 2)
    assert not np.allclose(unscaled.hsv, ref.hsv)  # the option changes the balancing


def test_keep_unstable(capsys, files):
    out = files / "r.json"
    code, stdout, err = run(
        capsys,
        ["reduce", files / "integ.json", "--method", "bt", "--order", "2", "--keep-unstable", "-o", out],
    )
    assert code == 0, err
    assert load_model(out).state_names == ("bt1", "btu1")
    assert "1 unstable mode(s) kept" in stdout


@pytest.mark.parametrize(
    "text, name, combo",
    [
        ("eta=v-8.99*xv", "eta", {"v": 1.0, "xv": -8.99}),
        ("e = -2e-3*pL + xv", "e", {"pL": -2e-3, "xv": 1.0}),
        ("e=v*3-.5*v", "e", {"v": 2.5}),
        ("d=x1.a-1E+2*x2", "d", {"x1.a": 1.0, "x2": -100.0}),
    ],
)
def test_parse_coord(text, name, combo):
    n, c = parse_coord(text)
    assert n == name and c == pytest.approx(combo)


@pytest.mark.parametrize("text", ["eta", "=v", "eta=", "eta=v xv", "eta=v-*xv", "eta=2", "1a=v"])
def test_parse_coord_rejects(text):
    with pytest.raises(OptionError, match="--coord"):
        parse_coord(text)


CASES = [
    ("unknown state", ["{d}/servo.json", "--method", "spa", "--fast", "xq"], "unknown state"),
    (
        "all states",
        ["{d}/servo.json", "--method", "spa", "--fast", "x,v,xv,xf"],
        "keep at least one slow state",
    ),
    ("unstable without split", ["{d}/integ.json", "--method", "bt", "--order", "2"], "--keep-unstable"),
    ("singular A22", ["{d}/integ.json", "--method", "spa", "--fast", "p"], "singular"),
    ("fast with bt", ["{d}/servo.json", "--method", "bt", "--fast", "xf"], "--fast only applies to --method spa"),
    ("coord with bt", ["{d}/servo.json", "--method", "bt", "--order", "2", "--coord", "e=v"], "--coord only applies"),
    (
        "coord without fast",
        ["{d}/servo.json", "--method", "spa", "--order", "2", "--coord", "e=v"],
        "needs --fast",
    ),
    ("bad coord", ["{d}/servo.json", "--method", "spa", "--fast", "e", "--coord", "e=v+"], "--coord"),
    ("spa order too large", ["{d}/servo.json", "--method", "spa", "--order", "4"], r"1\.\.3"),
    ("bt order too large", ["{d}/servo.json", "--method", "bt", "--order", "9"], r"1\.\.4"),
    (
        "keep-unstable with spa",
        ["{d}/servo.json", "--method", "spa", "--fast", "xf", "--keep-unstable"],
        "bt and bt-dc",
    ),
    ("missing file", ["{d}/nope.json", "--method", "bt", "--order", "2"], "does not exist"),
    ("repeated names", ["{d}/dup.json", "--method", "bt", "--order", "2"], r"\['x'\] appear more than once"),
    ("folder", ["{d}", "--method", "bt", "--order", "2"], "is a folder"),
    ("data file", ["{d}/data.csv", "--method", "bt", "--order", "2"], "identify a model from it first"),
    (
        "coordinate twice",
        ["{d}/servo.json", "--method", "spa", "--fast", "e", "--coord", "e=v", "--coord", "e=x"],
        "defines 'e' twice",
    ),
    ("max-cond with bt", ["{d}/servo.json", "--method", "bt", "--order", "2", "--max-cond", "1e8"], "--max-cond only"),
    ("scales with spa", ["{d}/servo.json", "--method", "spa", "--fast", "xf", "--input-scales", "1"], "bt and bt-dc"),
    ("scales count", ["{d}/servo.json", "--method", "bt", "--order", "2", "--output-scales", "1"], "2 positive"),
    ("scales sign", ["{d}/servo.json", "--method", "bt", "--order", "2", "--input-scales", "-1"], "1 positive number"),
    ("scales text", ["{d}/servo.json", "--method", "bt", "--order", "2", "--input-scales", "a"], "comma-separated"),
    ("scales on a plant", ["servo_cylinder", "--method", "bt", "--order", "2", "--input-scales", "1"], "model files"),
    ("max-cond on a plant", ["servo_cylinder", "--method", "spa", "--split", "R2", "--max-cond", "1e8"], "model files"),
    (
        "both order and fast",
        ["{d}/servo.json", "--method", "spa", "--order", "2", "--fast", "xf"],
        "not allowed",
    ),
    ("no order or fast", ["{d}/servo.json", "--method", "bt"], "one of the arguments"),
    ("unknown method", ["{d}/servo.json", "--method", "pod", "--order", "2"], "invalid choice"),
    ("t-final", ["{d}/servo.json", "--method", "bt", "--order", "2", "--t-final", "-1"], "--t-final"),
    (
        "manifold with bt",
        ["{d}/servo.json", "--method", "bt", "--order", "2", "--manifold", "invariant"],
        "--manifold only applies",
    ),
    (
        "no invariant manifold",
        ["{d}/servo.json", "--method", "spa", "--fast", "v", "--manifold", "invariant"],
        "do not parametrise the full model's 3 slowest modes",
    ),
]


@pytest.mark.parametrize("name, argv, match", CASES, ids=[c[0] for c in CASES])
def test_bad_input_gives_one_error_line_and_exit_2(capsys, files, name, argv, match):
    out = files / "out.json"
    code, stdout, err = run(capsys, ["reduce", *[a.format(d=files) for a in argv], "-o", out])
    assert code == 2
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    assert re.search(match, lines[0]), lines[0]
    assert not out.exists() and stdout == ""


def test_existing_output_is_refused_before_any_work(capsys, files):
    target = files / "exists.json"
    code, _, err = run(capsys, ["reduce", files / "servo.json", "--method", "bt", "--order", "2", "-o", target])
    assert code == 2 and "--force" in err and target.read_text() == "{}"
    code, _, _ = run(
        capsys, ["reduce", files / "servo.json", "--method", "bt", "--order", "2", "-o", target, "--force"]
    )
    assert code == 0 and load_model(target).state_names == ("bt1", "bt2")
