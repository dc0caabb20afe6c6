"""``sysid validate`` with the papers' designs: flatness, skyhook and pid-de, and their refusals."""

from __future__ import annotations

import json
import re
import warnings

import numpy as np
import pytest

from plants import get_plant
from sysid.cli import main
from sysid.closedloop import cases
from sysid.closedloop.skyhook import identify_actuator
from sysid.curves import fit_friction, fit_leakage, save_curvefit
from sysid.errors import StabilityWarning
from sysid.models import save_model


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("plant_cli")
    with warnings.catch_warnings():
        # the vane and the car integrate (psi; the road height): N4SID's unit-circle pole warns
        warnings.simplefilter("ignore", StabilityWarning)
        vane = get_plant("rotary_vane")
        out = {
            "vane": save_model(cases.identify(vane), d / "vane.json"),
            "pump": save_model(cases.identify(get_plant("swashplate_pump")), d / "pump.json"),
            "car": save_model(identify_actuator(get_plant("quarter_car")), d / "car.json"),
            "car_plain": save_model(cases.identify(get_plant("quarter_car")), d / "car_plain.json"),
        }
    # friction and leakage curves fitted to the vane's own laws (the rig tests are exercised in
    # test_plant_vane.py; here the command line only reads the files)
    w = np.array([s * m for m in (0.2, 0.3, 0.5, 0.8, 1.2, 1.6, 2.0) for s in (1, -1)])
    p = np.linspace(-9e6, 9e6, 13)
    fr = fit_friction(w, vane.friction_torque(w), units=("rad/s", "N m"))
    lk = fit_leakage(p, vane.leakage_flow(p), degree=3, units=("Pa", "m^3/s"))
    out["friction"] = save_curvefit(fr, d / "friction.json")
    out["leakage"] = save_curvefit(lk, d / "leakage.json")
    return {k: str(v) for k, v in out.items()}


def _run(capsys, *args):
    code = main(["validate", *args, "--json"])
    return code, json.loads(capsys.readouterr().out)


def test_flatness(files, tmp_path, capsys):
    code, out = _run(capsys, files["vane"], "--plant", "rotary_vane", "--controller", "flatness", "--input", "U",
                     "--set", f"friction={files['friction']}", "--set", f"leakage={files['leakage']}",
                     "--amplitude", "0.2", "-o", str(tmp_path / "r.json"))  # fmt: skip
    assert code == 0 and out["validated"] and out["stable"]
    # the default run is the case's: 4 levels of 1 s, each step a 0.5 s 7th-order transition;
    # measured fit 94.8 %, share 99.5 %, overshoot 0.05 % of the 0.2 rad steps
    assert out["samples"] == 4000 and out["closed_loop_fit"]["psi"] >= 90.0
    assert out["feedforward_share"] >= 90.0
    assert out["overshoot"]["psi"] < 5.0
    report = json.loads(open(tmp_path / "r.json").read())
    assert report["controller"]["kind"] == "flatness" and report["controller"]["trajectory"]["transition"] == 0.5


def test_skyhook(files, tmp_path, capsys):
    code, out = _run(capsys, files["car"], "--plant", "quarter_car", "--controller", "skyhook", "--input", "i",
                     "--controlled", "d", "--ideal-sensors", "-o", str(tmp_path / "r.json"))  # fmt: skip
    t = out["transmissibility"]
    # 24 s of road; the emulated damper within 10 % of the ideal to 1 Hz, far off at 15 Hz
    assert out["samples"] == 24000 and out["stable"]
    assert t["band_10pct"] >= 1.0 and t["max_error_15Hz"] > 1.0
    for key in ("validated", "closed_loop_fit", "tracking_rms", "overshoot", "settling_time"):
        assert key in out
    # the verdict compares the plant's deflection with the identified model's under the same road:
    # the model's road-to-deflection channel (oil compliance, a tiny signal) is poorly identified,
    # so the deflections differ and the model is not validated (exit 1)
    assert code == 1 and out["validated"] is False


def test_skyhook_mpc(files, tmp_path, capsys):
    """The 15 Hz emulation from the command line: the car's physics identified from the rig's records,
    the predictive law on it, scored against that identified car under the same road."""
    code, out = _run(capsys, files["car"], "--plant", "quarter_car", "--controller", "skyhook-mpc", "--input", "i",
                     "--controlled", "d", "--ideal-sensors", "-o", str(tmp_path / "r.json"))  # fmt: skip
    t = out["transmissibility"]
    # measured: within 10 % of the ideal damper to the road's last line (20 Hz), 0.64 % at most to
    # 15 Hz; the identified car predicts the plant's deflection (closed-loop fit 99.8 %). With the
    # rig's sensors (no --ideal-sensors): 10 % to 12.5 Hz, 21 % at most to 15 Hz
    assert code == 0 and out["validated"] and out["stable"]
    assert t["max_error_15Hz"] <= 0.02 and t["band_10pct"] == pytest.approx(20.0)  # the acceptance: 0.10
    assert out["closed_loop_fit"]["d"] >= 98.0
    report = json.loads(open(tmp_path / "r.json").read())
    assert report["controller"]["kind"] == "skyhook-mpc" and set(report["controller"]["fit"]["params"]) >= {"gamma"}
    assert report["controller"]["estimator"] == "ekf" and set(report["controller"]["sensors"]) == {"d", "a_s", "a_u",
                                                                                                   "tyre", "F"}


def test_pid_de(files, tmp_path, capsys):
    code, out = _run(capsys, files["pump"], "--plant", "swashplate_pump", "--controller", "pid-de", "--amplitude",
                     "0.035", "--set", "maxiter=2", "--set", "popsize=3", "-o", str(tmp_path / "r.json"))  # fmt: skip
    report = json.loads(open(tmp_path / "r.json").read())
    design = report["controller"]["design"]
    # a short search (3 x 3 candidates, 3 generations) at the three default pressures
    assert design["nfev"] == 27 and design["pressures"] == [3.5e6, 7e6, 10.5e6]
    assert code == 0 and out["validated"]


@pytest.mark.parametrize(
    "model, args, match",
    [
        ("vane", ["--plant", "servo_cylinder", "--controller", "flatness"], "model/plant channel mismatch"),
        ("pump", ["--plant", "swashplate_pump", "--controller", "flatness", "--input", "V"],
         "applies to rotary_vane, not to swashplate_pump"),
        ("vane", ["--plant", "rotary_vane", "--controller", "flatness", "--input", "U", "--set", "friction=f.json"],
         "give both --set friction=FILE and --set leakage=FILE"),
        ("car_plain", ["--plant", "quarter_car", "--controller", "skyhook"], r"lacks \['a_u', 'F'\]"),
        ("pump", ["--plant", "swashplate_pump", "--controller", "pid-de", "--set", "pressures=a,b"],
         "must be comma-separated numbers"),
        ("pump", ["--plant", "swashplate_pump", "--controller", "pid-de", "--set", "pressures=0.01"], "outside"),
        ("pump", ["--plant", "swashplate_pump", "--controller", "pid-de", "--set", "maxiter=0"], "maxiter"),
        ("car", ["--plant", "quarter_car", "--controller", "skyhook", "--input", "i", "--controlled", "d",
                 "--duration", "4"], "at least two road periods"),
    ],
)  # fmt: skip
def test_errors(files, tmp_path, capsys, model, args, match):
    out = tmp_path / "report.json"
    code = main(["validate", files[model], *args, "-o", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    errors = [e for e in err if e.startswith("error:")]
    assert code == 2
    assert len(errors) == 1, err
    assert re.search(match, errors[0]), errors[0]
    assert not out.exists()
