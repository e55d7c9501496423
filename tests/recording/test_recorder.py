"""The recorder's files, read back by an independent reader: every topic, every count, the
values, the bag directory's metadata, and what survives a killed process or a full disk."""

from __future__ import annotations

import io
import json
import os
import signal
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from recording.bag import RecordingError
from recording.reader import Messages, read_messages, read_recording
from recording.recorder import Recorder
from recording.records import JointSample, PointsSample, RunInfo, Transforms
from recording.topics import TOPICS

from .conftest import GEOMETRY, IDS, expected_counts, independent_read, synthetic_run

HERE = Path(__file__).parent


def record(path: Path, records: list, **options) -> object:
    with Recorder(path, geometry=GEOMETRY, lossless=True, **options) as rec:
        for r in records:
            assert rec.record(r)
    return rec.close()


def test_every_topic_and_count_read_back_by_mcap(tmp_path):
    records = synthetic_run(300)
    stats = record(tmp_path / "run.mcap", records)
    counts, decoded = independent_read(tmp_path / "run.mcap")
    want = expected_counts(records)
    assert counts == want
    assert set(counts) == {t.name for t in TOPICS.values()}     # every topic is exercised
    assert stats.messages == dict(want) and stats.dropped == {} and stats.error is None
    assert not list(tmp_path.glob(".*")), "the writer's scratch directory is left behind"

    samples = [r for r in records if isinstance(r, JointSample)]
    js = decoded["/joint_states"]
    assert [list(m.position) for m in js] == [list(s.position) for s in samples]
    assert [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in js] == \
        [round(s.t * 1e9) for s in samples]
    points = [r for r in records if isinstance(r, PointsSample)]
    ap = decoded["/attention/points"]
    assert [m.t for m in ap] == [p.t for p in points]
    assert all(list(m.ids) == list(IDS) for m in ap)
    np.testing.assert_array_equal([np.reshape(m.positions, (-1, 3)) for m in ap],
                                  [p.xyz for p in points])
    kinds = Counter(m.kind for m in decoded["/attention/events"])
    assert kinds == Counter({4: 8, 2: 7, 0: 1, 6: 1})   # fixation, attend, added, fault
    fault = decoded["/attention/events"][-1]
    assert json.loads(fault.info) == {"error": "timeout", "id": 1}
    goal = decoded["/attention/goals"][1]
    assert (goal.arrival.sec * 10**9 + goal.arrival.nanosec) == round(goal.arrival_t * 1e9)
    frames = {(x.header.frame_id, x.child_frame_id)
              for m in decoded["/tf"] for x in m.transforms}
    assert {("robot", "head_pan"), ("head_pan", "head_tilt"), ("robot", "p1")} == frames
    static = {(x.header.frame_id, x.child_frame_id)
              for m in decoded["/tf_static"] for x in m.transforms}
    assert static == {("head_tilt", "camera"), ("camera", "camera_optical"), ("robot", "t1")}
    levels = [[s.level for s in m.status] for m in decoded["/diagnostics"]]
    assert levels[0] == [0, 2]                           # the tilt reports an alert
    namespaces = {mk.ns for m in decoded["/attention/markers"] for mk in m.markers}
    assert {"points", "targets", "tour", "frustum", "fovea", "scene.table", "scene.person",
            "labels"} <= namespaces
    runs = [json.loads(m.data) for m in decoded["/neck/run_info"]]
    assert runs == [records[0].data, {"cycles": 3}]


def test_marker_colours_follow_unattended_time(tmp_path):
    records = synthetic_run(200)
    record(tmp_path / "run.mcap", records)
    _, decoded = independent_read(tmp_path / "run.mcap")
    last = decoded["/attention/markers"][-1]
    pts = next(mk for mk in last.markers if mk.ns == "points")
    # unattended (t, t/2, t) at t ~ 5 s with a 10 s scale: the first and last redder
    red = [c.r for c in pts.colors]
    green = [c.g for c in pts.colors]
    assert red[0] == red[2] > red[1] and green[1] >= green[0]


def test_bag_directory_has_metadata_for_ros2_bag(tmp_path):
    from rosbags.rosbag2 import Reader
    from ruamel.yaml import YAML

    records = synthetic_run(100)
    record(tmp_path / "bag", records)
    bag = tmp_path / "bag"
    assert sorted(p.name for p in bag.iterdir()) == ["bag.mcap", "metadata.yaml"]
    meta = YAML(typ="safe").load((bag / "metadata.yaml").read_text())
    info = meta["rosbag2_bagfile_information"]
    want = expected_counts(records)
    assert info["storage_identifier"] == "mcap" and info["version"] == 8
    assert {t["topic_metadata"]["name"]: t["message_count"]
            for t in info["topics_with_message_count"]} == dict(want)
    hashes = {t["topic_metadata"]["name"]: t["topic_metadata"]["type_description_hash"]
              for t in info["topics_with_message_count"]}
    assert hashes["/joint_states"] == ("RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0"
                                       "350f11c5882bc9179260e")
    with Reader(bag) as reader:
        assert {c.topic: c.msgcount for c in reader.connections} == dict(want)
    counts, _ = independent_read(bag / "bag.mcap")
    assert counts == want


def test_an_existing_path_is_never_overwritten(tmp_path):
    target = tmp_path / "run.mcap"
    target.write_bytes(b"precious")
    with pytest.raises(RecordingError):
        Recorder(target)
    assert target.read_bytes() == b"precious"
    (tmp_path / "bag").mkdir()
    with pytest.raises(RecordingError):
        Recorder(tmp_path / "bag")
    with pytest.raises(RecordingError):
        Recorder(tmp_path / "missing" / "run.mcap")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bag", "run.mcap"]


def test_own_reader_gives_the_records_back(tmp_path):
    records = synthetic_run(120)
    record(tmp_path / "run.mcap", records)
    rec = read_recording(tmp_path / "run.mcap")
    assert rec.info.complete and rec.info.truncated_at is None
    assert rec.start == records[0] and rec.end == records[-1]
    got = [r for r in rec.records if isinstance(r, PointsSample)]
    want = [r for r in records if isinstance(r, PointsSample)]
    assert [(p.t, p.ids, p.targets) for p in got] == [(p.t, p.ids, p.targets) for p in want]
    for a, b in zip(got, want):
        np.testing.assert_array_equal(a.xyz, b.xyz)
        np.testing.assert_array_equal(a.unattended, b.unattended)
        np.testing.assert_array_equal(a.in_fovea, b.in_fovea)
    for kind in ("Event", "Goal", "Health"):
        assert [r for r in rec.records if type(r).__name__ == kind] == \
            [r for r in records if type(r).__name__ == kind]
    joints = [r for r in rec.records if isinstance(r, JointSample)]
    sent = [r for r in records if isinstance(r, JointSample)]
    assert [j.position for j in joints] == [s.position for s in sent]
    assert max(abs(j.t - s.t) for j, s in zip(joints, sent)) <= 1e-9
    scenes = rec.of(type(records[1]))
    assert len(scenes) == 1 and scenes[0].items == records[1].items


def _stream_count(path: Path) -> Counter:
    """Messages an MCAP stream reader decodes (mcap-ros2-support) before the file ends."""
    from mcap.records import Channel, Message, Schema
    from mcap.stream_reader import StreamReader
    from mcap_ros2.decoder import DecoderFactory

    factory = DecoderFactory()
    schemas: dict = {}
    channels: dict = {}
    counts: Counter = Counter()
    with open(path, "rb") as f:
        try:
            for r in StreamReader(f).records:
                if isinstance(r, Schema):
                    schemas[r.id] = r
                elif isinstance(r, Channel):
                    channels[r.id] = r
                elif isinstance(r, Message):
                    ch = channels[r.channel_id]
                    decode = factory.decoder_for(ch.message_encoding, schemas[ch.schema_id])
                    assert decode is not None
                    decode(r.data)
                    counts[ch.topic] += 1
        except Exception:
            pass      # the cut-short end
    return counts


def _prefix(path: Path) -> tuple[Messages, list[float]]:
    info = Messages(path)
    pans = [m.msg.position[0] for m in read_messages(path, info=info)
            if m.topic == "/joint_states"]
    return info, pans


def test_a_killed_recorder_leaves_a_file_readable_to_its_last_chunk(tmp_path):
    path = tmp_path / "killed.mcap"
    proc = subprocess.Popen([sys.executable, str(HERE / "record_proc.py"), str(path)],
                            stdout=subprocess.PIPE, text=True, cwd=HERE.parent.parent)
    try:
        assert proc.stdout is not None and proc.stdout.readline().strip() == "recording"
        deadline = time.monotonic() + 20.0
        while time.monotonic() < deadline and not _prefix(path)[1][50:]:
            time.sleep(0.05)
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
        if proc.stdout is not None:
            proc.stdout.close()
    assert proc.returncode == -signal.SIGKILL
    assert not list(tmp_path.glob(".*")), "the writer's scratch directory is left behind"
    info, pans = _prefix(path)
    assert not info.complete and len(pans) >= 50
    assert pans == [float(i) for i in range(len(pans))]       # a gap-free prefix
    theirs = _stream_count(path)
    assert theirs["/joint_states"] == len(pans) == info.counts["/joint_states"]
    assert theirs == info.counts


def test_a_full_disk_stops_the_writer_and_keeps_the_file_readable(tmp_path):
    path = tmp_path / "full.mcap"
    limit = 256 * 1024
    out = subprocess.run([sys.executable, str(HERE / "record_proc.py"), str(path), str(limit)],
                         capture_output=True, text=True, timeout=60, cwd=HERE.parent.parent)
    assert out.returncode == 0, out.stderr
    stats = json.loads(out.stdout.splitlines()[-1])
    assert stats["error"] is not None and stats["error"].startswith("OSError")
    assert os.path.getsize(path) <= limit
    info, pans = _prefix(path)
    assert not info.complete and len(pans) > 10
    assert pans == [float(i) for i in range(len(pans))]
    assert _stream_count(path) == info.counts
    # everything the loop handed over is either in the file or counted as dropped
    written = stats["messages"]["/joint_states"]
    assert len(pans) <= written
    assert written + stats["dropped"].get("JointSample", 0) >= stats["samples"]


def test_cdr_bytes_match_an_independent_serializer(tmp_path):
    """Our payloads are byte-for-byte what mcap-ros2-support's writer makes of the same
    message from the schema text alone."""
    from mcap.reader import make_reader
    from mcap_ros2.writer import Writer as Ros2Writer

    from recording import messages as m
    from recording.types import types

    ty = types()
    sample = JointSample(1.25, ("pan", "tilt"), (0.5, -0.25), (1.0, 0.0), (0.1, 0.2))
    ours = ty.serialize(m.joint_state(ty, sample, round(sample.t * 1e9)))
    points = next(r for r in synthetic_run(2) if isinstance(r, PointsSample))
    ours_points = ty.serialize(m.attention_points(ty, points, 0, "robot"))
    buf = io.BytesIO()
    w = Ros2Writer(buf)
    js = w.register_msgdef("sensor_msgs/msg/JointState", ty.msgdef("sensor_msgs/msg/JointState"))
    ap = w.register_msgdef("neck_msgs/msg/AttentionPoints",
                           ty.msgdef("neck_msgs/msg/AttentionPoints"))
    w.write_message("/j", js, {"header": {"stamp": {"sec": 1, "nanosec": 250_000_000},
                                          "frame_id": ""},
                               "name": ["pan", "tilt"], "position": [0.5, -0.25],
                               "velocity": [1.0, 0.0], "effort": [0.1, 0.2]})
    w.write_message("/p", ap, {"header": {"stamp": {"sec": 0, "nanosec": 0},
                                          "frame_id": "robot"},
                               "t": points.t, "ids": list(points.ids),
                               "positions": [float(v) for v in points.xyz.ravel()],
                               "unattended": list(points.unattended),
                               "in_fovea": [bool(v) for v in points.in_fovea],
                               "targets": list(points.targets)})
    w.finish()
    buf.seek(0)
    theirs = {ch.topic: msg.data for _, ch, msg in make_reader(buf).iter_messages()}
    assert ours == theirs["/j"] and ours_points == theirs["/p"]
    assert ours[:4] == b"\x00\x01\x00\x00"          # XCDR1 little-endian encapsulation


def test_type_hashes_are_rep_2011s():
    from recording.types import OWN_TYPES, types

    ty = types()
    assert ty.type_hash("sensor_msgs/msg/JointState") == (
        "RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e")
    assert ty.type_hash("tf2_msgs/msg/TFMessage") == (
        "RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087")
    own = {ty.type_hash(f"neck_msgs/msg/{n}") for n in OWN_TYPES}
    assert len(own) == len(OWN_TYPES) and all(h.startswith("RIHS01_") for h in own)


def test_a_simulated_run_is_stamped_with_simulated_time_and_a_real_one_with_wall_time(tmp_path):
    sample = JointSample(12.5, ("pan", "tilt"), (0.0, 0.0), (0.0, 0.0))
    record(tmp_path / "sim.mcap", [sample])
    record(tmp_path / "real.mcap", [sample], stamp_offset_s=1.7e9)
    _, sim = independent_read(tmp_path / "sim.mcap")
    _, real = independent_read(tmp_path / "real.mcap")
    s, r = sim["/joint_states"][0].header.stamp, real["/joint_states"][0].header.stamp
    assert (s.sec, s.nanosec) == (12, 500_000_000)
    assert (r.sec, r.nanosec) == (1_700_000_012, 500_000_000)


def test_a_real_runs_file_cut_short_reads_on_the_runs_clock(tmp_path):
    # Read as a stream, /tf_static comes before the START that gives the stamps' offset:
    # every record still comes back on the run's clock, as from the whole file.
    offset = 1.7e9
    records = synthetic_run(300)
    records[0] = RunInfo(0.0, "start", {**records[0].data, "stamp_offset_s": offset})
    record(tmp_path / "run.mcap", records, stamp_offset_s=offset, chunk_records=100)
    whole = read_recording(tmp_path / "run.mcap")
    from mcap.reader import make_reader

    with (tmp_path / "run.mcap").open("rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None and len(summary.chunk_indexes) >= 3
    last = max(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
    data = (tmp_path / "run.mcap").read_bytes()
    (tmp_path / "cut.mcap").write_bytes(data[: last.chunk_start_offset + last.chunk_length // 2])
    cut = read_recording(tmp_path / "cut.mcap")
    assert cut.info.truncated and cut.start == records[0] and cut.end is None
    assert 0 < len(cut.records) < len(whole.records)
    assert max(r.t for r in cut.records) <= 300 * 0.025
    static = [r for r in cut.records if isinstance(r, Transforms) and r.static]
    assert static and all(abs(r.t) < 1e-6 for r in static)
    wanted = {(type(r).__name__, round(r.t, 6)) for r in whole.records}
    assert {(type(r).__name__, round(r.t, 6)) for r in cut.records} <= wanted
