"""The record rendered headless (software Vulkan): every view healthy, every time-series view
showing its series in their colours, every tab and view captured; render errors are reported.

Skips with the reason when the machine has no Vulkan driver (``.ci/run`` installs
``mesa-vulkan-drivers libvulkan1``).
"""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np
import pytest

from sysid.cli import main
from sysid.viz.rerun_log import PALETTE

pytestmark = pytest.mark.visual

WINDOW = (1600, 1000)

# Where a series colour is drawn. Saturated colours (blue, orange, green, red, purple) never occur in
# the viewer's own grey interface, so a pixel counts when it is the colour blended with the view's
# background at >= 75 % (thin lines are mostly antialiased edges) within 6 levels per channel. Greys
# (measured, true) are told apart from antialiased interface text only at their exact value (within
# 3 levels: line cores are painted in their exact sRGB colour).
BLEND_MIN, BLEND_TOL, GREY_TOL = 0.75, 6.0, 3
# A series is shown when its colour is in >= 25 % of the view's pixel columns: a series spans the whole
# time axis (measured with llvmpipe: 67-98 % of the columns, the thin Measurements line 76 %), its
# legend dot covers ~2 %, and a colour that is not logged in the view 0 %.
MIN_COLUMNS = 0.25


def _image(path: Path) -> np.ndarray:
    from PIL import Image

    with Image.open(path) as im:
        return np.asarray(im.convert("RGB"), dtype=float)


def _saturated(colour) -> bool:
    return max(colour) - min(colour) > 60


def _columns(img: np.ndarray, colour) -> float:
    """Fraction of the image's pixel columns that hold the colour (see BLEND_MIN, GREY_TOL)."""
    c = np.asarray(colour, dtype=float)
    if _saturated(colour):
        bg = img[0, 0] if (img[0, 0] == img[-1, -1]).all() else np.median(img.reshape(-1, 3), axis=0)
        d = c - bg
        a = ((img - bg) @ d) / (d @ d)  # share of the colour in a colour/background blend
        off = np.abs(img - (bg + a[..., None] * d)).max(axis=-1)
        mask = (a >= BLEND_MIN) & (a <= 1.05) & (off <= BLEND_TOL)
    else:
        mask = np.abs(img - c).max(axis=-1) <= GREY_TOL
    return float(mask.any(axis=0).mean())


def _series_colours(data: dict, origin: str) -> dict[str, tuple[int, int, int]]:
    """Name -> RGB of every series logged under a view's origin, read back from the record."""
    from_file = {}
    for entity, cols in data.items():
        if entity == origin or entity.startswith(origin + "/"):
            for arch in ("SeriesLines", "Measurements"):
                if f"{arch}:colors" in cols:
                    name = str(cols[f"{arch}:names"][0])
                    from_file[name] = cols[f"{arch}:colors"][0]
    return from_file


@pytest.fixture(scope="module")
def shots(vulkan, record, tmp_path_factory):
    from sysid.viz.viewer import screenshot

    out = tmp_path_factory.mktemp("shots") / "wb.png"
    return screenshot(record.path, out, timeout=90, window_size=WINDOW)


def test_every_tab_and_view_captured(shots, record, rrd):
    # a sub-tab per step of the run under each plant's tab (sysid.viz.rerun_log.workbench_blueprint)
    servo = ["servo_identification", "servo_reduction", "servo_curves", "servo_estimation", "servo_closed loop"]
    assert [p.name for p in shots.pages] == [*servo, "vane_identification", "log"]
    assert all(p.settled for p in shots.pages)
    want = sorted((v["name"], v["origin"]) for v in rrd.blueprint_views(record.path))
    assert sorted((v.name, v.origin) for v in shots.views) == want
    for f in shots.files:
        assert f.is_file() and f.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", f
    assert shots.window.name == "wb.png"
    names = [*servo, "vane_identification", "log"]
    assert {p.path.name for p in shots.pages} == {f"wb_{n.replace(' ', '-')}.png" for n in names}
    assert _image(shots.window).shape == (WINDOW[1], WINDOW[0], 3)  # logical px = px in headless mode


def test_no_view_reports_a_render_error(shots):
    assert shots.errors == ()
    assert [w for v in shots.views for w in v.warnings] == []


def test_time_series_views_show_their_colours(shots, record, rrd):
    data = rrd.read_rrd(record.path)
    saturated = {role: c for role, c in PALETTE.items() if _saturated(c)}
    checked = 0
    for v in shots.views:
        if v.view_class != "TimeSeries":
            continue
        img = _image(v.path)
        logged = {name: tuple(int(c) for c in rrd.rgb(p)) for name, p in _series_colours(data, v.origin).items()}
        assert logged, v.origin
        for name, rgb in logged.items():
            frac = _columns(img, rgb)
            assert frac >= MIN_COLUMNS, f"{v.page} / {v.name}: series {name!r} colour {rgb} in {frac:.0%} of columns"
            checked += 1
        for role, colour in saturated.items():  # the check can fail: colours not logged here are absent
            if colour not in logged.values():
                frac = _columns(img, colour)
                assert frac < MIN_COLUMNS, f"{v.page} / {v.name}: {role} {colour} in {frac:.0%} of columns, not logged"
    assert checked == 14  # every series of the record (13 lines, 1 estimate with its band), where it is shown


def test_log_view_lists_the_messages(shots):
    """The text log is on its own timeline and at time 0: it must be listed while "time" is active."""
    (log,) = [v for v in shots.views if v.view_class == "TextLog"]
    img = _image(log.path)
    warn_orange = np.array([255, 140, 0])  # WARN level text colour of the viewer: any strong orange
    strong = (img[..., 0] > 200) & (img[..., 1] > 90) & (img[..., 1] < 190) & (img[..., 2] < 80)
    assert strong.sum() > 10, f"no {warn_orange}-like WARN text in the log view"


@pytest.fixture(scope="module")
def broken_record(tmp_path_factory) -> Path:
    """A record whose image view cannot draw (buffer shorter than its declared format)."""
    import rerun as rr
    import rerun.blueprint as rrb

    path = tmp_path_factory.mktemp("broken") / "broken.rrd"
    rec = rr.RecordingStream("sysid_test", recording_id="broken")
    bp = rrb.Blueprint(
        rrb.Grid(rrb.TimeSeriesView(name="fine", origin="/fine"), rrb.Spatial2DView(name="img", origin="/img"))
    )
    rec.save(path, default_blueprint=bp)
    rec.set_log_time_enabled(False)
    t = 0.01 * np.arange(100)
    rec.send_columns("/fine", indexes=[rr.TimeColumn("time", duration=t)], columns=rr.Scalars.columns(scalars=t))
    fmt = rr.components.ImageFormat(width=100, height=100, color_model="RGB", channel_datatype="U8")
    rec.log("/img", rr.Image.from_fields(buffer=np.zeros(10, np.uint8), format=fmt), static=True)
    rec.flush()
    rec.disconnect()
    return path


def test_render_errors_are_reported_by_the_cli(vulkan, broken_record, tmp_path, capsys):
    out = tmp_path / "b.png"
    code = main(["view", str(broken_record), "--screenshot", str(out), "--json"])
    cap = capsys.readouterr()
    assert code == 1  # a view failed to draw: the render is not clean
    report = json.loads(cap.out)
    assert report["errors"] == [e for e in report["errors"] if e.startswith("img: ")] and len(report["errors"]) == 1
    assert "Invalid data length" in report["errors"][0]
    (line,) = [ln for ln in cap.err.splitlines() if ln.startswith("render error:")]
    assert "img" in line
    fine = [v for p in report["pages"] for v in p["views"] if v["name"] == "fine"]
    assert fine and fine[0]["errors"] == []
    assert {Path(p).name for p in [report["window"], *(v["path"] for p in report["pages"] for v in p["views"])]} == {
        "b.png", "b_fine.png", "b_img.png"}  # fmt: skip
    assert all(Path(p).is_file() for p in [report["window"]])
    assert not list(tmp_path.glob(".*.tmp"))


def test_png_decodes(shots):
    from PIL import Image

    with Image.open(io.BytesIO(shots.window.read_bytes())) as im:
        assert im.format == "PNG"
