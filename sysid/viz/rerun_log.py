"""Rerun records of workbench runs: the only module that imports rerun.

A :class:`Recorder` writes one ``.rrd`` file through an explicit :class:`rerun.RecordingStream`
(no global state), with the wall-clock timeline disabled so that the data part of a record
depends only on what was logged. Bulk signals go through ``send_columns`` (about 1e6 samples in
0.1 s); styling is logged once, statically. See ``../shared/notes/RERUN.md`` for the 0.41 API.

Rerun has no XY plot: a :class:`TimeSeriesView` always plots against the active timeline. Plots
against frequency, lag or velocity (Bode diagrams, residual correlations, friction curves) are
therefore drawn by :meth:`Recorder.plot2d` in a 2D view, with their own frame, grid and tick
labels (a 2D view is y-down, so y is flipped).

Entity layout of a workbench record (``PLANT`` is the plant name)::

    /PLANT/summary                          markdown table of the plant's figures
    /PLANT/inputs/NAME                      input signals (estimation record)
    /PLANT/outputs/NAME/{measured,MODEL}    validation output against each model's simulation
    /PLANT/residuals/plot                   residual auto/cross-correlation with 99 % bounds (2D)
    /PLANT/hsv                              Hankel singular values (bar chart)
    /PLANT/bode/{magnitude,phase}           full vs reduced vs identified (2D)
    /PLANT/reduction/steps                  step of the full model and of each split (2D)
    /PLANT/curves/{friction,leakage}        data, fitted curve and 95 % band (2D)
    /PLANT/estimation/STATE/{true,estimate} filter estimate with a +/-1 sigma band
    /PLANT/closed_loop/NAME/{reference,plant,model}
    /log                                    verdicts and warnings (text log)
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import rerun as rr
import rerun.blueprint as rrb
from numpy.typing import ArrayLike, NDArray

from sysid.errors import FileFormatError, OutputExistsError

__all__ = [
    "PALETTE",
    "Curve",
    "PlantLayout",
    "Recorder",
    "workbench_blueprint",
    "recording_id",
    "viewer_client",
]

#: colours per series role, reused across views so that a legend reads the same everywhere; chosen for
#: the viewer's dark theme (background (13, 13, 13)): no role is a dark grey
PALETTE: dict[str, tuple[int, int, int]] = {
    "measured": (120, 120, 120),
    "true": (235, 235, 235),
    "reference": (235, 235, 235),
    "arx": (31, 119, 180),
    "n4sid": (255, 127, 14),
    "pem": (44, 160, 44),
    "reduced": (214, 39, 40),
    "full": (235, 235, 235),
    "bt": (148, 103, 189),
    "invariant": (23, 190, 207),
    "split1": (188, 189, 34),
    "split2": (227, 119, 194),
    "split3": (140, 86, 75),
    "identified": (255, 127, 14),
    "plant": (31, 119, 180),
    "model": (255, 127, 14),
    "estimate": (44, 160, 44),
    "fit": (214, 39, 40),
    "bound": (150, 150, 150),
    "data": (31, 119, 180),
}
_EXTRA = [(23, 190, 207), (188, 189, 34), (227, 119, 194), (140, 86, 75), (127, 127, 127)]


def color(role: str) -> tuple[int, int, int]:
    """The colour of a series role (stable for unknown roles: chosen from their name)."""
    if role in PALETTE:
        return PALETTE[role]
    return _EXTRA[sum(map(ord, role)) % len(_EXTRA)]


@dataclass(frozen=True)
class Curve:
    """One series of a 2D plot: ``x`` and ``y`` arrays, a label and a colour role.

    ``kind`` is ``"line"`` or ``"points"``; ``band`` (optional, same length as ``x``) draws the
    lines ``y +/- band`` in a lighter shade (confidence intervals, sigma bands).
    """

    x: NDArray[np.float64]
    y: NDArray[np.float64]
    label: str
    role: str = ""
    kind: str = "line"
    band: NDArray[np.float64] | None = None


@dataclass(frozen=True)
class PlantLayout:
    """What a plant's tab shows: the outputs, inputs, estimated states and which panels exist."""

    name: str
    outputs: tuple[str, ...] = ()
    inputs: tuple[str, ...] = ()
    states: tuple[str, ...] = ()
    closed_loop: tuple[str, ...] = ()
    panels: tuple[str, ...] = ("summary", "residuals", "hsv", "bode", "curves")


#: the 2D plots' canvas (plot2d draws the data in [0, 1000] x [0, 600], y down) with room for the
#: tick labels on the left and below, the title above and the legend on the right
_PLOT_BOUNDS = rrb.VisualBounds2D(x_range=[-90.0, 1180.0], y_range=[-60.0, 670.0])


def _plot_view(name: str, origin: str) -> rrb.Spatial2DView:
    return rrb.Spatial2DView(name=name, origin=origin, visual_bounds=_PLOT_BOUNDS)


def _plant_groups(p: PlantLayout) -> list[tuple[str, list[Any]]]:
    """A plant's views in the groups that become its sub-tabs (empty groups left out)."""
    ident: list[Any] = []
    if "summary" in p.panels:
        ident.append(rrb.TextDocumentView(name=f"{p.name}: summary", origin=f"/{p.name}/summary"))
    ident += [rrb.TimeSeriesView(name=f"output {o}", origin=f"/{p.name}/outputs/{o}") for o in p.outputs]
    if p.inputs:
        ident.append(rrb.TimeSeriesView(name="inputs", origin=f"/{p.name}/inputs"))
    if "residuals" in p.panels:
        ident.append(_plot_view("residual correlation", f"/{p.name}/residuals"))
    red: list[Any] = []
    if "hsv" in p.panels:
        red.append(rrb.BarChartView(name="Hankel singular values [dB re first]", origin=f"/{p.name}/hsv"))
    if "bode" in p.panels:
        red += [_plot_view("Bode magnitude", f"/{p.name}/bode/magnitude"),
                _plot_view("Bode phase", f"/{p.name}/bode/phase")]  # fmt: skip
    if "steps" in p.panels:
        red.append(_plot_view("reduced models: step", f"/{p.name}/reduction/steps"))
    curves: list[Any] = []
    if "curves" in p.panels:
        curves += [_plot_view("friction", f"/{p.name}/curves/friction"),
                   _plot_view("leakage", f"/{p.name}/curves/leakage")]  # fmt: skip
    est = [rrb.TimeSeriesView(name=f"estimate {s}", origin=f"/{p.name}/estimation/{s}") for s in p.states]
    loop = [rrb.TimeSeriesView(name=f"closed loop {o}", origin=f"/{p.name}/closed_loop/{o}") for o in p.closed_loop]
    groups = [("identification", ident), ("reduction", red), ("curves", curves), ("estimation", est),
              ("closed loop", loop)]  # fmt: skip
    return [(name, views) for name, views in groups if views]


def workbench_blueprint(plants: Sequence[PlantLayout]) -> rrb.Blueprint:
    """The default layout: one tab per plant, then the run log.

    A plant's tab has a sub-tab per step of the run (identification, reduction, curves, estimation,
    closed loop), each a grid of its views: one grid of every view of a plant (up to 20) left each
    view too small to read its legend and axes.
    """
    tabs = []
    for p in plants:
        subtabs = [rrb.Grid(*views, grid_columns=3 if len(views) > 4 else 2, name=name)
                   for name, views in _plant_groups(p)]  # fmt: skip
        tabs.append(rrb.Tabs(*subtabs, name=p.name))
    tabs.append(rrb.Vertical(rrb.TextLogView(name="log", origin="/log"), name="log"))
    return rrb.Blueprint(
        rrb.Tabs(*tabs),
        rrb.TimePanel(timeline="time", state="collapsed", play_state="paused"),
        collapse_panels=True,
    )


@dataclass
class _Frame:
    """Mapping of data coordinates onto a 2D canvas (x right, y down)."""

    x0: float
    x1: float
    y0: float
    y1: float
    logx: bool
    width: float = 1000.0
    height: float = 600.0

    def px(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        xv = np.log10(x) if self.logx else x
        a, b = (math.log10(self.x0), math.log10(self.x1)) if self.logx else (self.x0, self.x1)
        return (xv - a) / (b - a) * self.width

    def py(self, y: NDArray[np.float64]) -> NDArray[np.float64]:
        return (self.y1 - y) / (self.y1 - self.y0) * self.height


def _nice_ticks(lo: float, hi: float, n: int = 6) -> NDArray[np.float64]:
    span = hi - lo
    if span <= 0:
        return np.array([lo])
    step = 10 ** math.floor(math.log10(span / n))
    for m in (1, 2, 2.5, 5, 10):
        if span / (m * step) <= n:
            step *= m
            break
    return np.arange(math.ceil(lo / step) * step, hi + 1e-9 * span, step)


class Recorder:
    """Writes a Rerun recording file.

    Parameters
    ----------
    path : path-like
        The ``.rrd`` file. It is written to a temporary sibling and renamed on :meth:`close`, so an
        interrupted run leaves no partial record.
    recording_id : str
        Identifier of the recording (the run name).
    blueprint : rerun.blueprint.Blueprint, optional
        Stored in the file as its default layout.
    overwrite : bool
        Replace an existing file.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        recording_id: str,
        blueprint: rrb.Blueprint | None = None,
        overwrite: bool = False,
        application_id: str = "sysid_workbench",
    ) -> None:
        self.path = Path(path)
        if self.path.exists() and not overwrite:
            raise OutputExistsError(f"{self.path} exists; pass --force to replace it")
        self._tmp = self.path.with_name(f".{self.path.name}.tmp")
        self.rec = rr.RecordingStream(application_id, recording_id=recording_id)
        self.rec.save(self._tmp, default_blueprint=blueprint)
        self.rec.set_log_time_enabled(False)
        self.rec.send_recording_name(recording_id)
        self._closed = False

    # -- context manager -------------------------------------------------------------------------
    def __enter__(self) -> Recorder:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:  # noqa: ANN001
        self.close(keep=exc_type is None)

    def close(self, *, keep: bool = True) -> None:
        """Flush and close the file; ``keep=False`` discards it (a failed run)."""
        if self._closed:
            return
        self.rec.flush()
        self.rec.disconnect()
        self._closed = True
        if keep:
            os.replace(self._tmp, self.path)
        elif self._tmp.exists():
            self._tmp.unlink()

    # -- time series -----------------------------------------------------------------------------
    def series(self, entity: str, t: ArrayLike, values: ArrayLike, *, name: str, role: str | None = None,
               width: float = 2.0) -> None:
        """A scalar time series ``values (N,)`` at times ``t (N,)`` [s], drawn as a named line."""
        t = np.asarray(t, dtype=float)
        v = np.asarray(values, dtype=float).ravel()
        self.rec.send_columns(entity, indexes=[rr.TimeColumn("time", duration=t)],
                              columns=rr.Scalars.columns(scalars=v))
        self.rec.log(entity, rr.SeriesLines(names=name, colors=[color(role or name)], widths=width), static=True)

    def measurements(self, entity: str, t: ArrayLike, values: ArrayLike, variances: ArrayLike, *, name: str,
                     unit: str = "", role: str = "estimate") -> None:
        """An estimate with a +/-1 sigma band (``rr.Measurements``: values and variances)."""
        t = np.asarray(t, dtype=float)
        v = np.asarray(values, dtype=float).ravel()
        var = np.clip(np.asarray(variances, dtype=float).ravel(), 0.0, None)
        n = v.size
        self.rec.send_columns(
            entity,
            indexes=[rr.TimeColumn("time", duration=t)],
            columns=rr.Measurements.columns(values=v, variances=var, names=[name] * n, units=[unit] * n,
                                            colors=[color(role)] * n),
        )

    # -- static views ----------------------------------------------------------------------------
    def bar_chart(self, entity: str, values: ArrayLike) -> None:
        """A bar chart (e.g. Hankel singular values)."""
        self.rec.log(entity, rr.BarChart(np.asarray(values, dtype=float)), static=True)

    def markdown(self, entity: str, text: str) -> None:
        """A markdown document."""
        self.rec.log(entity, rr.TextDocument(text, media_type=rr.MediaType.MARKDOWN), static=True)

    def text_log(self, entity: str, messages: Sequence[tuple[str, str]]) -> None:
        """Text-log lines ``(level, message)``, one per sequence step of the ``log`` timeline (and at
        time 0 of ``time``, so that the log view also lists them while ``time`` is the active timeline)."""
        for k, (level, msg) in enumerate(messages):
            self.rec.set_time("log", sequence=k)
            self.rec.set_time("time", duration=0.0)
            self.rec.log(entity, rr.TextLog(msg, level=level))
        self.rec.reset_time()

    def property(self, name: str, values: Mapping[str, Any]) -> None:
        """Run metadata shown in the recording's properties."""
        clean = {k: (float(v) if isinstance(v, int | float | np.floating) else str(v)) for k, v in values.items()}
        self.rec.send_property(name, rr.AnyValues(**clean))

    def plot2d(self, entity: str, curves: Sequence[Curve], *, xlabel: str, ylabel: str, logx: bool = False,
               title: str = "", hlines: Sequence[float] = ()) -> None:
        """An XY plot in a 2D view: frame, grid, tick labels, axis labels and a legend.

        Parameters
        ----------
        curves : sequence of Curve
        logx : bool
            Logarithmic frequency axis (Bode plots); x must then be positive.
        hlines : sequence of float
            Horizontal reference lines (e.g. bounds), drawn dashed-grey.
        """
        xs = np.concatenate([c.x for c in curves])
        ys = np.concatenate([c.y for c in curves] + [c.y + c.band for c in curves if c.band is not None]
                            + [c.y - c.band for c in curves if c.band is not None] + [np.asarray(hlines, float)])
        ys = ys[np.isfinite(ys)]
        if logx:
            xs = xs[xs > 0]
        x0, x1 = float(np.min(xs)), float(np.max(xs))
        y0, y1 = float(np.min(ys)), float(np.max(ys))
        if x1 <= x0:
            x1 = x0 + 1.0
        pad = 0.05 * (y1 - y0 if y1 > y0 else max(1.0, abs(y0)))
        y0, y1 = y0 - pad, y1 + pad
        fr = _Frame(x0, x1, y0, y1, logx)
        grid = []
        if logx:
            xt = 10.0 ** np.arange(math.ceil(math.log10(x0)), math.floor(math.log10(x1)) + 1)
        else:
            xt = _nice_ticks(x0, x1)
        yt = _nice_ticks(y0, y1)
        for x in xt:
            grid.append([[fr.px(np.array([x]))[0], 0.0], [fr.px(np.array([x]))[0], fr.height]])
        for y in yt:
            grid.append([[0.0, fr.py(np.array([y]))[0]], [fr.width, fr.py(np.array([y]))[0]]])
        frame = [[0.0, 0.0], [fr.width, 0.0], [fr.width, fr.height], [0.0, fr.height], [0.0, 0.0]]
        self.rec.log(f"{entity}/grid", rr.LineStrips2D(grid, colors=[(60, 60, 60)], radii=0.6), static=True)
        self.rec.log(f"{entity}/frame", rr.LineStrips2D([frame], colors=[(150, 150, 150)], radii=1.0), static=True)
        ticks, labels = [], []
        for x in xt:
            ticks.append([fr.px(np.array([x]))[0], fr.height + 18.0])
            labels.append(f"{x:g}")
        for y in yt:
            ticks.append([-40.0, fr.py(np.array([y]))[0]])
            labels.append(f"{y:.3g}")
        ticks.append([fr.width / 2, fr.height + 45.0])
        labels.append(xlabel)
        ticks.append([-40.0, -45.0])
        labels.append(ylabel)
        if title:
            ticks.append([fr.width / 2, -20.0])
            labels.append(title)
        self.rec.log(f"{entity}/labels", rr.Points2D(ticks, labels=labels, radii=0.1, colors=[(200, 200, 200)],
                                                     show_labels=True), static=True)
        for k, y in enumerate(hlines):
            yy = fr.py(np.array([y]))[0]
            self.rec.log(f"{entity}/hline{k}", rr.LineStrips2D([[[0.0, yy], [fr.width, yy]]], colors=[color("bound")],
                                                               radii=1.0), static=True)
        legend = []
        for k, c in enumerate(curves):
            ok = np.isfinite(c.x) & np.isfinite(c.y) & ((c.x > 0) if logx else True)
            px, py = fr.px(c.x[ok]), fr.py(c.y[ok])
            col = color(c.role or c.label)
            path = f"{entity}/{_slug(c.label)}"
            if c.kind == "points":
                self.rec.log(path, rr.Points2D(np.column_stack([px, py]), colors=[col], radii=2.5), static=True)
            else:
                self.rec.log(path, rr.LineStrips2D([np.column_stack([px, py])], colors=[col], radii=1.5), static=True)
            if c.band is not None:
                light = tuple(int(0.5 * v + 127) for v in col)
                b = np.asarray(c.band)[ok]
                strips = [np.column_stack([px, fr.py(c.y[ok] + b)]), np.column_stack([px, fr.py(c.y[ok] - b)])]
                self.rec.log(f"{path}_band", rr.LineStrips2D(strips, colors=[light], radii=1.0), static=True)
            legend.append(([fr.width + 20.0, fr.height * (0.04 + 0.07 * k)], c.label, col))
        self.rec.log(f"{entity}/legend", rr.Points2D([p for p, _, _ in legend], labels=[s for _, s, _ in legend],
                                                     colors=[c for _, _, c in legend], radii=5.0, show_labels=True),
                     static=True)


def _slug(label: str) -> str:
    out = "".join(ch if ch.isalnum() or ch in "-_" else "_" for ch in label.strip())
    return out or "series"


# ---------------------------------------------------------------------------------------------
# reading records and talking to a running viewer (for sysid.viz.viewer)
# ---------------------------------------------------------------------------------------------
def recording_id(path: Path) -> str:
    """The id of the first recording in the ``.rrd`` file ``path``.

    Raises
    ------
    FileFormatError
        The file is not a Rerun record, or holds no recording.
    """
    from rerun.chunk import RrdReader

    try:
        recs = RrdReader(path).recordings()
    except Exception as exc:  # the reader raises plain errors from its bindings
        raise FileFormatError(f"{path} cannot be read as a Rerun record ({exc}); give an .rrd file") from None
    if not recs:
        raise FileFormatError(f"{path} holds no recording (only blueprints?); give a record written by 'sysid run'")
    return str(recs[0].recording_id)


def viewer_client(url: str) -> Any:
    """A connected :class:`rerun.experimental.ViewerClient` that has answered one state query.

    Raises whatever the bindings raise while the server is still starting (the caller retries).
    """
    from rerun.experimental import ViewerClient

    client = ViewerClient.connect(url)
    client.get_state()
    return client
