"""Fault injection by text commands: the control language of ``neck emulate --control``.

Owns: the grammar of one command line (``parse``), applying a parsed command to a running
``FakeBus`` through the fake's public test hooks (``apply``), and the one-line reply that
acknowledges it (``respond``). Reading lines, printing replies and threads are the CLI's
(``neck_cli.emulate``); what a fault does is ``bus`` / ``servo``'s - nothing is modelled
here.

Commands, one per line (blank lines and ``#`` comments are skipped, without a reply), for
example ``alert 1 overload``, ``drop 0.5``, ``vanish 2 1.5``, ``status``. The list of them is
``_GRAMMAR`` below, each command with its usage and a one-line description; ``USAGE`` and
``command_table()`` (what ``neck emulate --help`` shows) are made from it, so it is written
nowhere else.

Every command gets exactly one reply line: ``ok COMMAND`` (the command as received,
whitespace collapsed) or ``error MESSAGE`` (what was wrong and what is allowed, or that a
``sleep`` was cut short); ``status``
answers ``ok status {JSON}``, the JSON being ``{"servos": [{"id", "model", "position"
(Present Position, ticks), "torque", "hardware_error" (the register), "alerts" (names),
"vanished"}...], "faults": {"drop", "corrupt", "garbage", "truncate"}}``. A bad command
changes nothing.

Thread safety: the bus is served by another thread (the pty bridge); every change is made
under the bus lock, which the servo hooks and ``FakeBus.vanish`` / ``restore`` take too.
"""

from __future__ import annotations

import dataclasses
import json
import math
import textwrap
import time
from collections.abc import Callable
from typing import Any, NamedTuple

from neck_driver import protocol as p
from neck_driver.control_table import Reg
from neck_driver.errors import HARDWARE_ERROR_BITS, NeckError
from neck_driver.fake.bus import FakeBus
from neck_driver.fake.faults import Faults
from neck_driver.fake.motion import TICKS_PER_REV, rad_to_ticks
from neck_driver.fake.servo import ServoFault

# One token per Hardware Error Status bit: the project's names, hyphenated.
ALERTS = {name.replace(" ", "-"): 1 << bit for bit, name in HARDWARE_ERROR_BITS.items()}
FAULT_KNOBS = tuple(f.name for f in dataclasses.fields(Faults))


class ControlError(NeckError, ValueError):
    """A command that cannot be parsed or applied; the message is the ``error`` reply."""


class Command(NamedTuple):
    name: str
    args: tuple
    text: str       # as received, whitespace collapsed: what ``ok`` echoes


SHOWN_CHARS = 40   # of an input word quoted in an error reply: a reply stays one short line


def _quote(text: str) -> str:
    """``text`` quoted for an error reply, cut to SHOWN_CHARS (a 5 MB word is not echoed)."""
    if len(text) <= SHOWN_CHARS:
        return repr(text)
    return f"{text[:SHOWN_CHARS]!r}... ({len(text)} characters)"


def _servo_id(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise ControlError(f"servo ID {_quote(text)} is not an integer") from None
    if not 0 <= value <= p.MAX_ID:
        raise ControlError(f"servo ID {value} is outside 0..{p.MAX_ID}")
    return value


def _number(text: str, what: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise ControlError(f"{what} {_quote(text)} is not a number") from None
    if not math.isfinite(value):
        raise ControlError(f"{what} {_quote(text)} is not a finite number")
    return value


def _probability(text: str) -> float:
    value = _number(text, "probability")
    if not 0.0 <= value <= 1.0:
        raise ControlError(f"probability {value} is outside 0..1")
    return value


def _seconds(text: str) -> float:
    value = _number(text, "SECONDS")
    if value <= 0:
        raise ControlError(f"SECONDS must be > 0, got {value}")
    return value


def _radians(text: str) -> float:
    # The horn lands on the nearest tick, and a single turn is ticks 0..4095: -pi is tick 0,
    # +pi would be 4096 (so is anything within half a tick of it), one past the range.
    value = _number(text, "RAD")
    # Far outside first: a huge finite value would overflow the rounding below.
    tick = round(rad_to_ticks(value)) if abs(value) < 4.0 else None
    if tick is None or not 0 <= tick < TICKS_PER_REV:
        where = f"it is tick {tick}, and " if tick is not None else ""
        raise ControlError(f"RAD {value} is outside -pi <= RAD < pi (radians from the centre; "
                           f"{where}a turn is ticks 0..{TICKS_PER_REV - 1})")
    return value


def _alert(text: str) -> int:
    flag = ALERTS.get(text.lower())
    if flag is None:
        raise ControlError(f"alert {_quote(text)} unknown; choose one of {', '.join(sorted(ALERTS))}")
    return flag


class _Syntax(NamedTuple):
    usage: str
    types: tuple[Callable[[str], Any], ...]   # one per argument
    optional: int                             # how many of the last arguments may be left out
    help: str                                 # one line of ``command_table``, wrapped there


# What each fault knob does to a reply (a knob added to Faults without a line here fails).
_KNOB_HELP = {"drop": "a reply is lost", "corrupt": "a reply has a flipped bit",
              "garbage": "noise bytes come before a reply", "truncate": "a reply is cut short"}

_GRAMMAR: dict[str, _Syntax] = {
    "alert": _Syntax("alert ID NAME", (_servo_id, _alert), 0,
                     "latch a hardware alert (torque off until reboot); NAME is one of "
                     + ", ".join(ALERTS) + " (the Hardware Error Status bits)"),
    **{knob: _Syntax(f"{knob} P", (_probability,), 0,
                     f"probability that {_KNOB_HELP[knob]} (0..1)") for knob in FAULT_KNOBS},
    "vanish": _Syntax("vanish ID [SECONDS]", (_servo_id, _seconds), 1,
                      "the servo stops hearing and answering, for SECONDS or until return ID"),
    "return": _Syntax("return ID", (_servo_id,), 0, "a vanished servo is back"),
    "hand": _Syntax("hand ID RAD", (_servo_id, _radians), 0,
                    "turn a torque-off horn by hand to RAD radians from its centre, "
                    f"-pi <= RAD < pi (ticks 0..{TICKS_PER_REV - 1}); hard stops bound it"),
    "status": _Syntax("status", (), 0,
                      'answers "ok status {JSON}": each servo\'s id, model, position (ticks), '
                      "torque, hardware_error, alerts, vanished; the fault knobs"),
    "sleep": _Syntax("sleep SECONDS", (_seconds,), 0,
                     "wait before reading the next command (for scripts piped in); answered "
                     'when the wait is over, or "error sleep interrupted after X s" when a '
                     "signal cuts it short"),
}
USAGE = tuple(syntax.usage for syntax in _GRAMMAR.values())


def command_table(*, indent: int = 2, width: int = 79) -> str:
    """Every command's usage and description, one per line (wrapped under its description
    column), as text ending in a newline: the command list of ``neck emulate --help``."""
    column = indent + max(len(usage) for usage in USAGE) + 2
    lines = []
    for syntax in _GRAMMAR.values():
        wrapped = textwrap.wrap(syntax.help, width - column, break_on_hyphens=False)
        lines.append(f"{' ' * indent}{syntax.usage:<{column - indent}}{wrapped[0]}")
        lines.extend(" " * column + more for more in wrapped[1:])
    return "\n".join(lines) + "\n"


def parse(line: str) -> Command:
    """One command line -> ``Command``; ``ControlError`` names what is wrong."""
    words = line.split()
    if not words:
        raise ControlError("empty command; commands: " + ", ".join(_GRAMMAR))
    name, given = words[0].lower(), words[1:]
    if name not in _GRAMMAR:
        raise ControlError(f"unknown command {_quote(words[0])}; commands: {', '.join(_GRAMMAR)}")
    usage, types, optional, _ = _GRAMMAR[name]
    if not len(types) - optional <= len(given) <= len(types):
        raise ControlError(f"{name} takes {len(types) - optional}"
                           + (f" to {len(types)}" if optional else "")
                           + f" argument(s), got {len(given)}: usage {usage!r}")
    try:
        args = tuple(kind(text) for kind, text in zip(types, given))
    except ControlError as exc:
        raise ControlError(f"{exc} (usage {usage!r})") from None
    return Command(name, args, " ".join([name, *given]))


def _servo(bus: FakeBus, servo_id: int):
    try:
        return bus.servo(servo_id)
    except KeyError:
        ids = ", ".join(str(s.id) for s in bus.servos) or "none"
        raise ControlError(f"no servo {servo_id} on this bus (servos: {ids})") from None


def status(bus: FakeBus) -> dict:
    """The servos and the fault knobs now (what ``status`` answers)."""
    with bus.lock:
        servos = [{
            "id": s.id,
            "model": s.model.name,
            "position": s.get(Reg.PRESENT_POSITION),
            "torque": s.torque,
            "hardware_error": s.hardware_error,
            "alerts": [name for name, flag in ALERTS.items() if s.hardware_error & flag],
            "vanished": bus.is_vanished(s.id),
        } for s in bus.servos]
        faults = dataclasses.asdict(bus.faults)
    return {"servos": servos, "faults": faults}


def apply(bus: FakeBus, cmd: Command, *,
          wait: Callable[[float], object] = time.sleep) -> dict | None:
    """Apply ``cmd`` to ``bus``; ``status`` returns its dict, the others None.

    ``wait(seconds)`` is how ``sleep`` waits; a true result means it was cut short (the CLI
    passes its stop event's ``wait``, so a signal cuts a sleep short), and ``sleep`` is then
    ``ControlError("sleep interrupted after X s")``. ``ControlError`` also when the bus
    refuses (no such servo, torque on for ``hand``); nothing has changed then.
    """
    name, args = cmd.name, cmd.args
    if name == "status":
        return status(bus)
    if name == "sleep":
        start = time.monotonic()
        if wait(args[0]):
            # The reply must not claim a wait that did not happen.
            raise ControlError(f"sleep interrupted after {time.monotonic() - start:.1f} s")
        return None
    if name in FAULT_KNOBS:
        with bus.lock:
            # A new Faults validates the value; the bus reads bus.faults under this lock.
            bus.faults = dataclasses.replace(bus.faults, **{name: args[0]})
        return None
    servo = _servo(bus, args[0])
    if name == "alert":
        servo.trip_alert(args[1])
    elif name == "vanish":
        bus.vanish(servo.id, args[1] if len(args) > 1 else None)
    elif name == "return":
        bus.restore(servo.id)
    elif name == "hand":
        try:
            servo.move_by_hand(to=rad_to_ticks(args[1]))
        except ServoFault as exc:
            raise ControlError(f"{exc}; hand needs torque off") from None
    return None


def respond(bus: FakeBus, line: str, *,
            wait: Callable[[float], object] = time.sleep) -> str | None:
    """The reply line to one input line (None for a blank line or a ``#`` comment)."""
    text = line.strip()
    if not text or text.startswith("#"):
        return None
    try:
        cmd = parse(text)
        result = apply(bus, cmd, wait=wait)
    except ControlError as exc:
        return f"error {exc}"
    if result is None:
        return f"ok {cmd.text}"
    return f"ok {cmd.text} {json.dumps(result, separators=(',', ':'))}"
