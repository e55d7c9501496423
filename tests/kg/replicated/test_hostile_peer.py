"""A hostile Zenoh peer cannot stop the replicated graph, nor crash the commands that join it.

The peer is a bare Zenoh session (no replica): it puts payloads on ``NAME/kg/ops/evil``,
answers state queries with them, or sends malformed queries. A replica drops what does not
decode, counts it (``stats["rejected"]``), logs one line per peer per minute and keeps
merging; ``neck kg dump`` and ``neck run --kg-connect`` refuse or ignore a malformed state
reply instead of a traceback. A merging thread that dies anyway (a bug) is reported:
``ReplicatedGraph.failed``, ``check_health()``, and ``neck run --kg-name`` ending with exit 1.
"""

from __future__ import annotations

import json
import logging
import os
import selectors
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager

import pytest
import zenoh
from kg_replicas import ROOT, endpoint, free_port

from kg.replicated import ReplicaFailed, ReplicatedGraph
from neck_cli.main import main

ENV = {**os.environ, "PYTHONPATH": str(ROOT)}
SCENARIO = str(ROOT / "attention" / "trials" / "scenarios" / "exp1.toml")

NESTED = b'{"v": 1, "r": "evil", "d": [' + b"[" * 100_000 + b"]" * 100_000 + b"]}"
HUGE_POSE = (b'{"v": 1, "r": "evil", "d": [["e", ["a", "b", "transform", null], null, '
             b'[[[1, 0, "evil"], [1, 0, "evil"], [1, 0, "evil"], [1, 0, "evil"], '
             b'{"xyz": [' + b"9" * 400 + b', 0, 0], "rpy": [0, 0, 0]}]]]]}')
WRONG_TYPES = b'{"v": 1, "r": "evil", "d": [["n", {"id": 1}, [1, 2], "adds"]]}'
HOSTILE = {"nested": NESTED, "huge_pose": HUGE_POSE, "wrong_types": WRONG_TYPES}


def _session(listen: list[str] | None = None, connect: list[str] | None = None) -> zenoh.Session:
    conf = zenoh.Config()
    conf.insert_json5("listen/endpoints", json.dumps(listen or []))
    conf.insert_json5("connect/endpoints", json.dumps(connect or []))
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("transport/shared_memory/enabled", "false")
    return zenoh.open(conf)


def _put(session: zenoh.Session, key: str, payload: bytes) -> None:
    # Blocking, not dropped when the link is busy: the test counts what arrives.
    session.put(key, payload, congestion_control=zenoh.CongestionControl.BLOCK)


def _wait(predicate, timeout: float = 10.0) -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        assert time.monotonic() < deadline, "condition not reached in time"
        time.sleep(0.01)


def _valid_message(node: str) -> bytes:
    peer = ReplicatedGraph(detached=True, replica_id="good")
    peer.add_node(node, "thing")
    (payload,) = peer.take_outgoing()
    return payload


@contextmanager
def _state_server(name: str, payload: bytes) -> Iterator[str]:
    """A peer that looks like a replica (liveliness token, state queryable) and answers
    every query with ``payload``; yields the endpoint it listens on."""
    ep = endpoint(free_port())
    session = _session(listen=[ep])
    key = f"{name}/kg/state/evil"
    queryable = session.declare_queryable(key, lambda query: query.reply(key, payload))
    token = session.liveliness().declare_token(f"{name}/kg/alive/evil")
    try:
        yield ep
    finally:
        token.undeclare()
        queryable.undeclare()
        session.close()


@pytest.fixture
def quiet_records():
    """The records the ``kg.replicated`` logger emits during the test."""
    records: list[logging.LogRecord] = []
    handler = logging.Handler()
    handler.emit = records.append
    log = logging.getLogger("kg.replicated")
    log.addHandler(handler)
    yield records
    log.removeHandler(handler)


def test_hostile_messages_are_dropped_counted_logged_once_and_merging_goes_on(quiet_records):
    ep = endpoint(free_port())
    with ReplicatedGraph("hostile", listen=[ep], sync_interval=60.0) as replica:
        session = _session(connect=[ep])
        try:
            before = _valid_message("before")

            def heard() -> bool:  # the replica's subscription has reached the session
                _put(session, "hostile/kg/ops/good", before)
                time.sleep(0.05)
                return replica.has_node("before")

            _wait(heard)
            for _ in range(20):
                for payload in HOSTILE.values():
                    _put(session, "hostile/kg/ops/evil", payload)
            _put(session, "hostile/kg/ops/good", _valid_message("after"))
            _wait(lambda: replica.has_node("after"))
        finally:
            session.close()
        assert replica.stats["rejected"] == 60
        assert replica.failed is None
        replica.check_health()
        replica.check_replica()
    lines = [r for r in quiet_records if r.levelno >= logging.WARNING]
    assert len(lines) == 1 and not lines[0].exc_info     # one peer, one minute: one line


def test_a_malformed_query_gets_no_answer_and_one_line_without_a_traceback(quiet_records):
    ep = endpoint(free_port())
    with ReplicatedGraph("queries", listen=[ep]) as replica:
        session = _session(connect=[ep])
        try:
            _wait(lambda: session.info.peers_zid())
            selector = f"queries/kg/state/{replica.replica_id}?buckets=1,x,{'9' * 5000}"
            answers = [r for _ in range(10) for r in session.get(selector, timeout=1.0)]
            good = list(session.get(f"queries/kg/state/{replica.replica_id}?digest", timeout=2.0))
        finally:
            session.close()
        assert answers == [] and len(good) == 1 and good[0].ok is not None
    lines = [r for r in quiet_records if r.levelno >= logging.WARNING]
    assert len(lines) == 1 and not lines[0].exc_info


def test_a_merging_thread_that_dies_is_reported_not_run_on_blind():
    ep = endpoint(free_port())
    with ReplicatedGraph("dies", listen=[ep]) as a, \
            ReplicatedGraph("dies", listen=[], connect=[ep]) as b:
        _wait(lambda: a.peers() and b.peers())

        def leave(event):          # a subscriber that ends its thread (runs on b's merger)
            raise SystemExit("a callback called sys.exit")

        b.subscribe(leave, kind="node", type="fatal")
        a.add_node("fatal", "fatal")
        _wait(lambda: b.failed is not None)
        assert isinstance(b.failed, SystemExit)
        with pytest.raises(ReplicaFailed) as info:
            b.check_health()
        assert info.value.cause is b.failed
        assert info.value.replica_id == b.replica_id
        t0 = time.monotonic()
        assert b.sync(5.0) is False and time.monotonic() - t0 < 1.0
        a.check_health()          # the peer is fine


def _serve(*args: str) -> tuple[subprocess.Popen, str]:
    proc = subprocess.Popen([sys.executable, "-m", "neck_cli.main", "kg", "serve", *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            cwd=ROOT, env=ENV)
    assert proc.stdout is not None
    line = proc.stdout.readline().strip()
    assert line, proc.communicate(timeout=10)
    return proc, line


def test_a_serving_process_keeps_merging_after_hostile_messages(capsys):
    ep = endpoint(free_port())
    proc, line = _serve("--listen", ep, "--name", "evil-serve")
    try:
        assert line == ep
        session = _session(connect=[ep])
        try:
            _wait(lambda: session.info.peers_zid())
            dumped: list[dict] = []

            def merged() -> bool:
                # Hostile first, then a valid change, again until the valid one shows.
                for payload in HOSTILE.values():
                    _put(session, "evil-serve/kg/ops/evil", payload)
                _put(session, "evil-serve/kg/ops/good", _valid_message("after"))
                time.sleep(0.3)
                assert main(["kg", "dump", "--connect", ep, "--name", "evil-serve", "--json"]) == 0
                dumped.append(json.loads(capsys.readouterr().out))
                return {"id": "after", "type": "thing"} in dumped[-1]["nodes"]

            _wait(merged, timeout=20.0)
        finally:
            session.close()
        assert proc.poll() is None          # still serving
    finally:
        proc.terminate()
        proc.communicate(timeout=10)


@pytest.mark.parametrize("kind", ["nested", "huge_pose"])
def test_dump_refuses_a_malformed_state_reply_with_exit_1(kind, capsys):
    with _state_server("evil-dump", HOSTILE[kind]) as ep:
        assert main(["kg", "dump", "--connect", ep, "--name", "evil-dump", "--timeout", "2"]) == 1
    captured = capsys.readouterr()
    assert captured.out == "" and len(captured.err.strip().splitlines()) == 1


@pytest.mark.parametrize("kind", ["nested", "huge_pose"])
def test_run_joining_a_peer_with_a_malformed_state_drops_it_and_runs(kind):
    with _state_server("evil-run", HOSTILE[kind]) as ep:
        out = subprocess.run(
            [sys.executable, "-m", "neck_cli.main", "run", SCENARIO, "--port", "fake://demo",
             "--duration", "0.5", "--json", "--kg-name", "evil-run", "--kg-connect", ep],
            capture_output=True, text=True, cwd=ROOT, env=ENV, timeout=120)
    assert out.returncode == 0, out.stderr
    summary = json.loads(out.stdout)
    assert summary["error"] is None and summary["kg"]["seeded"] is True  # nothing merged


# neck run whose replica has a bug in merging a peer's message (simulated: the merge path
# raises), so that its merging thread dies during the run.
_BUGGY_MERGE = ("import sys\n"
                "from kg.replicated.graph import ReplicatedGraph\n"
                "def broken(self, m):\n"
                "    raise RuntimeError('a bug in the merge')\n"
                "ReplicatedGraph._do_merge = broken\n"
                "from neck_cli.main import main\n"
                "sys.exit(main(['run', *sys.argv[1:]]))\n")


def _stderr_until(proc: subprocess.Popen, text: str, timeout: float = 60.0) -> str:
    """Read the process's stderr line by line until a line has ``text``; what was read."""
    assert proc.stderr is not None
    sel = selectors.DefaultSelector()
    sel.register(proc.stderr, selectors.EVENT_READ)
    deadline = time.monotonic() + timeout
    seen = ""
    try:
        while text not in seen:
            assert sel.select(max(0.0, deadline - time.monotonic())), seen
            line = proc.stderr.readline()
            assert line, f"the process ended: {seen}"
            seen += line
    finally:
        sel.close()
    return seen


def test_neck_run_ends_with_exit_1_and_the_error_when_its_merging_thread_dies():
    ep = endpoint(free_port())
    proc = subprocess.Popen(
        [sys.executable, "-c", _BUGGY_MERGE, SCENARIO, "--port", "fake://demo", "--duration",
         "60", "--json", "--kg-name", "buggy", "--kg-listen", ep],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT, env=ENV)
    try:
        seen = _stderr_until(proc, " s  target ")  # the attention loop is running
        with ReplicatedGraph("buggy", listen=[], connect=[ep], join_timeout=20.0) as planner:
            _wait(lambda: planner.has_node("robot"), timeout=30.0)   # the run has seeded it
            planner.add_node("cup", "object")                        # the run cannot merge it
            out, rest = proc.communicate(timeout=30)
            err = seen + rest
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 1, err
    summary = json.loads(out)
    assert summary["error"]["type"] == "GraphLost" and summary["error"]["kind"] == "kg_replica"
    assert summary["stopped"] == "fault"
