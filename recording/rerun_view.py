"""The live view: records drawn in rerun (the optional ``viz`` extra).

:class:`RerunView` logs each record to a rerun recording stream: the scene's items as boxes,
every attention point coloured by unattended time (:mod:`recording.colors`, as the
markers), the current targets and the tour, the head's frames as an entity tree
(``world/pan/tilt/camera/optical``, the transforms of :mod:`recording.frames`) with the
camera as a pinhole whose frustum rerun draws, the fovea as a rectangle in it, and time
series of pan, tilt, the goals and the largest unattended time. Events go to a text log.

:func:`open_stream` makes the stream and its sink: a native viewer (``spawn``), rerun's web
viewer served on loopback (``web``; the address is returned for printing), or an ``.rrd``
file. The view keeps only what a later record needs (the latest points, for the tour).
"""

from __future__ import annotations

import socket
import urllib.parse
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .colors import KIND_COLORS, unattended_colors
from .frames import OPTICAL_ROTATION, frustum_lines, quat_y, quat_z
from .markers import tour_points
from .records import (
    Event,
    Goal,
    HeadGeometry,
    Health,
    JointSample,
    PointsSample,
    RunInfo,
    Scene,
)

__all__ = ["RerunView", "open_stream", "ViewSink", "VIEW_MODES", "rerun_available",
           "has_display"]

VIEW_MODES = ("auto", "spawn", "web")
HEAD = "world/pan"
TILT = f"{HEAD}/tilt"
CAMERA = f"{TILT}/camera"
OPTICAL = f"{CAMERA}/optical"


def rerun_available() -> bool:
    try:
        import rerun  # noqa: F401
    except ImportError:
        return False
    return True


def _rgba(c: Any) -> np.ndarray:
    return (np.asarray(c, dtype=float) * 255).round().astype(np.uint8)


class RerunView:
    """Logs records to ``stream`` (see the module docstring). Times are the run's clock:
    a ``duration`` timeline for simulated time, wall-clock timestamps when
    ``stamp_offset_s`` maps the run's monotonic clock to wall time. With
    ``sample_period_s`` joint and point samples are drawn at most that often."""

    def __init__(self, stream: Any, geometry: HeadGeometry, *, scale_s: float = 10.0,
                 stamp_offset_s: float = 0.0, timeline: str = "time",
                 sample_period_s: float = 0.0):
        import rerun as rr

        self.rr = rr
        self.stream = stream
        self.geometry = geometry
        self.scale_s = float(scale_s)
        self.offset = float(stamp_offset_s)
        self.timeline = timeline
        self._points: PointsSample | None = None
        self._static_logged = False
        # Joint and point samples closer than this (run clock) are skipped: a live view
        # needs no more than the eye does, and rerun's logging is the view's cost.
        self.sample_period_s = float(sample_period_s)
        self._next = {JointSample: -np.inf, PointsSample: -np.inf}

    def _time(self, t: float) -> None:
        if self.offset:
            self.rr.set_time(self.timeline, timestamp=t + self.offset, recording=self.stream)
        else:
            self.rr.set_time(self.timeline, duration=t, recording=self.stream)

    def _log(self, path: str, *items: Any, static: bool = False) -> None:
        self.rr.log(path, *items, static=static, recording=self.stream)

    def _static(self) -> None:
        rr, g = self.rr, self.geometry
        self._static_logged = True
        self._log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        self._log(CAMERA, rr.Transform3D(translation=g.camera_offset), static=True)
        self._log(OPTICAL, rr.Transform3D(quaternion=OPTICAL_ROTATION), static=True)
        aspect = np.tan(g.hfov / 2) / np.tan(g.vfov / 2)
        self._log(f"{OPTICAL}/image", rr.Pinhole(fov_y=g.vfov, aspect_ratio=float(aspect),
                                                  camera_xyz=rr.ViewCoordinates.RDF,
                                                  image_plane_distance=1.0), static=True)
        fovea = frustum_lines(g, 1.0, g.fovea)[3::4]      # the far rectangle's corners
        self._log(f"{OPTICAL}/fovea", rr.LineStrips3D([np.vstack([fovea, fovea[:1]])],
                                                      colors=_rgba(KIND_COLORS["fovea"])),
                  static=True)
        self._log(HEAD, rr.Transform3D(translation=g.pan_axis, quaternion=quat_z(0.0)))
        self._log(TILT, rr.Transform3D(translation=g.tilt_offset, quaternion=quat_y(0.0)))
        for path, names in (("timeline/joints", ["pan", "tilt"]),
                            ("timeline/goal", ["goal pan", "goal tilt"]),
                            ("timeline/max_unattended", ["max unattended (s)"])):
            self._log(path, rr.SeriesLines(names=names), static=True)

    def log(self, record: Any) -> None:
        rr = self.rr
        if not self._static_logged:
            self._static()
        kind = type(record)
        if kind in self._next:
            if record.t < self._next[kind]:
                if kind is PointsSample:
                    self._points = record      # the tour is drawn on the latest points
                return
            self._next[kind] = record.t + self.sample_period_s
        self._time(record.t)
        if isinstance(record, JointSample):
            names = record.names
            if "pan" in names and "tilt" in names:
                pan = record.position[names.index("pan")]
                tilt = record.position[names.index("tilt")]
                g = self.geometry
                self._log(HEAD, rr.Transform3D(translation=g.pan_axis, quaternion=quat_z(pan)))
                self._log(TILT, rr.Transform3D(translation=g.tilt_offset,
                                               quaternion=quat_y(-tilt)))
            self._log("timeline/joints", rr.Scalars(np.asarray(record.position, dtype=float)))
        elif isinstance(record, PointsSample):
            self._points = record
            self._log("world/points", rr.Points3D(
                record.xyz, radii=0.02, colors=_rgba(unattended_colors(record.unattended,
                                                                       self.scale_s)),
                labels=list(record.ids), show_labels=False))
            where = {pid: i for i, pid in enumerate(record.ids)}
            rows = [where[p] for p in record.targets if p in where]
            self._log("world/targets", rr.Points3D(record.xyz[rows].reshape(-1, 3), radii=0.04,
                                                   colors=_rgba(KIND_COLORS["target"])))
            most = float(record.unattended.max()) if len(record.ids) else 0.0
            self._log("timeline/max_unattended", rr.Scalars(most))
        elif isinstance(record, Goal):
            self._log("timeline/goal", rr.Scalars([float(record.pan), float(record.tilt)]))
            self._tour(record)
        elif isinstance(record, Scene):
            items = record.items
            self._log("world/scene", rr.Boxes3D(
                centers=[i.xyz for i in items], sizes=[i.size for i in items],
                quaternions=[i.rotation for i in items],
                colors=[_rgba(KIND_COLORS[i.kind]) for i in items],
                labels=[i.name for i in items]))
        elif isinstance(record, Event):
            text = f"{record.kind} {' '.join(record.ids)} {record.detail}".strip()
            level = "WARN" if record.kind in ("watchdog", "fault", "unreachable",
                                                   "ignored") else "INFO"
            self._log("events", rr.TextLog(text, level=level))
        elif isinstance(record, RunInfo):
            self._log("events", rr.TextLog(f"run {record.phase}", level="INFO"))
        elif isinstance(record, Health):
            for j in record.joints:
                self._log(f"timeline/temperature/{j.name}", rr.Scalars(float(j.temperature)))

    def _tour(self, goal: Goal) -> None:
        pts = self._points
        if pts is None:
            return
        stops = tour_points(pts, goal)
        strips = [stops] if len(stops) > 1 else []
        self._log("world/tour", self.rr.LineStrips3D(strips, colors=_rgba(KIND_COLORS["tour"])))


@dataclass
class ViewSink:
    """An open rerun stream and where it goes: ``address`` is the web viewer's URL (web),
    the ``.rrd`` path (file) or ``None`` (a spawned native viewer)."""

    stream: Any
    mode: str
    address: str | None

    def close(self) -> None:
        self.stream.flush()
        if self.mode == "file":
            self.stream.disconnect()


def has_display() -> bool:
    """Whether a native viewer can open a window here (X11 or Wayland)."""
    import os

    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def open_stream(mode: str = "auto", *, path: str | Path | None = None,
                application: str = "neck") -> ViewSink:
    """A rerun stream for ``mode``: ``spawn`` a native viewer, serve the ``web`` viewer on
    127.0.0.1, ``auto`` (spawn with a display, web without), or ``file`` (``path``)."""
    import rerun as rr

    if mode not in VIEW_MODES + ("file",):
        raise ValueError(f"view mode must be one of {', '.join(VIEW_MODES)}, got {mode!r}")
    stream = rr.RecordingStream(application)
    if mode == "file":
        if path is None:
            raise ValueError("a file view needs a path")
        stream.save(str(path))
        return ViewSink(stream, "file", str(path))
    if mode == "auto":
        mode = "spawn" if has_display() else "web"
    if mode == "spawn":
        stream.spawn()
        return ViewSink(stream, "spawn", None)
    serve = getattr(stream, "serve_relay", None) or stream.serve_grpc
    uri = serve(bind_ip="127.0.0.1", grpc_port=_free_port())
    web_port = _free_port()
    rr.serve_web_viewer(bind_ip="127.0.0.1", web_port=web_port, open_browser=False,
                        connect_to=uri)
    address = f"http://127.0.0.1:{web_port}/?url={urllib.parse.quote(uri, safe='')}"
    return ViewSink(stream, "web", address)
