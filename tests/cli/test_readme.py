"""Every shell command and code block of README.md runs as written, on the emulator.

The README is cut into its fenced blocks; each is handled by ``BLOCKS`` below, found by its
first line, and a block the table does not know fails the test (a new README block needs
a plan here). In the shell blocks every command line is run, in order, with ``neck`` as
this checkout's ``python -m neck_cli.main``, in a scratch directory, and these words
replaced (``SUBSTITUTE``): the hardware port ``/dev/ttyUSB0`` and the example pty
``/dev/pts/5`` by a `neck emulate` of the test's, Zenoh's port 7447 by a free one, the LAN
address 192.168.1.20 by loopback. A command that needs a person or the machine's
administrator is listed in ``SKIP`` with the reason. Commands that serve until stopped are
stopped as a user would (SIGINT) once they are up, and must exit 130.
"""

from __future__ import annotations

import os
import re
import shlex
import signal
import socket
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
ENV = dict(os.environ, PYTHONPATH=str(ROOT))
README = (ROOT / "README.md").read_text()

# Command lines not run, by their start, and why.
SKIP = {
    "python3 -m venv": "creates a virtualenv and installs the package: the test runs in the "
                       "installed checkout",
    "sudo usermod": "changes the machine's groups (needs root and a new login)",
    "neck find-port --replug": "needs a person to unplug and replug a USB adapter "
                               "(tests/cli/test_port_cmds.py runs it on a scripted list)",
    "sudo neck udev --install": "writes /etc/udev/rules.d as root (tests/cli/test_port_cmds.py "
                                "installs into a scratch file)",
    "neck run SCENARIO --port URL": "a synopsis, not a command (test_readme_synopses checks "
                                    "the options)",
}
# Commands that serve until stopped: started, and stopped with SIGINT once this text is
# on their stderr (exit 130), or (background ones, ending in &) at the end of the block.
SERVES = ("neck emulate", "neck kg serve")   # serve until a signal: run in the background
UNTIL_UP = {"neck run exp1 --port fake://demo --kg-name": "graph neck at",
            "neck run exp1 --port /dev/ttyUSB0 --kg-name": "graph neck at"}


@dataclass
class Block:
    lang: str
    text: str
    line: int

    @property
    def first(self) -> str:
        return self.text.strip().splitlines()[0]


def blocks() -> list[Block]:
    return [Block(m.group(1), m.group(2), README[:m.start()].count("\n") + 1)
            for m in re.finditer(r"```(\w*)\n(.*?)```", README, re.S)]


def commands(text: str) -> list[str]:
    """The command lines of a shell block: continuations joined, comments dropped."""
    out = []
    for line in text.replace("\\\n", " ").splitlines():
        words = shlex.split(line, comments=True)
        if words:
            out.append(" ".join(shlex.quote(w) if w != "&" else w for w in words))
    return out


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Shell:
    """Runs README commands in ``cwd`` with the substitutions; keeps background ones."""

    def __init__(self, cwd: Path, pty: str | None = None):
        self.cwd = cwd
        self.subs = {"7447": str(free_port()), "192.168.1.20": "127.0.0.1"}
        if pty:
            self.subs.update({"/dev/ttyUSB0": pty, "/dev/pts/5": pty})
        self.background: list[subprocess.Popen] = []

    def argv(self, command: str) -> list[str]:
        for old, new in self.subs.items():
            command = command.replace(old, new)
        words = shlex.split(command)
        assert words[0] == "neck", f"not a neck command: {command}"
        return [sys.executable, "-m", "neck_cli.main", *words[1:]]

    def start(self, command: str) -> subprocess.Popen:
        return subprocess.Popen(self.argv(command), cwd=self.cwd, env=ENV, text=True,
                                stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE)

    def run(self, command: str) -> None:
        if any(command.startswith(s) for s in SKIP):
            return
        if command.endswith("&") or command.startswith(SERVES):
            proc = self.start(command.rstrip("&").strip())
            assert proc.stdout is not None
            first = proc.stdout.readline().strip()      # up: its pty path or endpoint
            assert first, f"{command}: printed nothing"
            if first.startswith("/dev/"):
                self.subs["/dev/pts/5"] = first         # the README's example path
            self.background.append(proc)
            return
        up = next((text for start, text in UNTIL_UP.items() if command.startswith(start)), None)
        if up is not None:
            proc = self.start(command)
            assert proc.stderr is not None
            seen = ""
            deadline = time.monotonic() + 60
            while up not in seen:
                assert time.monotonic() < deadline and proc.poll() is None, (command, seen)
                seen += proc.stderr.readline()
            time.sleep(1.0)
            proc.send_signal(signal.SIGINT)
            out, err = proc.communicate(timeout=60)
            assert proc.returncode == 130, (command, seen + err)
            return
        done = subprocess.run(self.argv(command), cwd=self.cwd, env=ENV, text=True,
                              stdin=subprocess.DEVNULL, capture_output=True, timeout=300)
        assert done.returncode == 0, (command, done.stdout[-2000:], done.stderr[-2000:])

    def python(self, code: str) -> str:
        for old, new in self.subs.items():
            code = code.replace(old, new)
        proc = subprocess.run([sys.executable, "-c", code], cwd=self.cwd, env=ENV, text=True,
                              capture_output=True, timeout=120)
        assert proc.returncode == 0, proc.stderr
        return proc.stdout

    def close(self) -> None:
        for proc in self.background:
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
            try:
                proc.communicate(timeout=20)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.communicate()


@pytest.fixture
def shell(tmp_path, controlled_emulator):
    made: list[Shell] = []

    def make(*, emulator: bool = True) -> Shell:
        pty = controlled_emulator(control=False).path if emulator else None
        sh = Shell(tmp_path, pty)
        made.append(sh)
        return sh

    yield make
    for sh in made:
        sh.close()


def section(heading: str) -> list[Block]:
    start = README.index(heading)
    end = README.find("\n## ", start + 1)
    return [b for b in blocks() if start < README.index(b.text) < (end if end > 0 else 10**9)]


# -- the blocks, by their first line -----------------------------------------------------------

def run_shell_block(shell, block: Block) -> None:
    sh = shell()
    for command in commands(block.text):
        sh.run(command)


def run_zenoh_section(shell, block: Block) -> None:
    """The shared-graph section as a whole: serve, run and dump (the first shell block),
    the planner (its python block, while the replica serves), the security example (python)
    and the robot's command that uses its file (the last shell block)."""
    pytest.importorskip("zenoh")
    sh = shell()
    found = section("## A graph shared across processes (Zenoh)")
    serve, run, dump = commands(found[0].text)
    sh.run(serve)
    sh.run(run)
    sh.run(dump)
    sh.python(found[1].text)                          # the planner writes and leaves
    sh.close()                                        # the robot below listens on that port
    sh.background = []
    sh.python(found[2].text)                          # robot.json5 and credentials.txt
    assert (sh.cwd / "credentials.txt").exists() and (sh.cwd / "robot.json5").exists()
    for command in commands(found[3].text):
        sh.run(command)


def part_of_the_zenoh_section(shell, block: Block) -> None:
    """Run with the section's first block (it needs the replica that block serves)."""


def run_python(shell, block: Block) -> None:
    shell(emulator=False).python(block.text)


def run_embedding_example(shell, block: Block) -> None:
    out = shell(emulator=False).python(block.text)
    lines = out.strip().splitlines()
    # What the README shows it prints: the status lines, then the summary line.
    assert re.fullmatch(r"\d+ attend events, max unattended [\d.]+ s, 0 retries", lines[-1])
    assert all(re.match(r" *[\d.]+ s  looking at ", ln) for ln in lines[:-1])
    shown = [b for b in blocks() if b.lang == "text" and "attend events" in b.text]
    assert shown, "the README shows no output of the embedding example"


def run_hooks_example(shell, block: Block) -> None:
    """The listener example prints what the README shows after it (a simulated clock:
    the same every time)."""
    out = shell(emulator=False).python(block.text)
    shown = [b for b in blocks() if b.lang == "text" and b.first.startswith("0.00 s  added")]
    assert len(shown) == 1 and out.strip() == shown[0].text.strip()


def run_recording_section(shell, block: Block) -> None:
    """The recording section: every command of its shell block in order (monitor, --view and
    neck view run until Ctrl-C, once up; a served view's page is fetched first), then its
    Python block on the file the commands recorded."""
    import importlib.util

    # Looked up, not imported: importing rerun here would open its runtime in this process.
    missing = [m for m in ("rosbags", "mcap", "rerun") if importlib.util.find_spec(m) is None]
    if missing:
        pytest.skip(f"needs the record and viz extras ({', '.join(missing)} missing)")
    sh = shell(emulator=False)
    cmds = commands(block.text)
    assert len(cmds) >= 8
    headless = {k: v for k, v in ENV.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    for command in cmds:
        argv = sh.argv(command)
        if argv[3] == "monitor":
            code = _until_interrupted(argv, sh.cwd, headless, b"pan", "stdout")
        elif "--view" in argv or argv[3] == "view":
            code = _until_interrupted(argv, sh.cwd, headless, b"serving the view at", "stderr")
        else:
            done = subprocess.run(argv, cwd=sh.cwd, env=headless, capture_output=True,
                                  text=True, stdin=subprocess.DEVNULL, timeout=600)
            assert done.returncode == 0, (command, done.stderr[-2000:])
            continue
        assert code == 130, command
    assert (sh.cwd / "run.mcap").is_file() and (sh.cwd / "monitor.mcap").is_file()
    assert sorted(p.name for p in (sh.cwd / "bag").iterdir()) == ["bag.mcap", "metadata.yaml"]
    assert {"scene_exp1.png", "scene_exp2_two_tables.png"} <= {
        p.name for p in (sh.cwd / "figs").iterdir()}
    (python,) = [b for b in section("## Recording, replay and the live view")
                 if b.lang == "python"]
    topic, stamp, names, _ = sh.python(python.text).split(" ", 3)
    assert topic == "/joint_states" and int(stamp) >= 0 and "pan" in names


def _until_interrupted(argv: list[str], cwd: Path, env: dict[str, str], ready: bytes,
                       stream: str) -> int:
    """Run ``argv`` until ``ready`` shows on ``stream``; GET a served view; then Ctrl-C."""
    import select
    import urllib.request

    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, cwd=cwd,
                            env=env, stdin=subprocess.DEVNULL)
    try:
        pipe = proc.stdout if stream == "stdout" else proc.stderr
        assert pipe is not None
        seen, deadline = b"", time.monotonic() + 180
        while ready not in seen:
            assert time.monotonic() < deadline, seen
            if select.select([pipe], [], [], 1.0)[0]:
                chunk = os.read(pipe.fileno(), 4096)
                assert chunk, (proc.wait(), seen)
                seen += chunk
        url = re.search(rb"(http://127\.0\.0\.1:\d+/\S*)", seen)
        if url:
            with urllib.request.urlopen(url.group(1).decode(), timeout=30) as page:
                assert b"<html" in page.read().lower()
        proc.send_signal(signal.SIGINT)
        proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        for p in (proc.stdout, proc.stderr):
            if p is not None:
                p.close()
    return proc.returncode


def run_ros2_section(shell, block: Block) -> None:
    """The ROS 2 section: its commands with a plain Zenoh router standing in for the ROS
    machine's (at the substituted address), then its embedding example on that router."""
    pytest.importorskip("rosbags")
    pytest.importorskip("zenoh")
    import json

    sh = shell(emulator=False)
    router = subprocess.Popen(
        [sys.executable, str(ROOT / "tests/neck_ros2/ros_side.py"), "router", sh.subs["7447"]],
        cwd=ROOT, env=ENV, text=True, stdin=subprocess.PIPE, stdout=subprocess.PIPE)
    try:
        assert router.stdout is not None
        assert "ready" in json.loads(router.stdout.readline())
        for command in commands(block.text):
            sh.run(command)
        (python,) = [b for b in section("## ROS 2: the head on a ROS 2 graph")
                     if b.lang == "python"]
        sent, _ = sh.python(python.text).split(" ", 1)
        assert int(sent) > 10      # the router was reached: 3 s of state reads went out
        sh.close()
    finally:
        router.communicate(timeout=20)     # its stdin closed: it leaves


def part_of_the_ros2_section(shell, block: Block) -> None:
    """Run with the section's shell block (it needs the router that block starts)."""


def part_of_the_recording_section(shell, block: Block) -> None:
    """Run with the section's shell block (it reads the file that block records)."""


def not_code(shell, block: Block) -> None:
    """A directory listing or an example's output: nothing to run."""


BLOCKS = {
    "python3 -m venv .venv && . .venv/bin/activate && pip install -e . && neck demo":
        run_shell_block,          # all skipped: installing (neck demo runs in test_demo.py)
    "python3 -m venv .venv && . .venv/bin/activate && pip install -e '.[test,zenoh]' && "
    "python -m pytest": run_shell_block,
    "sudo usermod": run_shell_block,
    "neck reg read": run_shell_block,
    "from neck_driver.clock import SimClock": run_python,
    "neck emulate --servo": run_shell_block,
    "neck_driver/  protocol.py": not_code,
    '"""Look at a cup, then at a person walking by': run_embedding_example,
    "0.0 s  looking at -": not_code,
    '"""Follow the server through its listener hooks': run_hooks_example,
    "0.00 s  added person.alice.0": not_code,
    "neck run SCENARIO --port URL": run_shell_block,
    "neck emulate &": run_shell_block,
    "neck kg serve --listen": run_zenoh_section,
    "neck run exp1 --port fake://demo --duration 5 --ros2": run_ros2_section,
    "import time\n\nfrom attention import AttentionSystem": part_of_the_ros2_section,
    "import time": part_of_the_zenoh_section,
    "import json": part_of_the_zenoh_section,
    "neck run exp1 --port /dev/ttyUSB0 --kg-name neck": part_of_the_zenoh_section,
    "neck simulate exp2_two_tables --duration 10 --record run.mcap": run_recording_section,
    "from mcap.reader import make_reader": part_of_the_recording_section,
}


def plan(block: Block):
    for start, how in BLOCKS.items():
        if block.text.lstrip().startswith(start) or block.first.startswith(start):
            return how
    raise AssertionError(f"README.md line {block.line}: a block this test does not know "
                         f"({block.first!r}); add it to BLOCKS")


def test_every_readme_block_has_a_plan():
    for block in blocks():
        plan(block)
    for block in blocks():
        if block.lang == "sh":
            for command in commands(block.text):
                if not any(command.startswith(s) for s in SKIP):
                    assert command.startswith("neck "), f"line {block.line}: {command}"


@pytest.mark.parametrize("block", blocks(), ids=lambda b: f"line{b.line}")
def test_the_readme_block_runs_as_written(block, shell):
    if block.first.startswith("python3 -m venv"):
        # Installing: the commands after it are the ones the checkout already has.
        assert all(c.startswith("python3 -m venv") for c in commands(block.text))
    plan(block)(shell, block)
