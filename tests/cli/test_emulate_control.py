"""``neck emulate --control``: fault injection by commands on stdin, out of process.

The language itself (every command, every bad input) is tested on a FakeBus in
tests/neck_driver/fake/test_fake_control.py; here the contract of the command line: the
path stays alone on the first line, one reply line per command, commands reach the wire,
bad commands and EOF do not stop it, signals do, and without ``--control`` stdin is unread.
"""

from __future__ import annotations

import json
import math
import re
import signal
import time

import pytest

from neck_cli.main import build_parser, main
from neck_driver.fake.control import USAGE


def monitor(path, capsys):
    assert main(["monitor", "--port", path, "--once", "--json"]) == 0
    return json.loads(capsys.readouterr().out)


def test_replies_come_one_line_per_command_after_the_path(controlled_emulator):
    emu = controlled_emulator("--servo", "1=xl430-w250", "--servo", "7=xm430-w350")
    assert emu.path.startswith("/dev/")
    replies = emu.send("drop 0.5", "# a comment", "", "bogus", "vanish 7 30", "status")
    assert replies[:3] == ["ok drop 0.5", "error unknown command 'bogus'; commands: "
                           "alert, drop, corrupt, garbage, truncate, vanish, return, hand, "
                           "status, sleep", "ok vanish 7 30"]
    assert replies[3].startswith("ok status ")
    s = json.loads(replies[3][len("ok status "):])
    assert [(v["id"], v["model"], v["vanished"]) for v in s["servos"]] == [
        (1, "xl430-w250", False), (7, "xm430-w350", True)]
    assert s["faults"]["drop"] == 0.5


def test_commands_reach_the_wire(controlled_emulator, capsys):
    emu = controlled_emulator()
    assert emu.send("hand 1 0.5", "alert 2 overheating") == [
        "ok hand 1 0.5", "ok alert 2 overheating"]
    st = monitor(emu.path, capsys)
    ticks = {st["pan"]["ticks"], st["tilt"]["ticks"]}
    assert round(2048 + 0.5 * 4096 / (2 * math.pi)) in ticks or \
        round(2048 - 0.5 * 4096 / (2 * math.pi)) in ticks
    assert {st["pan"]["hardware_error"], st["tilt"]["hardware_error"]} == {0, 4}
    assert emu.send("vanish 1", "vanish 2") == ["ok vanish 1", "ok vanish 2"]
    assert main(["monitor", "--port", emu.path, "--once", "--json"]) == 1
    capsys.readouterr()
    assert emu.send("return 1", "return 2") == ["ok return 1", "ok return 2"]
    monitor(emu.path, capsys)


def test_bad_commands_and_eof_do_not_stop_it_a_signal_does(controlled_emulator, capsys):
    emu = controlled_emulator()
    replies = emu.send("drop 7", "hand 1", "alert 1 melting", "vanish x", "hand 9 0.1")
    assert all(r.startswith("error ") for r in replies), replies
    emu.write("status")                           # a last line without a newline, then EOF
    emu.close_stdin()
    assert emu.readline().startswith("ok status {")
    time.sleep(0.5)
    assert emu.proc.poll() is None
    monitor(emu.path, capsys)                     # still serving
    emu.proc.send_signal(signal.SIGTERM)
    assert emu.proc.wait(10) == 0
    assert emu.rest_of_stdout() == ""


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=lambda s: s.name)
def test_a_signal_stops_it_while_it_waits_for_commands(controlled_emulator, sig):
    emu = controlled_emulator()
    emu.write("sleep 60\n")                       # a long sleep is cut short too
    time.sleep(0.3)
    t0 = time.monotonic()
    emu.proc.send_signal(sig)
    assert emu.proc.wait(10) == 0
    assert time.monotonic() - t0 < 5.0
    # One line for the command, and it does not claim the full wait.
    assert re.fullmatch(r"error sleep interrupted after \d+\.\d s\n", emu.rest_of_stdout())


def test_without_control_stdin_is_not_read(controlled_emulator, capsys):
    emu = controlled_emulator(control=False)
    emu.write("alert 1 overload\nalert 2 overload\nstatus\n")
    emu.close_stdin()
    time.sleep(0.5)
    st = monitor(emu.path, capsys)
    assert st["pan"]["hardware_error"] == st["tilt"]["hardware_error"] == 0
    emu.proc.send_signal(signal.SIGTERM)
    assert emu.proc.wait(10) == 0
    assert emu.rest_of_stdout() == ""


# Written out here, not taken from the grammar: a command the epilog loses must fail.
COMMANDS = ("alert ID NAME", "drop P", "corrupt P", "garbage P", "truncate P",
            "vanish ID [SECONDS]", "return ID", "hand ID RAD", "status", "sleep SECONDS")


def test_the_help_epilog_lists_every_command():
    sub = next(a for a in build_parser()._actions if a.dest == "command")
    text = sub.choices["emulate"].format_help()
    # The epilog section alone: the options above it name --drop P and --corrupt P too.
    heading = "\n--control: fault-injection commands on stdin"
    assert text.count(heading) == 1 and text.index("options:") < text.index(heading)
    epilog = text[text.index(heading):]
    assert "--drop P" not in epilog and "  --control " not in epilog
    rows = {}
    for line in epilog.splitlines():
        usage, sep, description = line.strip().partition("  ")
        if sep and line.startswith("  ") and not line.startswith("   "):
            rows[usage] = description.strip()
    assert set(USAGE) == set(COMMANDS)
    for usage in COMMANDS:
        assert rows.get(usage), (usage, epilog)            # its row, with a description
    for name in ("input-voltage", "overheating", "motor-encoder", "electrical-shock",
                 "overload"):
        assert name in epilog
    assert "sleep interrupted" in " ".join(epilog.split())


def test_a_huge_line_is_answered_with_one_short_error_and_changes_nothing(controlled_emulator):
    emu = controlled_emulator()
    # 5 MB of one unknown word, then a word of 5 MB after a known command
    replies = emu.send("x" * 5_000_000, "drop " + "7" * 100, "status", timeout=60)
    assert [r.split()[0] for r in replies] == ["error", "error", "ok"]
    assert len(replies[0]) < 200 and len(replies[1]) < 300
    s = json.loads(replies[2][len("ok status "):])
    assert s["faults"]["drop"] == 0.0
