"""Step 1 on the emulator: factory servos sharing ID 1 at 57600, distinct IDs, refusals."""

from __future__ import annotations

import pytest

from calibration.errors import Aborted, CalibrationError
from calibration.setup import (
    FASTEST_FIRST,
    find_servos,
    plan_assignment,
    setup_servos,
)
from neck_driver.control_table import BAUD_CODES, Reg
from neck_driver.errors import LimitError, ModelMismatch
from neck_driver.fake import EmulatedServo

from .conftest import Person


def factory(model: str = "xl430-w250") -> EmulatedServo:
    return EmulatedServo(1, model, baud=57600)   # ID 1, 57600, Return Delay 250: the box


def configured(servo: EmulatedServo, sid: int, baud: int) -> None:
    assert servo.get(Reg.ID) == sid
    assert servo.baud == baud
    assert servo.get(Reg.BAUD_RATE) == BAUD_CODES[baud]
    assert servo.get(Reg.RETURN_DELAY_TIME) == 0
    assert servo.get(Reg.OPERATING_MODE) == 3


def test_two_factory_servos_sharing_id_1_are_set_up_one_at_a_time(head, clock):
    pan, tilt = factory(), factory()
    fb, bus, _ = head(pan, tilt)
    assert _at(bus, 57600).count_answers(1) == 2
    bus.port.setBaudRate(1_000_000)

    def plug(person, question):
        if "ONLY the pan" in question:
            _unplug_all(fb)
            fb.add(pan)
        elif "ONLY the tilt" in question:
            _unplug_all(fb)
            fb.add(tilt)
        elif "connect both" in question.lower():
            fb.add(pan)

    person = Person(on_question=plug)
    result = setup_servos(bus, person, clock, pan_id=1, tilt_id=2, baud=1_000_000)
    configured(pan, 1, 1_000_000)
    configured(tilt, 2, 1_000_000)
    assert result.mode == "one at a time"
    assert {n: s.id for n, s in result.servos.items()} == {"pan": 1, "tilt": 2}
    assert result.servos["pan"].model_number == 1060 and result.servos["pan"].firmware == 48
    assert result.changes["tilt"]["id"] == (1, 2)
    assert result.changes["tilt"]["baud"] == (57600, 1_000_000)
    assert bus.baud == 1_000_000
    assert bus.counters["servo_errors"] == 0   # never an EEPROM write with torque on
    rec = result.record()
    assert rec["tilt"]["changes"]["return_delay_time"] == [250, 0]


def test_several_servos_answering_one_id_while_setting_up_one_is_refused(head, clock):
    fb, bus, _ = head(factory(), factory())
    person = Person()     # never unplugs anything: both keep answering as ID 1
    with pytest.raises(CalibrationError):
        setup_servos(bus, person, clock)
    assert sum("Retry" in q for q in person.questions) == 2
    assert all(s.get(Reg.ID) == 1 and s.baud == 57600 for s in fb.servos)


def test_distinct_ids_at_different_bauds_are_set_up_in_place(head, clock):
    a, b = EmulatedServo(1, baud=115200), EmulatedServo(2, baud=57600)
    fb, bus, _ = head(a, b)
    result = setup_servos(bus, Person(), clock, baud=2_000_000)
    configured(a, 1, 2_000_000)
    configured(b, 2, 2_000_000)
    assert result.mode == "distinct"


def test_ids_are_assigned_in_an_order_that_never_collides(head, clock):
    # Lower ID is proposed as pan: 1 -> 5 must wait until the servo at 5 became 6.
    a, b = EmulatedServo(1, baud=57600), EmulatedServo(5, baud=57600)
    fb, bus, _ = head(a, b)
    setup_servos(bus, Person(), clock, pan_id=5, tilt_id=6, baud=57600)
    configured(a, 5, 57600)
    configured(b, 6, 57600)


def test_plan_never_puts_two_servos_on_one_id_and_baud():
    cur = {"pan": (2, 57600), "tilt": (3, 57600)}
    want = {"pan": (3, 1_000_000), "tilt": (2, 1_000_000)}
    ops = plan_assignment(cur, want)
    state = dict(cur)
    for joint, what, value in ops:
        i, b = state[joint]
        state[joint] = (value, b) if what == "id" else (i, value)
        assert len(set(state.values())) == 2, ops
    assert state == want


def test_every_question_can_be_answered_no(head, clock):
    a, b = EmulatedServo(1, baud=57600), EmulatedServo(2, baud=57600)
    fb, bus, _ = head(a, b)
    with pytest.raises(Aborted):
        setup_servos(bus, Person(answer=False), clock)
    for s, sid in ((a, 1), (b, 2)):
        assert (s.get(Reg.ID), s.baud, s.get(Reg.RETURN_DELAY_TIME)) == (sid, 57600, 250)


def test_no_to_the_one_at_a_time_question_changes_nothing(head, clock):
    servo = factory()
    fb, bus, _ = head(servo)
    with pytest.raises(Aborted):
        setup_servos(bus, Person(answers={"ONLY the pan": False}), clock)
    assert (servo.get(Reg.ID), servo.baud) == (1, 57600)


def test_unexpected_models_and_missing_servos(head, clock):
    fb, bus, _ = head(EmulatedServo(1, "xm430-w350", baud=57600))
    with pytest.raises(ModelMismatch) as e:
        setup_servos(bus, Person(), clock, models=["xl430-w250"])
    assert e.value.servo_id == 1 and e.value.found == 1020
    fb.remove(1)
    with pytest.raises(CalibrationError):
        setup_servos(bus, Person(), clock)
    with pytest.raises(LimitError):
        setup_servos(bus, Person(), clock, pan_id=3, tilt_id=3)


def test_find_servos_scans_fastest_first_and_keeps_the_port_baud(head, clock):
    fb, bus, _ = head(EmulatedServo(7, baud=9600), EmulatedServo(9, baud=4_000_000))
    person = Person()
    found = find_servos(bus, person)
    assert [(s.id, s.baud) for s in found] == [(9, 4_000_000), (7, 9600)]
    assert [e.message.split()[-2] for e in person.events] == [str(b) for b in FASTEST_FIRST]
    assert bus.baud == 1_000_000


def _at(bus, baud):
    bus.port.setBaudRate(baud)
    return bus


def _unplug_all(fb):
    for s in fb.servos:
        fb.remove(s.id)


def test_a_servo_answering_pings_only_is_brought_back_to_status_level_2(head, clock):
    a = EmulatedServo(1, baud=57600, registers={Reg.STATUS_RETURN_LEVEL: 0})
    b = EmulatedServo(2, baud=57600)
    fb, bus, _ = head(a, b)
    result = setup_servos(bus, Person(), clock)
    configured(a, 1, 1_000_000)
    assert a.get(Reg.STATUS_RETURN_LEVEL) == 2
    assert result.changes["pan"]["status_return_level"] == (0, 2)
