"""The type layer: zero-filled building, errors that name the field, other distributions."""

from __future__ import annotations

import io

import pytest

from recording.markers import marker_array, static_markers
from recording.records import Event, PointsSample, RunInfo, SceneItem
from recording.types import Types, types

from .conftest import GEOMETRY, synthetic_run


def test_make_fills_what_is_not_given_and_refuses_unknown_fields():
    ty = types()
    js = ty.make("sensor_msgs/msg/JointState", name=["pan"], position=[1.5])
    assert js.header.frame_id == "" and js.header.stamp.sec == 0
    assert js.position.dtype.name == "float64" and list(js.position) == [1.5]
    assert len(js.velocity) == 0
    with pytest.raises(TypeError):
        ty.make("sensor_msgs/msg/JointState", positions=[1.0])
    with pytest.raises(KeyError):
        ty.make("sensor_msgs/msg/NoSuchThing")
    assert ty.unknown(["sensor_msgs/msg/JointState", "x/msg/Y"]) == ["x/msg/Y"]


def test_unknown_distribution():
    with pytest.raises(ValueError):
        Types("nosuchdistro")


def test_records_refuse_bad_kinds():
    with pytest.raises(ValueError):
        Event(0.0, "exploded")
    with pytest.raises(ValueError):
        RunInfo(0.0, "middle", {})
    with pytest.raises(ValueError):
        SceneItem("dragon", "d", (0, 0, 0), (1, 1, 1))


@pytest.mark.parametrize("distro", ["humble", "jazzy", "kilted"])
def test_the_markers_build_on_other_distributions(distro):
    """Humble's Marker has fewer fields than Jazzy's: the builders name only what they mean,
    so the same code serializes for either, and an independent decoder reads it from that
    distribution's schema text."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from mcap_ros2.writer import Writer as Ros2Writer

    ty = types(distro)
    records = synthetic_run(3)
    points = next(r for r in records if isinstance(r, PointsSample))
    scene = records[1]
    msg = marker_array(ty, 5, GEOMETRY, points=points,
                       static=static_markers(ty, GEOMETRY, scene))
    data = ty.serialize(msg)
    buf = io.BytesIO()
    w = Ros2Writer(buf)
    schema = w.register_msgdef("visualization_msgs/msg/MarkerArray",
                               ty.msgdef("visualization_msgs/msg/MarkerArray"))
    w.finish()
    buf.seek(0)
    decode = DecoderFactory().decoder_for("cdr", schema)
    assert decode is not None
    back = decode(data)
    assert [mk.ns for mk in back.markers][:2] == ["", "points"]
    assert len(back.markers[1].points) == len(points.ids)
    assert make_reader(io.BytesIO(buf.getvalue())).get_summary() is not None
