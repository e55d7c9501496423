"""want_see edges that give no point are warned about once per node and listed as
``ignored`` (node, type, reason) in the summary and ``neck simulate --json``."""

from __future__ import annotations

import json
import logging
import sys

if sys.version_info >= (3, 11):
    import tomllib
else:  # Python 3.10: the backport (a dependency there)
    import tomli as tomllib

from system_rig import scene  # on sys.path: conftest.py

from attention.ignored import NO_TRANSFORM, UNKNOWN_TYPE, IgnoredTargets
from attention.server import ServerListener
from attention.trials.scenario_file import bundled_scenarios, parse_scenario
from attention.trials.simulate import simulate
from kg import Graph
from neck_cli.main import main
from neck_driver.clock import SimClock


def scene_with_strays() -> dict:
    with open(bundled_scenarios()["exp2_one_table"], "rb") as f:
        data = tomllib.load(f)
    data["nodes"] += [{"id": "door1", "type": "door"}, {"id": "bob", "type": "Person"},
                      {"id": "lost", "type": "table"}]
    data["edges"] += [{"source": "robot", "target": "door1", "xyz": [2.0, 0.0, 0.0]},
                      {"source": "robot", "target": "bob", "xyz": [2.0, 1.0, 0.0]}]
    for node in ("door1", "bob", "lost"):
        data["edges"].append({"source": "robot", "target": node, "content": "want_see"})
    return data


def test_strays_are_listed_with_their_type_and_reason(caplog):
    caplog.set_level(logging.WARNING, logger="attention.clients")
    s = simulate(parse_scenario(scene_with_strays()), "paper", duration=4.0).summary()
    by = {e["node"]: e for e in s["ignored"]}
    assert set(by) == {"door1", "bob", "lost"}
    assert by["door1"]["type"] == "door" and by["door1"]["reason"].startswith(UNKNOWN_TYPE)
    assert by["bob"]["type"] == "Person" and by["bob"]["reason"].startswith(UNKNOWN_TYPE)
    assert by["lost"]["type"] == "table" and by["lost"]["reason"].startswith(NO_TRANSFORM)
    # One warning per node, however many graph events went by.
    warned = [r for r in caplog.records if r.name == "attention.clients"]
    assert sorted(r.args[1] for r in warned) == ["bob", "door1", "lost"]
    # The table that resolves is attended and not listed.
    assert s["points"] == 10 and not s["unreachable"]


def test_a_node_that_gets_its_transform_later_is_not_listed():
    g = Graph()
    g.add_node("robot", "robot")
    g.add_node("t1", "table")
    g.add_edge("robot", "t1", "want_see")
    watch = IgnoredTargets(g, ["table"])
    assert set(watch.current) == {"t1"}
    g.set_transform("robot", "t1", xyz=(1.0, 0.0, 0.0), rpy=(0.0, 0.0, 0.0))
    assert watch.current == {} and watch.ignored == []
    g.add_node("d", "door")
    g.add_edge("robot", "d", "want_see")
    assert [e["node"] for e in watch.ignored] == ["d"]
    watch.close()


def test_neck_simulate_json_lists_ignored(tmp_path, capsys):
    import tomli_w

    path = tmp_path / "strays.toml"
    path.write_bytes(tomli_w.dumps(scene_with_strays()).encode())
    assert main(["simulate", str(path), "--duration", "3", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert {e["node"] for e in out["ignored"]} == {"door1", "bob", "lost"}
    assert main(["simulate", str(path), "--duration", "3"]) == 0
    assert "door1" in capsys.readouterr().out


class Heard(ServerListener):
    """What the ignored-target hooks said, in order."""

    def __init__(self) -> None:
        self.heard: list[tuple] = []

    def on_ignored(self, node, node_type, reason, t):
        self.heard.append(("ignored", node, node_type, reason, t))

    def on_served(self, node, t):
        self.heard.append(("served", node, t))


def test_the_listeners_hear_a_target_ignored_and_served():
    clock = SimClock()
    heard = Heard()
    g = Graph()
    g.add_node("robot", "robot")
    g.add_node("t1", "table")
    g.add_edge("robot", "t1", "want_see")
    watch = IgnoredTargets(g, ["table"], listeners=[heard], clock=clock)
    assert [h[:3] for h in heard.heard] == [("ignored", "t1", "table")]
    assert heard.heard[0][3].startswith(NO_TRANSFORM) and heard.heard[0][4] == 0.0
    clock.advance(1.5)
    g.set_transform("robot", "t1", xyz=(1.0, 0.0, 0.0))
    assert heard.heard[1] == ("served", "t1", 1.5)
    # A target served from the start is served once, however many transforms go by.
    g.add_node("t2", "table")
    g.set_transform("robot", "t2", xyz=(1.0, 1.0, 0.0))
    g.add_edge("robot", "t2", "want_see")
    g.set_transform("robot", "t2", xyz=(1.0, 2.0, 0.0))
    assert heard.heard[2:] == [("served", "t2", 1.5)]
    # The same reason again is no news; a new one is.
    g.add_node("d", "door")
    g.add_edge("robot", "d", "want_see")
    g.set_transform("robot", "t1", xyz=(2.0, 0.0, 0.0))
    kinds = [(h[0], h[1], h[2]) for h in heard.heard[3:]]
    assert kinds == [("ignored", "d", "door")] and heard.heard[3][3].startswith(UNKNOWN_TYPE)
    watch.close()


def test_a_system_tells_its_listeners_of_ignored_targets(sim_head):
    from attention import AttentionSystem

    neck, _, clock = sim_head()
    heard = Heard()
    graph = scene().build_graph()
    graph.add_node("door1", "door")
    graph.add_edge("robot", "door1", "want_see")
    system = AttentionSystem(graph, neck, clock=clock, listeners=[heard], rest=None)
    summary = system.run(1.0)
    ignored = [h for h in heard.heard if h[0] == "ignored"]
    assert [h[1:3] for h in ignored] == [("door1", "door")]
    assert summary["ignored"] == [{"node": "door1", "type": "door", "reason": ignored[0][3]}]
    assert [h[1] for h in heard.heard if h[0] == "served"] == ["t1"]
