"""End to end: a planner process's want_see edges move an emulated head in another process.

The robot process (``robot.py``) holds a replica and runs ``attention.AttentionSystem``
on ``fake://demo``; the planner (``peer.py``) holds another replica and only writes
``want_see`` edges. The head turns left, then right, as the planner asks.
"""

from __future__ import annotations

import json
import os
import selectors
import subprocess
import sys
import time

import pytest
from kg_replicas import HERE, ROOT, endpoint, free_port


@pytest.fixture
def robot():
    ep = endpoint(free_port())
    proc = subprocess.Popen([sys.executable, str(HERE / "robot.py"), "--listen", ep],
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)})
    sel = selectors.DefaultSelector()
    sel.register(proc.stdout, selectors.EVENT_READ)

    def status(timeout=10.0) -> dict:
        assert sel.select(timeout), "the robot stopped reporting"
        line = proc.stdout.readline()
        assert line, f"the robot exited: {proc.stderr.read()}"
        return json.loads(line)

    try:
        assert status(20)["endpoint"] == ep
        yield ep, status, proc
    finally:
        sel.close()
        if proc.poll() is None:
            proc.kill()
        proc.communicate()


def wait_head(status, predicate, timeout=10.0) -> dict:
    deadline = time.monotonic() + timeout
    while True:
        s = status()
        assert s["error"] is None, s["error"]
        if s["head"] is not None and predicate(s):
            return s
        assert time.monotonic() < deadline, f"head never got there: last status {s}"


def test_want_see_edges_from_a_planner_process_move_the_head(robot, peers):
    ep, status, proc = robot
    planner = peers("--name", "e2e", "--listen", endpoint(free_port()), "--connect", ep)
    start = wait_head(status, lambda s: True)
    assert start["points"] == 0 and abs(start["head"][0]) < 0.05  # nothing wanted: straight ahead

    assert planner.send(cmd="apply", ops=[["add_edge", "robot", "left", "want_see"]])["errors"] == [None]
    s = wait_head(status, lambda s: s["head"][0] > 0.5)  # pan is positive to the left
    assert s["target"] == ["object.left.0"]

    assert planner.send(cmd="apply", ops=[["remove_edge", "robot", "left", "want_see"],
                                          ["add_edge", "robot", "right", "want_see"]])["errors"] == [None, None]
    s = wait_head(status, lambda s: s["head"][0] < -0.5)
    assert s["target"] == ["object.right.0"] and s["points"] == 1

    assert planner.send(cmd="apply", ops=[["remove_edge", "robot", "right", "want_see"]])["errors"] == [None]
    wait_head(status, lambda s: s["points"] == 0)
    proc.stdin.write("quit\n")
    proc.stdin.flush()
    assert proc.wait(15) == 0
