"""A want_see that gives no point is a live AttentionEvent: IGNORED (node, type, why) in the
recording, read back by the independent reader, and SERVED when one gives points after all;
the replay rebuilds the summary's ``ignored`` from them."""

from __future__ import annotations

import contextlib
import io
import json
import sys

import pytest

if sys.version_info >= (3, 11):
    import tomllib
else:  # Python 3.10: the backport (a dependency there)
    import tomli as tomllib

from attention.ignored import NO_TRANSFORM, UNKNOWN_TYPE
from attention.trials.scenario_file import bundled_scenarios
from neck_cli.main import main

from .conftest import independent_read

pytest.importorskip("mcap_ros2")


def strays_scene(tmp_path):
    """exp2_one_table plus a door (unknown type), a table with no transform, and a table
    whose transform comes at 1 s (ignored, then served: not listed)."""
    import tomli_w

    with open(bundled_scenarios()["exp2_one_table"], "rb") as f:
        data = tomllib.load(f)
    data["nodes"] += [{"id": "door1", "type": "door"}, {"id": "lost", "type": "table"},
                      {"id": "late", "type": "table"}]
    data["edges"] += [{"source": "robot", "target": "door1", "xyz": [2.0, 0.0, 0.0]}]
    data["edges"] += [{"source": "robot", "target": n, "content": "want_see"}
                      for n in ("door1", "lost", "late")]
    data.setdefault("events", []).insert(0, {"at": 1.0, "action": "add_edge", "source": "robot",
                                             "target": "late", "xyz": [2.0, -1.0, 0.0]})
    path = tmp_path / "strays.toml"
    path.write_bytes(tomli_w.dumps(data).encode())
    return path


def test_ignored_targets_are_recorded_and_replayed(tmp_path):
    from recording.types import types

    scene, rec = strays_scene(tmp_path), tmp_path / "run.mcap"
    out = io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(io.StringIO()):
        assert main(["simulate", str(scene), "--duration", "3", "--json",
                     "--record", str(rec)]) == 0
    summary = json.loads(out.getvalue())
    by = {e["node"]: e for e in summary["ignored"]}
    assert set(by) == {"door1", "lost"}

    cls = types().cls("neck_msgs/msg/AttentionEvent")
    _, decoded = independent_read(rec)
    events = decoded["/attention/events"]
    ignored = {m.ids[0]: m for m in events if m.kind == cls.IGNORED}
    assert set(ignored) == {"door1", "lost", "late"}
    types_of = {"door1": "door", "lost": "table", "late": "table"}
    assert {n: json.loads(m.info)["type"] for n, m in ignored.items()} == types_of
    assert all(len(m.ids) == 1 for m in ignored.values())
    assert ignored["door1"].detail == by["door1"]["reason"]
    assert ignored["door1"].detail.startswith(UNKNOWN_TYPE)
    assert ignored["lost"].detail == by["lost"]["reason"]
    assert ignored["lost"].detail.startswith(NO_TRANSFORM)
    served = {m.ids[0]: m.t for m in events if m.kind == cls.SERVED}
    assert "late" in served and served["late"] == pytest.approx(1.0, abs=0.05)
    assert "door1" not in served and "lost" not in served
    # END does not carry the list: the replay rebuilds it from the events.
    end = json.loads(decoded["/neck/run_info"][-1].data)
    assert "ignored" not in end["extra"]

    out = io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(io.StringIO()):
        assert main(["replay", str(rec), "--json"]) == 0
    replayed = json.loads(out.getvalue())
    assert replayed["ignored"] == summary["ignored"]
    assert replayed == summary
