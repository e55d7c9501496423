"""A Zenoh config file's per-mode endpoint maps are honoured, not dropped.

Zenoh lets ``listen.endpoints`` and ``connect.endpoints`` be a list or a map from mode
(``router``, ``peer``, ``client``) to a list. A replica uses the entry of its own mode,
checks it as it checks a list (loopback unless ``allow_remote``), and a key that is not a
mode is refused, naming the config.
"""

from __future__ import annotations

import json
import time

import pytest
from kg_replicas import endpoint, free_port

from kg import InvalidValue
from kg.replicated import ReplicatedGraph
from kg.replicated.transport import build_config


def _config(tmp_path, listen=None, connect=None) -> str:
    # No shared memory: its segment would outlive the test (the replica turns it off only
    # when it builds the whole config itself).
    conf: dict = {"transport": {"shared_memory": {"enabled": False}}}
    if listen is not None:
        conf["listen"] = {"endpoints": listen}
    if connect is not None:
        conf["connect"] = {"endpoints": connect}
    path = tmp_path / "zenoh.json5"
    path.write_text(json.dumps(conf))
    return str(path)


def test_the_listen_map_entry_of_the_replicas_mode_is_where_it_listens(tmp_path):
    ep, other = endpoint(free_port()), endpoint(free_port())
    path = _config(tmp_path, listen={"peer": [ep], "router": [other]})
    conf, endpoints, _ = build_config(zenoh_config=path)
    assert endpoints == [ep]
    assert json.loads(conf.get_json("listen/endpoints")) == [ep]
    with ReplicatedGraph("modes", zenoh_config=path) as a, \
            ReplicatedGraph("modes", listen=[], connect=[ep]) as b:
        assert a.endpoint == ep                      # it really listens there
        a.add_node("robot", "robot")
        deadline = time.monotonic() + 5
        while not b.has_node("robot"):
            assert time.monotonic() < deadline, "the peer never got the change"
            time.sleep(0.01)


def test_a_map_without_the_modes_entry_takes_the_defaults(tmp_path):
    _, endpoints, _ = build_config(zenoh_config=_config(tmp_path, listen={"router": [
        endpoint(free_port())]}))
    assert len(endpoints) == 1 and endpoints[0].startswith("tcp/127.0.0.1:")  # a port of its own
    _, endpoints, expect = build_config(mode="client", zenoh_config=_config(
        tmp_path, listen={"peer": [endpoint(free_port())]}, connect={"client": [endpoint(1)]}))
    assert endpoints == [] and expect                 # a client listens nowhere; it connects


def test_a_remote_endpoint_in_the_map_needs_allow_remote(tmp_path):
    path = _config(tmp_path, listen={"peer": ["tcp/0.0.0.0:7447"]})
    with pytest.raises(InvalidValue) as info:
        build_config(zenoh_config=path)
    assert info.value.where == "listen"
    assert build_config(zenoh_config=path, allow_remote=True)[1] == ["tcp/0.0.0.0:7447"]


def test_a_key_that_is_not_a_mode_is_refused(tmp_path):
    with pytest.raises(InvalidValue) as info:
        build_config(zenoh_config=_config(tmp_path, listen={"peers": [endpoint(free_port())]}))
    assert info.value.where == "zenoh_config"
