"""Fixtures of the ROS 2 tests: a Zenoh router and observers in other processes.

``ros_router`` starts a router on a free loopback port (the ROS machine's, as rmw_zenoh
runs one); ``observer(port)`` starts a plain Zenoh observer connected to it and collects
what it reports. Every process a test started is stopped after it.
"""

from __future__ import annotations

import json
import os
import queue
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import pytest

HERE = Path(__file__).parent
ROOT = HERE.parents[1]
if str(HERE) not in sys.path:
    sys.path.insert(0, str(HERE))


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class SideProcess:
    """``ros_side.py`` (or another script of this directory) in its own process; its
    JSON lines arrive in :attr:`lines` (a queue) from a reader thread."""

    def __init__(self, script: str, *args: str):
        self.proc = subprocess.Popen(
            [sys.executable, str(HERE / script), *map(str, args)], stdin=subprocess.PIPE,
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT,
            env={**os.environ, "PYTHONPATH": str(ROOT)})
        self.lines: queue.Queue[dict[str, Any]] = queue.Queue()
        self.seen: list[dict[str, Any]] = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()
        hello = self.next(lambda line: "ready" in line, 20.0)
        self.zid = hello.get("zid")

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.lines.put(json.loads(line))

    def next(self, match: Any, timeout: float = 10.0) -> dict[str, Any]:
        """The first line (seen before or arriving within ``timeout``) that ``match``es."""
        for line in self.seen:
            if match(line):
                return line
        deadline = time.monotonic() + timeout
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                raise TimeoutError(f"no matching line within {timeout} s; "
                                   f"exit {self.proc.poll()}")
            try:
                line = self.lines.get(timeout=left)
            except queue.Empty:
                continue
            self.seen.append(line)
            if match(line):
                return line

    def reply(self, timeout: float = 15.0) -> Any:
        """The answer to the command sent last (a scripted side replies in order)."""
        wanted = sum("reply" in m for m in self.seen) + 1
        count = 0

        def nth(m: dict[str, Any]) -> bool:
            nonlocal count
            count += "reply" in m
            return "reply" in m and count == wanted

        return self.next(nth, timeout)["reply"]

    def send(self, **cmd: Any) -> None:
        assert self.proc.stdin is not None
        self.proc.stdin.write(json.dumps(cmd) + "\n")
        self.proc.stdin.flush()

    def stop(self) -> None:
        if self.proc.poll() is None:
            try:
                assert self.proc.stdin is not None
                self.proc.stdin.close()
                self.proc.wait(10)
            except (BrokenPipeError, subprocess.TimeoutExpired):
                self.proc.kill()
                self.proc.wait()
        self._reader.join(5)
        for f in (self.proc.stdout, self.proc.stderr):
            if f is not None:
                f.close()


@pytest.fixture
def side():
    """Factory ``side(script, *args) -> SideProcess``; each is stopped after the test."""
    made: list[SideProcess] = []

    def start(script: str, *args: Any) -> SideProcess:
        p = SideProcess(script, *args)
        made.append(p)
        return p

    yield start
    for p in reversed(made):
        p.stop()


@pytest.fixture
def unused_port():
    """Factory ``unused_port() -> int``: a free loopback TCP port (a fixture, as test files
    of other directories have a module named ``conftest`` too)."""
    return free_port


@pytest.fixture
def ros_router(side):
    """The port of a Zenoh router on loopback, in another process."""
    port = free_port()
    side("ros_side.py", "router", port)
    return port


# Zenoh starts its runtime (threads, epoll descriptors) the first time it is used and keeps
# it for the process: use every part the tests use once, before any test's leak snapshot.
def _warm_up() -> None:
    try:
        import zenoh
    except ImportError:
        return
    from neck_ros2 import wire
    from neck_ros2.session import Ros2Session

    port = free_port()
    conf = zenoh.Config()
    conf.insert_json5("mode", '"router"')
    conf.insert_json5("listen/endpoints", f'["tcp/127.0.0.1:{port}"]')
    conf.insert_json5("scouting/multicast/enabled", "false")
    router = zenoh.open(conf)
    got = threading.Event()
    with Ros2Session(connect=[f"tcp/127.0.0.1:{port}"], domain=0) as a, \
            Ros2Session(connect=[f"tcp/127.0.0.1:{port}"], domain=0) as b:
        hash_ = "RIHS01_" + "0" * 64
        b.subscription(b.node("b"), "/w", "std_msgs/msg/String", hash_,
                       lambda *args: got.set())
        node = a.node("a")
        pub = a.publisher(node, "/w", "std_msgs/msg/String", hash_)
        a.publisher(node, "/s", "std_msgs/msg/String", hash_,
                    wire.QoS(durability=wire.TRANSIENT_LOCAL, depth=1)).put(wire.CDR_LE)
        a.wait_open(5.0)
        b.wait_open(5.0)
        deadline = time.monotonic() + 5.0
        while not got.is_set() and time.monotonic() < deadline:
            pub.put(wire.CDR_LE)
            got.wait(0.05)
    router.close()


_warm_up()
