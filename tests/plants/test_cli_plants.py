"""The plant commands: sysid plants, sysid generate, sysid datasets."""

from __future__ import annotations

import json
import warnings

import pytest

from plants import get_plant, plant_names
from plants.standard import RECORDS, standard_experiment
from sysid.cli import main
from sysid.cli.datasets import MANIFEST
from sysid.errors import SamplingWarning
from sysid.io import read_dataset


def run(capsys, argv):
    code = main(argv)
    out, err = capsys.readouterr()
    return code, out, err


def test_plants_lists_every_registered_plant(capsys):
    code, out, _ = run(capsys, ["plants", "--json"])
    assert code == 0
    names = [p["name"] for p in json.loads(out)["plants"]]
    assert names == list(plant_names())
    assert {"servo_cylinder", "rotary_vane", "swashplate_pump", "vapor_compression", "quarter_car"} <= set(names)


def test_plants_describes_one_with_sources_and_poles(capsys):
    code, out, _ = run(capsys, ["plants", "servo_cylinder", "--linearize", "--json"])
    assert code == 0
    d = json.loads(out)
    assert [s["name"] for s in d["states"]] == ["x", "v", "pL", "xv", "xf", "vf"]
    assert all(p["unit"] and p["source"] for p in d["parameters"])
    assert d["default_split"] == "R4" and d["splits"]["R3"]["recommended"] is False
    # PLANTS.md section 1: the oil column at -7.06 +/- 460.2j (within 1 %, as the plant's tests)
    oil = [p for p in d["poles"] if 400 < abs(p["im"]) < 500]
    assert oil and abs(oil[0]["abs"] - 460.25) / 460.25 < 0.01
    code, out, _ = run(capsys, ["plants", "servo_cylinder"])
    assert code == 0 and "parameters (source" in out and "seed 002" in out


def test_generate_writes_a_reproducible_dataset(capsys, tmp_path):
    argv = ["generate", "swashplate_pump", "--signal", "prbs", "--duration", "0.5", "--seed", "3"]
    assert main([*argv, "-o", str(tmp_path / "a")]) == 0
    assert main([*argv, "-o", str(tmp_path / "b")]) == 0
    assert (tmp_path / "a.csv").read_bytes() == (tmp_path / "b.csv").read_bytes()
    assert (tmp_path / "a.json").read_bytes() == (tmp_path / "b.json").read_bytes()
    e = read_dataset(tmp_path / "a")
    assert e.N == 500 and e.input_names == ("V", "A_o") and e.state_names == ("i", "theta", "omega", "P")
    assert e.meta["signal"]["seed"] == 3 and e.meta["plant"]["name"] == "swashplate_pump"
    capsys.readouterr()


def test_generate_rig_test(capsys, tmp_path):
    assert main(["generate", "servo_cylinder", "--test", "leakage", "-o", str(tmp_path / "leak")]) == 0
    e = read_dataset(tmp_path / "leak")
    assert {"pressure", "flow"} <= set(e.output_names)
    capsys.readouterr()


CASES = [
    ("unknown plant", ["generate", "nope", "-o", "{d}/x"], "unknown plant"),
    ("amplitude beyond the limits", ["generate", "servo_cylinder", "--amplitude", "i=0.05", "-o", "{d}/x"],
     "exceeds the input limits"),
    ("unknown input", ["generate", "servo_cylinder", "--amplitude", "j=0.001", "-o", "{d}/x"], "has no input 'j'"),
    ("duration <= 0", ["generate", "servo_cylinder", "--duration", "0", "-o", "{d}/x"], "--duration"),
    ("dt <= 0", ["generate", "servo_cylinder", "--dt", "-1", "-o", "{d}/x"], "--dt"),
    ("unknown signal", ["generate", "servo_cylinder", "--signal", "noise", "-o", "{d}/x"], "unknown signal"),
    ("sine without a frequency", ["generate", "servo_cylinder", "--signal", "sine", "-o", "{d}/x"], "--freq"),
    ("no such protocol", ["generate", "swashplate_pump", "--test", "friction", "-o", "{d}/x"], "no friction test"),
    ("existing output", ["generate", "servo_cylinder", "--duration", "0.1", "-o", "{d}/exists"], "--force"),
    ("missing folder", ["generate", "servo_cylinder", "--duration", "0.1", "-o", "{d}/no/x"], "does not exist"),
    ("snr with ideal sensors", ["generate", "bicycle", "--snr", "20", "--ideal-sensors", "-o", "{d}/x"],
     "give one of them"),
    ("unknown plant to describe", ["plants", "nope"], "unknown plant"),
    ("datasets of an unknown plant", ["datasets", "--plants", "nope", "--out", "{d}"], "unknown plant"),
    ("datasets check without a manifest", ["datasets", "--check", "--out", "{d}"], "MANIFEST.json does not exist"),
]


@pytest.mark.parametrize("name, argv, match", CASES, ids=[c[0] for c in CASES])
def test_bad_input(capsys, tmp_path, name, argv, match):
    (tmp_path / "exists.csv").write_text("x")
    before = sorted(p.name for p in tmp_path.iterdir())
    code, _, err = run(capsys, [a.format(d=tmp_path) for a in argv])
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert code == 2 and len(lines) == 1 and lines[0].startswith("error: ") and match in lines[0], err
    assert sorted(p.name for p in tmp_path.iterdir()) == before


def test_coarse_dt_warns_with_the_bandwidth(capsys, tmp_path):
    # the servo's outputs reach about 74 Hz (its -3 dB bandwidth); 10 ms sampling (50 Hz Nyquist) aliases it
    with warnings.catch_warnings():
        warnings.simplefilter("default", SamplingWarning)
        code, _, err = run(capsys, ["generate", "servo_cylinder", "--dt", "0.01", "--duration", "1", "--clock",
                                    "0.01", "-o", str(tmp_path / "coarse")])
    assert code == 0
    warn = [ln for ln in err.splitlines() if ln.startswith("warning: ")]
    assert len(warn) == 1 and "bandwidth" in warn[0] and "Hz" in warn[0]


def test_datasets_regenerate_and_check(capsys, tmp_path):
    # the pump only: its three records take about a second; the manifest names exactly its files
    assert main(["datasets", "--plants", "swashplate_pump", "--out", str(tmp_path)]) == 0
    manifest = json.loads((tmp_path / MANIFEST).read_text())
    assert sorted(manifest["files"]) == sorted(f"swashplate_pump_{r}.{ext}" for r in RECORDS for ext in ("csv", "json"))
    assert main(["datasets", "--check", "--plants", "swashplate_pump", "--out", str(tmp_path)]) == 0
    # the files are the standard records
    e = read_dataset(tmp_path / "swashplate_pump_prbs")
    assert e.equals(standard_experiment(get_plant("swashplate_pump"), "prbs"))
    # a tampered file is found
    p = tmp_path / "swashplate_pump_steps.json"
    p.write_text(p.read_text().replace('"N"', '"N" ', 1))
    assert main(["datasets", "--check", "--plants", "swashplate_pump", "--out", str(tmp_path)]) == 1
    capsys.readouterr()
