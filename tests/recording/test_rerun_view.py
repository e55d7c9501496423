"""The live view's logging, read back from an .rrd file with rerun's own reader; and our
MCAP files open in rerun's MCAP reader (whole, and cut short with recovery)."""

from __future__ import annotations

import shutil
from collections import Counter

import pytest

pytest.importorskip("rerun")

from recording.records import Goal, JointSample, PointsSample, Scene  # noqa: E402
from recording.rerun_view import OPTICAL, RerunView, open_stream  # noqa: E402

from .conftest import GEOMETRY, synthetic_run  # noqa: E402
from .test_recorder import record  # noqa: E402


def rows(path) -> Counter:
    from rerun.chunk import RrdReader

    out: Counter = Counter()
    for chunk in RrdReader(path).stream():
        out[chunk.entity_path.lstrip("/")] += chunk.num_rows
    return out


def test_every_record_kind_reaches_its_entity(tmp_path):
    records = synthetic_run(120)
    sink = open_stream("file", path=tmp_path / "view.rrd")
    view = RerunView(sink.stream, GEOMETRY)
    for r in records:
        view.log(r)
    sink.close()
    got = rows(tmp_path / "view.rrd")
    n = {kind: sum(isinstance(r, kind) for r in records)
         for kind in (JointSample, PointsSample, Goal, Scene)}
    assert got["world/points"] == got["world/targets"] == n[PointsSample]
    assert got["timeline/max_unattended"] == n[PointsSample] + 1      # + its series name
    assert got["timeline/joints"] == n[JointSample] + 1
    # the joint transforms: one per sample, and the rest pose logged with the statics
    assert got["world/pan"] == got["world/pan/tilt"] == n[JointSample] + 1
    assert got["timeline/goal"] == n[Goal] + 1 and got["world/tour"] == n[Goal]
    assert got["world/scene"] == n[Scene]
    for static in (f"{OPTICAL}/image", f"{OPTICAL}/fovea", OPTICAL, "world"):
        assert got[static] == 1
    assert got["events"] > 0


def test_a_viewer_that_goes_away_is_the_views_error_not_the_runs(tmp_path):
    from recording.live import LiveView
    from recording.rerun_view import ViewSink

    class Gone(ViewSink):
        def close(self) -> None:
            super().close()
            raise RuntimeError("gRPC has been unable to connect")

    rrd = open_stream("file", path=tmp_path / "v.rrd")
    view = LiveView(Gone(rrd.stream, "file", rrd.address), GEOMETRY)
    for r in synthetic_run(10):
        view.put(r)
    stats = view.close()
    assert isinstance(stats.error, RuntimeError) and stats.handled > 0


def test_bad_mode():
    with pytest.raises(ValueError):
        open_stream("hologram")


def test_our_recordings_open_in_reruns_mcap_reader(tmp_path):
    from rerun.chunk import McapReader

    records = synthetic_run(80)
    record(tmp_path / "run.mcap", records, chunk_records=100)
    info = McapReader(tmp_path / "run.mcap", timeline_type="duration_ns").info()
    assert info.profile == "ros2" and info.summary_source == "embedded"
    assert {c.topic: c.message_count for c in info.channels}["/joint_states"] == 80
    topics = {c.entity_path.lstrip("/").split("/")[0] for c in
              McapReader(tmp_path / "run.mcap", timeline_type="duration_ns").stream()}
    assert {"joint_states", "tf", "attention", "neck"} <= topics
    # cut short: rerun recovers it too
    from mcap.reader import make_reader

    with (tmp_path / "run.mcap").open("rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None and len(summary.chunk_indexes) >= 2
    last = max(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
    data = (tmp_path / "run.mcap").read_bytes()
    (tmp_path / "cut.mcap").write_bytes(data[: last.chunk_start_offset + last.chunk_length // 2])
    cut = McapReader(tmp_path / "cut.mcap", timeline_type="duration_ns", recover=True).info()
    assert cut.summary_source != "embedded" and cut.message_count > 0
    shutil.rmtree(tmp_path)


def _serve(argv: list[str], timeout: float = 120.0) -> tuple[str, str, int]:
    """Run a neck command that ends up serving the web view; GET its address, then Ctrl-C.
    Returns (the page, stdout, exit code)."""
    import os
    import re
    import select
    import signal
    import subprocess
    import sys
    import time
    import urllib.request
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    env = dict(os.environ, PYTHONPATH=str(root))
    env.pop("DISPLAY", None)
    env.pop("WAYLAND_DISPLAY", None)
    proc = subprocess.Popen([sys.executable, "-m", "neck_cli.main", *argv],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, cwd=root, env=env)
    try:
        assert proc.stderr is not None
        err, deadline, address = b"", time.monotonic() + timeout, None
        while address is None:
            assert time.monotonic() < deadline, err
            if select.select([proc.stderr], [], [], 1.0)[0]:
                chunk = os.read(proc.stderr.fileno(), 4096)
                assert chunk, (proc.wait(), err)
                err += chunk
                found = re.search(rb"serving the view at (http://127\.0\.0\.1:\d+/\S*)", err)
                address = found.group(1).decode() if found else None
        with urllib.request.urlopen(address, timeout=30) as page:
            html = page.read().decode(errors="replace")
        proc.send_signal(signal.SIGINT)
        out, _ = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        for pipe in (proc.stdout, proc.stderr):
            if pipe is not None:
                pipe.close()
    return html, out.decode(), proc.returncode


def test_neck_view_serves_the_web_viewer_on_loopback(tmp_path):
    record(tmp_path / "run.mcap", synthetic_run(40))
    html, _, code = _serve(["view", str(tmp_path / "run.mcap"), "--mode", "web"])
    assert "<html" in html.lower() and code == 130


def test_simulate_view_plays_and_serves_then_ctrl_c(tmp_path):
    import json

    html, out, code = _serve(["simulate", "exp2_one_table", "--duration", "2", "--json",
                              "--view", "web", "--speed", "20"])
    assert "<html" in html.lower() and code == 130
    assert json.loads(out.splitlines()[0])["duration_s"] == 2.0
