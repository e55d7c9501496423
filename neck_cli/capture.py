"""``--record`` and ``--view`` for the commands that drive a head, and what they print.

:func:`add_capture_options` adds the flags; :func:`check_capture` refuses bad ones before
anything runs (a path that exists, a missing optional extra: exit 2 naming it). A
:class:`Capture` opens the recorder and the live view, writes the run's START description,
hands out the sinks the run feeds (an attention feed, a scene watch, a pacer) and at the
end writes the END description, closes both and reports what was dropped. A simulated run
is recorded without loss and stamped with simulated time; a real one may drop (counted)
and is stamped with wall time.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path
from typing import Any

from neck_cli.exits import EXIT_FAIL, EXIT_OK
from neck_cli.signals import finish as finish_despite_signals

RECORD_EXTRA = "record"
VIEW_EXTRA = "viz"


def add_capture_options(p: argparse.ArgumentParser, *, view: bool = True,
                        speed: bool = False) -> None:
    p.add_argument("--record", metavar="PATH",
                   help="record the run as ROS 2 messages: PATH.mcap is one MCAP file, any "
                        "other PATH a rosbag2 bag directory (needs the record extra)")
    if view:
        p.add_argument("--view", nargs="?", const="auto", choices=("auto", "spawn", "web"),
                       help="show the run live in rerun: a native viewer with a display, "
                            "else the web viewer served on 127.0.0.1 (needs the viz extra)")
    if speed:
        p.add_argument("--speed", type=float, metavar="X",
                       help="with --view: play simulated time at X times real speed "
                            "(default 1)")


def missing_extra(module: str, extra: str) -> str | None:
    """A message naming the extra when ``module`` cannot be imported."""
    import importlib.util

    if importlib.util.find_spec(module) is None:
        return (f"{module} is not installed: install the optional extra with "
                f"pip install -e '.[{extra}]' from the checkout")
    return None


def spawn_problem(mode: str) -> str | None:
    """Why a native viewer (``spawn``) cannot open here, or None."""
    from recording.rerun_view import has_display

    if mode == "spawn" and not has_display():
        return ("spawn opens a native viewer, and neither DISPLAY nor WAYLAND_DISPLAY is "
                "set: use web (rerun's web viewer on 127.0.0.1) or auto")
    return None


def check_capture(args: argparse.Namespace) -> str | None:
    """What is wrong with the capture flags (exit 2), or ``None``."""
    record = getattr(args, "record", None)
    if record is not None:
        for module in ("rosbags", "mcap"):
            msg = missing_extra(module, RECORD_EXTRA)
            if msg:
                return f"--record: {msg}"
        path = Path(record)
        if path.exists() or path.is_symlink():
            return f"--record: {path} exists; the recorder never overwrites (choose a new path)"
        if not path.parent.is_dir():
            return f"--record: {path.parent} is not a directory"
    view = getattr(args, "view", None)
    if view is not None:
        msg = missing_extra("rerun", VIEW_EXTRA) or spawn_problem(view)
        if msg:
            return f"--view: {msg}"
    speed = getattr(args, "speed", None)
    if speed is not None:
        if getattr(args, "view", None) is None:
            return "--speed paces a simulation for its live view: give --view too"
        if not (math.isfinite(speed) and speed > 0):
            return f"--speed must be a positive factor, got {speed}"
    return None


def _err(command: str, text: str) -> None:
    print(f"neck {command}: {text}", file=sys.stderr, flush=True)


class Capture:
    """The recorder and live view of one command (see the module docstring). ``start``
    is the START description; ``now`` the run's clock at this moment."""

    def __init__(self, args: argparse.Namespace, command: str, config: Any, *,
                 simulated: bool, now: float, start: dict[str, Any]):
        from recording.attention_feed import head_geometry

        self.command = command
        self.geometry = head_geometry(config)
        self.offset = 0.0 if simulated else time.time() - now
        self.simulated = simulated
        self.recorder: Any = None
        self.view: Any = None
        self.finished = False
        record, view = getattr(args, "record", None), getattr(args, "view", None)
        if record is not None:
            from recording.recorder import Recorder

            self.recorder = Recorder(record, geometry=self.geometry, stamp_offset_s=self.offset,
                                     lossless=simulated)
        if view is not None:
            from recording.live import LiveView
            from recording.rerun_view import open_stream

            sink = open_stream(view, application=f"neck {command}")
            self.view = LiveView(sink, self.geometry, stamp_offset_s=self.offset)
            if sink.address:
                _err(command, f"live view at {sink.address}")
        from recording.records import RunInfo

        self.put(RunInfo(now, "start", {
            "command": command, "clock": "simulated" if simulated else "real",
            "stamp_offset_s": self.offset, "head": config.to_dict(), **start}))

    @property
    def active(self) -> bool:
        return self.recorder is not None or self.view is not None

    def sinks(self) -> list[Any]:
        return [s for s in (self.recorder and self.recorder.record, self.view and self.view.put)
                if s]

    def put(self, record: Any) -> None:
        for sink in self.sinks():
            sink(record)

    def attention_feed(self, head_model: Any) -> Any:
        from recording.attention_feed import AttentionFeed

        return AttentionFeed(self.sinks(), head_model.in_fovea)

    def scene_watch(self, graph: Any, robot: str) -> Any:
        from recording.attention_feed import SceneWatch

        return SceneWatch(graph, robot, self.put)

    def pacer(self, speed: float | None) -> Any:
        """The tick hook that plays a simulation at ``speed`` x real time for its view."""
        if self.view is None or not self.simulated:
            return None
        from recording.live import Pacer

        return Pacer(speed if speed is not None else 1.0)

    def finish(self, now: float, end: dict[str, Any] | None, *,
               wait_view: bool = True) -> int:
        """Write END (none when ``end`` is None: a run that did not end, interrupted or
        never started), close the recorder and the view; EXIT_FAIL if the recording failed
        or lost records. A web view keeps serving until Ctrl-C when ``wait_view``. Once
        only: a second call does nothing."""
        from recording.records import RunInfo

        if self.finished:
            return EXIT_OK
        self.finished = True
        code = EXIT_OK
        if self.recorder is not None:
            # What the queue dropped so far goes into END; the total is reported below.
            if end is not None:
                self.recorder.record(RunInfo(now, "end", {**end, "recording": {
                    "dropped": self.recorder.dropped}}))
            stats = finish_despite_signals(self.recorder.close)
            if stats.error is not None:
                _err(self.command, f"the recording stopped early: {stats.error}; "
                                   f"{stats.path} holds what was written before it")
                code = EXIT_FAIL
            if stats.dropped_total:
                _err(self.command, f"the recorder dropped {stats.dropped_total} records "
                                   f"({dict(stats.dropped)}): it could not keep up")
                code = EXIT_FAIL
            if code == EXIT_OK:
                _err(self.command, f"recorded {sum(stats.messages.values())} messages to "
                                   f"{stats.path}")
        if self.view is not None:
            if end is not None:
                self.view.put(RunInfo(now, "end", end))
            vstats = finish_despite_signals(self.view.close)
            if vstats.error is not None:
                _err(self.command, f"the live view stopped: {vstats.error}")
            elif vstats.dropped_total:
                _err(self.command, f"the live view skipped {vstats.dropped_total} records "
                                   "it could not draw in time")
            if wait_view and self.view.address:
                serve_until_interrupted(self.command, self.view.address)
        return code


def serve_until_interrupted(command: str, address: str) -> None:
    """Keep this process (and rerun's server in it) alive until Ctrl-C."""
    _err(command, f"serving the view at {address}; Ctrl-C to stop")
    while True:
        time.sleep(3600)
