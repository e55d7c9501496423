"""``neck kg serve`` and ``neck kg dump`` (contracts): endpoint line, dumps, signals, exit codes."""

from __future__ import annotations

import json
import os
import re
import selectors
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from kg_replicas import ROOT, endpoint, free_port

from neck_cli.main import main

SCENARIO = ROOT / "attention" / "trials" / "scenarios" / "exp1.toml"


# ``neck kg serve`` with the zero-configuration default endpoint moved to a free port,
# so that two of them show the default-port fallback without touching Zenoh's 7447.
_WITH_DEFAULT = ("import sys\n"
                 "import kg.replicated.config as c, kg.replicated.transport as t\n"
                 "c.DEFAULT_ENDPOINT = t.DEFAULT_ENDPOINT = sys.argv.pop(1)\n"
                 "from neck_cli.main import main\n"
                 "sys.exit(main(['kg', 'serve', *sys.argv[1:]]))\n")


@pytest.fixture
def serve():
    procs = []

    def start(*args: str, default: str | None = None,
              may_fail: bool = False) -> tuple[subprocess.Popen, str]:
        command = (["-m", "neck_cli.main", "kg", "serve"] if default is None
                   else ["-c", _WITH_DEFAULT, default])
        proc = subprocess.Popen([sys.executable, *command, *args],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT,
                                env={**os.environ, "PYTHONPATH": str(ROOT)})
        procs.append(proc)
        assert proc.stdout is not None
        sel = selectors.DefaultSelector()
        sel.register(proc.stdout, selectors.EVENT_READ)
        ready = sel.select(20)
        sel.close()
        line = proc.stdout.readline() if ready else ""
        if not line and not (may_fail and ready):
            # It died or hangs: show why, not just that it said nothing.
            if proc.poll() is None:
                proc.kill()
            _, err = proc.communicate()
            raise AssertionError(f"serve printed nothing (exit {proc.returncode}); "
                                 f"stderr: {err.strip()[-2000:]!r}")
        return proc, line.rstrip("\n")

    yield start
    for proc in procs:
        if proc.poll() is None:
            proc.kill()
        proc.communicate()


def test_serve_prints_its_endpoint_and_dump_shows_the_scenario(serve, capsys):
    ep = endpoint(free_port())
    proc, line = serve(str(SCENARIO), "--listen", ep, "--name", "cli")
    assert line == ep
    assert main(["kg", "dump", "--connect", ep, "--name", "cli", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert {n["id"] for n in data["nodes"]} == {"robot", "t1", "t2"}
    assert {"source": "robot", "target": "t2", "content": "want_see"} in data["edges"]
    assert main(["kg", "dump", "--connect", ep, "--name", "cli"]) == 0
    text = capsys.readouterr().out
    assert "3 nodes, 4 edges" in text and "robot -> t1: want_see" in text
    assert "robot -> t2: xyz=(1.5, 2, 0) rpy=(0, 0, 0)" in text
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(10) == 0


def test_serve_stops_cleanly_on_sigint_and_keeps_changes_of_peers(serve, capsys):
    ep = endpoint(free_port())
    proc, _ = serve("--listen", ep, "--name", "cli2")
    from kg.replicated import ReplicatedGraph

    with ReplicatedGraph("cli2", connect=[ep]) as planner:
        planner.add_node("robot", "robot")
        planner.add_node("cup", "object")
        planner.add_edge("robot", "cup", "want_see")
        planner.sync()
    # The planner is gone: what dump shows now, the serving replica holds.
    deadline = time.monotonic() + 5
    while True:
        assert main(["kg", "dump", "--connect", ep, "--name", "cli2", "--json"]) == 0
        if {"source": "robot", "target": "cup", "content": "want_see"} in json.loads(capsys.readouterr().out)["edges"]:
            break
        assert time.monotonic() < deadline
        time.sleep(0.1)
    proc.send_signal(signal.SIGINT)
    assert proc.wait(10) == 0


def listening(pid: int) -> set[str]:
    """The loopback TCP endpoints process ``pid`` holds a listening socket on (Linux)."""
    inodes = set()
    for fd in Path(f"/proc/{pid}/fd").iterdir():
        try:
            target = os.readlink(fd)
        except OSError:
            continue
        if target.startswith("socket:["):
            inodes.add(target[8:-1])
    held = set()
    for line in Path("/proc/net/tcp").read_text().splitlines()[1:]:
        fields = line.split()
        address, port = fields[1].split(":")
        if fields[3] == "0A" and fields[9] in inodes and address == "0100007F":  # LISTEN, 127.0.0.1
            held.add(endpoint(int(port, 16)))
    return held


def served_on(proc: subprocess.Popen) -> list[str]:
    """The endpoints serve's stderr line says it serves on."""
    assert proc.stderr is not None
    line = proc.stderr.readline()
    match = re.search(r" on (.*); Ctrl-C", line)
    assert match, line
    return match.group(1).split(", ")


@pytest.mark.skipif(not Path("/proc/net/tcp").exists(), reason="reads /proc to see who listens")
def test_a_second_serve_reports_only_the_endpoints_it_holds(serve, capsys):
    # Two zero-configuration replicas on one machine: the first holds the default port,
    # the second's bind of it fails (not an error) and it must not claim it.
    default = endpoint(free_port())
    first, first_line = serve(str(SCENARIO), "--name", "two", default=default)
    second, second_line = serve("--name", "two", default=default)
    first_on, second_on = served_on(first), served_on(second)
    assert default in first_on and default not in second_on
    for proc, line, on in ((first, first_line, first_on), (second, second_line, second_on)):
        held = listening(proc.pid)
        assert line == on[0] and line != default  # its own port comes first
        assert set(on) <= held, (on, held)
        for ep in on:  # a peer reaches the graph through every endpoint printed
            assert main(["kg", "dump", "--connect", ep, "--name", "two", "--json"]) == 0
            assert {n["id"] for n in json.loads(capsys.readouterr().out)["nodes"]} == {"robot", "t1", "t2"}
    for proc in (first, second):
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(10) == 0


@pytest.mark.skipif(not Path("/proc/net/tcp").exists(), reason="reads /proc to see who listens")
def test_a_listen_that_fails_is_not_printed_and_listening_nowhere_exits_1(serve, tmp_path, capsys):
    taken, free = endpoint(free_port()), endpoint(free_port())
    holder, _ = serve("--listen", taken, "--name", "held")

    def config(*listen: str) -> str:
        path = tmp_path / f"zenoh{len(listen)}.json5"
        path.write_text(json.dumps({"listen": {"endpoints": list(listen), "exit_on_failure": False},
                                    "scouting": {"multicast": {"enabled": False}}}))
        return str(path)

    proc, line = serve("--zenoh-config", config(taken, free), "--name", "held")
    assert line == free and served_on(proc) == [free]
    assert listening(proc.pid) == {free}
    assert main(["kg", "dump", "--connect", line, "--name", "held", "--timeout", "5"]) == 0
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(10) == 0

    nowhere, line = serve("--zenoh-config", config(taken), "--name", "held", may_fail=True)
    assert line == "" and nowhere.wait(10) == 1
    assert "listens nowhere" in nowhere.stderr.read()
    holder.send_signal(signal.SIGTERM)
    assert holder.wait(10) == 0


def test_a_serve_that_listens_nowhere_publishes_nothing_to_its_peers(serve, tmp_path):
    # It exits 1; a seed it had published first would stay in the peers' graph for good.
    from kg.replicated import ReplicatedGraph

    taken = endpoint(free_port())
    holder, _ = serve("--listen", taken, "--name", "other")  # holds the port, another graph
    config = tmp_path / "zenoh.json5"
    config.write_text(json.dumps({"listen": {"endpoints": [taken], "exit_on_failure": False},
                                  "scouting": {"multicast": {"enabled": False}}}))
    peer_ep = endpoint(free_port())
    with ReplicatedGraph("seedless", listen=[peer_ep]) as peer:
        out = subprocess.run([sys.executable, "-m", "neck_cli.main", "kg", "serve", str(SCENARIO),
                              "--zenoh-config", str(config), "--connect", peer_ep,
                              "--name", "seedless"],
                             capture_output=True, text=True, cwd=ROOT, timeout=30,
                             env={**os.environ, "PYTHONPATH": str(ROOT)})
        assert out.returncode == 1 and out.stdout == ""
        assert "listens nowhere" in out.stderr
        time.sleep(1.0)  # time for a published seed to arrive
        assert peer.nodes() == [] and peer.edges() == []
    holder.send_signal(signal.SIGTERM)
    assert holder.wait(10) == 0


def test_dump_with_nobody_there_fails_with_exit_1(capsys):
    assert main(["kg", "dump", "--connect", endpoint(free_port()), "--timeout", "0.3"]) == 1
    assert "no replica" in capsys.readouterr().err


@pytest.mark.parametrize("argv, message", [
    (["kg", "dump"], "--connect"),
    (["kg", "dump", "--connect", "nonsense"], "endpoint"),
    (["kg", "dump", "--connect", "tcp/127.0.0.1:1", "--timeout", "-1"], "> 0"),
    (["kg", "serve", "--listen", "tcp/0.0.0.0:7447"], "--allow-remote"),
    (["kg", "serve", "--listen", ""], "--listen"),
    (["kg", "serve", "--name", "a/*"], "name"),
    (["kg", "serve", "/nonexistent/scenario.toml"], "cannot read"),
    (["kg", "serve", "--bogus"], "unrecognized"),
])
def test_bad_usage_exits_2_with_a_clear_message(argv, message, capsys):
    with pytest.raises(SystemExit) as info:
        main(argv)
    assert info.value.code == 2
    assert message in capsys.readouterr().err


@pytest.mark.parametrize("argv, flag", [
    (["kg", "serve", "--listen", "tcp/0.0.0.0:7448"], "--allow-remote"),
    (["run", "exp1", "--port", "fake://demo", "--kg-name", "x", "--kg-listen", "tcp/0.0.0.0:7448"],
     "--kg-allow-remote"),
])
def test_refusing_a_non_loopback_listen_names_the_flag_that_permits_it(argv, flag, capsys):
    # A command-line user is told the command's flag, not the Python keyword.
    try:
        code = main(argv)
    except SystemExit as exc:
        code = exc.code
    assert code == 2
    err = capsys.readouterr().err
    assert f"pass {flag} " in err and "allow_remote=True" not in err
    assert "tcp/0.0.0.0:7448" in err


def test_a_bad_scenario_names_the_entry_and_exits_2(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text('schema = 1\nduration = 10.0\nrobot = "robot"\n[[nodes]]\nid = "robot"\ntype = "robot"\n'
                   '[[edges]]\nsource = "robot"\ntarget = "ghost"\ncontent = "want_see"\n')
    with pytest.raises(SystemExit) as info:
        main(["kg", "serve", str(bad)])
    assert info.value.code == 2
    assert "edges[0]" in capsys.readouterr().err


def test_serve_takes_a_bundled_scene_by_name(serve, capsys):
    ep = endpoint(free_port())
    proc, line = serve("exp1", "--listen", ep, "--name", "bundled")
    assert line == ep, proc.stderr.read() if not line else line
    assert main(["kg", "dump", "--connect", ep, "--name", "bundled", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert {n["id"] for n in data["nodes"]} == {"robot", "t1", "t2"}
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(10) == 0


def test_serve_takes_a_graph_file_kg_wrote(serve, tmp_path, capsys):
    # kg's own graph files have no duration or robot: they are graph files, not scenarios.
    import kg

    graph = kg.Graph()
    graph.add_node("robot", "robot")
    graph.add_node("table", "table")
    graph.set_transform("robot", "table", xyz=(1.0, 0.0, 0.0))
    graph.add_edge("robot", "table", "want_see")
    path = tmp_path / "g.toml"
    kg.save_graph(graph, path)
    ep = endpoint(free_port())
    proc, line = serve(str(path), "--listen", ep, "--name", "graphfile")
    assert line == ep, proc.stderr.read() if not line else line
    assert main(["kg", "dump", "--connect", ep, "--name", "graphfile", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["nodes"] == graph.to_dict()["nodes"]
    assert sorted(map(str, data["edges"])) == sorted(map(str, graph.to_dict()["edges"]))
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(10) == 0


@pytest.mark.parametrize("text, read_as, key", [
    ('schema = 1\nnodes = [{ id = "robot", type = "robot" }]\n'
     '[[edges]]\nsource = "robot"\ntarget = "ghost"\ncontent = "want_see"\n',
     "kg graph file", "edges[0].target"),                     # graph keys only: a graph file
    ('schema = 2\nnodes = []\n', "kg graph file", "schema"),
    ('schema = 1\nrobot = "robot"\nnodes = [{ id = "robot", type = "robot" }]\n',
     "scenario", "duration"),                                 # a scenario key: a scenario
    ('nodes = [\n', "scenario", "not valid TOML"),           # neither
])
def test_a_file_serve_cannot_read_says_what_it_read_it_as_and_what_it_takes(
        tmp_path, capsys, text, read_as, key):
    bad = tmp_path / "bad.toml"
    bad.write_text(text)
    with pytest.raises(SystemExit) as info:
        main(["kg", "serve", str(bad)])
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert key in err and read_as in err
    assert "scenario file" in err and "kg graph file" in err  # the two kinds it takes


_GOOD = ('schema = 1\nduration = 10.0\nrobot = "robot"\n'
         '[[nodes]]\nid = "robot"\ntype = "robot"\n[[nodes]]\nid = "t1"\ntype = "table"\n'
         '[[edges]]\nsource = "robot"\ntarget = "t1"\nxyz = [1.0, 0.0, 0.0]\n')


@pytest.mark.parametrize("extra, key", [
    ('colour = "red"\n', "colour"),                                   # unknown top-level key
    ('[[events]]\nat = 1.0\naction = "add_edge"\nsource = "robot"\ntarget = "t1"\n'
     'content = "want_see"\nspeed = 2\n', "events[0].speed"),          # unknown event key
    ('[[events]]\nat = 5.0\naction = "remove_node"\nid = "t1"\n'
     '[[events]]\nat = 2.0\naction = "add_node"\nid = "t2"\ntype = "table"\n',
     "events[1].at"),                                                  # events out of order
])
def test_serve_refuses_what_simulate_refuses_naming_the_entry(tmp_path, capsys, extra, key):
    bad = tmp_path / "bad.toml"
    # A top-level key must come before the first table.
    bad.write_text(extra + _GOOD if not extra.startswith("[") else _GOOD + extra)
    assert main(["simulate", str(bad)]) == 2
    assert key in capsys.readouterr().err
    # In a process of its own: a serve that accepted the file would serve until stopped.
    out = subprocess.run([sys.executable, "-m", "neck_cli.main", "kg", "serve", str(bad),
                          "--listen", endpoint(free_port()), "--name", "refused"],
                         capture_output=True, text=True, cwd=ROOT, timeout=30,
                         env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert out.returncode == 2 and out.stdout == ""
    assert key in out.stderr


def test_kg_without_a_subcommand_is_usage(capsys):
    assert main(["kg"]) == 2
