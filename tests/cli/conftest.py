"""Fixtures for the CLI tests: ``neck emulate --control`` in a subprocess, driven by lines,
and the scenes the ``neck run`` tests run.

``controlled_emulator(*flags)`` starts ``neck emulate --control *flags`` and returns a
:class:`ControlledEmulator` once the device path has arrived; the fixture terminates every
emulator it started and closes its pipes (the suite's leak check counts descriptors).
"""

from __future__ import annotations

import io
import json
import os
import select
import subprocess
import sys
import time
from contextlib import redirect_stdout
from pathlib import Path
from typing import IO

import pytest

from neck_cli.main import main

ROOT = Path(__file__).resolve().parents[2]
ENV = dict(os.environ, PYTHONPATH=str(ROOT))


class ControlledEmulator:
    """The process, its device ``path``, and ``send`` for commands on its stdin."""

    def __init__(self, *flags: str, control: bool = True):
        argv = [sys.executable, "-m", "neck_cli.main", "emulate", *flags]
        if control:
            argv.append("--control")
        # Unbuffered bytes: select() on the pipe then tells the truth about what is unread.
        self.proc = subprocess.Popen(argv, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     stderr=subprocess.DEVNULL, cwd=ROOT, env=ENV, bufsize=0)
        self._buf = b""
        self.path: str | None = None

    @staticmethod
    def _pipe(pipe: IO[bytes] | None) -> IO[bytes]:
        assert pipe is not None, "the emulator was started with PIPE"
        return pipe

    def start(self, timeout: float = 30.0) -> ControlledEmulator:
        self.path = self.readline(timeout)
        assert self.path.startswith("/dev/"), self.path
        return self

    def readline(self, timeout: float = 15.0) -> str:
        """The next stdout line; AssertionError if none comes in ``timeout`` seconds."""
        fd = self._pipe(self.proc.stdout).fileno()
        deadline = time.monotonic() + timeout
        while b"\n" not in self._buf:
            left = deadline - time.monotonic()
            assert left > 0, f"no line from neck emulate in {timeout} s; so far {self._buf!r}"
            if select.select([fd], [], [], left)[0]:
                chunk = os.read(fd, 4096)
                assert chunk, f"neck emulate closed stdout; so far {self._buf!r}"
                self._buf += chunk
        line, _, self._buf = self._buf.partition(b"\n")
        return line.decode()

    def write(self, text: str) -> None:
        self._pipe(self.proc.stdin).write(text.encode())

    def send(self, *commands: str, timeout: float = 15.0) -> list[str]:
        """Send the lines at once; the replies, in order (one per command: blank lines
        and ``#`` comments get none)."""
        self.write("".join(f"{c}\n" for c in commands))
        answered = [c for c in commands if c.strip() and not c.strip().startswith("#")]
        return [self.readline(timeout) for _ in answered]

    def close_stdin(self) -> None:
        self._pipe(self.proc.stdin).close()

    def rest_of_stdout(self, timeout: float = 10.0) -> str:
        """Everything stdout still carries, once the process has ended."""
        self.proc.wait(timeout)
        return (self._buf + self._pipe(self.proc.stdout).read()).decode()

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
        try:
            self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(timeout=10)
        for pipe in (self.proc.stdin, self.proc.stdout):
            try:
                self._pipe(pipe).close()
            except OSError:
                pass  # stdin to a process that is gone: nothing left to flush


@pytest.fixture
def controlled_emulator():
    started: list[ControlledEmulator] = []

    def start(*flags: str, control: bool = True) -> ControlledEmulator:
        emu = ControlledEmulator(*flags, control=control)
        started.append(emu)
        return emu.start()

    yield start
    for emu in started:
        emu.close()


@pytest.fixture
def static_scenario(tmp_path):
    path = tmp_path / "static.toml"
    path.write_text(STATIC)
    return str(path)


@pytest.fixture
def scenario(tmp_path):
    path = tmp_path / "scene.toml"
    path.write_text(SCENARIO)
    return str(path)


# -- the scenes of the `neck run` tests, and what `neck simulate` prints for one ----------

SCENARIO = """
schema = 1
duration = 60.0
robot = "robot"
nodes = [{ id = "robot", type = "robot" }, { id = "t1", type = "table" }]
edges = [
  { source = "robot", target = "t1", xyz = [2.0, 0.0, 0.0] },
  { source = "robot", target = "t1", content = "want_see" },
]
[[events]]
at = 0.5
action = "add_node"
id = "cup"
type = "object"
[[events]]
at = 0.5
action = "add_edge"
source = "robot"
target = "cup"
xyz = [1.0, 0.5, 0.0]
[[events]]
at = 0.5
action = "add_edge"
source = "robot"
target = "cup"
content = "want_see"
"""

# The same scene with the cup in place from the start and only its want_see edge arriving:
# no frame moves, so it has a lower bound (SCENARIO's cup transform arriving at 0.5 s
# counts as a move: no bound).
STATIC = """
schema = 1
duration = 60.0
robot = "robot"
nodes = [{ id = "robot", type = "robot" }, { id = "t1", type = "table" },
         { id = "cup", type = "object" }]
edges = [
  { source = "robot", target = "t1", xyz = [2.0, 0.0, 0.0] },
  { source = "robot", target = "t1", content = "want_see" },
  { source = "robot", target = "cup", xyz = [1.0, 0.5, 0.0] },
]
[[events]]
at = 0.5
action = "add_edge"
source = "robot"
target = "cup"
content = "want_see"
"""


def _simulate_json(scenario: str, *argv: str) -> dict:
    """What `neck simulate SCENARIO --json` prints (the command, not ``simulate()``: the
    command adds its reporters' keys, e.g. the lower bound, which ``simulate()`` alone
    does not - comparing with the bare function is how `neck run` lost them unseen)."""
    out = io.StringIO()
    with redirect_stdout(out):
        assert main(["simulate", scenario, *argv, "--json"]) == 0
    return json.loads(out.getvalue())


def _simulate_keys() -> set[str]:
    return set(_simulate_json(str(ROOT / "attention" / "trials" / "scenarios" / "exp1.toml"),
                              "--duration", "1"))


@pytest.fixture
def simulate_json():
    return _simulate_json


@pytest.fixture
def simulate_keys():
    return _simulate_keys
