"""rmw_zenoh's wire format, byte by byte.

The expected strings are derived by hand from rmw_zenoh's sources (ros2/rmw_zenoh,
``rmw_zenoh_cpp/src/detail/``): tokens and QoS from ``liveliness_utils.cpp`` at commit
3411fdec149fe0c932f24d4d79ef908eb81d7482 (``Entity::Entity``, ``qos_to_keyexpr``,
``mangle_name``; the topic key from ``TopicInfo::TopicInfo``), the DDS type name from
``type_support_common.cpp`` at d0ed920afebf008659ab02e4584eb2466cbba29b, the attachment
from ``attachment_helpers.cpp`` at 534747dca92adf15e1b1b975123037ca278db5ba (current) and
christophebedard/rmw_zenoh 37bef80040b450a78d6fb6e3f705b657fac29fd9 (named fields), with
zenoh-cpp's ``ext/serialization.hxx`` (a ``std::array`` is a sequence: LEB128 length, then
its elements). The GIDs were computed by rmw_zenoh's own ``simplified_xxhash3.cpp``
(ros2/rmw_zenoh bfc065f8c80cc3bc4d1963dc44ac5a472460903a) compiled standalone, fed the
token strings below.
"""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from neck_ros2 import wire

ZID = "31a8859f1780cdb5c5d89f75a232a570"
JS = "RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e"
TF = "RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087"
GU = "RIHS01_a39607203ccbdfc1b2ccf024e51f9397b42ffc2a3299533faf6c2bd1c3421ea3"

NODE = wire.NodeId(0, ZID, 0, "neck")
HEAD = wire.NodeId(7, ZID, 3, "neck", "/robot/head")

GOLDEN = [
    # (entity, token, gid)
    (NODE, f"@ros2_lv/0/{ZID}/0/0/NN/%/%/neck", "ba77edc3245ca15e6a7ea421068bd8b5"),
    (wire.Endpoint(NODE, 1, wire.PUBLISHER, "/joint_states", "sensor_msgs/msg/JointState", JS),
     f"@ros2_lv/0/{ZID}/0/1/MP/%/%/neck/%joint_states/sensor_msgs::msg::dds_::JointState_/"
     f"{JS}/1:2:1,10:,:,:,,", "e1d172464f03de545fc58f28a71ff0bd"),
    (wire.Endpoint(HEAD, 5, wire.PUBLISHER, "/tf_static", "tf2_msgs/msg/TFMessage", TF,
                   wire.QoS(durability=wire.TRANSIENT_LOCAL, depth=1)),
     f"@ros2_lv/7/{ZID}/3/5/MP/%/%robot%head/neck/%tf_static/tf2_msgs::msg::dds_::TFMessage_/"
     f"{TF}/1:1:1,1:,:,:,,", "36931f80600717d90591989399a7d714"),
    (wire.Endpoint(HEAD, 6, wire.SUBSCRIPTION, "graph_update",
                   "ros2_knowledge_graph_msgs/msg/GraphUpdate", GU, wire.QoS(depth=100)),
     f"@ros2_lv/7/{ZID}/3/6/MS/%/%robot%head/neck/%robot%head%graph_update/"
     f"ros2_knowledge_graph_msgs::msg::dds_::GraphUpdate_/{GU}/1:2:1,100:,:,:,,",
     "a31f4dd119de9e53ff20cfa2f06938de"),
]


@pytest.mark.parametrize("entity, token, gid", GOLDEN)
def test_tokens_and_gids_are_rmw_zenohs(entity, token, gid):
    made = wire.node_token(entity) if isinstance(entity, wire.NodeId) else wire.endpoint_token(entity)
    assert made == token
    assert wire.gid(made).hex() == gid
    assert wire.parse_token(token) == entity


def test_topic_keys():
    assert wire.topic_key(0, "/joint_states", "sensor_msgs/msg/JointState", JS) == \
        f"0/joint_states/sensor_msgs::msg::dds_::JointState_/{JS}"
    # Inner slashes are kept in the key, the leading one dropped; a relative name goes
    # under the node's namespace.
    assert GOLDEN[3][0].key == \
        f"7/robot/head/graph_update/ros2_knowledge_graph_msgs::msg::dds_::GraphUpdate_/{GU}"
    assert wire.topic_key(3, "attention/markers", "visualization_msgs/msg/MarkerArray",
                          "TypeHashNotSupported") == \
        "3/attention/markers/visualization_msgs::msg::dds_::MarkerArray_/TypeHashNotSupported"


def test_qos_strings():
    assert wire.QoS().token() == "1:2:1,10:,:,:,,"
    assert wire.QoS(wire.BEST_EFFORT, wire.VOLATILE, wire.KEEP_ALL, 0).token() == "2:2:2,0:,:,:,,"
    # Empty fields (how rmw_zenoh writes values equal to its default) read as its defaults.
    assert wire.QoS.parse(":1:,1:,:,:,,") == wire.QoS(durability=wire.TRANSIENT_LOCAL, depth=1)
    assert wire.QoS.parse("::,:,:,:,,") == wire.QoS(depth=42)
    assert wire.QoS.parse("1:2:1,10:5,0:,:1,2,3") == wire.QoS()  # durations are not ours


def test_type_names():
    assert wire.dds_type_name("tf2_msgs/msg/TFMessage") == "tf2_msgs::msg::dds_::TFMessage_"
    assert wire.ros_type_name("tf2_msgs::msg::dds_::TFMessage_") == "tf2_msgs/msg/TFMessage"


SEQ, STAMP = 0x0102030405060708, 1_700_000_000_123_456_789
GID = bytes.fromhex("e1d172464f03de545fc58f28a71ff0bd")
CURRENT = (SEQ.to_bytes(8, "little") + STAMP.to_bytes(8, "little") + b"\x10" + GID)
NAMED = (b"\x0fsequence_number" + SEQ.to_bytes(8, "little")
         + b"\x10source_timestamp" + STAMP.to_bytes(8, "little")
         + b"\x0asource_gid" + b"\x10" + GID)


def test_attachments_in_both_layouts():
    assert wire.encode_attachment(SEQ, STAMP, GID) == CURRENT
    assert len(CURRENT) == 33
    assert wire.encode_attachment(SEQ, STAMP, GID, wire.NAMED) == NAMED
    for data, layout in ((CURRENT, wire.CURRENT), (NAMED, wire.NAMED)):
        assert wire.decode_attachment(data) == (wire.Attachment(SEQ, STAMP, GID), layout)


def test_attachments_equal_zenoh_ext_serializer():
    """zenoh-ext's own serializer (what rmw_zenoh calls through zenoh-cpp) writes the
    same bytes for the same values."""
    ze = pytest.importorskip("zenoh.ext")
    ours = wire.encode_attachment(1, STAMP, GID)
    assert ours == ze.z_serialize((ze.Int64(1), ze.Int64(STAMP), GID)).to_bytes()
    named = ze.z_serialize(("sequence_number", ze.Int64(1), "source_timestamp", ze.Int64(STAMP),
                            "source_gid", GID)).to_bytes()
    assert wire.encode_attachment(1, STAMP, GID, wire.NAMED) == named


@pytest.mark.parametrize("data", [b"", CURRENT[:-1], CURRENT + b"\0", NAMED[:-1],
                                  NAMED.replace(b"source_gid", b"source_gif"), b"\x0f" * 33])
def test_bad_attachments_are_refused(data):
    with pytest.raises(wire.WireError) as info:
        wire.decode_attachment(data)
    assert info.value.where == "attachment"


@pytest.mark.parametrize("call, where", [
    (lambda: wire.NodeId(0, ZID, 0, "1neck"), "node name"),
    (lambda: wire.NodeId(0, ZID, 0, "ne*ck"), "node name"),
    (lambda: wire.NodeId(0, ZID, 0, "neck", "/ro$bot"), "namespace"),
    (lambda: wire.NodeId(0, ZID, 0, "neck", "/robot/"), "namespace"),
    (lambda: wire.NodeId(233, ZID, 0, "neck"), "domain"),
    (lambda: wire.NodeId(0, "Z1", 0, "neck"), "zid"),
    (lambda: wire.NodeId(0, ZID, -1, "neck"), "nid"),
    (lambda: wire.topic_key(0, "/a/**", "std_msgs/msg/String", JS), "topic"),
    (lambda: wire.topic_key(0, "/a#b", "std_msgs/msg/String", JS), "topic"),
    (lambda: wire.topic_key(0, "/a", "std_msgs/String", JS), "type"),
    (lambda: wire.topic_key(0, "/a", "std_msgs/msg/String", "RIHS01_xyz"), "type hash"),
    (lambda: wire.QoS(reliability=3), "reliability"),
    (lambda: wire.QoS(depth=-1), "depth"),
    (lambda: wire.Endpoint(NODE, 1, wire.SERVICE, "/a", "std_msgs/msg/String", JS), "kind"),
    (lambda: wire.encode_attachment(1, 2, b"short"), "gid"),
    (lambda: wire.encode_attachment(1, 2, GID, "old"), "layout"),
    (lambda: wire.parse_token(f"@ros2_lv/0/{ZID}/0/0/NN/%/%"), "token"),
    (lambda: wire.parse_token(f"@ros2_lv/0/{ZID}/0/0/XX/%/%/neck"), "token"),
    (lambda: wire.parse_token(f"@ros2_lv/x/{ZID}/0/0/NN/%/%/neck"), "token"),
    (lambda: wire.parse_token(GOLDEN[1][1].replace("1:2:1,10", "1:2:1")), "qos"),
    (lambda: wire.check_payload(b"\x00\x01"), "payload"),
])
def test_bad_names_and_values_name_the_part(call, where):
    with pytest.raises(wire.WireError) as info:
        call()
    assert info.value.where == where
    assert isinstance(info.value, ValueError)


def test_cdr_payload_header():
    wire.check_payload(wire.CDR_LE + b"\0\0\0\0")
    wire.check_payload(b"\x00\x00\x00\x00")  # big-endian CDR is CDR too


_part = st.from_regex(r"[A-Za-z_][A-Za-z0-9_]{0,12}", fullmatch=True)


@given(name=_part, ns=st.lists(_part, max_size=3), topic=st.lists(_part, min_size=1, max_size=3),
       nid=st.integers(0, 10**6), eid=st.integers(0, 10**6), domain=st.integers(0, 232),
       depth=st.integers(0, 10**4), transient=st.booleans())
def test_tokens_round_trip(name, ns, topic, nid, eid, domain, depth, transient):
    node = wire.NodeId(domain, ZID, nid, name, "/" + "/".join(ns))
    assert wire.parse_token(wire.node_token(node)) == node
    qos = wire.QoS(durability=wire.TRANSIENT_LOCAL if transient else wire.VOLATILE, depth=depth)
    ep = wire.Endpoint(node, eid, wire.PUBLISHER, "/" + "/".join(topic), "std_msgs/msg/String",
                       JS, qos)
    token = wire.endpoint_token(ep)
    assert wire.parse_token(token) == ep
    assert not any(c in token for c in "*$#?") and "//" not in token
