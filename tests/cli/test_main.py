"""The entry point itself (neck_cli.main): what every command shares - a stdout its reader
closed, and how usage errors are reported."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from neck_cli.main import main

ROOT = Path(__file__).resolve().parents[2]
ENV = dict(os.environ, PYTHONPATH=str(ROOT))


def test_a_reader_that_closes_stdout_early_ends_the_command_quietly_with_141():
    # `neck monitor --port fake://demo | head -1`
    proc = subprocess.Popen([sys.executable, "-m", "neck_cli.main", "monitor", "--port",
                             "fake://demo"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            cwd=ROOT, env=ENV)
    try:
        first = proc.stdout.readline()
        proc.stdout.close()                  # head -1 has what it wanted and exits
        _, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        proc.stderr.close()
    assert b"pan" in first
    assert proc.returncode == 141
    assert err == b"", err.decode(errors="replace")   # no traceback, no "Exception ignored"


def test_a_broken_pipe_that_is_not_stdouts_is_an_error_not_a_quiet_141(capsys, monkeypatch):
    import errno

    from neck_cli import driver_cmds

    def write_to_a_closed_fifo(args):
        print("before")
        raise BrokenPipeError(errno.EPIPE, "Broken pipe", "/tmp/out.fifo")

    monkeypatch.setattr(driver_cmds, "cmd_config", write_to_a_closed_fifo)
    assert main(["config", "--default"]) == 1
    out, err = capsys.readouterr()
    assert out == "before\n" and "Broken pipe" in err and "/tmp/out.fifo" in err


def test_a_real_broken_pipe_elsewhere_with_stdout_a_healthy_pipe_is_exit_1():
    # The command writes to a pipe whose reader is gone (a FIFO output file, a socket);
    # its own stdout is a pipe that is still read.
    script = """
import os, sys
from neck_cli import driver_cmds
from neck_cli.main import main
def cmd(args):
    print("before")
    r, w = os.pipe()
    os.close(r)
    try:
        os.write(w, b"x")
    finally:
        os.close(w)
driver_cmds.cmd_config = cmd
sys.exit(main(["config", "--default"]))
"""
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, cwd=ROOT,
                          env=ENV, timeout=60)
    assert proc.returncode == 1, proc.stderr.decode(errors="replace")
    assert proc.stdout == b"before\n" and b"Broken pipe" in proc.stderr
    assert b"Traceback" not in proc.stderr


# -- usage errors ---------------------------------------------------------------------------------

def usage_error(capsys, argv) -> str:
    with pytest.raises(SystemExit) as info:
        main(argv)
    assert info.value.code == 2
    return capsys.readouterr().err


@pytest.mark.parametrize("argv, usage", [
    (["look", "--port", "fake://demo", "--pan", "0", "--tilt", "0", "--bogus"], "neck look"),
    (["simulate", "exp1", "--bogus"], "neck simulate"),
    (["calibrate", "range", "--port", "fake://demo", "--config", "h.toml", "--bogus"],
     "neck calibrate range"),
    (["kg", "dump", "--connect", "tcp/127.0.0.1:7447", "--bogus"], "neck kg dump"),
    (["demo", "--bogus"], "neck demo"),
])
def test_an_unknown_flag_is_reported_by_the_subcommands_parser(capsys, argv, usage):
    err = usage_error(capsys, argv)
    assert err.startswith(f"usage: {usage} ")
    assert f"{usage}: error: unrecognized arguments: --bogus" in err
    assert "COMMAND" not in err                  # not the top-level usage


def test_an_unknown_flag_without_a_command_is_the_top_levels(capsys):
    err = usage_error(capsys, ["--bogus"])
    assert err.startswith("usage: neck ") and "neck: error: unrecognized arguments" in err


@pytest.mark.parametrize("argv, needles", [
    (["calibrate", "--port", "fake://demo"],
     ["no step", "setup, zero, direction, range, timing, verify", "--auto --output FILE"]),
    (["calibrate", "--port", "fake://demo", "--auto"], ["--auto needs --output FILE"]),
    (["calibrate", "--port", "fake://demo", "--output", "h.toml"], ["--output FILE needs --auto"]),
    (["kg"], ["no subcommand", "serve or dump"]),
])
def test_a_missing_step_or_subcommand_is_one_line_naming_the_choices(capsys, argv, needles):
    assert main(argv) == 2
    out, err = capsys.readouterr()
    assert out == "" and len(err.strip().splitlines()) == 1, err
    assert err.startswith(f"neck {argv[0]}: error: ")
    for needle in needles:
        assert needle in err


@pytest.mark.parametrize("argv", [["simulate", ""], ["run", " ", "--port", "fake://demo"],
                                  ["kg", "serve", ""]])
def test_an_empty_scenario_is_a_usage_error_of_the_argument(argv):
    # not the current directory ("" is "."), read and refused as a scenario file
    with pytest.raises(SystemExit) as e:
        main(argv)
    assert e.value.code == 2
