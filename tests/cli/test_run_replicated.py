"""`neck run --kg-name`: the attention system on a graph shared over Zenoh (loopback only).

`neck run` runs in a subprocess on a real-clock `fake://demo` head and holds one replica;
the test process is the planner, with another replica connected to the endpoint the run
printed, and only writes `want_see` edges. The head follows (the run's --json summary
names the points it attended), SIGINT ends the run with exit 130. Also: a graph somebody
already holds is not re-seeded from the scenario, and bad `--kg-*` usage exits 2.
"""

from __future__ import annotations

import json
import os
import re
import selectors
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from neck_cli.main import main

ROOT = Path(__file__).resolve().parents[2]
ENV = dict(os.environ, PYTHONPATH=str(ROOT))

# The robot's perception: where things are. What to look at is the planner's business.
SCENARIO = """
schema = 1
duration = 60.0
robot = "robot"
nodes = [{ id = "robot", type = "robot" }, { id = "left", type = "object" },
         { id = "right", type = "object" }]
edges = [
  { source = "robot", target = "left", xyz = [1.0, 0.8, 1.0] },
  { source = "robot", target = "right", xyz = [1.0, -0.8, 1.0] },
]
"""


def free_endpoint() -> str:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{s.getsockname()[1]}"


@pytest.fixture(scope="module")
def zenoh_runtime():
    """Zenoh keeps a process-wide runtime (threads, descriptors) from its first session
    on: start it before the leak check's snapshot, as tests/kg/replicated does."""
    pytest.importorskip("zenoh")
    from kg.replicated import ReplicatedGraph

    ep = free_endpoint()
    with ReplicatedGraph("warm-up-run", listen=[ep]) as a, \
            ReplicatedGraph("warm-up-run", listen=[], connect=[ep]) as b:
        a.add_node("x", "y")
        deadline = time.monotonic() + 2
        while not b.has_node("x") and time.monotonic() < deadline:
            time.sleep(0.01)


@pytest.fixture
def scenario(tmp_path):
    path = tmp_path / "scene.toml"
    path.write_text(SCENARIO)
    return str(path)


class Run:
    """`neck run` in a subprocess; stderr read line by line without blocking."""

    def __init__(self, *args: str):
        self.proc = subprocess.Popen([sys.executable, "-m", "neck_cli.main", "run", *args],
                                     stdout=subprocess.PIPE, stderr=subprocess.PIPE, bufsize=0,
                                     cwd=ROOT, env=ENV)
        self.err = b""

    def wait_stderr(self, pattern: str, timeout: float = 20.0) -> re.Match:
        sel = selectors.DefaultSelector()
        stderr = self.proc.stderr
        assert stderr is not None
        sel.register(stderr, selectors.EVENT_READ)
        deadline = time.monotonic() + timeout
        try:
            while True:
                m = re.search(pattern, self.err.decode(errors="replace"))
                if m:
                    return m
                left = deadline - time.monotonic()
                assert left > 0, f"no {pattern!r} from neck run; stderr: {self.err!r}"
                if sel.select(min(left, 0.1)):
                    chunk = os.read(stderr.fileno(), 65536)
                    assert chunk, f"neck run exited ({self.proc.wait()}); stderr: {self.err!r}"
                    self.err += chunk
        finally:
            sel.close()

    def finish(self, timeout: float = 15.0) -> tuple[int, dict, str]:
        out, rest = self.proc.communicate(timeout=timeout)
        err = (self.err + rest).decode(errors="replace")
        assert out.strip(), f"no summary; stderr: {err}"
        return self.proc.returncode, json.loads(out), err

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.communicate()


@pytest.fixture
def runs():
    made: list[Run] = []

    def start(*args: str) -> Run:
        made.append(Run(*args))
        return made[-1]

    yield start
    for r in made:
        r.kill()


def test_a_planner_in_another_process_moves_the_head_through_neck_run(zenoh_runtime, scenario,
                                                                      runs):
    from kg.replicated import ReplicatedGraph

    ep = free_endpoint()
    run = runs(scenario, "--port", "fake://demo", "--json", "--kg-name", "run-e2e",
               "--kg-listen", ep)
    m = run.wait_stderr(r"graph run-e2e at (\S+) \(replica (\w+); 3 nodes, 2 edges; "
                        r"seeded from the scenario\)")
    assert m.group(1) == ep
    run.wait_stderr(r" s  target ")                  # the attention loop is running

    with ReplicatedGraph("run-e2e", listen=[], connect=[ep]) as planner:
        assert m.group(2) in planner.peers()
        assert {n.id for n in planner.nodes()} == {"robot", "left", "right"}  # the seed
        planner.add_edge("robot", "left", "want_see")
        time.sleep(2.5)
        with planner.transaction():                  # one message: left out, right in
            planner.remove_edge("robot", "left", "want_see")
            planner.add_edge("robot", "right", "want_see")
        time.sleep(2.5)
        planner.remove_edge("robot", "right", "want_see")
        assert planner.sync(5.0)
    time.sleep(0.3)
    run.proc.send_signal(signal.SIGINT)
    code, s, err = run.finish()
    assert code == 128 + signal.SIGINT, err
    assert s["stopped"] == "SIGINT" and s["error"] is None
    assert s["attended"] >= 2                        # looked left, then right
    assert set(s["per_point_max_s"]) == {"object.left.0", "object.right.0"}
    assert s["points"] == 1                          # left had gone when right came
    assert s["kg"]["name"] == "run-e2e" and s["kg"]["endpoint"] == ep and s["kg"]["seeded"]
    # The bound is the scenario's, as `neck simulate` would report it: this file wants
    # nothing seen (the planner does), so there is no scene to bound.
    assert s["lower_bound_s"] is None and s["bound_ratio"] is None and "lower_bound" in s
    assert "SIGINT: stopping" in err


def test_a_graph_somebody_holds_is_not_seeded_again(zenoh_runtime, scenario, runs):
    from kg.replicated import ReplicatedGraph

    ep = free_endpoint()
    with ReplicatedGraph("run-held", listen=[ep]) as holder:
        holder.add_node("robot", "robot")
        holder.add_node("cup", "object")
        holder.set_transform("robot", "cup", xyz=(1.0, 0.0, 0.5))
        holder.add_edge("robot", "cup", "want_see")
        before = holder.to_dict()
        run = runs(scenario, "--port", "fake://demo", "--json", "--duration", "2",
                   "--kg-name", "run-held", "--kg-connect", ep)
        code, s, err = run.finish(timeout=30)
        assert code == 0, err
        assert "2 nodes, 2 edges; as the peers hold it" in err
        assert s["kg"]["seeded"] is False and s["stopped"] == "duration"
        assert set(s["per_point_max_s"]) == {"object.cup.0"}   # it ran on the shared graph
        assert holder.to_dict() == before                       # left/right never came


@pytest.mark.parametrize("argv, needle", [
    (["--kg-listen", "tcp/127.0.0.1:7447"], "--kg-listen needs --kg-name"),
    (["--kg-connect", "tcp/127.0.0.1:7447", "--kg-scouting"], "--kg-connect, --kg-scouting need"),
    (["--kg-name", "a/*"], "--kg-name: a graph name"),
    (["--kg-name", "x", "--kg-listen", "tcp/0.0.0.0:7447"], "--kg-allow-remote"),
    (["--kg-name", "x", "--kg-listen", ""], "--kg-listen"),
    (["--kg-name", "x", "--kg-connect", "nonsense"], "--kg-connect"),
    (["--kg-name", "x", "--kg-config", "/no/such/zenoh.json5"], "--kg-config"),
])
def test_bad_shared_graph_flags_exit_2_before_anything_moves(zenoh_runtime, scenario, capsys,
                                                              argv, needle):
    from neck_driver.clock import RealClock
    from neck_driver.fake import EmulatedServo, FakeBus, register_bus, unregister_bus

    bus = FakeBus([EmulatedServo(1), EmulatedServo(2)], clock=RealClock())
    register_bus(f"run-kg-{os.getpid()}", bus)
    try:
        assert main(["run", scenario, "--port", f"fake://run-kg-{os.getpid()}", *argv]) == 2
    finally:
        unregister_bus(f"run-kg-{os.getpid()}")
    assert needle in capsys.readouterr().err
    assert len(bus.history) == 0                     # nothing was sent to the head


def test_from_options_opens_nothing_without_a_name_and_refuses_half_options():
    from kg import InvalidValue
    from kg.replicated import from_options

    assert from_options() is None
    with pytest.raises(InvalidValue, match="listen, scouting need a graph name"):
        from_options(listen=["tcp/127.0.0.1:7447"], scouting=True)
    with pytest.raises(InvalidValue, match="list of endpoints") as info:
        from_options("x", connect="tcp/127.0.0.1:7447")   # a string, not a list
    assert info.value.where == "connect"


def test_without_zenoh_kg_name_exits_2_saying_what_to_install(scenario):
    code = ("import sys; sys.modules['zenoh'] = None\n"
            "from neck_cli.main import main\n"
            f"sys.exit(main(['run', {scenario!r}, '--port', 'fake://demo', '--kg-name', 'x']))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=ROOT, env=ENV, timeout=60)
    assert out.returncode == 2, out.stderr
    assert "-e '.[zenoh]'" in out.stderr and "--kg-name" in out.stderr
    assert "neck[zenoh]" not in out.stderr


def test_a_session_zenoh_cannot_open_is_one_line_naming_the_endpoint(scenario):
    pytest.importorskip("zenoh")
    # 192.0.2.1 (TEST-NET-1) is no address of this machine: Zenoh cannot bind to it.
    out = subprocess.run([sys.executable, "-m", "neck_cli.main", "run", scenario, "--port",
                          "fake://demo", "--kg-name", "x", "--kg-listen", "tcp/192.0.2.1:7447",
                          "--kg-allow-remote"], capture_output=True, text=True, cwd=ROOT,
                         env=ENV, timeout=60)
    assert out.returncode == 1, out.stderr
    (line,) = out.stderr.strip().splitlines()
    assert "tcp/192.0.2.1:7447" in line and ".rs:" not in line and "Traceback" not in line
