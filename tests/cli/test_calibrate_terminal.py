"""The terminal side of a calibration: readouts are one progress line, rewritten in place on
a terminal and a line every few seconds otherwise; --yes answers leave, not observations."""

from __future__ import annotations

import builtins
import io

import neck_cli.calibrate_terminal as term
from neck_cli.calibrate_terminal import PLAIN_EVERY_S, TerminalInteraction


class Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


def feed(ia: TerminalInteraction, monkeypatch, seconds: float, every: float = 0.02) -> None:
    now = [0.0]
    monkeypatch.setattr(term.time, "monotonic", lambda: now[0])
    while now[0] < seconds:
        ia.readout({"pan": now[0]})
        now[0] += every


def test_readouts_not_on_a_terminal_are_a_line_every_few_seconds(monkeypatch):
    out = io.StringIO()
    feed(TerminalInteraction(out=out), monkeypatch, 30.0)        # 1500 polls
    lines = out.getvalue().splitlines()
    assert len(lines) == int(30.0 / PLAIN_EVERY_S) and "\r" not in out.getvalue()


def test_readouts_on_a_terminal_rewrite_one_line(monkeypatch):
    out = Tty()
    feed(TerminalInteraction(out=out), monkeypatch, 3.0)
    text = out.getvalue()
    assert "\n" not in text and text.count("\r") > 10


def test_yes_answers_leave_but_not_what_only_the_person_knows(monkeypatch):
    asked = []
    monkeypatch.setattr(builtins, "input", lambda prompt="": asked.append(prompt) or "n")
    ia = TerminalInteraction(yes=True, out=io.StringIO())
    assert ia.confirm("Go on?") and not asked
    assert not ia.confirm("Did it move left?", observation=True) and len(asked) == 1
