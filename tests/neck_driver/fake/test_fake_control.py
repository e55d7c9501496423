"""The control language of ``neck emulate --control``: parse, apply, respond, on a FakeBus."""

from __future__ import annotations

import json
import math
import threading

import pytest

from neck_driver import protocol as p
from neck_driver.clock import SimClock
from neck_driver.control_table import (
    HW_ELECTRICAL_SHOCK,
    HW_INPUT_VOLTAGE,
    HW_MOTOR_ENCODER,
    HW_OVERHEATING,
    HW_OVERLOAD,
    Reg,
)
from neck_driver.fake import EmulatedServo, FakeBus, Faults
from neck_driver.fake.control import (
    ALERTS,
    FAULT_KNOBS,
    USAGE,
    Command,
    ControlError,
    apply,
    command_table,
    parse,
    respond,
    status,
)


@pytest.fixture
def bus():
    return FakeBus([EmulatedServo(1, return_delay=0), EmulatedServo(2, return_delay=0)],
                   clock=SimClock())


def ping(bus, servo_id):
    bus.handle(p.encode_instruction(servo_id, p.PING))
    return bus.receive(14, timeout=0.01)


def torque_on(bus, servo_id):
    bus.handle(p.encode_instruction(servo_id, p.WRITE, bytes([64, 0, 1])))
    bus.receive(11, timeout=0.01)


# -- parse ---------------------------------------------------------------------------------

@pytest.mark.parametrize("line, expected", [
    ("alert 1 overload", Command("alert", (1, HW_OVERLOAD), "alert 1 overload")),
    ("ALERT 2 Overheating", Command("alert", (2, HW_OVERHEATING), "alert 2 Overheating")),
    ("drop 1.0", Command("drop", (1.0,), "drop 1.0")),
    ("  corrupt   0.25 ", Command("corrupt", (0.25,), "corrupt 0.25")),
    ("garbage 0", Command("garbage", (0.0,), "garbage 0")),
    ("truncate 1", Command("truncate", (1.0,), "truncate 1")),
    ("vanish 2", Command("vanish", (2,), "vanish 2")),
    ("vanish 2 1.5", Command("vanish", (2, 1.5), "vanish 2 1.5")),
    ("return 2", Command("return", (2,), "return 2")),
    ("hand 1 -0.5", Command("hand", (1, -0.5), "hand 1 -0.5")),
    ("status", Command("status", (), "status")),
    ("sleep 0.3", Command("sleep", (0.3,), "sleep 0.3")),
])
def test_every_command_parses(line, expected):
    assert parse(line) == expected


def test_the_alert_names_are_the_hardware_error_bits():
    assert ALERTS == {"input-voltage": HW_INPUT_VOLTAGE, "overheating": HW_OVERHEATING,
                      "motor-encoder": HW_MOTOR_ENCODER,
                      "electrical-shock": HW_ELECTRICAL_SHOCK, "overload": HW_OVERLOAD}
    assert set(FAULT_KNOBS) == {"drop", "corrupt", "garbage", "truncate"}
    assert len(USAGE) == 10


def test_the_command_table_has_a_described_row_per_command_within_the_width():
    table = command_table(indent=2, width=79)
    lines = table.splitlines()
    assert table.endswith("\n") and all(len(line) <= 79 for line in lines)
    column = lines[0].index("latch")
    starts = [line[2:column].rstrip() for line in lines if line[2:3] != " "]
    assert starts == list(USAGE)                       # one row per command, in order
    assert all(line[column - 1] == " " and line[column] != " " for line in lines)
    words = " ".join(table.split())
    assert all(name in words for name in ALERTS)
    assert all(f"  {knob} P " in table and "(0..1)" in table.split(f"  {knob} P ")[1]
               .splitlines()[0] for knob in FAULT_KNOBS)
    assert "-pi <= RAD < pi" in words and "sleep interrupted" in words


@pytest.mark.parametrize("line, needles", [
    ("", ["empty", "alert"]),
    ("bogus 1", ["'bogus'", "alert", "status"]),
    ("alert 1", ["alert takes 2", "got 1", "alert ID NAME"]),
    ("alert 1 overload 3", ["takes 2", "got 3"]),
    ("alert x overload", ["servo ID 'x'", "integer"]),
    ("alert 253 overload", ["253", "0..252"]),
    ("alert 1 melting", ["'melting'", "overload", "input-voltage", "electrical-shock"]),
    ("drop", ["drop takes 1", "drop P"]),
    ("drop 1.5", ["1.5", "0..1"]),
    ("corrupt -0.1", ["-0.1", "0..1"]),
    ("drop lots", ["'lots'", "not a number"]),
    ("drop nan", ["'nan'", "finite"]),
    ("vanish", ["vanish takes 1 to 2", "vanish ID [SECONDS]"]),
    ("vanish 2 0", ["SECONDS", "> 0"]),
    ("vanish 2 inf", ["SECONDS", "finite"]),
    ("vanish 2 1 1", ["1 to 2", "got 3"]),
    ("return", ["return takes 1", "return ID"]),
    ("hand 1", ["hand takes 2", "hand ID RAD"]),
    ("hand 1 4", ["RAD 4.0", "-pi <= RAD < pi", "0..4095"]),
    ("hand 1 3.141592653589793", ["-pi <= RAD < pi", "tick 4096", "0..4095"]),
    ("hand 1 3.141", ["-pi <= RAD < pi", "tick 4096"]),   # within half a tick of +pi
    ("hand 1 -3.15", ["-pi <= RAD < pi", "tick -5"]),
    ("hand 1 1e308", ["RAD 1e+308", "-pi <= RAD < pi", "0..4095"]),  # no OverflowError
    ("hand 1 -1e308", ["-pi <= RAD < pi"]),
    ("status now", ["status takes 0", "got 1"]),
    ("sleep -1", ["SECONDS", "> 0"]),
])
def test_every_bad_input_is_an_error_that_names_the_problem(line, needles):
    with pytest.raises(ControlError) as e:
        parse(line)
    assert isinstance(e.value, ValueError)
    for needle in needles:
        assert needle in str(e.value)


# -- apply ---------------------------------------------------------------------------------

@pytest.mark.parametrize("name", sorted(ALERTS))
def test_alert_latches_the_flag_and_cuts_torque(bus, name):
    torque_on(bus, 1)
    assert bus[1].torque
    assert apply(bus, parse(f"alert 1 {name}")) is None
    assert bus[1].hardware_error == ALERTS[name] and not bus[1].torque
    assert ping(bus, 1)[8] & 0x80                     # the alert bit of every status
    assert bus[2].hardware_error == 0


@pytest.mark.parametrize("knob", FAULT_KNOBS)
def test_a_fault_knob_sets_its_probability_only(bus, knob):
    apply(bus, parse(f"{knob} 0.5"))
    assert getattr(bus.faults, knob) == 0.5
    assert sum(getattr(bus.faults, k) for k in FAULT_KNOBS) == 0.5
    apply(bus, parse(f"{knob} 0"))
    assert bus.faults == Faults()


def test_drop_1_silences_the_line_and_drop_0_brings_it_back(bus):
    apply(bus, parse("drop 1"))
    assert ping(bus, 1) == b""
    apply(bus, parse("drop 0"))
    assert len(ping(bus, 1)) == 14


def test_vanish_until_return(bus):
    apply(bus, parse("vanish 2"))
    assert bus.is_vanished(2) and ping(bus, 2) == b"" and len(ping(bus, 1)) == 14
    bus.clock.advance(100.0)
    assert bus.is_vanished(2)
    apply(bus, parse("return 2"))
    assert not bus.is_vanished(2) and len(ping(bus, 2)) == 14


def test_vanish_for_seconds_comes_back_by_itself(bus):
    apply(bus, parse("vanish 1 0.5"))
    bus.clock.advance(0.4)
    assert ping(bus, 1) == b""
    bus.clock.advance(0.2)
    assert not bus.is_vanished(1) and len(ping(bus, 1)) == 14


def test_return_of_a_servo_that_is_there_is_harmless(bus):
    assert apply(bus, parse("return 1")) is None
    assert not bus.is_vanished(1)


def test_hand_moves_a_torque_off_horn_to_radians_from_the_centre(bus):
    apply(bus, parse("hand 1 0.5"))
    assert bus[1].get(Reg.PRESENT_POSITION) == round(2048 + 0.5 * 4096 / (2 * math.pi))
    apply(bus, parse("hand 1 -0.25"))
    assert bus[1].get(Reg.PRESENT_POSITION) == round(2048 - 0.25 * 4096 / (2 * math.pi))


@pytest.mark.parametrize("rad, tick", [(-math.pi, 0), (math.pi - 2 * math.pi / 4096, 4095),
                                       (3.1408, 4095)])
def test_hand_reaches_both_ends_of_the_single_turn_range(bus, rad, tick):
    assert respond(bus, f"hand 1 {rad!r}") == f"ok hand 1 {rad!r}"
    assert bus[1].get(Reg.PRESENT_POSITION) == tick


def test_hand_stops_at_the_hard_stop():
    bus = FakeBus([EmulatedServo(1, stops=(-0.5, 0.5))], clock=SimClock())
    apply(bus, parse("hand 1 1.0"))
    assert bus[1].get(Reg.PRESENT_POSITION) == round(2048 + 0.5 * 4096 / (2 * math.pi))


def test_hand_with_torque_on_is_refused_and_nothing_moves(bus):
    torque_on(bus, 1)
    with pytest.raises(ControlError) as e:
        apply(bus, parse("hand 1 0.5"))
    assert "torque" in str(e.value)
    assert bus[1].get(Reg.PRESENT_POSITION) == 2048


@pytest.mark.parametrize("line", ["alert 3 overload", "vanish 3", "return 3", "hand 3 0.1"])
def test_a_servo_that_is_not_emulated_is_refused_naming_the_ids(bus, line):
    with pytest.raises(ControlError) as e:
        apply(bus, parse(line))
    assert "no servo 3" in str(e.value) and "1, 2" in str(e.value)


def test_status_describes_the_servos_and_the_knobs(bus):
    torque_on(bus, 1)
    apply(bus, parse("alert 1 overload"))
    apply(bus, parse("vanish 2"))
    apply(bus, parse("hand 2 0.5"))
    apply(bus, parse("corrupt 0.1"))
    s = apply(bus, parse("status"))
    assert s == {
        "servos": [
            {"id": 1, "model": "xl430-w250", "position": 2048, "torque": False,
             "hardware_error": HW_OVERLOAD, "alerts": ["overload"], "vanished": False},
            {"id": 2, "model": "xl430-w250", "position": 2374, "torque": False,
             "hardware_error": 0, "alerts": [], "vanished": True},
        ],
        "faults": {"drop": 0.0, "corrupt": 0.1, "garbage": 0.0, "truncate": 0.0},
    }


def test_sleep_waits_through_the_given_wait(bus):
    waited = []
    assert apply(bus, parse("sleep 0.3"), wait=waited.append) is None
    assert waited == [0.3]


def test_a_sleep_cut_short_is_an_error_not_ok(bus):
    stop = threading.Event()
    threading.Timer(0.2, stop.set).start()
    reply = respond(bus, "sleep 60", wait=stop.wait)       # Event.wait: True when set
    assert reply.startswith("error sleep interrupted after ") and reply.endswith(" s"), reply
    assert 0.1 <= float(reply.split()[-2]) < 5.0
    assert respond(bus, "sleep 0.01", wait=stop.wait) == "error sleep interrupted after 0.0 s"
    assert respond(bus, "sleep 0.01", wait=threading.Event().wait) == "ok sleep 0.01"


# -- respond: the reply lines -------------------------------------------------------------

def test_each_command_gets_one_ok_line_echoing_it(bus):
    assert respond(bus, "  drop   1.0 \n") == "ok drop 1.0"
    assert respond(bus, "vanish 2 3") == "ok vanish 2 3"
    assert respond(bus, "sleep 1", wait=lambda s: None) == "ok sleep 1"


def test_status_answers_ok_status_and_json_on_one_line(bus):
    line = respond(bus, "status")
    assert "\n" not in line and line.startswith("ok status {")
    s = json.loads(line[len("ok status "):])
    assert [servo["id"] for servo in s["servos"]] == [1, 2]


def test_blank_lines_and_comments_get_no_reply(bus):
    assert respond(bus, "") is None and respond(bus, "   \n") is None
    assert respond(bus, "# drop 1") is None
    assert bus.faults == Faults()


@pytest.mark.parametrize("line", ["bogus", "drop 2", "hand 1 9", "alert 9 overload",
                                  "vanish", "status please"])
def test_a_bad_command_answers_error_and_changes_nothing(bus, line):
    before = respond(bus, "status")
    reply = respond(bus, line)
    assert reply.startswith("error ") and "\n" not in reply
    assert respond(bus, "status") == before


def sync_read_positions(bus):
    """A Sync Read of both servos' Present Position: one transaction, two replies."""
    bus.handle(p.encode_instruction(p.BROADCAST_ID, p.SYNC_READ, bytes([132, 0, 4, 0, 1, 2])))
    return bus.receive(2 * 15, timeout=0.01)


@pytest.mark.parametrize("line, changed", [
    ("drop 1", lambda bus: bus.faults.drop == 1.0),
    ("corrupt 0.5", lambda bus: bus.faults.corrupt == 0.5),
    ("vanish 2", lambda bus: bus.is_vanished(2)),
    ("return 2", lambda bus: not bus.is_vanished(2)),
    ("alert 1 overload", lambda bus: bus[1].hardware_error == HW_OVERLOAD),
    ("hand 1 0.5", lambda bus: bus[1].get(Reg.PRESENT_POSITION) == 2374),
    ("status", lambda bus: True),
])
def test_a_command_waits_for_the_transaction_the_serving_thread_is_in(bus, line, changed):
    """What the bus lock buys: a command is applied between transactions, never inside
    one (whose replies would then mix old and new knobs - a Sync Read answered by one servo
    with the other's reply dropped), and ``status`` never reads a transaction half-way.
    The test holds the lock as the pty bridge's thread does while it handles a request."""
    if line.startswith("return"):
        bus.vanish(2)
    replies = []
    with bus.lock:
        before = status(bus)
        t = threading.Thread(target=lambda: replies.append(respond(bus, line)))
        t.start()
        t.join(0.3)
        assert t.is_alive() and not replies, "the command did not wait for the lock"
        assert status(bus) == before
    t.join(5)
    assert not t.is_alive() and replies[0].startswith(f"ok {line}")
    assert changed(bus)


def test_commands_beside_a_serving_thread_raise_nothing_and_leave_no_half_transaction(bus):
    """A stress test beside the deterministic one above: the serving thread runs Sync Reads
    while the knobs flip between all and none dropped. Each transaction is answered by both
    servos or by neither; under the GIL a change landing inside one is rare, so this catches
    a missing lock only sometimes - the test above is the one that always does."""
    stop = threading.Event()
    errors, answers = [], []

    def serve():
        try:
            while not stop.is_set():
                answers.append(len(sync_read_positions(bus)))
        except BaseException as exc:  # noqa: BLE001 - reported below
            errors.append(exc)

    t = threading.Thread(target=serve)
    t.start()
    try:
        for _ in range(200):
            for line in ("drop 1", "status", "drop 0", "corrupt 0"):
                assert respond(bus, line).startswith("ok ")
    finally:
        stop.set()
        t.join()
    assert not errors
    assert set(answers) <= {0, 30}, sorted(set(answers))
    assert bus.faults == Faults()
