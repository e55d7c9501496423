"""`neck --help` and `--version`, `neck find-port` (the system's list of serial ports is
replaced: a USB adapter has no emulated form) and `neck udev`."""

from __future__ import annotations

import builtins
import json
import re

import pytest

import neck_driver.port as port
from neck_cli.main import HELP_ORDER, build_parser, main
from neck_driver.port import SerialAdapter


def test_help_lists_the_commands_in_the_order_a_user_meets_them_one_line_each(capsys):
    with pytest.raises(SystemExit) as e:
        main(["--help"])
    assert e.value.code == 0
    out = capsys.readouterr().out
    listed = re.findall(r"^    ([a-z][a-z-]*) +\S", out, re.M)
    commands = [a for a in build_parser()._subparsers._group_actions[0].choices]
    assert sorted(listed) == sorted(commands)           # every command, each on one line
    assert listed[:10] == ["demo", "simulate", "emulate", "scan", "calibrate", "doctor",
                           "look", "monitor", "run", "kg"]
    assert listed == [c for c in HELP_ORDER if c in listed]


def test_version(capsys):
    with pytest.raises(SystemExit) as e:
        main(["--version"])
    assert e.value.code == 0
    assert re.fullmatch(r"neck \d+\.\d+\.\d+\S*\n", capsys.readouterr().out)


U2D2 = SerialAdapter("/dev/ttyUSB0", ("/dev/serial/by-id/usb-FTDI_USB__-__Serial_Converter_"
                                      "FT6Z5XYZ-if00-port0",), "USB <-> Serial Converter",
                     0x0403, 0x6014, "FT6Z5XYZ")
OTHER = SerialAdapter("/dev/ttyACM0", (), "Arduino Uno", 0x2341, 0x0043, "123")


def test_find_port_lists_the_adapters_with_their_by_id_names(monkeypatch, capsys):
    monkeypatch.setattr(port, "list_adapters", lambda: [OTHER, U2D2])
    assert main(["find-port", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert [r["device"] for r in rows] == ["/dev/ttyACM0", "/dev/ttyUSB0"]
    assert rows[1]["by_id"] == list(U2D2.by_id) and (rows[1]["vid"], rows[1]["pid"]) == (
        "0403", "6014")


def test_find_port_replug_names_the_adapter_that_went_and_came_back(monkeypatch, capsys):
    back = SerialAdapter("/dev/ttyUSB1", U2D2.by_id, U2D2.description, U2D2.vid, U2D2.pid,
                         U2D2.serial_number)   # it may come back under another number
    seen = iter([[OTHER, U2D2], [OTHER], [OTHER, back]])
    monkeypatch.setattr(port, "list_adapters", lambda: next(seen))
    monkeypatch.setattr(builtins, "input", lambda prompt="": "")
    assert main(["find-port", "--replug", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["device"] == "/dev/ttyUSB1"


def test_find_port_replug_without_an_answer_finds_nothing(monkeypatch):
    monkeypatch.setattr(port, "list_adapters", lambda: [U2D2])

    def eof(prompt=""):
        raise EOFError

    monkeypatch.setattr(builtins, "input", eof)
    assert main(["find-port", "--replug"]) == 1


def test_udev_prints_a_rule_with_name_group_and_latency(capsys):
    assert main(["udev", "--name", "head0", "--serial", "FT6Z5XYZ"]) == 0
    rules = [ln for ln in capsys.readouterr().out.splitlines() if ln and not ln.startswith("#")]
    tty, latency = rules
    assert 'SYMLINK+="head0"' in tty and 'GROUP="dialout"' in tty
    assert 'ATTRS{serial}=="FT6Z5XYZ"' in tty and 'ATTRS{idVendor}=="0403"' in tty
    assert 'ATTR{latency_timer}="1"' in latency and 'SUBSYSTEM=="usb-serial"' in latency


@pytest.mark.parametrize("argv", [["--name", "a b"], ["--vendor", "12"],
                                  ["--serial", 'x", RUN+="/bin/sh']])
def test_udev_refuses_what_would_break_the_rule(argv):
    with pytest.raises(SystemExit) as e:
        main(["udev", *argv])
    assert e.value.code == 2


def test_udev_install_asks_and_writes_the_rules_file(tmp_path, monkeypatch, capsys):
    path = tmp_path / "99-neck.rules"
    monkeypatch.setattr(builtins, "input", lambda prompt="": "n")
    assert main(["udev", "--install", "--rules-file", str(path)]) == 1
    assert not path.exists()
    monkeypatch.setattr(builtins, "input", lambda prompt="": "y")
    assert main(["udev", "--install", "--rules-file", str(path)]) == 0
    capsys.readouterr()
    assert main(["udev"]) == 0
    assert path.read_text() == capsys.readouterr().out
    assert main(["udev", "--install", "--yes", "--rules-file", str(tmp_path / "no" / "x")]) == 1
