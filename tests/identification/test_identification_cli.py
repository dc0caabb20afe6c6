"""``sysid identify``, ``sysid compare``, ``sysid resid``: results, JSON, warnings and bad input."""

from __future__ import annotations

import json

import numpy as np
import pytest

from sysid.cli import main
from sysid.data import Experiment
from sysid.io import write_dataset
from sysid.models import load_model


def _csv(path, u, y, dt=0.1, names=("u", "y")):
    t = dt * np.arange(len(u))
    rows = [f"t,{names[0]},{names[1]}"] + [
        f"{a!r},{b!r},{c!r}" for a, b, c in zip(t.tolist(), u.tolist(), y.tolist(), strict=True)
    ]
    path.write_text("\n".join(rows) + "\n")
    return path


def _system(N, seed, pole=0.9, noise=0.02):
    rng = np.random.default_rng(seed)
    u = rng.standard_normal(N)
    y = np.zeros(N)
    for t in range(2, N):
        y[t] = 2 * pole * 0.9 * y[t - 1] - 0.81 * pole**2 * y[t - 2] + u[t - 1] + 0.3 * u[t - 2]
    return u + 1.0, y + noise * y.std() * rng.standard_normal(N) + 4.0


@pytest.fixture
def files(tmp_path):
    u, y = _system(1200, 0)
    uv, yv = _system(800, 1)
    est = _csv(tmp_path / "est.csv", u, y)
    val = _csv(tmp_path / "val.csv", uv, yv)
    return tmp_path, est, val


def _run(capsys, argv):
    rc = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return rc, out, err


def test_identify_n4sid_json_and_compare(files, capsys):
    tmp, est, val = files
    model = tmp / "m.json"
    rc, out, err = _run(
        capsys, ["identify", est, "--inputs", "u", "--outputs", "y", "--val", val, "--json", "-o", model]
    )
    assert rc == 0, err
    d = json.loads(out)
    assert d["method"] == "moesp" or d["method"] == "n4sid"
    assert d["nx"] == load_model(model).nx and d["stable"] is True
    assert set(d["fit"]) >= {"estimation", "validation"} and d["fit"]["validation"]["y"] > 95
    assert "order_selection" in d and d["order_selection"]["chosen"] == d["nx"]
    m = load_model(model)
    assert m.u0[0] == pytest.approx(np.genfromtxt(est, delimiter=",", names=True)["u"].mean())
    rc, out, err = _run(capsys, ["compare", model, val, "--inputs", "u", "--outputs", "y", "--json"])
    assert rc == 0, err
    c = json.loads(out)
    # the CLI's compare is the library's: the same figure as stored at identification
    assert c["pooled_fit"]["y"] == pytest.approx(d["fit"]["validation"]["y"], rel=1e-12)
    rc, out, _ = _run(capsys, ["compare", model, val, "--inputs", "u", "--outputs", "y", "--kstep", "3"])
    assert rc == 0 and "3-step prediction" in out and "fit [%]" in out


@pytest.mark.parametrize(
    "method, extra",
    [
        ("arx", ["--na", "2", "--nb", "2", "--nk", "1"]),
        ("arx", []),  # structure search: delayest + arxstruc
        ("arx", ["--na", "2", "--nb", "2", "--arx-method", "iv4"]),
        ("cva", ["--order", "2"]),
        ("n4sid", ["--order", "2", "--horizon", "8,6", "--offset", "linear"]),
        ("pem", ["--order", "2"]),
        ("pem", ["--order", "2", "--focus", "prediction"]),
    ],
)
def test_identify_methods(files, capsys, method, extra):
    tmp, est, val = files
    model = tmp / f"{method}.json"
    rc, out, err = _run(
        capsys, ["identify", est, "--inputs", "u", "--outputs", "y", "--method", method, *extra, "-o", model]
    )
    assert rc == 0, err
    m = load_model(model)
    assert m.method in (method, "moesp") and "estimation fit" in out
    # second-order system, 2 % output noise: every method fits the estimation data closely, ARX
    # least squares a little less (output noise biases it; measured 93.9 %)
    assert m.fit["estimation"]["y"] > (92 if extra and extra[0] == "--na" and "iv4" not in extra else 95)


def test_resid_cli(files, capsys):
    tmp, est, val = files
    model = tmp / "m.json"
    assert _run(capsys, ["identify", est, "--inputs", "u", "--outputs", "y", "--order", "2", "-o", model])[0] == 0
    rc, out, err = _run(capsys, ["resid", model, val, "--inputs", "u", "--outputs", "y", "--json"])
    assert rc == 0, err
    d = json.loads(out)
    assert d["max_lag"] == 25 and len(d["lags"]) == 51
    assert set(d["autocorrelation"]) == {"y"} and set(d["cross_correlation"]) == {"y~u"}
    rc, out, _ = _run(capsys, ["resid", model, val, "--inputs", "u", "--outputs", "y", "--max-lag", "10"])
    assert rc == 0 and "chi2" in out


def test_unstable_model_is_flagged(tmp_path, capsys):
    rng = np.random.default_rng(3)
    u = rng.standard_normal(200)
    y = np.zeros(200)
    for t in range(1, 200):
        y[t] = 1.02 * y[t - 1] + u[t - 1]
    data = _csv(tmp_path / "unstable.csv", u, y)
    model = tmp_path / "m.json"
    rc, out, err = _run(
        capsys,
        [
            "identify",
            data,
            "--inputs",
            "u",
            "--outputs",
            "y",
            "--order",
            "1",
            "--offset",
            "none",
            "--json",
            "-o",
            model,
        ],
    )
    assert rc == 0
    d = json.loads(out)
    assert d["stable"] is False and d["spectral_radius"] > 1 and d["warnings"]
    assert err.count("warning: ") == 1 and "unstable" in err


def test_identify_dataset_and_val_samples(tmp_path, capsys):
    u, y = _system(1500, 4)
    exp = Experiment(
        u=u, y=y, dt=0.1, input_names=["valve"], output_names=["flow"], input_units=["V"], output_units=["l/s"]
    )
    write_dataset(exp, tmp_path / "rig")
    model = tmp_path / "m.json"
    rc, out, err = _run(
        capsys,
        [
            "identify",
            tmp_path / "rig",
            "--samples",
            "0:1000",
            "--val",
            tmp_path / "rig",
            "--val-samples",
            "1000:1500",
            "--order",
            "2",
            "--json",
            "-o",
            model,
        ],
    )
    assert rc == 0, err
    m = load_model(model)
    assert m.input_names == ("valve",) and m.output_units == ("l/s",) and m.dt == 0.1
    assert json.loads(out)["fit"]["validation"]["flow"] > 95


def _nan_csv(tmp_path):
    p = tmp_path / "nan.csv"
    p.write_text("t,u,y\n0,1,2\n0.1,,3\n0.2,1,2\n")
    return p


@pytest.mark.parametrize(
    "argv, match",
    [
        (["--order", "200"], "too large"),  # a 402-sample Hankel window on 1200 samples
        (["--order", "0"], "--order"),
        (["--order", "x"], "--order"),
        (["--method", "arx", "--na", "2"], "both --na and --nb"),
        (["--method", "arx", "--na", "2,1;1", "--nb", "1"], "rows of different lengths"),
        (["--method", "arx", "--order", "2"], "--order applies"),
        (["--method", "n4sid", "--na", "2", "--nb", "2"], "apply to --method arx"),
        (["--criterion", "val"], "needs validation data"),
        (["--criterion", "fpe"], "applies to --method arx"),
        (["--horizon", "a"], "--horizon"),
        (["--method", "magic"], "invalid choice"),
    ],
)
def test_identify_bad_options(files, capsys, argv, match):
    tmp, est, _ = files
    out_file = tmp / "bad.json"
    rc, out, err = _run(capsys, ["identify", est, "--inputs", "u", "--outputs", "y", *argv, "-o", out_file])
    assert rc == 2
    # one error line (progress lines may precede it on stderr), nothing on stdout, no file
    errors = [line for line in err.splitlines() if line.startswith("error:")]
    assert len(errors) == 1 and match in errors[0] and out == ""
    assert not out_file.exists()


def test_identify_bad_data(tmp_path, capsys):
    const = _csv(tmp_path / "const.csv", np.ones(300), np.arange(300.0))
    other = _csv(tmp_path / "other.csv", *_system(300, 5), names=("v", "y"))
    good = _csv(tmp_path / "good.csv", *_system(300, 6))
    cases = [
        (["identify", const, "--inputs", "u", "--outputs", "y"], "constant"),
        (["identify", _nan_csv(tmp_path), "--inputs", "u", "--outputs", "y"], "NaN"),
        (["identify", good, "--inputs", "u", "--outputs", "y", "--val", other], "no column 'u'"),
    ]
    for argv, match in cases:
        out_file = tmp_path / "x.json"
        rc, out, err = _run(capsys, [*argv, "-o", out_file])
        assert rc == 2 and err.count("error:") == 1 and match in err, err
        assert not out_file.exists()
    # a model applied to data with other channels
    model = tmp_path / "m.json"
    assert _run(capsys, ["identify", good, "--inputs", "u", "--outputs", "y", "--order", "2", "-o", model])[0] == 0
    rc, out, err = _run(capsys, ["compare", model, other, "--inputs", "v", "--outputs", "y"])
    assert rc == 2 and err.count("error:") == 1 and "channels" in err and out == ""
    # an existing output is not overwritten without --force
    rc, _, err = _run(capsys, ["identify", good, "--inputs", "u", "--outputs", "y", "--order", "2", "-o", model])
    assert rc == 2 and "--force" in err
    rc, _, err = _run(
        capsys, ["identify", good, "--inputs", "u", "--outputs", "y", "--order", "2", "-o", model, "--force"]
    )
    assert rc == 0


def test_help_has_examples(capsys):
    for cmd in ("identify", "compare", "resid"):
        with pytest.raises(SystemExit):
            main([cmd, "--help"])
        assert "example" in capsys.readouterr().out


def _one_error(rc, out, err, out_file):
    errors = [line for line in err.splitlines() if line.startswith("error:")]
    assert rc == 2 and len(errors) == 1 and out == "" and "Traceback" not in err, err
    assert not out_file.exists()
    return errors[0]


def test_auto_order_is_capped_on_a_short_record(files, capsys):
    # 30 samples cannot hold order 10's window: --order auto (the default) searches the orders the
    # record supports and says so, instead of refusing an order the user never gave
    tmp, est, _ = files
    model = tmp / "short.json"
    base = ["identify", est, "--inputs", "u", "--outputs", "y", "--samples", "0:30"]
    rc, out, err = _run(capsys, [*base, "--json", "-o", model])
    assert rc == 0, err
    sel = json.loads(out)["order_selection"]
    assert sel["orders"] == list(range(1, len(sel["orders"]) + 1)) and 1 <= len(sel["orders"]) < 10
    note = load_model(model).provenance["subspace"]["note"]
    assert f"1..{len(sel['orders'])}" in note and "not 1..10" in note and f"note: {note}" in err
    # the largest order kept fits, the next one does not
    from sysid import subspace
    from sysid.errors import IdentificationError
    from sysid.io import load_experiment

    exp = load_experiment(est, inputs="u", outputs="y", samples=slice(0, 30))
    n = len(sel["orders"])
    assert subspace.n4sid(exp, n).nx == n
    with pytest.raises(IdentificationError, match=f"order {n + 1} is too large"):
        subspace.n4sid(exp, n + 1)
    # explicit orders and candidate lists too large stay errors
    with pytest.raises(IdentificationError, match="order 10 is too large"):
        subspace.n4sid(exp, orders=range(1, 11))
    bad = model.with_name("x.json")
    line = _one_error(*_run(capsys, [*base, "--order", "10", "-o", bad]), bad)
    assert "order 10 is too large" in line
    # without a user horizon a long record keeps the default 1..10, and no note
    m = subspace.n4sid(load_experiment(est, inputs="u", outputs="y"))
    assert list(m.provenance["order_selection"]["orders"]) == list(range(1, 11))
    assert "note" not in m.provenance["subspace"]
    # a given horizon caps the default candidates at what it supports ((f - 1) ny, p ny)
    m = subspace.n4sid(load_experiment(est, inputs="u", outputs="y"), horizon=3)
    assert list(m.provenance["order_selection"]["orders"]) == [1, 2]
    assert "horizons p=3, f=3" in m.provenance["subspace"]["note"]
    # too short even for order 1: says so
    line = _one_error(*_run(capsys, ["identify", est, "--inputs", "u", "--outputs", "y", "--samples", "0:5",
                                     "-o", model.with_name("y.json")]), model.with_name("y.json"))
    assert "too short" in line and "order 1" in line and "order 10" not in line


def test_a_too_long_horizon_is_blamed_with_the_largest_that_fits(files, capsys):
    tmp, est, _ = files
    out_file = tmp / "h.json"
    base = ["identify", est, "--inputs", "u", "--outputs", "y", "-o", out_file]
    for horizon, order in (("5000", []), ("5000", ["--order", "2"]), ("5000,10", [])):
        line = _one_error(*_run(capsys, [*base, "--horizon", horizon, *order]), out_file)
        assert "order" not in line.split(";")[-1] and "too large" not in line, line
        given = "horizon 5000 " if "," not in horizon else "horizon p=5000, f=10 "
        assert given in line and "too long for the data" in line, line
    # the largest given: 1200 samples, 1 input and 1 output hold a window of (1200 + 1) // 5 = 240
    line = _one_error(*_run(capsys, [*base, "--horizon", "5000"]), out_file)
    assert line.endswith("use a horizon <= 120")
    line = _one_error(*_run(capsys, [*base, "--horizon", "5000,10"]), out_file)
    assert line.endswith("use horizons with p + f <= 240")
    assert _one_error(*_run(capsys, [*base, "--horizon", "121", "--order", "2"]), out_file).endswith("<= 120")
    rc, _, err = _run(capsys, [*base, "--horizon", "120", "--order", "2"])
    assert rc == 0, err


@pytest.mark.parametrize(
    "argv, match",
    [
        (["--val-samples", "0:100"], "--val-samples selects rows of the validation data; give --val"),
        (["--arx-method", "iv"], "--arx-method applies to --method arx only; leave it out with --method n4sid"),
        (["--method", "pem", "--arx-method", "ls"], "--arx-method applies to --method arx only"),
        (["--method", "arx", "--horizon", "5"], "--horizon applies to the subspace methods"),
        (["--focus", "prediction"], "--focus applies to --method pem only; leave it out with --method n4sid"),
        (["--method", "cva", "--focus", "simulation"], "--focus applies to --method pem only"),
        (["--method", "arx", "--focus", "prediction"], "--focus applies to --method pem only"),
        (["--weighting", "cva"], "--weighting applies to --method pem only"),
        (["--method", "moesp", "--weighting", "moesp"], "--method moesp is itself the weighting"),
        (["--method", "arx", "--weighting", "cva"], "--weighting applies to --method pem only"),
        (["--method", "arx", "--stable"], "--stable applies to n4sid, moesp and cva"),
        (["--method", "arx", "--feedthrough"], "give --nk 0"),
        (["--method", "arx", "--na", "2", "--nb", "2", "--criterion", "aic"], "--criterion picks the ARX orders"),
        (["--order", "2", "--criterion", "aic"], "--criterion picks the order of --order auto"),
        (["--order", "2", "--orders", "1..4"], "--orders lists the candidates of --order auto; leave it out with"),
        (["--method", "arx", "--orders", "1..4"], "--orders lists the candidates of --order auto"),
        (["--orders", "4..2"], "--orders '4..2' must hold positive orders"),
        (["--orders", "a..b"], "--orders 'a..b' must be a range 'A..B'"),
    ],
)
def test_options_the_method_ignores_are_refused(files, capsys, argv, match):
    tmp, est, val = files
    out_file = tmp / "ignored.json"
    argv = ["identify", est, "--inputs", "u", "--outputs", "y", *argv, "-o", out_file]
    assert match in _one_error(*_run(capsys, argv), out_file)
    # and were not refused because of their defaults: the same method without them runs
    # (checked for the ones whose defaults changed: --arx-method, --focus)
    if argv[-3] in ("iv", "prediction") and "arx" not in argv:
        assert _run(capsys, [a for a in argv if a not in ("--arx-method", "iv", "--focus", "prediction")])[0] == 0


def test_options_given_where_they_apply_still_run(files, capsys):
    tmp, est, val = files
    cases = [
        ["--method", "arx", "--na", "2", "--nb", "2", "--arx-method", "iv"],
        ["--method", "pem", "--order", "2", "--focus", "prediction", "--weighting", "cva", "--horizon", "8"],
        ["--val", val, "--val-samples", "0:400", "--criterion", "val"],
        ["--method", "arx", "--criterion", "aic"],
    ]
    for k, extra in enumerate(cases):
        argv = ["identify", est, "--inputs", "u", "--outputs", "y", *extra, "-o", tmp / f"ok{k}.json"]
        rc, _, err = _run(capsys, argv)
        assert rc == 0, (extra, err)


def test_orders_set_the_candidates_and_an_edge_choice_is_reported(files, capsys):
    """--orders sets the candidates; a search that ends on its largest one says so, once."""
    tmp, est, _ = files
    rc, out, err = _run(capsys, ["identify", est, "--inputs", "u", "--outputs", "y", "--orders", "1..1", "--json",
                                 "-o", tmp / "m1.json"])  # fmt: skip
    assert rc == 0, err
    assert json.loads(out)["nx"] == 1
    rc, out, err = _run(capsys, ["identify", est, "--inputs", "u", "--outputs", "y", "--orders", "1,2",
                                 "-o", tmp / "m2.json"])  # fmt: skip
    assert rc == 0 and "nx=2" in out
    assert err.count("picked its largest candidate, nx=2 (orders 1..2, by bic)") == 1, err
