"""Files: a bad head configuration or scenario is refused naming the key; a writer killed at
any moment never leaves a corrupt or half-written file.

* Head configuration files (``neck_driver.config.load_config``) and scenario files
  (``attention.trials.scenario_file.load_scenario``) that are malformed, truncated, of the wrong types,
  with unknown keys or values out of range raise ``ConfigError`` / ``ScenarioError`` whose
  ``key`` is the dotted path of the entry (and ``path`` the file) - asserted on the
  attributes, never the message. Hypothesis mutates valid files (random configurations, the
  bundled scenes): truncation and byte flips must end in the typed error or a valid file;
  a wrong type, an out-of-range value, an unknown or a missing key must be named exactly
  (or, where the rules tie fields together, by the field that the rule names).
* ``calibration.record.save_head``, ``neck_driver.config.save_config`` and
  ``kg.save_graph`` are run in a forked child that writes two versions in turn as fast as
  it can; the parent kills it with SIGKILL at random moments. After every kill the target
  file is exactly the old or the new complete version and loads (``FILE.bak`` too).
"""

from __future__ import annotations

import math
import os
import random
import signal
import sys
import time
from pathlib import Path

import pytest
import strategies as sts
import tomli_w
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from attention.trials.scenario_file import ScenarioError, bundled_scenarios, load_scenario
from neck_driver.config import HeadConfig, default_config, dumps_config, load_config, save_config
from neck_driver.errors import ConfigError

if sys.version_info >= (3, 11):
    import tomllib
else:  # Python 3.10: the backport (a dependency there)
    import tomli as tomllib

HYP = settings(deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                 HealthCheck.too_slow])


# -- head configuration files ----------------------------------------------------------------

@pytest.mark.parametrize("table, key, value, named", [
    ("pan", "id", "1", "pan.id"),                      # wrong type
    ("pan", "speed", 1.0, "pan.speed"),                # unknown key
    ("pan", "max_velocity", 99.0, "pan.max_velocity"),  # out of range
    ("tilt", "max_acceleration", math.nan, "tilt.max_acceleration"),
    ("pan", "model", "ax-12", "pan.model"),
    ("pan", "reverse", 1, "pan.reverse"),
    ("tilt", "zero_offset", 5000, "tilt.zero_offset"),
    ("bus", "baud", 12345, "bus.baud"),
    ("bus", "retries", -1, "bus.retries"),
    ("bus", "profile", "fast", "bus.profile"),
    ("camera", "fovea", 0, "camera.fovea"),
    ("camera", "hfov_deg", math.inf, "camera.hfov_deg"),
    ("geometry", "pan_axis", [1.0, 2.0], "geometry.pan_axis"),
    ("rest", "pan", 9.0, "rest.pan"),
    ("rest", "roll", 0.0, "rest.roll"),
    ("tilt", "id", 1, "tilt.id"),                      # the same ID as pan
    (None, "schema", 2, "schema"),
    (None, "extra", {"a": 1}, "extra"),
])
def test_each_kind_of_bad_head_file_is_refused_naming_the_key(tmp_path, table, key, value,
                                                             named):
    d = default_config().to_dict()
    (d[table] if table else d)[key] = value
    path = tmp_path / "head.toml"
    path.write_text(tomli_w.dumps(d))
    with pytest.raises(ConfigError) as e:
        load_config(path)
    assert e.value.key == named and e.value.path == str(path)


def test_a_missing_table_or_key_is_named(tmp_path):
    for drop, named in ((("tilt",), "tilt"), (("pan", "max"), "pan.max"),
                        (("camera", "fovea"), "camera.fovea"), (("schema",), "schema")):
        d = default_config().to_dict()
        (d[drop[0]] if len(drop) == 2 else d).pop(drop[-1])
        path = tmp_path / "head.toml"
        path.write_text(tomli_w.dumps(d))
        with pytest.raises(ConfigError) as e:
            load_config(path)
        assert e.value.key == named


def _leaves(d: dict):
    for table, v in d.items():
        if isinstance(v, dict):
            for key in v:
                yield table, key
        else:
            yield None, table


def _tied(table, key) -> set[str]:
    """Keys a rule may name when ``table.key`` is wrong (the rules that join fields)."""
    path = f"{table}.{key}" if table else key
    out = {path}
    if table in ("pan", "tilt"):
        if key in ("min", "max", "reverse", "zero_offset"):
            out |= {f"{table}.min", f"{table}.max", f"rest.{table}"}
        if key == "id":
            out.add("tilt.id")
    return out


WRONG_TYPES = st.sampled_from(["text", True, [1, 2], {"a": 1}, -1e300, 1e300, math.nan,
                               math.inf, -math.inf, 0, -5, 4096])


@settings(HYP, max_examples=250)
@given(cfg=sts.head_configs(), data=st.data(),
       kind=st.sampled_from(["value", "unknown", "delete", "drop_table"]))
def test_mutated_head_files_are_valid_or_refused_naming_the_key(tmp_path_factory, cfg, data,
                                                                kind):
    d = cfg.to_dict()
    table, key = data.draw(st.sampled_from(sorted(_leaves(d), key=str)), label="leaf")
    target = d[table] if table else d
    if kind == "value":
        target[key] = data.draw(WRONG_TYPES, label="value")
        allowed = _tied(table, key)
    elif kind == "unknown":
        target["zz_" + key] = 1
        allowed = {f"{table}.zz_{key}" if table else f"zz_{key}"}
    elif kind == "delete":
        del target[key]
        allowed = _tied(table, key)
    else:
        assume(table is not None)
        del d[table]
        allowed = {table, *(f"{table}.{k}" for k in ("pan", "tilt"))}
    path = tmp_path_factory.mktemp("cfg") / "head.toml"
    path.write_text(tomli_w.dumps(d))
    try:
        loaded = load_config(path)
    except ConfigError as e:
        assert e.key in allowed, (e.key, allowed, str(e))
        assert e.path == str(path)
    else:
        # Accepted: then it is a valid configuration that writes and reads back the same.
        again = path.with_name("again.toml")
        save_config(loaded, again)
        assert load_config(again) == loaded


@settings(HYP, max_examples=200)
@given(cfg=sts.head_configs(), cut=st.floats(0.0, 1.0), flips=st.lists(
    st.tuples(st.floats(0.0, 1.0), st.integers(0, 255)), max_size=3))
def test_truncated_or_damaged_head_files_end_in_a_config_error(tmp_path_factory, cfg, cut,
                                                               flips):
    text = dumps_config(cfg).encode()
    raw = bytearray(text[:int(len(text) * cut)])
    for where, byte in flips:
        if raw:
            raw[min(int(where * len(raw)), len(raw) - 1)] = byte
    path = tmp_path_factory.mktemp("cut") / "head.toml"
    path.write_bytes(bytes(raw))
    try:
        loaded = load_config(path)
    except ConfigError as e:
        assert e.path == str(path)
    else:
        assert isinstance(loaded, HeadConfig)


# -- scenario files ----------------------------------------------------------------------------

def _scenario_dict(name="exp1") -> dict:
    return tomllib.loads(bundled_scenarios()[name].read_text())


def _scenario_leaves(d, prefix=""):
    """(path, container, key) of every leaf, paths as ScenarioError names them."""
    items = d.items() if isinstance(d, dict) else enumerate(d)
    for k, v in items:
        if isinstance(d, dict):
            path = f"{prefix}.{k}" if prefix else k
        else:
            path = f"{prefix}[{k}]"
        if isinstance(v, (dict, list)) and v:
            yield from _scenario_leaves(v, path)
        else:
            yield path, d, k


def _write(tmp, d) -> Path:
    path = tmp / "scene.toml"
    path.write_text(tomli_w.dumps(d))
    return path


@pytest.mark.parametrize("edit, named", [
    (lambda d: d.update(duration="long"), "duration"),
    (lambda d: d.update(duration=-1.0), "duration"),
    (lambda d: d.update(schema=3), "schema"),
    (lambda d: d.update(colour="red"), "colour"),
    (lambda d: d["nodes"][1].update(id=""), "nodes[1].id"),
    (lambda d: d["nodes"][1].update(size=3), "nodes[1].size"),
    (lambda d: d["edges"][0].update(xyz=[1.0, "a", 0.0]), "edges[0].xyz[1]"),
    (lambda d: d["edges"][0].update(xyz=[1.0, 0.0]), "edges[0].xyz"),
    (lambda d: d["events"][1].update(at=math.nan), "events[1].at"),
    (lambda d: d["events"][2].update(at=1.0), "events[2].at"),      # out of order
    (lambda d: d["events"][0].update(action="jump"), "events[0].action"),
    (lambda d: d["events"][1].update(target="nobody"), "events[1].target"),
    (lambda d: d["events"][0].update(target="nobody"), "events[0]"),  # no such edge
    (lambda d: d["events"][0].pop("source"), "events[0].source"),
    (lambda d: d.update(robot="t1"), "robot"),
    (lambda d: d.update(head={"file": 3}), "head.file"),
    (lambda d: d.update(head={**default_config().to_dict(), "bus": {"baud": 7}}), "head.bus.baud"),
])
def test_each_kind_of_bad_scenario_is_refused_naming_the_key(tmp_path, edit, named):
    d = _scenario_dict()
    edit(d)
    path = _write(tmp_path, d)
    with pytest.raises(ScenarioError) as e:
        load_scenario(path)
    assert e.value.key == named and e.value.path == str(path)


@settings(HYP, max_examples=200)
@given(name=st.sampled_from(sorted(bundled_scenarios())), data=st.data(),
       kind=st.sampled_from(["wrong_type", "unknown", "empty_string"]))
def test_mutated_scenarios_are_refused_naming_the_entry(tmp_path_factory, name, data, kind):
    d = _scenario_dict(name)
    leaves = [leaf for leaf in _scenario_leaves(d)
              if kind != "empty_string" or isinstance(leaf[1][leaf[2]], str)]
    if kind == "wrong_type":
        leaves = [leaf for leaf in leaves if isinstance(leaf[1][leaf[2]], (int, float))
                  and not isinstance(leaf[1][leaf[2]], bool) and leaf[0] != "schema"]
    path, container, key = data.draw(st.sampled_from(leaves), label="leaf")
    if kind == "wrong_type":
        container[key] = data.draw(st.sampled_from(["1.0", True, [1.0], {"x": 1}, math.nan]))
        named = path
    elif kind == "empty_string":
        if path.endswith(".content"):
            assume(False)   # an empty content is a different edge, not a bad value
        container[key] = ""
        named = path
    else:
        holder = container if isinstance(container, dict) else None
        assume(holder is not None)
        holder["zz"] = 1
        named = path.rsplit(".", 1)[0] + ".zz" if "." in path else "zz"
    file = _write(tmp_path_factory.mktemp("scene"), d)
    with pytest.raises(ScenarioError) as e:
        load_scenario(file)
    # The head file's rules name a vector as a whole (geometry.pan_axis), scenarios its item.
    whole = named.rsplit("[", 1)[0] if named.startswith("head.") else named
    assert e.value.key in (named, whole), (e.value.key, named, str(e.value))


@settings(HYP, max_examples=150)
@given(name=st.sampled_from(sorted(bundled_scenarios())), cut=st.floats(0.0, 1.0),
       flips=st.lists(st.tuples(st.floats(0.0, 1.0), st.integers(0, 255)), max_size=3))
def test_truncated_or_damaged_scenarios_end_in_a_scenario_error(tmp_path_factory, name, cut,
                                                                flips):
    raw = bytearray(bundled_scenarios()[name].read_bytes())
    raw = raw[:int(len(raw) * cut)]
    for where, byte in flips:
        if raw:
            raw[min(int(where * len(raw)), len(raw) - 1)] = byte
    path = tmp_path_factory.mktemp("cut") / "scene.toml"
    path.write_bytes(bytes(raw))
    try:
        load_scenario(path)
    except ScenarioError as e:
        assert e.path == str(path)


# -- writers killed at random moments -----------------------------------------------------------

def _versions_head():
    from calibration.record import dumps_head, load_head, new_record, save_head, stamp

    cfg = default_config()
    a = cfg
    b = HeadConfig.from_dict({**cfg.to_dict(), "pan": {**cfg.to_dict()["pan"],
                                                        "max_velocity": 1.5}})
    rec_a, rec_b = new_record(), new_record()
    stamp(rec_b, "zero", {"method": "by hand", "raw_ticks": list(range(200))}, "pan")
    texts = [dumps_head(a, rec_a), dumps_head(b, rec_b)]
    writers = [lambda p: save_head(a, rec_a, p), lambda p: save_head(b, rec_b, p)]
    return texts, writers, load_head


def _versions_config():
    cfg = default_config()
    b = HeadConfig.from_dict({**cfg.to_dict(), "tilt": {**cfg.to_dict()["tilt"], "min": -1.0}})
    return ([dumps_config(cfg), dumps_config(b)],
            [lambda p: save_config(cfg, p), lambda p: save_config(b, p)], load_config)


def _versions_graph():
    from kg import Graph, load_graph, save_graph
    from kg.files import graph_to_dict

    graphs = []
    for n in (50, 400):
        g = Graph()
        g.add_node("robot", "robot")
        for i in range(n):
            g.add_node(f"thing{i}", "object")
            g.set_transform("robot", f"thing{i}", xyz=(i * 0.01, 0.0, 1.0))
            g.add_edge("robot", f"thing{i}", "want_see")
        graphs.append(g)
    texts = [tomli_w.dumps(graph_to_dict(g)) for g in graphs]
    return texts, [lambda p, g=g: save_graph(g, p) for g in graphs], load_graph


WRITERS = {"calibration.record.save_head": _versions_head,
           "neck_driver.config.save_config": _versions_config,
           "kg.save_graph": _versions_graph}


def _writer_loop(writers, path, ready_fd):
    os.write(ready_fd, b"r")
    i = 0
    while True:
        writers[i % 2](path)
        i += 1


@pytest.mark.parametrize("writer", sorted(WRITERS))
def test_a_writer_killed_at_any_moment_leaves_the_old_or_the_new_file(tmp_path, writer):
    texts, writers, load = WRITERS[writer]()
    path = tmp_path / "file.toml"
    t = time.perf_counter()
    writers[1](path)
    writers[0](path)
    pair = time.perf_counter() - t           # how long the child takes for both versions
    rng = random.Random(writer)
    seen = set()
    kill = 0
    # Under load the child writes slower than the parent measured, and the kills can keep
    # landing before its first write ends: keep going until both versions were seen, giving
    # the child twice as long after every 25 kills that saw only one.
    scale = 1.0
    while kill < 25 or (seen != {0, 1} and kill < 400):
        kill += 1
        if kill % 25 == 0 and seen != {0, 1}:
            scale = min(scale * 2.0, 64.0)
        r, w = os.pipe()
        pid = os.fork()
        if pid == 0:  # the child: write until killed
            try:
                os.close(r)
                _writer_loop(writers, path, w)
            finally:
                os._exit(1)
        os.close(w)
        try:
            assert os.read(r, 1) == b"r"
            time.sleep(rng.uniform(0.0, 2.0 * pair * scale))
            os.kill(pid, signal.SIGKILL)
            _, status = os.waitpid(pid, 0)
            assert os.WIFSIGNALED(status), "the writer died by itself"
        finally:
            os.close(r)
        text = path.read_text()
        assert text in texts, f"after kill {kill} the file is neither version"
        seen.add(texts.index(text))
        load(path)
        backup = path.with_name(path.name + ".bak")
        if backup.exists():
            assert backup.read_text() in texts
            load(backup)
    assert seen == {0, 1}, "the kills never caught one of the versions in place"
    for leftover in tmp_path.glob(".*.tmp"):
        leftover.unlink()  # temporary files of writers killed mid-write: never the target
