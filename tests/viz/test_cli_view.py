"""``sysid view``: bad input and machines without a display or a Vulkan driver give one ``error:``
line, exit status 2 and no output file; nothing here starts a viewer."""

from __future__ import annotations

import shlex
import socket

import pytest

from sysid.cli import main
from sysid.viz import viewer


@pytest.fixture
def files(tmp_path, record):
    """A run folder, a folder without a record, files that are not records, an existing screenshot."""
    run = tmp_path / "runs" / "r1"
    run.mkdir(parents=True)
    (run / "workbench.rrd").write_bytes(record.path.read_bytes())
    (tmp_path / "empty").mkdir()
    (tmp_path / "notes.rrd").write_text("not a record\n")
    (tmp_path / "shots").mkdir()
    (tmp_path / "shots" / "old.png").write_bytes(b"mine")
    (tmp_path / "shots" / "older_servo.png").write_bytes(b"mine")
    return tmp_path


@pytest.fixture
def busy_port():
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        s.listen(1)
        yield s.getsockname()[1]


CASES = [
    ("missing run", ["view", "{d}/runs/nope"], "does not exist"),
    ("folder without record", ["view", "{d}/empty"], "holds no workbench.rrd"),
    ("not a record", ["view", "{d}/notes.rrd"], "is not a Rerun record"),
    ("screenshot not png", ["view", "{d}/runs/r1", "--screenshot", "{d}/shots/x.jpg"], "must end in .png"),
    ("screenshot folder missing", ["view", "{d}/runs/r1", "--screenshot", "{d}/nope/x.png"], "does not exist"),
    ("existing screenshot", ["view", "{d}/runs/r1", "--screenshot", "{d}/shots/old.png"], "--force"),
    ("existing view screenshot", ["view", "{d}/runs/r1", "--screenshot", "{d}/shots/older.png"], "--force"),
    ("port 0", ["view", "{d}/runs/r1", "--screenshot", "{d}/shots/new.png", "--port", "0"], "1..65535"),
    ("port too large", ["view", "{d}/runs/r1", "--screenshot", "{d}/shots/new.png", "--port", "70000"], "1..65535"),
    ("port in use", ["view", "{d}/runs/r1", "--screenshot", "{d}/shots/new.png", "--port", "{busy}"], "in use"),
    ("negative timeout", ["view", "{d}/runs/r1", "--screenshot", "{d}/shots/new.png", "--timeout", "-1"], "positive"),
    ("nan timeout", ["view", "{d}/runs/r1", "--screenshot", "{d}/shots/new.png", "--timeout", "nan"], "positive"),
    ("json without screenshot", ["view", "{d}/runs/r1", "--json"], "--screenshot"),
    ("no run", ["view"], "required: RUN"),
]


@pytest.mark.parametrize("name, argv, match", CASES, ids=[c[0] for c in CASES])
def test_bad_input_gives_one_error_line_and_exit_2(capsys, files, busy_port, name, argv, match):
    before = sorted(p.name for p in (files / "shots").iterdir())
    code = main([a.format(d=files, busy=busy_port) for a in argv])
    out, err = capsys.readouterr()
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and match in lines[0], err
    assert out == ""
    assert sorted(p.name for p in (files / "shots").iterdir()) == before  # nothing written
    assert (files / "shots" / "old.png").read_bytes() == b"mine"


def test_no_display_says_so_with_the_command(capsys, files, monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr(viewer.sys, "platform", "linux")
    code = main(["view", str(files / "runs" / "r1"), "--port", "9999"])
    out, err = capsys.readouterr()
    assert code == 2 and out == ""
    (line,) = err.strip().splitlines()
    assert line.startswith("error: no display")
    cmd = shlex.split(line.split("run: ", 1)[1])
    assert cmd == [str(viewer.rerun_executable()), "--bind", "127.0.0.1", "--port", "9999",
                   str(files / "runs" / "r1" / "workbench.rrd")]  # fmt: skip


def test_without_vulkan_the_render_refuses_in_one_line(capsys, files, monkeypatch):
    """A loader that cannot be found: the probe reports it (the real probe, on a bogus library name)."""
    probe = viewer._VULKAN_PROBE
    monkeypatch.setattr(viewer, "_VULKAN_PROBE", probe.replace("sys.argv[1]", "'libvulkan-absent.so.9'"))
    code = main(["view", str(files / "runs" / "r1"), "--screenshot", str(files / "shots" / "new.png")])
    out, err = capsys.readouterr()
    assert code == 2 and out == ""
    (line,) = [ln for ln in err.strip().splitlines() if ln.startswith("error: ")]
    assert "no Vulkan driver" in line and "mesa-vulkan-drivers" in line
    assert not (files / "shots" / "new.png").exists()


def test_help_has_an_example(capsys):
    with pytest.raises(SystemExit):
        main(["view", "--help"])
    assert "sysid view runs/demo --screenshot" in capsys.readouterr().out
