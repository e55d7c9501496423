"""Shared pieces of the recording tests: a synthetic run and an independent reader.

The independent reader is Foxglove's ``mcap`` with ``mcap-ros2-support``: it parses the
container itself (using the summary a clean close writes) and decodes every payload from
the schema text the file carries, so it checks rosbags' writing and our type definitions,
not our own reader.
"""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rosbags")
pytest.importorskip("mcap_ros2")

from recording.records import (  # noqa: E402
    Event,
    Goal,
    HeadGeometry,
    Health,
    JointHealth,
    JointSample,
    PointsSample,
    RunInfo,
    Scene,
    SceneItem,
    Transform,
    Transforms,
)

GEOMETRY = HeadGeometry(pan_axis=(0.0, 0.0, 1.1), tilt_offset=(0.0, 0.0, 0.06),
                        camera_offset=(0.05, 0.0, 0.04))
IDS = ("table.t1.0", "table.t1.1", "person.p1.0")


def synthetic_run(n: int, tick: float = 0.025) -> list:
    """A run of ``n`` samples with every record kind, in the order a run makes them."""
    from neck_driver.config import default_config

    out: list = [RunInfo(0.0, "start", {"command": "test", "stamp_offset_s": 0.0,
                                        "head": default_config().to_dict()}),
                 Scene(0.0, (SceneItem("table", "t1", (1.5, 0.0, 0.7), (0.8, 1.2, 0.05)),
                             SceneItem("person", "p1", (2.0, 1.0, 0.9), (0.4, 0.4, 1.8)))),
                 Transforms(0.0, (Transform("robot", "t1", (1.5, 0.0, 0.7)),), static=True),
                 Event(0.0, "added", IDS)]
    xyz = np.array([[1.5, -0.3, 0.75], [1.5, 0.3, 0.75], [2.0, 1.0, 1.6]])
    for i in range(n):
        t = i * tick
        pan = 0.4 * np.sin(t)
        out.append(JointSample(t, ("pan", "tilt"), (pan, -0.2), (0.4 * np.cos(t), 0.0),
                               (0.01, -0.02)))
        seen = np.array([i % 3 == 0, i % 3 == 1, False])
        out.append(PointsSample(t, IDS, xyz + [0.0, 0.001 * i, 0.0], np.array([t, t / 2, t]),
                                seen, (IDS[i % 3],)))
        if i % 40 == 0:
            out.append(Goal(t, (IDS[i % 3],), pan, -0.2, t + 0.4, (IDS[0], " ".join(IDS[1:]))))
            out.append(Event(t, "fixation", (IDS[i % 3],), "", (pan, -0.2)))
        if i % 40 == 20:
            out.append(Event(t, "attend", (IDS[i % 3],), "dwell"))
            out.append(Transforms(t, (Transform("robot", "p1", (2.0, 0.001 * i, 0.0)),)))
        if i % 100 == 50:
            out.append(Health(t, (JointHealth("pan", pan, pan, 0.0, 0.01, 35.0, 12.1, True,
                                              False, (-2.0, 2.0)),
                                  JointHealth("tilt", -0.2, -0.2, 0.0, 0.0, 36.0, 12.1, True,
                                              False, (-0.5, 0.5), 4, ("overheating",)))))
    out.append(Event(n * tick, "fault", (), "comm", (), {"error": "timeout", "id": 1}))
    out.append(RunInfo(n * tick, "end", {"cycles": 3}))
    return out


def expected_counts(records: list, geometry: HeadGeometry | None = GEOMETRY,
                    marker_period_s: float = 0.1) -> Counter:
    """The messages per topic the encoder makes of ``records`` (its contract: markers at
    most every ``marker_period_s`` of points samples, and at each scene)."""
    c: Counter = Counter()
    next_markers = -float("inf")
    for r in records:
        kind = type(r).__name__
        if kind == "JointSample":
            c["/joint_states"] += 1
            c["/tf"] += geometry is not None
        elif kind == "PointsSample":
            c["/attention/points"] += 1
            if r.t >= next_markers:
                next_markers = r.t + marker_period_s
                c["/attention/markers"] += geometry is not None
        elif kind == "Scene":
            c["/attention/markers"] += geometry is not None
        elif kind == "Event":
            c["/attention/events"] += 1
        elif kind == "Goal":
            c["/attention/goals"] += 1
        elif kind == "Transforms":
            c["/tf_static" if r.static else "/tf"] += 1
        elif kind == "Health":
            c["/diagnostics"] += 1
        elif kind == "RunInfo":
            c["/neck/run_info"] += 1
    if geometry is not None:
        c["/tf_static"] += 1            # the head's fixed frames, once
    return +c


def independent_read(path: Path) -> tuple[Counter, dict[str, list]]:
    """Counts per topic from the summary, and every decoded message per topic."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        counts = Counter({ch.topic: summary.statistics.channel_message_counts.get(cid, 0)
                          for cid, ch in summary.channels.items()})
        decoded: dict[str, list] = {}
        for _schema, channel, _message, msg in reader.iter_decoded_messages():
            decoded.setdefault(channel.topic, []).append(msg)
    return +counts, decoded
