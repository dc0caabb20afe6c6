"""The Rerun viewer: open a record in it, or render the record headless and save screenshots.

It drives the viewer binary shipped inside the rerun-sdk wheel (``site-packages/rerun_cli/rerun``),
never the ``rerun`` Python wrapper on ``PATH``, so that the process it starts is the one it stops.
The rerun API it needs (a record's id, a client of the running viewer) comes from
:mod:`sysid.viz.rerun_log`, the only module that imports rerun.

Headless rendering (``rerun --headless``) needs a Vulkan driver; on a machine without a GPU the
software rasteriser of Mesa (llvmpipe, Debian packages ``mesa-vulkan-drivers libvulkan1``) is
enough. :func:`screenshot` starts the viewer on a free local port, waits until the record is
loaded, puts the time cursor at the end of the recording, then visits every page of the layout
(each combination of active tabs), waits until the page has stopped changing (the viewer fetches
the data of a page when it is first shown) and captures the window and each of its views. A view
that could not draw its data says so in ``ViewerState.views[i].reports``; those reports are
returned with the images.

The viewer writes analytics files under ``$XDG_CONFIG_HOME/rerun`` and ``$XDG_DATA_HOME/rerun``
and a ``rerun-data-*`` folder under ``$TMPDIR``. For headless renders all three point at a
temporary folder that is removed afterwards, and analytics are disabled in it.
"""

from __future__ import annotations

import copy
import json
import os
import re
import shlex
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from sysid.errors import DataError, FileFormatError, OptionError, OutputExistsError, ViewerError
from sysid.io import atomic_write_many

__all__ = [
    "RECORD_NAME",
    "ViewerError",
    "ViewShot",
    "Page",
    "Screenshots",
    "resolve_record",
    "rerun_executable",
    "viewer_command",
    "has_display",
    "vulkan_devices",
    "open_viewer",
    "check_screenshot_args",
    "screenshot",
]

#: file name of the record inside a run folder (``runs/<name>/workbench.rrd``)
RECORD_NAME = "workbench.rrd"

_RRD_MAGIC = b"RRF2"  # first bytes of a Rerun 0.2x+ record file
_HOST = "127.0.0.1"
_MEMORY_LIMIT = re.compile(r"\d+(\.\d+)?\s*(%|[KMGT]i?B|B)", re.IGNORECASE)
_SETTLE_POLL_S = 0.15  # pause between two probe frames while a page is still changing
_PAGE_SETTLE_MAX_S = 20.0  # longest wait for one page to stop changing


@dataclass(frozen=True)
class ViewShot:
    """One view of a rendered page.

    Attributes
    ----------
    view_id : str
        The view's id in the blueprint.
    name, view_class, origin : str
        Its title, class (``"TimeSeries"``, ``"2D"``, ``"BarChart"``, ``"TextDocument"``,
        ``"TextLog"``, ...) and origin entity path.
    page : str
        Name of the page (tab) that shows it; ``""`` for a layout without tabs.
    path : Path
        The PNG of the view alone.
    errors, warnings : tuple of str
        What the view reported it could not draw (empty for a healthy view).
    """

    view_id: str
    name: str
    view_class: str
    origin: str
    page: str
    path: Path
    errors: tuple[str, ...]
    warnings: tuple[str, ...]


@dataclass(frozen=True)
class Page:
    """One page of the layout (one combination of active tabs) as rendered.

    ``path`` is the PNG of the whole window showing the page; ``settled`` is False when the page
    was still changing when its wait ran out (the images may then miss data).
    """

    name: str
    path: Path
    settled: bool
    views: tuple[ViewShot, ...]


@dataclass(frozen=True)
class Screenshots:
    """What :func:`screenshot` wrote.

    Attributes
    ----------
    record : Path
        The ``.rrd`` file rendered.
    window : Path
        PNG of the window as the record opens (its default layout, time cursor at the end).
    pages : tuple of Page
        Every page of the layout, each with its window image and its views.
    viewer_version : str
        Version of the viewer that rendered them.
    adapter : str
        The Vulkan device the viewer could use (e.g. ``"llvmpipe (LLVM 15.0.6, 256 bits)"``).
    seconds : float
        Wall time of the whole render, viewer start-up included [s].
    """

    record: Path
    window: Path
    pages: tuple[Page, ...]
    viewer_version: str
    adapter: str
    seconds: float

    @property
    def views(self) -> tuple[ViewShot, ...]:
        """All views of all pages, in page order."""
        return tuple(v for p in self.pages for v in p.views)

    @property
    def files(self) -> tuple[Path, ...]:
        """Every PNG written: the window, then each page and its views."""
        out = [self.window]
        for p in self.pages:
            if p.path != self.window:
                out.append(p.path)
            out.extend(v.path for v in p.views)
        return tuple(out)

    @property
    def errors(self) -> tuple[str, ...]:
        """One line per render error: ``page / view: message``."""
        return tuple(f"{_where(v)}: {msg}" for v in self.views for msg in v.errors)

    def to_dict(self) -> dict[str, Any]:
        """Plain-type summary (the ``--json`` output of ``sysid view``)."""
        return {
            "record": str(self.record),
            "window": str(self.window),
            "viewer_version": self.viewer_version,
            "adapter": self.adapter,
            "seconds": round(self.seconds, 3),
            "pages": [
                {
                    "name": p.name,
                    "path": str(p.path),
                    "settled": p.settled,
                    "views": [
                        {
                            "name": v.name,
                            "class": v.view_class,
                            "origin": v.origin,
                            "path": str(v.path),
                            "errors": list(v.errors),
                            "warnings": list(v.warnings),
                        }
                        for v in p.views
                    ],
                }
                for p in self.pages
            ],
            "errors": list(self.errors),
        }


def _where(v: ViewShot) -> str:
    return f"{v.page} / {v.name}" if v.page else v.name


# -- locating things -------------------------------------------------------------------------------


def resolve_record(path: str | os.PathLike[str]) -> Path:
    """The ``.rrd`` file named by a run folder (``RUN/workbench.rrd``) or given directly.

    Raises
    ------
    DataError
        The path does not exist, or the folder holds no ``workbench.rrd``.
    FileFormatError
        The file is not a Rerun record.
    """
    p = Path(path)
    if p.is_dir():
        rec = p / RECORD_NAME
        if not rec.is_file():
            raise DataError(f"{p} holds no {RECORD_NAME}; give a run folder written by 'sysid run' or an .rrd file")
        p = rec
    elif not p.exists():
        raise DataError(f"{p} does not exist; give a run folder (runs/NAME) or an .rrd file")
    elif not p.is_file():
        raise DataError(f"{p} is not a file or folder; give a run folder (runs/NAME) or an .rrd file")
    with open(p, "rb") as fh:
        head = fh.read(len(_RRD_MAGIC))
    if head != _RRD_MAGIC:
        raise FileFormatError(f"{p} is not a Rerun record (it does not start with {_RRD_MAGIC!r}); give an .rrd file")
    return p


def rerun_executable() -> Path:
    """The viewer binary inside the rerun-sdk wheel (``site-packages/rerun_cli/rerun``)."""
    import rerun_cli

    exe = Path(rerun_cli.__file__).parent / ("rerun.exe" if sys.platform.startswith("win") else "rerun")
    if not exe.is_file():
        raise ViewerError(f"the Rerun viewer binary {exe} is missing; reinstall rerun-sdk (pip install rerun-sdk)")
    return exe


def viewer_command(record: str | os.PathLike[str], *, port: int | None = None) -> list[str]:
    """The command line that opens ``record`` in the native viewer, serving on 127.0.0.1 only."""
    cmd = [str(rerun_executable()), "--bind", _HOST]
    if port is not None:
        cmd += ["--port", str(_check_port(port))]
    return [*cmd, str(record)]


def has_display() -> bool:
    """Whether a native window can be opened (on Linux: ``DISPLAY`` or ``WAYLAND_DISPLAY`` is set)."""
    if sys.platform.startswith("linux") or "bsd" in sys.platform:
        return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
    return True


# The probe runs in a child interpreter so that a broken driver cannot take the caller down.
# Vulkan 1.0 spec: VkApplicationInfo (sType 0), VkInstanceCreateInfo (sType 1), vkCreateInstance,
# vkEnumeratePhysicalDevices, vkGetPhysicalDeviceProperties (deviceType at byte 16, deviceName[256]
# at byte 20 of VkPhysicalDeviceProperties).
_VULKAN_PROBE = r"""
import ctypes, json, sys
try:
    vk = ctypes.CDLL(sys.argv[1])
except OSError as exc:
    print(json.dumps({"error": f"the Vulkan loader {sys.argv[1]} cannot be loaded ({exc})"})); sys.exit(0)
class AppInfo(ctypes.Structure):
    _fields_ = [("sType", ctypes.c_int), ("pNext", ctypes.c_void_p), ("pApplicationName", ctypes.c_char_p),
                ("applicationVersion", ctypes.c_uint32), ("pEngineName", ctypes.c_char_p),
                ("engineVersion", ctypes.c_uint32), ("apiVersion", ctypes.c_uint32)]
class CreateInfo(ctypes.Structure):
    _fields_ = [("sType", ctypes.c_int), ("pNext", ctypes.c_void_p), ("flags", ctypes.c_uint32),
                ("pApplicationInfo", ctypes.POINTER(AppInfo)), ("enabledLayerCount", ctypes.c_uint32),
                ("ppEnabledLayerNames", ctypes.c_void_p), ("enabledExtensionCount", ctypes.c_uint32),
                ("ppEnabledExtensionNames", ctypes.c_void_p)]
vk.vkCreateInstance.restype = ctypes.c_int
vk.vkEnumeratePhysicalDevices.restype = ctypes.c_int
app = AppInfo(0, None, b"sysid-vulkan-probe", 1, b"none", 1, (1 << 22) | (1 << 12))  # VK_API_VERSION_1_1
info = CreateInfo(1, None, 0, ctypes.pointer(app), 0, None, 0, None)
inst = ctypes.c_void_p()
res = vk.vkCreateInstance(ctypes.byref(info), None, ctypes.byref(inst))
if res != 0:
    why = {-9: "VK_ERROR_INCOMPATIBLE_DRIVER: no driver installed", -3: "VK_ERROR_INITIALIZATION_FAILED"}
    print(json.dumps({"error": f"vkCreateInstance returned {res} ({why.get(res, 'see the VkResult codes')})"}))
    sys.exit(0)
n = ctypes.c_uint32(0)
vk.vkEnumeratePhysicalDevices(inst, ctypes.byref(n), None)
devs = (ctypes.c_void_p * max(n.value, 1))()
vk.vkEnumeratePhysicalDevices(inst, ctypes.byref(n), devs)
names = []
for k in range(n.value):
    buf = ctypes.create_string_buffer(4096)
    vk.vkGetPhysicalDeviceProperties(ctypes.c_void_p(devs[k]), buf)
    names.append(buf.raw[20:276].split(b"\0", 1)[0].decode("utf-8", "replace"))
vk.vkDestroyInstance(inst, None)
print(json.dumps({"devices": names}))
"""


def vulkan_devices(*, env: Mapping[str, str] | None = None, timeout: float = 30.0) -> tuple[str, ...]:
    """Names of the Vulkan devices a headless viewer could render with.

    Loads the Vulkan loader in a child interpreter, creates an instance and lists the physical
    devices (a software rasteriser such as llvmpipe counts). On platforms other than Linux the
    viewer uses the system's graphics API and the probe is skipped.

    Parameters
    ----------
    env : mapping, optional
        Environment of the probe (``VK_ICD_FILENAMES``, ``VK_DRIVER_FILES`` are honoured);
        defaults to this process's.
    timeout : float
        Longest wait for the probe [s].

    Raises
    ------
    ViewerError
        No loader, no driver, or no device: the message says which, and what to install.
    """
    if not sys.platform.startswith("linux"):
        return ("system default",)
    hint = "install a Vulkan driver (Debian/Ubuntu: apt-get install mesa-vulkan-drivers libvulkan1)"
    try:
        done = subprocess.run(
            [sys.executable, "-c", _VULKAN_PROBE, "libvulkan.so.1"],
            capture_output=True,
            text=True,
            timeout=timeout,
            env=None if env is None else dict(env),
        )
    except subprocess.TimeoutExpired:
        raise ViewerError(f"the Vulkan probe did not finish within {timeout:g} s; {hint}") from None
    try:
        answer = json.loads(done.stdout.strip().splitlines()[-1])
    except (IndexError, json.JSONDecodeError):
        tail = (done.stderr.strip().splitlines() or ["no output"])[-1]
        raise ViewerError(f"the Vulkan probe failed (exit {done.returncode}: {tail}); {hint}") from None
    if "error" in answer:
        raise ViewerError(f"no Vulkan driver: {answer['error']}; {hint}")
    if not answer["devices"]:
        raise ViewerError(f"no Vulkan device: the loader found no driver with a usable device; {hint}")
    return tuple(answer["devices"])


# -- the interactive viewer ------------------------------------------------------------------------


def open_viewer(record: str | os.PathLike[str], *, port: int | None = None) -> int:
    """Open ``record`` in the native Rerun viewer and wait until the viewer is closed.

    If a viewer already serves on ``port`` (default 9876) the record is handed to it and this
    returns at once. The viewer's ``rerun-data-*`` scratch folder goes to a temporary folder that
    is removed afterwards.

    Returns
    -------
    int
        The viewer's exit status.

    Raises
    ------
    ViewerError
        No display to open a window on (the message gives the command to run on a desktop).
    """
    path = resolve_record(record)
    cmd = viewer_command(path, port=port)
    if not has_display():
        raise ViewerError(
            "no display to open the Rerun viewer on (DISPLAY and WAYLAND_DISPLAY are unset); "
            f"on a desktop run: {shlex.join(cmd)}"
        )
    scratch = tempfile.mkdtemp(prefix="sysid-viewer-")
    try:
        return subprocess.call(cmd, env={**os.environ, "TMPDIR": scratch})
    finally:
        shutil.rmtree(scratch, ignore_errors=True)


# -- headless screenshots --------------------------------------------------------------------------


def screenshot(
    record: str | os.PathLike[str],
    out: str | os.PathLike[str],
    *,
    port: int | None = None,
    timeout: float = 180.0,
    window_size: tuple[int, int] = (1600, 1000),
    memory_limit: str = "2GB",
    overwrite: bool = False,
) -> Screenshots:
    """Render a record headless and save PNGs of the window, of each page and of each view.

    Files, for ``out = DIR/NAME.png``: ``NAME.png`` (the window as the record opens),
    ``NAME_<page>.png`` (the window showing each page, i.e. each tab) and
    ``NAME_<page>__<view>.png`` (each view alone); a layout without tabs gives
    ``NAME_<view>.png``. Names are the titles with every run of characters other than letters,
    digits, ``_``, ``.`` and ``-`` replaced by ``-``. Nothing is written unless the whole render
    succeeds.

    Parameters
    ----------
    record : path-like
        A run folder (``runs/NAME``, holding ``workbench.rrd``) or an ``.rrd`` file.
    out : path-like
        The window PNG; must end in ``.png``, its folder must exist.
    port : int, optional
        Port of the viewer's server (on 127.0.0.1); default: a free one. It must be free.
    timeout : float
        Longest time for the whole render [s], viewer start-up included (the five-plant workbench
        record takes about 25 s with llvmpipe on 2 cores).
    window_size : (int, int)
        Window width and height [logical px].
    memory_limit : str
        The viewer's memory limit (``"2GB"``, ``"50%"``).
    overwrite : bool
        Replace existing ``NAME.png`` / ``NAME_*.png`` files.

    Returns
    -------
    Screenshots
        The files written, with each view's render errors and warnings.

    Raises
    ------
    DataError, FileFormatError
        The record cannot be found or is not a Rerun record.
    OptionError
        A bad ``out``, ``port``, ``timeout``, ``window_size`` or ``memory_limit``.
    OutputExistsError
        Output files exist and ``overwrite`` is False.
    ViewerError
        No Vulkan driver, or the viewer failed, exited or did not answer in time.
    """
    t_start = time.monotonic()
    path = resolve_record(record)
    out = check_screenshot_args(
        out, port=port, timeout=timeout, window_size=window_size, memory_limit=memory_limit, overwrite=overwrite
    )
    deadline = t_start + float(timeout)
    exe = rerun_executable()
    rec_id = _recording_id(path)

    scratch = Path(tempfile.mkdtemp(prefix="sysid-viewer-"))
    runtime = scratch / "run"
    runtime.mkdir(mode=0o700)
    env = {
        **os.environ,
        "XDG_CONFIG_HOME": str(scratch / "config"),
        "XDG_DATA_HOME": str(scratch / "data"),
        "XDG_RUNTIME_DIR": str(runtime),
        "TMPDIR": str(scratch),
        # errors only: the viewer turns log lines into notifications drawn over the views
        "RUST_LOG": "error",
    }
    proc: subprocess.Popen[bytes] | None = None
    log_path = scratch / "viewer.log"
    try:
        adapter = vulkan_devices(env=env)[0]
        subprocess.run([str(exe), "analytics", "disable"], env=env, capture_output=True, timeout=30, check=False)
        port = port if port is not None else _free_port()
        cmd = [
            str(exe), "--headless", "--bind", _HOST, "--port", str(port), "--hide-welcome-screen",
            "--window-size", f"{window_size[0]}x{window_size[1]}", "--memory-limit", memory_limit, str(path),
        ]  # fmt: skip
        with open(log_path, "wb") as log:
            proc = subprocess.Popen(
                cmd, env=env, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, start_new_session=True
            )
        client = _connect(port, proc, deadline, log_path)
        state = _wait_loaded(client, rec_id, proc, deadline, log_path)
        _time_to_end(client, state)
        images, result = _render_pages(client, state, out, deadline, proc, log_path)
        viewer_version = state.viewer_version or ""
    finally:
        if proc is not None:
            _stop(proc)
        shutil.rmtree(scratch, ignore_errors=True)
    atomic_write_many(images, overwrite=overwrite)  # all files or none
    window, pages = result
    return Screenshots(
        record=path,
        window=window,
        pages=pages,
        viewer_version=viewer_version,
        adapter=adapter,
        seconds=time.monotonic() - t_start,
    )


def check_screenshot_args(
    out: str | os.PathLike[str],
    *,
    port: int | None = None,
    timeout: float = 180.0,
    window_size: tuple[int, int] = (1600, 1000),
    memory_limit: str = "2GB",
    overwrite: bool = False,
) -> Path:
    """Check the options of :func:`screenshot` before any work; return ``out`` as a Path.

    Raises
    ------
    OptionError
        ``out`` does not end in ``.png`` or its folder does not exist; a bad ``port`` (or one in
        use), ``timeout``, ``window_size`` or ``memory_limit``.
    OutputExistsError
        ``out`` or a ``<stem>_*.png`` beside it exists and ``overwrite`` is False.
    """
    out = Path(out)
    if out.suffix.lower() != ".png":
        raise OptionError(f"screenshot file {out} must end in .png, e.g. {out.with_suffix('.png')}")
    if not out.parent.is_dir():
        raise OptionError(f"folder {out.parent} does not exist; create it first")
    if isinstance(timeout, bool) or not isinstance(timeout, int | float) or not 0 < timeout < float("inf"):
        raise OptionError(f"timeout {timeout!r} must be a positive number of seconds, e.g. 120")
    if (
        len(window_size) != 2
        or not all(isinstance(s, int) and not isinstance(s, bool) for s in window_size)
        or min(window_size) < 200
        or max(window_size) > 8192
    ):
        raise OptionError(f"window_size {window_size!r} must be two integers in 200..8192, e.g. (1600, 1000)")
    if not isinstance(memory_limit, str) or not _MEMORY_LIMIT.fullmatch(memory_limit.strip()):
        raise OptionError(f"memory_limit {memory_limit!r} must be a size or a share of RAM, e.g. '2GB' or '50%'")
    if port is not None:
        _check_port(port)
        if not _port_free(port):
            raise OptionError(f"port {port} on {_HOST} is in use; pick a free one or leave --port out")
    if not overwrite:
        taken = [p for p in [out, *sorted(out.parent.glob(f"{out.stem}_*.png"))] if p.exists()]
        if taken:
            more = f" (and {len(taken) - 1} more {out.stem}_*.png)" if len(taken) > 1 else ""
            raise OutputExistsError(f"{taken[0]} exists{more}; pass --force to replace it")
    return out


def _check_port(port: int) -> int:
    if isinstance(port, bool) or not isinstance(port, int) or not 1 <= port <= 65535:
        raise OptionError(f"port {port!r} must be an integer in 1..65535, e.g. 9877")
    return port


def _port_free(port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        try:
            s.bind((_HOST, port))
        except OSError:
            return False
    return True


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((_HOST, 0))
        return int(s.getsockname()[1])


def _recording_id(path: Path) -> str:
    from sysid.viz.rerun_log import recording_id

    return recording_id(path)


def _log_tail(log_path: Path, n: int = 3) -> str:
    try:
        lines = [ln.strip() for ln in log_path.read_text(errors="replace").splitlines() if ln.strip()]
    except OSError:
        return ""
    lines = [ln for ln in lines if "XDG_RUNTIME_DIR" not in ln]
    return " | ".join(lines[-n:])


def _check_alive(proc: subprocess.Popen[bytes], log_path: Path) -> None:
    code = proc.poll()
    if code is not None:
        raise ViewerError(f"the headless Rerun viewer exited with status {code}: {_log_tail(log_path) or 'no output'}")


def _connect(port: int, proc: subprocess.Popen[bytes], deadline: float, log_path: Path) -> Any:
    from sysid.viz.rerun_log import viewer_client

    url = f"rerun+http://{_HOST}:{port}/proxy"
    last = ""
    while time.monotonic() < deadline:
        _check_alive(proc, log_path)
        try:
            client = viewer_client(url)
        except Exception as exc:  # the bindings raise plain errors while the server is starting
            last = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            time.sleep(0.1)
            continue
        # A viewer that finds its port taken hands the file to whoever holds it and exits: make sure
        # the server that answered is the process we started.
        if not _listens(proc.pid, port):
            raise ViewerError(f"port {port} was taken by another process while the viewer started; try again")
        return client
    raise ViewerError(f"the headless Rerun viewer did not answer on {url} in time ({last}); raise --timeout")


def _listens(pid: int, port: int) -> bool:
    """Whether process ``pid`` holds a listening TCP socket on ``port``."""
    import psutil

    try:
        conns = psutil.Process(pid).net_connections(kind="tcp")
    except psutil.Error:
        return False
    return any(c.status == psutil.CONN_LISTEN and c.laddr and c.laddr.port == port for c in conns)


def _wait_loaded(client: Any, rec_id: str, proc: subprocess.Popen[bytes], deadline: float, log_path: Path) -> Any:
    """Poll until the record is the active recording, nothing is loading and its views exist."""
    while time.monotonic() < deadline:
        _check_alive(proc, log_path)
        state = client.get_state()
        active = state.active_recording or ""
        if active.endswith(f":{rec_id}") and not state.loading and state.views:
            return state
        time.sleep(0.1)
    raise ViewerError(f"the headless Rerun viewer did not finish loading recording {rec_id!r} in time; raise --timeout")


def _time_to_end(client: Any, state: Any) -> None:
    """Put the time cursor at the last time of the active timeline, paused."""
    import numpy as np

    rec = next((r for r in state.recordings if r.store_id == state.active_recording), None)
    if rec is None or not rec.timelines:
        return  # only static data: there is no time to set
    by_name = {t.name: t for t in rec.timelines}
    tl = by_name.get(rec.current_timeline or "") or rec.timelines[0]
    if tl.end is None:
        return
    if tl.time_type == "sequence":
        client.set_time(tl.name, sequence=int(tl.end), play_state="paused", recording=rec.store_id)
    elif tl.time_type == "timestamp":
        client.set_time(
            tl.name, timestamp=np.datetime64(int(tl.end), "ns"), play_state="paused", recording=rec.store_id
        )
    else:
        client.set_time(
            tl.name, duration=np.timedelta64(int(tl.end), "ns"), play_state="paused", recording=rec.store_id
        )


def _contents(node: Mapping[str, Any]) -> list[str]:
    """A container's children as blueprint keys (``/view/ID``, ``/container/ID``); the viewer
    writes them with or without the leading slash, and a single child as a bare string."""
    c = node.get("contents", [])
    return ["/" + k.lstrip("/") for k in ([c] if isinstance(c, str) else c)]


def _layout_pages(bp: Mapping[str, Any]) -> list[tuple[dict[str, str], list[str], str]]:
    """The pages of a blueprint: ``(active tab per Tabs container, view keys shown, page name)``.

    A view is shown when, for every ``Tabs`` container above it, the tab that leads to it is the
    active one; views under the same choices of tabs share a page.
    """
    root = bp.get("/viewport", {}).get("ViewportBlueprint", {}).get("root_container")
    if not root:
        return [({}, [k for k in bp if k.startswith("/view/") and k.count("/") == 2], "")]
    pages: dict[tuple[tuple[str, str], ...], tuple[list[str], list[str]]] = {}

    def title(key: str) -> str:
        node = bp.get(key, {})
        body = node.get("ContainerBlueprint") or node.get("ViewBlueprint") or {}
        return str(body.get("display_name") or "")

    def walk(key: str, choice: tuple[tuple[str, str], ...], names: tuple[str, ...]) -> None:
        node = bp.get(key, {})
        if "ViewBlueprint" in node:
            if node["ViewBlueprint"].get("visible", True) is not False:
                pages.setdefault(choice, ([], list(names)))[0].append(key)
            return
        body = node.get("ContainerBlueprint", {})
        if body.get("visible", True) is False:
            return
        children = _contents(body)
        if body.get("container_kind") == "Tabs":
            for k, child in enumerate(children):
                walk(child, (*choice, (key, child)), (*names, title(child) or f"tab{k + 1}"))
        else:
            for child in children:
                walk(child, choice, names)

    walk(f"/container/{root}", (), ())
    return [(dict(choice), views, "_".join(names)) for choice, (views, names) in pages.items()]


def _slug(text: str) -> str:
    s = re.sub(r"[^A-Za-z0-9_.-]+", "-", text.strip())
    s = re.sub(r"_{2,}", "_", s).strip("-_.")
    return s or "view"


def _settle(client: Any, deadline: float, proc: subprocess.Popen[bytes], log_path: Path) -> tuple[bool, bytes]:
    """Paint frames until two consecutive ones are identical (the page's data fetched, loading
    spinners gone); return whether that happened in time, and the last frame (PNG)."""
    stop = min(deadline, time.monotonic() + _PAGE_SETTLE_MAX_S)
    prev = client.take_screenshot()
    while time.monotonic() < stop:
        _check_alive(proc, log_path)
        time.sleep(_SETTLE_POLL_S)
        frame = client.take_screenshot()
        if frame == prev:
            return True, frame
        prev = frame
    return False, prev


def _render_pages(
    client: Any, state: Any, out: Path, deadline: float, proc: subprocess.Popen[bytes], log_path: Path
) -> tuple[dict[Path, bytes], tuple[Path, tuple[Page, ...]]]:
    from concurrent.futures import ThreadPoolExecutor

    store = state.active_recording
    bp = client.get_blueprint(store_id=store).blueprint
    layout = _layout_pages(bp)
    images: dict[Path, bytes] = {}
    settled, frame = _settle(client, deadline, proc, log_path)
    images[out] = frame
    pages: list[Page] = []
    used: set[str] = set()
    shown = bp  # the blueprint the viewer is showing
    for choice, view_keys, name in layout:
        if time.monotonic() >= deadline:
            raise ViewerError(f"the render ran out of time after {len(pages)} of {len(layout)} pages; raise --timeout")
        if any(shown[tabs]["ContainerBlueprint"].get("active_tab") != child for tabs, child in choice.items()):
            shown = copy.deepcopy(bp)
            for tabs, child in choice.items():
                shown[tabs]["ContainerBlueprint"]["active_tab"] = child
            client.set_blueprint(shown, store_id=store)
            settled, frame = _settle(client, deadline, proc, log_path)
        page_slug = _slug(name) if name else ""
        page_path = out.with_name(f"{out.stem}_{page_slug}.png") if page_slug else out
        if page_slug:  # views outside every tab are on the window image
            images[page_path] = frame
        now = {v.view_id: v for v in client.get_state().views}
        found = [now[k.split("/")[2]] for k in view_keys if k.split("/")[2] in now]  # unknown classes are dropped
        paths = []
        for v in found:
            stem = f"{out.stem}_{page_slug}__{_slug(v.name)}" if page_slug else f"{out.stem}_{_slug(v.name)}"
            k, unique = 2, stem
            while unique.lower() in used:  # also distinct on case-insensitive file systems
                unique, k = f"{stem}-{k}", k + 1
            used.add(unique.lower())
            paths.append(out.with_name(unique + ".png"))
        # The viewer answers screenshot requests that arrive together from one painted frame.
        with ThreadPoolExecutor(max_workers=max(1, min(8, len(found)))) as pool:
            pngs = list(pool.map(client.take_screenshot, [v.view_id for v in found]))
        shots = []
        for v, vpath, png in zip(found, paths, pngs, strict=True):
            images[vpath] = png
            shots.append(
                ViewShot(
                    view_id=v.view_id,
                    name=v.name,
                    view_class=v.view_class,
                    origin=v.origin,
                    page=name,
                    path=vpath,
                    errors=tuple(_report(r) for r in v.reports if r.severity == "error"),
                    warnings=tuple(_report(r) for r in v.reports if r.severity != "error"),
                )
            )
        pages.append(Page(name=name, path=page_path, settled=settled, views=tuple(shots)))
    return images, (out, tuple(pages))


def _report(r: Any) -> str:
    return f"{r.summary} ({r.details})" if r.details else str(r.summary)


def _stop(proc: subprocess.Popen[bytes], grace: float = 5.0) -> None:
    """Stop the viewer binary we started (it is the process itself, not a wrapper)."""
    if proc.poll() is not None:
        return
    proc.terminate()
    try:
        proc.wait(timeout=grace)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait(timeout=grace)
