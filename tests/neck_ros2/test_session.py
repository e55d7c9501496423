"""The session as a ROS machine sees it: a plain Zenoh observer in another process,
connected to a router on loopback, receives the tokens and attachments rmw_zenoh writes."""

from __future__ import annotations

import time

import pytest

from neck_ros2 import wire
from neck_ros2.session import DEFAULT_ROUTER, Ros2Session, build_config, domain_from_env

JS = "RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e"
TF = "RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087"


def test_tokens_and_samples_reach_an_observer(side, ros_router):
    observer = side("ros_side.py", "observe", ros_router)
    with Ros2Session(connect=[f"tcp/127.0.0.1:{ros_router}"], domain=3) as s:
        node = s.node("neck", "/robot")
        pub = s.publisher(node, "/joint_states", "sensor_msgs/msg/JointState", JS)
        static = s.publisher(node, "/tf_static", "tf2_msgs/msg/TFMessage", TF,
                             wire.QoS(durability=wire.TRANSIENT_LOCAL, depth=1))
        token = observer.next(lambda m: "/NN/" in m.get("token", ""))["token"]
        assert wire.parse_token(token) == node
        assert node.zid == s.zid and node.domain == 3
        tokens = {observer.next(lambda m, t=t: t in m.get("token", ""))["token"]
                  for t in ("%joint_states", "%tf_static")}
        assert tokens == {pub.token_key, static.token_key}
        assert wire.parse_token(static.token_key).qos.durability == wire.TRANSIENT_LOCAL
        payload = wire.CDR_LE + bytes(range(12))
        deadline = time.monotonic() + 10
        sample = None
        while sample is None and time.monotonic() < deadline:
            pub.put(payload)   # until the router has the observer's interest
            try:
                sample = observer.next(lambda m: m.get("key") == pub.endpoint.key, 0.2)
            except TimeoutError:
                pass
        assert sample is not None
        assert sample["key"] == f"3/joint_states/sensor_msgs::msg::dds_::JointState_/{JS}"
        assert bytes.fromhex(sample["payload"]) == payload
        att, layout = wire.decode_attachment(bytes.fromhex(sample["attachment"]))
        assert layout == wire.CURRENT and att.gid == wire.gid(pub.token_key)
        assert 1 <= att.sequence <= pub.sequence
        assert abs(att.timestamp_ns - time.time_ns()) < 30e9
    # Closing the session takes its tokens off the graph.
    observer.next(lambda m: m.get("token") == token and m["alive"] is False)


def test_named_layout_on_request(side, ros_router):
    observer = side("ros_side.py", "observe", ros_router)
    with Ros2Session(connect=[f"tcp/127.0.0.1:{ros_router}"], domain=0,
                     layout=wire.NAMED) as s:
        pub = s.publisher(s.node("neck"), "/joint_states", "sensor_msgs/msg/JointState", JS)
        observer.next(lambda m: m.get("token") == pub.token_key)
        for _ in range(100):
            pub.put(wire.CDR_LE)
            try:
                sample = observer.next(lambda m: m.get("key") == pub.endpoint.key, 0.1)
                break
            except TimeoutError:
                continue
        att, layout = wire.decode_attachment(bytes.fromhex(sample["attachment"]))
        assert layout == wire.NAMED and att.gid == pub.gid


def test_humble_keys_carry_no_type_hash():
    with Ros2Session(connect=["tcp/127.0.0.1:9"], domain=1, type_hashes=False) as s:
        pub = s.publisher(s.node("neck"), "/joint_states", "sensor_msgs/msg/JointState", JS)
        assert pub.endpoint.key == \
            "1/joint_states/sensor_msgs::msg::dds_::JointState_/TypeHashNotSupported"
        assert "/TypeHashNotSupported/" in pub.token_key


def test_remote_endpoints_need_the_allow_flag():
    for where, kwargs in (("connect", {"connect": ["tcp/192.0.2.1:7447"]}),
                          ("listen", {"listen": ["tcp/0.0.0.0:7448"]})):
        with pytest.raises(wire.WireError) as info:
            build_config(kwargs.get("connect"), kwargs.get("listen"), False, None)
        assert info.value.where == where
    build_config(["tcp/192.0.2.1:7447"], None, True, None)   # allowed explicitly
    build_config(None, None, False, None)                     # the local router
    assert DEFAULT_ROUTER == "tcp/127.0.0.1:7447"


def test_an_absent_router_delays_nothing_and_is_joined_when_it_comes(side, unused_port):
    port = unused_port()
    t0 = time.monotonic()
    with Ros2Session(connect=[f"tcp/127.0.0.1:{port}"], domain=0, retry_s=0.2) as s:
        pub = s.publisher(s.node("neck"), "/joint_states", "sensor_msgs/msg/JointState", JS)
        assert pub.put(wire.CDR_LE) == 0 and pub.dropped == 1   # no router: dropped
        assert time.monotonic() - t0 < 0.5 and not s.connected
        side("ros_side.py", "router", port)
        observer = side("ros_side.py", "observe", port)
        assert s.wait_open(10.0)
        observer.next(lambda m: m.get("token") == pub.token_key)   # declared on opening


@pytest.mark.parametrize("env, domain", [({}, 0), ({"ROS_DOMAIN_ID": ""}, 0),
                                         ({"ROS_DOMAIN_ID": "42"}, 42)])
def test_ros_domain_id(env, domain):
    assert domain_from_env(env) == domain


@pytest.mark.parametrize("value", ["x", "-1", "233"])
def test_bad_ros_domain_id(value):
    with pytest.raises(wire.WireError) as info:
        domain_from_env({"ROS_DOMAIN_ID": value})
    assert info.value.where == "ROS_DOMAIN_ID"
