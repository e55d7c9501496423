"""The replica's decoder holds against a hostile peer: limits on depth, size and numbers.

Every payload a peer can send either decodes to well-formed deltas or is refused with
:class:`CodecError` - never RecursionError, OverflowError or anything else that would end
the thread merging it - and after each one the replica keeps merging valid messages.
Hypothesis takes real messages of a replica and replaces one part of them with something
nested, huge or of the wrong type.
"""

from __future__ import annotations

import json
import logging
import uuid

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from kg.replicated import ReplicatedGraph, codec
from kg.replicated.throttle import LogThrottle


def _source() -> ReplicatedGraph:
    """A replica whose messages reach every part of the format: nodes, a removal, text
    edges, transforms in rpy and quat, a moved frame."""
    g = ReplicatedGraph(detached=True, replica_id="src", wall_clock=iter(range(1, 10**6)).__next__)
    g.add_node("robot", "robot")
    g.add_node("t1", "table")
    g.add_node("gone", "x")
    g.remove_node("gone")
    g.add_edge("robot", "t1", "want_see")
    g.set_transform("robot", "t1", xyz=(1.0, 0.5, 0.0), rpy=(0.0, 0.0, 0.3))
    g.set_transform("robot", "t1", xyz=(1.5, 0.5, 0.0), rpy=(0.0, 0.0, 0.3))
    g.add_node("cam", "camera")
    g.set_transform("t1", "cam", quat=(0.0, 0.0, 0.0, 1.0))
    return g


SOURCE = _source()
MESSAGES = [json.loads(p) for p in SOURCE.take_outgoing()] + [json.loads(SOURCE.state_message())]


def _nested(depth: int) -> str:
    """JSON text nested ``depth`` deep, lists and objects in turn (as text: the standard
    encoder itself would not go that deep)."""
    opens = "".join("[" if i % 2 else '{"a":' for i in range(depth))
    closes = "".join("]" if i % 2 else "}" for i in reversed(range(depth)))
    return opens + "0" + closes


def _paths(value: object, path: tuple = ()) -> list[tuple]:
    out = [path]
    if isinstance(value, list):
        for i, v in enumerate(value):
            out += _paths(v, (*path, i))
    elif isinstance(value, dict):
        for k, v in value.items():
            out += _paths(v, (*path, k))
    return out


def _replace(value: object, path: tuple, new: object) -> object:
    if not path:
        return new
    copy = list(value) if isinstance(value, list) else dict(value)  # type: ignore[call-overload]
    copy[path[0]] = _replace(copy[path[0]], path[1:], new)
    return copy


# Hostile JSON fragments, as text.
hostile = st.one_of(
    st.integers(min_value=2, max_value=5000).map(_nested),                # nested
    st.integers(min_value=20, max_value=4000).map(lambda n: "9" * n),     # huge numbers
    st.integers(min_value=20, max_value=4000).map(lambda n: "-" + "9" * n),
    st.sampled_from(["1e400", "-1e400", "NaN", "Infinity", str(2**63), str(2**64), "-1"]),
    st.one_of(st.text(max_size=40), st.none(), st.booleans(), st.floats(), st.integers(),
              st.lists(st.integers(), max_size=5),
              st.dictionaries(st.text(max_size=5), st.integers(), max_size=3),
              st.just("[" * 2000 + "]" * 2000)).map(json.dumps),        # wrong types
)
_MARK = "\u0000hostile\u0000"


def _fresh_peer_message() -> tuple[bytes, str]:
    """A valid message from another replica adding a node no fuzzed payload names."""
    node = f"after-{uuid.uuid4().hex}"
    peer = ReplicatedGraph(detached=True, replica_id="good")
    peer.add_node(node, "thing")
    (payload,) = peer.take_outgoing()
    return payload, node


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_any_part_replaced_with_something_hostile_is_refused_or_merged_and_merging_goes_on(data):
    replica = ReplicatedGraph(detached=True, replica_id="victim")
    message = data.draw(st.sampled_from(MESSAGES))
    path = data.draw(st.sampled_from(_paths(message)))
    text = json.dumps(_replace(message, path, _MARK))
    payload = text.replace(json.dumps(_MARK), data.draw(hostile), 1).encode()
    try:
        replica.receive(payload)
    except codec.CodecError:
        pass                            # refused whole: nothing of it merged
    replica.check_replica()             # the view is what the state stands for
    good, node = _fresh_peer_message()
    replica.receive(good)
    assert replica.has_node(node)
    replica.check_replica()


@settings(max_examples=100, deadline=None)
@given(blob=st.binary(max_size=200) | st.text(max_size=200).map(str.encode))
def test_arbitrary_bytes_are_refused_or_decoded(blob):
    replica = ReplicatedGraph(detached=True, replica_id="victim")
    try:
        replica.receive(blob)
    except codec.CodecError:
        pass
    good, node = _fresh_peer_message()
    replica.receive(good)
    assert replica.has_node(node)


def test_deep_nesting_is_refused_before_it_is_parsed():
    for depth in (codec.MAX_DEPTH - 1, 5_000, 200_000):  # within "d": one level more each
        payload = ('{"v": 1, "r": "evil", "d": [' + _nested(depth) + "]}").encode()
        with pytest.raises(codec.CodecError):
            codec.decode(payload)
    # The same brackets inside strings are data, not depth.
    g = ReplicatedGraph(detached=True, replica_id="b")
    peer = ReplicatedGraph(detached=True, replica_id="a")
    peer.add_node("[[[[[[[[[[{{{{{{{{", "x")
    for payload in peer.take_outgoing():
        g.receive(payload)
    assert g.has_node("[[[[[[[[[[{{{{{{{{")


def test_a_pose_number_too_large_for_a_float_is_refused_as_malformed():
    edge = [m for m in MESSAGES if '"transform"' in json.dumps(m)][0]
    text = json.dumps(edge).replace('"xyz": [1.0', '"xyz": [' + "9" * 400, 1).encode()
    assert text != json.dumps(edge).encode()
    with pytest.raises(codec.CodecError) as info:
        codec.decode(text)
    assert info.value.where.endswith(".xyz") and info.value.replica == "src"


@pytest.mark.parametrize("stamp", [[codec.MAX_STAMP + 1, 0, "a"], [0, codec.MAX_STAMP + 1, "a"],
                                   [-1, 0, "a"], [10**400, 0, "a"]])
def test_stamps_beyond_64_bits_are_refused(stamp):
    payload = json.dumps({"v": 1, "r": "evil", "d": [["n", "x", stamp, []]]}).encode()
    with pytest.raises(codec.CodecError) as info:
        codec.decode(payload)
    assert info.value.where == "d[0][2]" and info.value.replica == "evil"


def test_a_message_over_the_size_limit_is_refused_unread():
    big = b'{"v": 1, "r": "evil", "d": [' + b" " * codec.MAX_MESSAGE_BYTES + b"]}"
    with pytest.raises(codec.CodecError) as info:
        codec.decode(big)
    assert info.value.replica is None            # not even read far enough to know who


def test_the_log_gets_one_line_per_peer_per_interval_and_a_cap_over_all():
    records: list[logging.LogRecord] = []
    log = logging.getLogger("test.throttle")
    log.propagate = False
    handler = logging.Handler()
    handler.emit = records.append
    log.addHandler(handler)
    now = [0.0]
    throttle = LogThrottle(log, interval=60.0, max_keys=3, clock=lambda: now[0])
    try:
        assert [throttle.warn("evil", "dropped", "bad") for _ in range(1000)].count(True) == 1
        now[0] = 30.0
        assert not throttle.warn("evil", "dropped", "bad")
        now[0] = 61.0                                 # a new interval: one more line, with the count
        assert throttle.warn("evil", "dropped", "bad")
        names = [f"peer{i}" for i in range(50)]       # a peer renaming itself every message
        assert [throttle.warn(n, "dropped", "bad") for n in names].count(True) == 2
        assert len(records) == 4
        assert all(r.levelno == logging.WARNING and not r.exc_info for r in records)
    finally:
        log.removeHandler(handler)
