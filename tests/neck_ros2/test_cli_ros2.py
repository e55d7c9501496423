"""``neck run --ros2`` and ``neck kg serve --ros2`` end to end, each in its own process: a
Zenoh router on loopback stands in for the ROS machine's, a plain Zenoh observer reads the
topics, a scripted ros2_knowledge_graph planner (``ros_planner.py``) writes ``want_see``
edges and the emulated head turns to them and stops attending when they go.
"""

from __future__ import annotations

import dataclasses
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip("recording.types")
idl = pytest.importorskip("idl")
from neck_driver.config import default_config, save_config  # noqa: E402
from neck_driver.names import Names  # noqa: E402
from neck_ros2 import kg_msgs as km  # noqa: E402
from neck_ros2 import wire  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]


SCENE = """schema = 1
duration = 60.0
robot = "robot"

[[nodes]]
id = "robot"
type = "robot"

[[nodes]]
id = "left"
type = "object"

[[nodes]]
id = "right"
type = "object"

[[edges]]
source = "robot"
target = "left"
xyz = [1.0, 0.8, 1.0]
rpy = [0.0, 0.0, 0.0]

[[edges]]
source = "robot"
target = "right"
xyz = [1.0, -0.8, 1.0]
rpy = [0.0, 0.0, 0.0]
"""


def _neck(*args: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "neck_cli.main", *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)})


def _stop(proc: subprocess.Popen, timeout: float = 20.0) -> tuple[int, str, str]:
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, err = proc.communicate()
    return proc.returncode, out, err


@pytest.fixture
def types():
    from recording.types import types as make

    ty = make()
    km.register(ty)
    return ty


def _reqsync(planner, timeout=30.0):
    """REQSYNC until our node answers (the command may still be starting)."""
    deadline = time.monotonic() + timeout
    while not _ask(planner, cmd="reqsync")["synced"]:
        assert time.monotonic() < deadline, f"no SYNC within {timeout} s"


def _ask(planner, **cmd):
    planner.send(**cmd)
    return planner.reply()


def test_neck_run_ros2_publishes_the_head_and_follows_a_ros_planner(side, ros_router, types,
                                                                    tmp_path):
    scene = tmp_path / "scene.toml"
    scene.write_text(SCENE)
    head = tmp_path / "head.toml"
    save_config(dataclasses.replace(default_config(), names=Names(
        pan_joint="neck_pan", tilt_joint="neck_tilt", pan_frame="neck_pan_link")), head)
    observer = side("ros_side.py", "observe", ros_router)
    planner = side("ros_planner.py", ros_router, "planner")
    proc = _neck("run", str(scene), "--port", "fake://cli-ros2", "--config", str(head),
                 "--json", "--ros2", "--ros2-connect", f"tcp/127.0.0.1:{ros_router}", "--ros2-name", "head")
    try:
        node = observer.next(lambda m: m.get("token", "").endswith("/NN/%/%/head")
                             and m["alive"], 30)
        assert wire.parse_token(node["token"]).name == "head"
        _reqsync(planner)
        theirs = _ask(planner, cmd="graph")
        assert theirs["graph"]["nodes"] == {"robot": "robot", "left": "object",
                                           "right": "object"}
        JointState = idl.idl_class(types.store, "sensor_msgs/msg/JointState")

        def pan_beyond(limit: float):
            def match(m):
                if "0/joint_states/" not in m.get("key", ""):
                    return False
                js = JointState.deserialize(bytes.fromhex(m["payload"]))
                assert list(js.name) == ["neck_pan", "neck_tilt"]
                return js.position[0] > limit if limit > 0 else js.position[0] < limit
            return match

        _ask(planner, cmd="edge", source="robot", target="left", text="want_see")
        observer.next(pan_beyond(0.5), 30)
        _ask(planner, cmd="edge", source="robot", target="left", text="want_see", remove=True)
        _ask(planner, cmd="edge", source="robot", target="right", text="want_see")
        observer.next(pan_beyond(-0.5), 30)
        _ask(planner, cmd="edge", source="robot", target="right", text="want_see", remove=True)
        attended = "0/attention/events/"
        removed = types.cls("neck_msgs/msg/AttentionEvent").POINTS_REMOVED
        AttentionEvent = idl.idl_class(types.store, "neck_msgs/msg/AttentionEvent")
        observer.next(lambda m: attended in m.get("key", "") and AttentionEvent.deserialize(
            bytes.fromhex(m["payload"])).kind == removed, 30)
        TFMessage = idl.idl_class(types.store, "tf2_msgs/msg/TFMessage")

        def tf_with(child):
            def match(m):
                if not m.get("key", "").startswith("0/tf/"):
                    return False
                return child in {t.child_frame_id for t in TFMessage.deserialize(
                    bytes.fromhex(m["payload"])).transforms}
            return match

        joints = TFMessage.deserialize(bytes.fromhex(
            observer.next(tf_with("neck_pan_link"), 15)["payload"])).transforms
        assert {(t.header.frame_id, t.child_frame_id) for t in joints} == {
            ("robot", "neck_pan_link"), ("neck_pan_link", "head_tilt")}
        scene = TFMessage.deserialize(bytes.fromhex(
            observer.next(tf_with("left"), 15)["payload"])).transforms
        left = next(t.transform.translation for t in scene if t.child_frame_id == "left")
        assert {t.header.frame_id for t in scene} == {"robot"}
        assert (left.x, left.y, left.z) == (1.0, 0.8, 1.0)
        observer.next(lambda m: "0/attention/markers/" in m.get("key", ""), 15)
        RunInfo = idl.idl_class(types.store, "neck_msgs/msg/RunInfo")
        start = RunInfo.deserialize(bytes.fromhex(observer.next(
            lambda m: "0/neck/run_info/" in m.get("key", ""), 15)["payload"]))
        assert start.phase == 0 and json.loads(start.data)["command"] == "run"
    finally:
        code, out, err = _stop(proc)
    assert code == 130, err
    summary = json.loads(out)
    ros = summary["ros2"]
    assert ros["node"] == "head" and ros["connected"] is True
    assert ros["topics"]["sent"]["/joint_states"] > 10
    assert ros["graph"]["applied"] >= 4 and ros["graph"]["rejected"] == 0
    assert summary["points"] == 1      # one want_see target at a time
    end = RunInfo.deserialize(bytes.fromhex(observer.next(
        lambda m: "0/neck/run_info/" in m.get("key", "") and RunInfo.deserialize(
            bytes.fromhex(m["payload"])).phase == 1, 15)["payload"]))
    assert json.loads(end.data)["duration_s"] == summary["duration_s"]
    # The node left the graph.
    assert observer.next(lambda m: m.get("token") == node["token"] and not m["alive"], 15)


def test_neck_kg_serve_ros2_shares_the_graph_both_ways(side, ros_router, tmp_path,
                                                      unused_port):
    scene = tmp_path / "scene.toml"
    scene.write_text(SCENE)
    planner = side("ros_planner.py", ros_router, "planner")
    port = unused_port()
    proc = _neck("kg", "serve", str(scene), "--listen", f"tcp/127.0.0.1:{port}", "--ros2",
                 "--ros2-connect", f"tcp/127.0.0.1:{ros_router}")
    try:
        assert proc.stdout is not None
        endpoint = proc.stdout.readline().strip()
        assert endpoint == f"tcp/127.0.0.1:{port}"
        _reqsync(planner)
        theirs = _ask(planner, cmd="graph")
        assert set(theirs["graph"]["nodes"]) == {"robot", "left", "right"}
        _ask(planner, cmd="node", id="cup", **{"class": "object"})

        def dumped():
            out = subprocess.run([sys.executable, "-m", "neck_cli.main", "kg", "dump",
                                  "--connect", endpoint, "--json"], capture_output=True,
                                 text=True, cwd=ROOT, timeout=30,
                                 env={**os.environ, "PYTHONPATH": str(ROOT)})
            assert out.returncode == 0, out.stderr
            return json.loads(out.stdout)

        deadline = time.monotonic() + 20
        while not any(n["id"] == "cup" for n in dumped()["nodes"]):
            assert time.monotonic() < deadline, "the planner's node never reached the replica"
            time.sleep(0.5)
    finally:
        code, _, err = _stop(proc)
    assert code == 0, err


@pytest.mark.parametrize("argv", [
    ("run", "exp1", "--port", "fake://ros2-bad", "--ros2", "--ros2-connect",
     "tcp/192.0.2.7:7447"),
    ("run", "exp1", "--port", "fake://ros2-bad", "--ros2-name", "head"),
    ("run", "exp1", "--port", "fake://ros2-bad", "--ros2", "--ros2-namespace", "/ro bot"),
    ("kg", "serve", "--ros2", "--ros2-connect", "tcp/192.0.2.7:7447"),
    ("kg", "serve", "--ros2-humble"),
])
def test_bad_ros2_flags_exit_2_before_anything_runs(argv, capsys):
    from neck_cli.main import main

    try:
        code = main(list(argv))
    except SystemExit as exc:      # argparse's error(), as neck kg serve reports usage
        code = exc.code
    assert code == 2
    assert capsys.readouterr().out == ""     # no summary, no endpoint: nothing ran


def test_a_remote_router_passes_the_checks_with_the_allow_flag():
    """--ros2-allow-remote lets a non-loopback endpoint through the checks (it is never
    dialled here: the run is over before the session could open)."""
    from neck_cli.main import main

    assert main(["run", "exp1", "--port", "fake://ros2-remote", "--duration", "0.3", "--json",
                 "--ros2", "--ros2-allow-remote", "--ros2-connect", "tcp/192.0.2.7:7447"]) == 0
