"""Replica processes and a TCP relay to cut, shared by the replicated-graph tests and
``tools/bench_replicated.py`` (the conftest makes this directory importable).

All addresses are loopback; whoever starts a peer or a relay stops it.
"""

from __future__ import annotations

import json
import os
import selectors
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

HERE = Path(__file__).parent
ROOT = HERE.parents[2]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def endpoint(port: int) -> str:
    return f"tcp/127.0.0.1:{port}"


class Peer:
    """A replica process (``peer.py``) and its command channel."""

    def __init__(self, *args: str):
        self.args = args
        self.proc = proc = subprocess.Popen(
            [sys.executable, str(HERE / "peer.py"), *args], stdin=subprocess.PIPE,
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT,
            env={**os.environ, "PYTHONPATH": str(ROOT)})
        assert proc.stdin is not None and proc.stdout is not None and proc.stderr is not None
        self.stdin, self.stdout, self.stderr = proc.stdin, proc.stdout, proc.stderr
        hello = self._line(20.0)
        self.endpoint, self.replica = hello["endpoint"], hello["replica"]

    def _line(self, timeout: float) -> dict:
        sel = selectors.DefaultSelector()
        sel.register(self.stdout, selectors.EVENT_READ)
        if not sel.select(timeout):
            raise TimeoutError(f"peer {self.args} did not answer within {timeout} s")
        line = self.stdout.readline()
        if not line:
            raise RuntimeError(f"peer {self.args} exited: {self.proc.wait()} {self.stderr.read()}")
        return json.loads(line)

    def send(self, timeout: float = 30.0, **cmd) -> dict:
        self.stdin.write(json.dumps(cmd) + "\n")
        self.stdin.flush()
        return self._line(timeout)

    def dump(self) -> dict:
        return self.send(cmd="dump")

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.wait()
        for f in (self.stdin, self.stdout, self.stderr):
            f.close()

    def stop(self) -> int | None:
        if self.proc.poll() is None:
            try:
                self.stdin.write(json.dumps({"cmd": "quit"}) + "\n")
                self.stdin.flush()
                self.proc.wait(10)
            except (BrokenPipeError, subprocess.TimeoutExpired):
                pass
        code = self.proc.poll()
        self.kill()
        return code


def converge(peers: list[Peer], timeout: float = 15.0) -> list[dict]:
    """Dump every peer until all digests agree; return the dumps."""
    deadline = time.monotonic() + timeout
    while True:
        dumps = [p.dump() for p in peers]
        if len({d["digest"] for d in dumps}) == 1:
            return dumps
        if time.monotonic() > deadline:
            raise AssertionError(f"no convergence in {timeout} s: {[d['stats'] for d in dumps]}")
        time.sleep(0.05)


class Relay:
    """A TCP relay 127.0.0.1:port -> target that a test can cut and restore (a partition)."""

    def __init__(self, target_port: int):
        self.port = free_port()
        self.target = target_port
        self._lock = threading.Lock()
        self._conns: list[socket.socket] = []
        self._threads: list[threading.Thread] = []
        self._acceptor: threading.Thread | None = None
        self._stop = threading.Event()
        self.restore()

    def restore(self) -> None:
        server = socket.socket()
        server.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        server.bind(("127.0.0.1", self.port))
        server.listen()
        server.settimeout(0.05)
        self._stop.clear()
        self._acceptor = threading.Thread(target=self._accept, args=(server,), name="relay-accept")
        self._acceptor.start()

    def _accept(self, server: socket.socket) -> None:
        while not self._stop.is_set():
            try:
                client, _ = server.accept()
            except (TimeoutError, OSError):
                continue
            try:
                upstream = socket.create_connection(("127.0.0.1", self.target))
            except OSError:
                client.close()
                continue
            client.settimeout(None)
            with self._lock:
                self._conns += [client, upstream]
                for a, b in ((client, upstream), (upstream, client)):
                    t = threading.Thread(target=self._pump, args=(a, b), name="relay-pump")
                    t.start()
                    self._threads.append(t)
        server.close()

    @staticmethod
    def _pump(src: socket.socket, dst: socket.socket) -> None:
        try:
            while True:
                data = src.recv(65536)
                if not data:
                    break
                dst.sendall(data)
        except OSError:
            pass
        for s in (src, dst):
            try:
                s.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass

    def cut(self) -> None:
        """Refuse new connections and break the open ones."""
        if self._acceptor is None:
            return
        # Stop accepting first: the peer reconnects at once, and a connection accepted
        # while the others are being broken would survive the cut.
        self._stop.set()
        self._acceptor.join()
        self._acceptor = None
        with self._lock:
            conns, self._conns = self._conns, []
            threads, self._threads = self._threads, []
        for s in conns:
            try:
                s.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass
        for t in threads:
            t.join()
        for s in conns:
            s.close()

    def close(self) -> None:
        self.cut()


def warm_up_zenoh() -> None:
    """Open, use and close a pair of replicas once, so Zenoh's process-wide runtime exists."""
    import zenoh  # noqa: F401  (ImportError: the caller decides)

    from kg.replicated import ReplicatedGraph

    ep = endpoint(free_port())
    a = ReplicatedGraph("warm-up", listen=[ep], sync_interval=0.05)
    b = ReplicatedGraph("warm-up", connect=[ep], sync_interval=0.05)
    try:
        a.add_node("x", "y")
        deadline = time.monotonic() + 2
        while not b.has_node("x") and time.monotonic() < deadline:
            time.sleep(0.005)
        b.sync(2.0)
    finally:
        b.close()
        a.close()
