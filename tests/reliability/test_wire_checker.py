"""The wire checker itself: it passes a normal session and catches every unsafe instruction.

Each unsafe instruction is sent with the raw bus (``DynamixelBus.write_block`` /
``sync_write``, which check nothing), bypassing the ``Neck``; the checker must name it with
the right kind and servo. A checker that never complains would make every safety property
of this suite vacuous.
"""

from __future__ import annotations

import dataclasses
import struct

import pytest
from wire import WireChecker, check_history

from neck_driver import protocol as p
from neck_driver.bus import DynamixelBus
from neck_driver.config import default_config
from neck_driver.control_table import DRIVE_TIME_BASED, DRIVE_TORQUE_ON_GOAL, Reg
from neck_driver.errors import ServoError
from neck_driver.neck import Neck

MOVE = struct.Struct("<IIi")


def _kinds(checker):
    return [(v.servo_id, v.kind) for v in checker.violations]


def test_a_normal_session_is_safe(rig):
    r = rig()
    with Neck.connect(r.url, r.config, clock=r.clock) as neck:
        neck.move_to(1.0, -0.5)
        neck.wait()
        neck.move_to(-1.9, 0.6, velocity=1.0)
        neck.stop()
        neck.torque_off()
        neck.torque_on()
        neck.rest()
        neck.wait()
    checker = check_history(r.bus, r.config)
    checker.assert_safe()
    assert checker.counts["goals"] >= 8 and checker.counts["eeprom_writes"] >= 6


def test_each_kind_of_unsafe_instruction_is_caught(rig):
    r = rig()
    cfg = r.config
    neck = Neck.connect(r.url, cfg, clock=r.clock)   # torque on, limits applied
    try:
        checker = WireChecker.for_bus(r.bus, cfg)
        r.bus.history.clear()
        bus: DynamixelBus = neck.bus
        lo, hi = cfg.pan.units.tick_range(cfg.pan.min, cfg.pan.max)
        # A goal one tick past the range (the servo refuses it: it still reached the wire).
        bus.sync_write(108, 12, {1: MOVE.pack(10, 40, hi + 1)})
        # Profile Velocity above max_velocity (83 units for 2 rad/s).
        bus.sync_write(108, 12, {2: MOVE.pack(10, 84, 2048)})
        # Profile Acceleration 0 means unlimited.
        bus.sync_write(108, 12, {2: MOVE.pack(0, 40, 2048)})
        # EEPROM with torque on: Velocity Limit (44) - refused with Access Error.
        with pytest.raises(ServoError):
            bus.write_block(1, 44, (60).to_bytes(4, "little"))
        # Half of Goal Position.
        with pytest.raises(ServoError):
            bus.write_block(2, 116, b"\x00\x08")
        checker.drain(r.bus)
        # (The Profile Velocity 84 is capped by Velocity Limit 83 at the goal: one report.)
        assert _kinds(checker) == [(1, "goal"), (2, "velocity"), (2, "acceleration"),
                                   (1, "eeprom"), (2, "partial")]
    finally:
        neck.close()


def test_torque_is_tracked_from_the_history(rig):
    r = rig()
    bus = DynamixelBus.open(r.url)
    try:
        checker = WireChecker.for_bus(r.bus, r.config)
        bus.ping(1)
        bus.write_block(1, 44, (50).to_bytes(4, "little"))      # torque off: fine
        bus.write_block(1, 64, b"\x01")                          # torque on
        with pytest.raises(ServoError):
            bus.write_block(1, 44, (50).to_bytes(4, "little"))  # refused; unsafe
        bus.reboot(1)                                            # torque off again
        bus.wait_for(1, 1.0, r.clock)
        bus.write_block(1, 44, (50).to_bytes(4, "little"))      # fine
        # Broadcast torque on, then a Velocity Limit above the cap through Reg Write/Action.
        bus.ph.write1ByteTxOnly(bus.port, p.BROADCAST_ID, 64, 1)
        checker.drain(r.bus)
        assert _kinds(checker) == [(1, "eeprom")]
        bus.write_block(1, 64, b"\x00")
        bus.write_block(2, 64, b"\x00")
        bus.ph.regWriteTxRx(bus.port, 2, 44, 4, list((500).to_bytes(4, "little")))
        bus.ph.action(bus.port, 2)
        # Drive Mode bit 3: a goal write turns torque on; an EEPROM write after it is unsafe.
        bus.write_block(1, 10, bytes((DRIVE_TORQUE_ON_GOAL,)))
        bus.sync_write(108, 12, {1: MOVE.pack(10, 40, 2048)})
        bus.ph.factoryReset(bus.port, 1, 0x02)
        checker.drain(r.bus)
        assert _kinds(checker)[1:] == [(2, "velocity"), (1, "eeprom")]
        # An alert cuts torque: afterwards EEPROM writes are safe, even after Torque Enable 1.
        r.bus.servo(1).trip_alert()
        checker.note_alert(1)
        bus.write_block(1, 64, b"\x01")
        bus.write_block(1, 44, (50).to_bytes(4, "little"))
        checker.drain(r.bus)
        assert len(checker.violations) == 3
    finally:
        bus.close()


def test_time_based_goals_are_checked_from_the_distance(rig):
    cfg = default_config()
    cfg = dataclasses.replace(cfg, bus=dataclasses.replace(cfg.bus, profile="time"))
    r = rig(cfg)
    neck = Neck.connect(r.url, cfg, clock=r.clock)
    try:
        def present(sid, t):
            # Only the present is known: checked live, right after each call.
            if abs(t - r.clock.now()) > 1e-9:
                return None
            return r.bus.servo(sid).get(Reg.PRESENT_POSITION)

        checker = WireChecker.for_bus(r.bus, cfg, position_of=present)
        r.bus.history.clear()
        assert r.bus.servo(1).get(Reg.DRIVE_MODE) & DRIVE_TIME_BASED
        neck.move_to(1.5, 0.0)
        checker.drain(r.bus)
        checker.assert_safe()
        neck.wait()
        # Back to the centre (~980 ticks) with t3 = 300 ms, t1 = 100 ms: ~7.5 rad/s.
        neck.bus.sync_write(108, 12, {1: MOVE.pack(100, 300, 2048)})
        checker.drain(r.bus)
        assert _kinds(checker) == [(1, "velocity")]
        assert checker.counts["unchecked_time_goals"] == 0
    finally:
        neck.close()
