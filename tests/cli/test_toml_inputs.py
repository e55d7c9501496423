"""Every command that reads TOML refuses an endless, huge or deeply nested file: exit 2,
no traceback, the file named, memory bounded.

``/dev/zero`` as a head file, scenario or graph file used to be read until memory ran out;
TOML nested a few thousand deep ended in a RecursionError traceback and exit 1. Each
command runs in a subprocess whose address space is limited, so a reader that regresses
fails the test instead of the machine.
"""

from __future__ import annotations

import os
import resource
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
ENV = dict(os.environ, PYTHONPATH=str(ROOT), OPENBLAS_NUM_THREADS="1")
MEMORY = 3 * 1024**3          # bytes of address space each command may have
NESTED_HEAD = "[bus]\nport = " + "[" * 5000 + "]" * 5000 + "\n"
NESTED_GRAPH = "schema = 1\nnodes = " + "[" * 5000 + "]" * 5000 + "\n"


def _limited() -> None:
    resource.setrlimit(resource.RLIMIT_AS, (MEMORY, MEMORY))


def neck(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "neck_cli.main", *args], capture_output=True,
                          text=True, cwd=ROOT, env=ENV, timeout=60, preexec_fn=_limited)


COMMANDS = {  # each reads FILE as TOML
    "simulate": lambda f: ("simulate", f),
    "config --check": lambda f: ("config", "--check", f),
    "kg serve": lambda f: ("kg", "serve", f, "--listen", "tcp/127.0.0.1:0"),
    "calibrate verify --config": lambda f: ("calibrate", "verify", "--port", "fake://demo",
                                            "--config", f),
    "run --config": lambda f: ("run", "exp1", "--port", "fake://demo", "--config", f),
    "run": lambda f: ("run", f, "--port", "fake://demo"),
}


@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_dev_zero_is_refused_with_exit_2(command):
    out = neck(*COMMANDS[command]("/dev/zero"))
    assert out.returncode == 2, out.stderr[-2000:]
    assert "Traceback" not in out.stderr and "/dev/zero" in out.stderr


@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_deeply_nested_toml_is_refused_with_exit_2(command, tmp_path):
    path = tmp_path / "deep.toml"
    path.write_text(NESTED_GRAPH if command in ("simulate", "kg serve", "run") else NESTED_HEAD)
    out = neck(*COMMANDS[command](str(path)))
    assert out.returncode == 2, out.stderr[-2000:]
    assert "Traceback" not in out.stderr and str(path) in out.stderr
    assert len([line for line in out.stderr.splitlines() if str(path) in line]) == 1
