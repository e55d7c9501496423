"""Scenario files: the bundled scenes load; every kind of mistake names its entry."""

from __future__ import annotations

import copy
import math
import sys

import pytest
import tomli_w

if sys.version_info >= (3, 11):
    import tomllib
else:  # Python 3.10: the backport (a dependency there)
    import tomli as tomllib

from attention.clients import TABLE_POINTS
from attention.kinematics import HeadModel
from attention.trials.scenario_file import (
    ScenarioError,
    bundled_scenarios,
    load_scenario,
    parse_scenario,
)
from neck_driver.errors import ConfigError

pytestmark = pytest.mark.ideal_only("builds no servo")

BASE = {
    "schema": 1, "duration": 10.0, "robot": "robot",
    "nodes": [{"id": "robot", "type": "robot"}, {"id": "t1", "type": "table"}],
    "edges": [{"source": "robot", "target": "t1", "xyz": [1.0, 0.0, 0.0]},
              {"source": "robot", "target": "t1", "content": "want_see"}],
    "events": [{"at": 1.0, "action": "remove_edge", "source": "robot", "target": "t1",
                "content": "want_see"},
               {"at": 2.0, "action": "set_transform", "source": "robot", "target": "t1",
                "xyz": [1.0, 0.5, 0.0], "velocity": [0.0, 0.1, 0.0]}],
}


def bad(mutate) -> ScenarioError:
    d = copy.deepcopy(BASE)
    mutate(d)
    with pytest.raises(ScenarioError) as info:
        parse_scenario(d)
    assert isinstance(info.value, ConfigError) and isinstance(info.value, ValueError)
    return info.value


def test_bundled_scenes_load_and_every_point_is_reachable():
    scenes = bundled_scenarios()
    assert {"exp1", "exp2_one_table", "exp2_two_tables", "exp2_three_tables"} <= set(scenes)
    tables = {"exp1": 2, "exp2_one_table": 1, "exp2_two_tables": 2, "exp2_three_tables": 3}
    for name, n in tables.items():
        s = load_scenario(scenes[name])
        assert s.duration == 120.0 and s.robot == "robot" and s.name == name
        g = s.build_graph()
        assert len(g.nodes("table")) == n
        assert len(g.edges(source="robot", content="want_see")) == n
        head = HeadModel.from_config(s.head_config())
        assert head.pan_axis == (0.18, 0.0, 1.1) and head.fovea == 0.5
        for node in g.nodes("table"):
            pts = g.transform_point(TABLE_POINTS, node.id, "robot")
            assert head.aim(pts).reachable.all(), (name, node.id)
    exp1 = load_scenario(scenes["exp1"])
    assert [(e.at, e.action) for e in exp1.events] == [
        (30.0, "remove_edge"), (60.0, "add_edge"), (90.0, "remove_edge")]


def test_valid_base_parses():
    s = parse_scenario(copy.deepcopy(BASE))
    assert s.events[1].velocity == (0.0, 0.1, 0.0) and s.moving
    assert s.edges[0].is_transform and not s.edges[1].is_transform


@pytest.mark.parametrize("mutate, key", [
    (lambda d: d.update(colour="red"), "colour"),
    (lambda d: d.pop("schema"), "schema"),
    (lambda d: d.update(schema=2), "schema"),
    (lambda d: d.update(duration=-1), "duration"),
    (lambda d: d.update(duration="long"), "duration"),
    (lambda d: d.update(robot="r2d2"), "robot"),
    (lambda d: d.update(robot="t1"), "robot"),
    (lambda d: d["nodes"][1].update(colour=1), "nodes[1].colour"),
    (lambda d: d["nodes"][1].pop("type"), "nodes[1].type"),
    (lambda d: d["edges"][0].update(xyz=[1.0, 2.0]), "edges[0].xyz"),
    (lambda d: d["edges"][0].update(xyz=[1.0, "a", 2.0]), "edges[0].xyz[1]"),
    (lambda d: d["edges"][0].update(rpy=[0.0, float("nan"), 0.0]), "edges[0].rpy[1]"),
    (lambda d: d["edges"][0].update(content="want_see"), "edges[0]"),
    (lambda d: d["edges"][1].update(target="t9"), "edges[1].target"),
    (lambda d: d["events"][0].update(at=5.0), "events[1].at"),
    (lambda d: d["events"][0].pop("at"), "events[0].at"),
    (lambda d: d["events"][0].update(action="explode"), "events[0].action"),
    (lambda d: d["events"][0].update(velocity=[1, 0, 0]), "events[0].velocity"),
    (lambda d: d["events"][1].update(velocity=[1, 0]), "events[1].velocity"),
    (lambda d: d["events"][1].pop("xyz"), "events[1].xyz"),
    (lambda d: d["events"][1].update(target="ghost"), "events[1].target"),
    (lambda d: d["events"].insert(0, {"at": 0.5, "action": "remove_node", "id": "t1"}),
     "events[1]"),                 # the edge it removes went with the node
    (lambda d: d.update(clients={"dragon": {"points": [[0, 0, 0]]}}), "clients.dragon"),
    (lambda d: d.update(clients={"table": {"points": [[0, 0]]}}), "clients.table.points[0]"),
    (lambda d: d.update(clients={"table": {"pts": []}}), "clients.table.pts"),
    (lambda d: d.update(head={"schema": 1}), "head.pan"),
])
def test_errors_name_the_entry(mutate, key):
    assert bad(mutate).key == key


def test_inline_head_errors_carry_the_head_path():
    scenes = bundled_scenarios()
    with open(scenes["exp2_one_table"], "rb") as f:
        d = tomllib.load(f)
    d["head"]["pan"]["max"] = 99.0
    with pytest.raises(ScenarioError) as info:
        parse_scenario(d)
    assert info.value.key == "head.pan.max"


def test_head_file_is_read_relative_to_the_scenario(tmp_path):
    from neck_driver.config import default_config, save_config

    save_config(default_config(), tmp_path / "head.toml")
    text = (bundled_scenarios()["exp2_one_table"].read_text().split("[head]")[0]
            + '[head]\nfile = "head.toml"\n')
    (tmp_path / "s.toml").write_text(text)
    s = load_scenario(tmp_path / "s.toml")
    assert s.head == default_config()
    (tmp_path / "t.toml").write_text(text.replace("head.toml", "missing.toml"))
    with pytest.raises(ScenarioError) as info:
        load_scenario(tmp_path / "t.toml")
    assert info.value.key.startswith("head")


def test_unreadable_and_malformed_files(tmp_path):
    with pytest.raises(ScenarioError):
        load_scenario(tmp_path / "absent.toml")
    (tmp_path / "x.toml").write_text("schema = = 1")
    with pytest.raises(ScenarioError) as info:
        load_scenario(tmp_path / "x.toml")
    assert info.value.path == str(tmp_path / "x.toml")


# -- rotations as quaternions (the convention of kg's graph files) -----------------------------

YAW_90 = [0.0, 0.0, math.sin(math.pi / 4), math.cos(math.pi / 4)]   # [x, y, z, w]


def test_a_transform_may_give_its_rotation_as_a_quaternion():
    d = copy.deepcopy(BASE)
    d["edges"][0]["quat"] = YAW_90
    d["events"][1]["quat"] = YAW_90
    s = parse_scenario(d)
    assert s.edges[0].quat == tuple(YAW_90) and s.edges[0].rpy is None
    g = s.build_graph()
    assert g.get_transform("robot", "t1").quat == tuple(YAW_90)   # kept as given
    as_rpy = copy.deepcopy(BASE)
    as_rpy["edges"][0]["rpy"] = [0.0, 0.0, math.pi / 2]
    expected = parse_scenario(as_rpy).build_graph().transform_point([[1.0, 0.0, 0.0]], "t1", "robot")
    assert g.transform_point([[1.0, 0.0, 0.0]], "t1", "robot") == pytest.approx(expected)
    # The moving frame of the set_transform event keeps its quaternion while it moves.
    from attention.trials.scenario import ScenarioPump

    pump = ScenarioPump(s, g)
    pump(3.0)
    moved = g.get_transform("robot", "t1")
    assert moved.quat == tuple(YAW_90) and moved.xyz == pytest.approx((1.0, 0.6, 0.0))


def test_the_edges_of_a_kg_graph_file_are_scenario_edges(tmp_path):
    import kg

    g = kg.Graph()
    g.add_node("robot", "robot")
    g.add_node("t1", "table")
    g.set_transform("robot", "t1", xyz=(1.0, 0.5, 0.0), quat=YAW_90)
    g.add_edge("robot", "t1", "want_see")
    kg.save_graph(g, tmp_path / "g.toml")
    with open(tmp_path / "g.toml", "rb") as f:
        saved = tomllib.load(f)
    assert any("quat" in e for e in saved["edges"])
    s = parse_scenario({"schema": 1, "duration": 5.0, "robot": "robot",
                        "nodes": saved["nodes"], "edges": saved["edges"]})
    assert s.build_graph().to_dict() == g.to_dict()


@pytest.mark.parametrize("mutate, key", [
    (lambda d: d["edges"][0].update(rpy=[0.0, 0.0, 0.0], quat=YAW_90), "edges[0]"),
    (lambda d: d["edges"][0].update(quat=[0.0, 0.0, 1.0]), "edges[0].quat"),
    (lambda d: d["edges"][0].update(quat=[0.0, 0.0, float("nan"), 1.0]), "edges[0].quat[2]"),
    (lambda d: d["edges"][0].update(quat=[0.0, 0.0, 0.0, 0.0]), "edges[0].quat"),
    (lambda d: d["edges"][1].update(quat=YAW_90), "edges[1]"),            # a text edge
    (lambda d: d["events"][1].update(rpy=[0.0, 0.0, 0.0], quat=YAW_90), "events[1]"),
    (lambda d: d["events"][1].update(quat="yaw"), "events[1].quat"),
    (lambda d: d["events"][0].update(quat=YAW_90), "events[0].quat"),     # remove_edge
])
def test_bad_quaternions_name_the_entry(mutate, key):
    assert bad(mutate).key == key


def test_a_vector_error_names_its_components():
    e = bad(lambda d: d["edges"][0].update(rpy=[0.0, 0.0]))
    assert e.key == "edges[0].rpy" and "[roll, pitch, yaw]" in str(e) and "[x, y, z]" not in str(e)
    e = bad(lambda d: d["events"][1].update(velocity=[0.0]))
    assert e.key == "events[1].velocity" and "[vx, vy, vz]" in str(e)
    assert "[x, y, z]" in str(bad(lambda d: d["edges"][0].update(xyz=[1.0])))


def test_a_head_error_names_its_key_once(tmp_path):
    from neck_driver.config import default_config

    d = copy.deepcopy(BASE)
    d["head"] = default_config().to_dict()
    d["head"]["pan"]["id"] = 300
    with pytest.raises(ScenarioError) as info:
        parse_scenario(d, path="s.toml")
    assert info.value.key == "head.pan.id"
    assert str(info.value).startswith("s.toml: head.pan.id") and str(info.value).count("pan.id") == 1
    cfg = default_config().to_dict()
    cfg["pan"]["id"] = 300
    (tmp_path / "head.toml").write_text(tomli_w.dumps(cfg))
    d["head"] = {"file": "head.toml"}
    with pytest.raises(ScenarioError) as info:
        parse_scenario(d, path="s.toml", base_dir=tmp_path)
    assert info.value.key == "head.pan.id"
    assert str(info.value).count("pan.id") == 1 and "head.toml" in str(info.value)


def test_a_name_that_is_neither_a_file_nor_a_bundled_scene_lists_the_bundled_ones(capsys):
    from neck_cli.main import main

    with pytest.raises(ScenarioError) as info:
        load_scenario("nosuch")
    assert all(name in str(info.value) for name in bundled_scenarios())
    assert main(["simulate", "nosuch"]) == 2
    err = capsys.readouterr().err
    assert "nosuch" in err and all(name in err for name in bundled_scenarios())
