"""Replicas in one process over real Zenoh sessions on loopback.

Events, joins, transactions, anti-entropy, the defaults and the configuration checks.
Every replica is closed by the ``replicas`` fixture (which joins its thread).
"""

from __future__ import annotations

import json
import threading
import time

import pytest
import zenoh

import kg
from kg import Event, Graph, GraphError, InvalidValue
from kg.replicated import ReplicatedGraph
from kg.replicated import transport as transport_mod
from kg.replicated.config import free_endpoint, is_loopback, write_acl


@pytest.fixture
def replicas():
    made: list[ReplicatedGraph] = []

    def make(*args, **kwargs) -> ReplicatedGraph:
        kwargs.setdefault("sync_interval", 0.5)
        g = ReplicatedGraph(*args, **kwargs)
        made.append(g)
        return g

    yield make
    for g in made:
        g.close()


def wait_for(predicate, timeout=5.0):
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError("condition not reached in time")
        time.sleep(0.002)


def pair(replicas, name="pair", **kwargs):
    ep = free_endpoint()
    a = replicas(name, listen=[ep], **kwargs)
    b = replicas(name, connect=[ep], **kwargs)
    wait_for(lambda: a.peers() and b.peers())
    assert a.sync() and b.sync()  # the rounds that meeting triggers are over
    return a, b


def strip(e: Event) -> tuple:
    return (e.action, e.node, e.edge, e.old)


def test_remote_changes_fire_the_same_events_as_local_ones(replicas):
    # No periodic round in the middle: the events come from the messages alone.
    a, b = pair(replicas, sync_interval=60.0)
    local, remote, threads = [], [], []
    a.subscribe(local.append)
    b.subscribe(lambda e: (remote.append(e), threads.append(threading.current_thread().name)))
    a.add_node("robot", "robot")
    a.add_node("t1", "table")
    a.set_transform("robot", "t1", xyz=(1.0, 0.0, 0.0))
    a.add_edge("robot", "t1", "want_see")
    a.set_transform("robot", "t1", xyz=(2.0, 0.0, 0.0))
    a.remove_node("t1")
    wait_for(lambda: len(remote) == len(local) == 8)
    assert [strip(e) for e in remote] == [strip(e) for e in local]
    assert [e.action for e in local] == ["added"] * 4 + ["updated", "removed", "removed", "removed"]
    assert all(name.startswith("kg-replica-") for name in threads)  # never a Zenoh thread


def test_filtered_subscriptions_see_remote_want_see_edges(replicas):
    a, b = pair(replicas)
    b.add_node("robot", "robot")
    b.add_node("t1", "table")
    wait_for(lambda: a.has_node("t1"))
    seen = []
    a.subscribe(seen.append, kind="text", content="want_see", target_type="table")
    b.add_edge("robot", "t1", "want_see")
    b.add_edge("robot", "t1", "is_at")
    wait_for(lambda: a.has_edge("robot", "t1", "is_at"))
    assert [e.edge.content for e in seen] == ["want_see"]


def test_a_late_joiner_holds_the_state_when_its_constructor_returns(replicas):
    ep = free_endpoint()
    a = replicas("late", listen=[ep])
    kg.graph_from_entries([{"id": "robot", "type": "robot"}, {"id": "t1", "type": "table"}],
                          [{"source": "robot", "target": "t1", "xyz": [1, 0, 0]},
                           {"source": "robot", "target": "t1", "content": "want_see"}], a)
    b = replicas("late", connect=[ep])
    assert b.has_edge("robot", "t1", "want_see")
    assert b.transform("t1", "robot")[0, 3] == 1.0
    assert b.digest() == a.digest()


def test_a_transaction_travels_as_one_message_and_lands_at_once(replicas):
    a, b = pair(replicas, sync_interval=60.0)
    batches = []
    b.subscribe(lambda e: batches.append((e.seq, len(b.nodes()))))
    before = a.stats["puts"]
    with a.transaction():
        for i in range(5):
            a.add_node(f"n{i}", "thing")
    assert a.stats["puts"] == before + 1
    wait_for(lambda: len(batches) == 5)
    # Delivered after the whole batch was applied: every callback saw all five nodes.
    assert [n for _, n in batches] == [5] * 5


def test_a_rolled_back_transaction_sends_nothing(replicas):
    a, b = pair(replicas)
    before = a.stats["puts"]
    with pytest.raises(kg.NodeNotFound):
        with a.transaction():
            a.add_node("x", "thing")
            a.add_edge("x", "missing", "want_see")
    assert a.stats["puts"] == before and not a.has_node("x")
    a.check_replica()


def test_local_errors_are_the_plain_graph_errors(replicas):
    a, b = pair(replicas)
    a.add_node("t1", "table")
    wait_for(lambda: b.has_node("t1"))
    with pytest.raises(kg.NodeTypeConflict):
        b.add_node("t1", "person")
    with pytest.raises(kg.NodeNotFound):
        b.add_edge("t1", "nobody", "want_see")
    with pytest.raises(kg.FrameLoop):
        b.set_transform("t1", "t1")
    with pytest.raises(kg.SchemaError):
        b.apply({"op": "\0merge", "deltas": []})  # the internal path is not a public op


def test_anti_entropy_repairs_a_lost_message(replicas):
    a, b = pair(replicas, sync_interval=60.0)
    lost = []
    b._replicator.on_message = lambda payload, origin: lost.append(payload)  # b stops hearing a's puts
    a.add_node("robot", "robot")
    wait_for(lambda: lost)
    assert not b.has_node("robot")
    assert b.sync(5.0)
    assert b.has_node("robot") and b.digest() == a.digest()
    assert b.stats["repairs"] >= 1


def test_the_periodic_round_converges_without_being_asked(replicas):
    a, b = pair(replicas)
    b._replicator.on_message = lambda payload, origin: None
    a.add_node("robot", "robot")
    wait_for(lambda: b.has_node("robot"), timeout=3 * 0.5 + 2)


def test_a_malformed_message_is_dropped_and_counted(replicas):
    a, b = pair(replicas, name="junk")
    conf = zenoh.Config()
    conf.insert_json5("listen/endpoints", "[]")
    conf.insert_json5("connect/endpoints", f'["{a.endpoint}"]')
    conf.insert_json5("scouting/multicast/enabled", "false")
    with zenoh.open(conf) as s:
        time.sleep(0.2)
        s.put("junk/kg/ops/evil", b'{"v": 1, "r": "evil", "d": [["n", "", null, []]]}')
        wait_for(lambda: a.stats["rejected"] >= 1)
    assert a.nodes() == []


def test_defaults_work_on_one_machine_without_configuration(replicas, monkeypatch):
    monkeypatch.setattr(transport_mod, "DEFAULT_ENDPOINT", free_endpoint())
    first = replicas()
    second = replicas()
    assert all(is_loopback(e) for e in first.endpoints + second.endpoints)
    first.add_node("robot", "robot")
    wait_for(lambda: second.has_node("robot"))
    third = replicas()
    assert third.has_node("robot")
    first.close()  # the process holding the default port goes; the others stay meshed
    second.add_node("t1", "table")
    wait_for(lambda: third.has_node("t1"))


def test_graph_names_separate_graphs(replicas):
    ep = free_endpoint()
    a = replicas("one", listen=[ep])
    b = replicas("two", connect=[ep], join_timeout=0.3)
    a.add_node("robot", "robot")
    time.sleep(0.3)
    assert not b.has_node("robot")


def test_a_replicated_graph_goes_wherever_a_graph_goes(tmp_path):
    from attention.trials.scenario_file import bundled_scenarios, load_scenario

    g = ReplicatedGraph(detached=True)
    assert isinstance(g, Graph) and isinstance(g, kg.GraphBase)
    load_scenario(bundled_scenarios()["exp2_two_tables"]).build_graph(g)  # the attention scenes
    kg.save_graph(g, tmp_path / "g.toml")
    loaded = kg.load_graph(tmp_path / "g.toml", ReplicatedGraph(detached=True))
    assert loaded.to_dict() == g.to_dict()
    assert ReplicatedGraph.from_dict(g.to_dict(), detached=True).digest() != g.digest()  # new stamps
    g.check_replica()


@pytest.mark.parametrize("kwargs, where", [
    ({"listen": ["tcp/0.0.0.0:7447"]}, "listen"),
    ({"listen": ["tcp/192.168.1.20:7447"]}, "listen"),
    ({"listen": ["nonsense"]}, "listen"),
    ({"connect": [7447]}, "connect"),
    ({"mode": "router"}, "mode"),
    ({"zenoh_config": "/nonexistent/zenoh.json5"}, "zenoh_config"),
    ({"zenoh_config": {"no/such/key": 1}}, "zenoh_config"),
])
def test_bad_configuration_is_refused_naming_the_field(kwargs, where):
    with pytest.raises(InvalidValue) as info:
        ReplicatedGraph("cfg", **kwargs)
    assert info.value.where == where


@pytest.mark.parametrize("name", ["", "a/*", "a//b", "/a", "a b", "a?b", 5])
def test_bad_names_are_refused(name):
    with pytest.raises(InvalidValue) as info:
        ReplicatedGraph(name, detached=True)
    assert info.value.where == "name"


def test_listening_beyond_loopback_is_an_explicit_choice():
    conf, endpoints, _ = transport_mod.build_config(listen=["tcp/0.0.0.0:0"], allow_remote=True)
    assert endpoints == ["tcp/0.0.0.0:0"]
    conf, endpoints, _ = transport_mod.build_config()
    assert all(is_loopback(e) for e in endpoints)
    assert '"enabled":false' in conf.get_json("scouting/multicast").replace(" ", "")


def test_write_acl_denies_writes_of_the_readers():
    acl = write_acl("neck", readers={"usernames": ["viewer"]})
    assert acl["rules"][0]["messages"] == ["put", "delete", "reply"]
    assert acl["rules"][0]["key_exprs"] == ["neck/kg/**"]
    assert acl["subjects"][0]["usernames"] == ["viewer"]
    with pytest.raises(GraphError):
        write_acl("neck", readers={"colours": ["red"]})


@pytest.mark.parametrize("replica_id", ["", "a/b", "a*", 7])
def test_bad_replica_ids_are_refused(replica_id):
    with pytest.raises(InvalidValue) as info:
        ReplicatedGraph(detached=True, replica_id=replica_id)
    assert info.value.where == "replica_id"


def test_peers_cannot_read_a_replicas_admin_space(replicas):
    # The replica reads its own locators there; another session must get nothing from it
    # (its metadata, Zenoh version, peers and links), while replication still works.
    ep = free_endpoint()
    a = replicas("admin", listen=[ep])
    assert a.endpoints == [ep]  # its own (local) read of the admin space still works
    zid = str(a._replicator.transport.session.zid())
    conf = zenoh.Config()
    conf.insert_json5("connect/endpoints", f'["{ep}"]')
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("transport/shared_memory/enabled", "false")  # no file left in /dev/shm
    with zenoh.open(conf) as other:
        wait_for(lambda: other.info.peers_zid())
        for selector in (f"@/{zid}/**", f"@/{zid}/peer", "@/**"):
            keys = [str(r.ok.key_expr) for r in other.get(selector, timeout=1.0) if r.ok is not None]
            assert not [k for k in keys if k.startswith(f"@/{zid}/")], (selector, keys)
        # Queries elsewhere still reach the replica: its state, as anti-entropy asks for it.
        a.add_node("robot", "robot")
        assert [r for r in other.get("admin/kg/state/*?digest", timeout=2.0) if r.ok is not None]
    b = replicas("admin", connect=[ep])
    assert b.get_node("robot").type == "robot"  # fetched by anti-entropy queries
    b.add_node("cup", "object")
    wait_for(lambda: a.has_node("cup"))
    assert a.sync() and b.sync() and b.stats["replies"] > 0


def test_the_admin_rule_is_the_default_access_control_and_leaves_a_configs_own_alone():
    conf, _, _ = transport_mod.build_config()
    got = json.loads(conf.get_json("access_control"))
    assert got["enabled"] and got["default_permission"] == "allow"  # all else is allowed
    assert [r["id"] for r in got["rules"]] == [transport_mod.ADMIN_RULE]
    assert got["rules"][0]["key_exprs"] == ["@/**"] and got["rules"][0]["flows"] == ["ingress"]
    assert got["rules"][0]["messages"] == ["query"]
    # A config's own access control is the author's: not a rule added (see the docstring).
    acl = write_acl("neck", readers={"usernames": ["viewer"]}, default="deny")
    conf, _, _ = transport_mod.build_config(zenoh_config={"access_control": acl})
    got = json.loads(conf.get_json("access_control"))
    assert got["default_permission"] == "deny" and [r["id"] for r in got["rules"]] == ["kg-no-writes"]
    # A zenoh.Config given twice keeps the one rule.
    again, _, _ = transport_mod.build_config(zenoh_config=transport_mod.build_config()[0])
    assert len(json.loads(again.get_json("access_control"))["rules"]) == 1
