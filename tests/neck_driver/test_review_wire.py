"""Review of the wire behaviour against the e-manual: regressions of the bugs it found.

Each test names the fact it holds the driver or the emulator to.
"""

from __future__ import annotations

import dataclasses

import pytest

from neck_driver.config import default_config
from neck_driver.control_table import Reg
from neck_driver.neck import Neck
from neck_driver.port import open_port
from neck_driver.units import RAD_PER_TICK


def _at(baud, retries=0, **bus_changes):
    cfg = default_config()
    return dataclasses.replace(cfg, bus=dataclasses.replace(cfg.bus, baud=baud, retries=retries,
                                                            **bus_changes))


# -- the bytes of a Sync Write are still leaving the UART when the next transaction starts ----

def test_the_budget_counts_bytes_still_on_the_wire_from_a_packet_without_reply():
    # A Sync Write gets no status, so nothing waits for its bytes to leave the line; the
    # status of the next instruction can only start after them (half duplex, 8N1).
    port = open_port("loop://", baudrate=57600, latency_ms=1.0)
    try:
        port.return_delay_us = 0.0
        with port.transaction(replies=0):
            port.writePort(b"\x00" * 40)            # 6.9 ms on the wire at 57600
        with port.transaction():
            port.writePort(b"\x00" * 13)
            port.setPacketTimeout(11)
        own = port.timeout_for(11, 1, 13)
        assert port.last_timeout_s >= own + 40 * 10 / 57600 - 1e-3
    finally:
        port.closePort()


def test_a_state_read_after_a_move_does_not_time_out_at_57600(emulated, slack):
    from neck_driver.fake import EmulatedServo
    url, fake, clock = emulated([EmulatedServo(1, baud=57600, return_delay=0),
                                 EmulatedServo(2, baud=57600, return_delay=0)], wire_time=True)
    with Neck.connect(url, _at(57600), clock=clock) as neck:   # retries=0: no second chance
        for k in range(4):
            arrival = neck.move_to(0.2 * k, -0.1 * k)
            neck.state()                  # the 25-byte Sync Read of both servos
        clock.set(arrival + 0.05 + slack.settle_s)
        assert neck.state().position == pytest.approx((0.6, -0.3), abs=RAD_PER_TICK + slack.rest_rad)
        assert neck.counters["timeouts"] == 0


# -- Bus Watchdog (98): after expiry goal writes are refused until 0 is written -----------------

def test_a_move_after_a_status_poll_that_ended_a_silence_is_not_lost(emulated, slack):
    # e-manual, Bus Watchdog: once it expired, Goal Position is read-only (Data Range Error)
    # until 0 is written; a Sync Write gets no status, so only the driver can notice.
    url, fake, clock = emulated()
    with Neck.connect(url, clock=clock, watchdog_s=0.1) as neck:
        clock.advance(0.5)                # the host was silent: the watchdog expired
        neck.state()                      # the first thing it does again is a poll
        arrival = neck.move_to(0.6, 0.0)
        while clock.now() < arrival + 0.01 + slack.settle_s:
            clock.advance(0.05)
            st = neck.state()
        assert st.pan.position == pytest.approx(0.6, abs=RAD_PER_TICK + slack.rest_rad)
        assert fake.servo(1).get(Reg.BUS_WATCHDOG) == 5


# -- Reboot (0x08) is not idempotent: a lost status does not mean it did not happen -----------

def _drop_reboot_status(fake, monkeypatch):
    from neck_driver import protocol as p
    fake.faults.drop = 1e-300           # turns the fault path on; never drops by itself
    plain = fake._mangle

    def mangle(packet):
        if fake.history and fake.history[-1].instruction.instruction == p.REBOOT:
            return None
        return plain(packet)

    monkeypatch.setattr(fake, "_mangle", mangle)


def _reboots(fake):
    from neck_driver import protocol as p
    return sum(h.instruction.instruction == p.REBOOT for h in fake.history)


def test_a_reboot_is_sent_once_even_when_its_status_is_lost(emulated, monkeypatch):
    from neck_driver.bus import DynamixelBus
    from neck_driver.errors import ServoTimeout
    url, fake, clock = emulated()
    with DynamixelBus.open(url, retries=2) as bus:
        bus.ping(1)
        _drop_reboot_status(fake, monkeypatch)
        with pytest.raises(ServoTimeout):
            bus.reboot(1)
    assert _reboots(fake) == 1


def test_recover_goes_on_when_the_status_of_its_reboot_is_lost(emulated, monkeypatch, slack):
    from neck_driver.control_table import HW_OVERLOAD
    url, fake, clock = emulated()
    with Neck.connect(url, clock=clock) as neck:
        fake.servo(1).trip_alert(HW_OVERLOAD)
        neck.state()
        _drop_reboot_status(fake, monkeypatch)
        assert neck.recover() == {"pan": HW_OVERLOAD}
        assert _reboots(fake) == 1
        assert fake.servo(1).hardware_error == 0 and fake.servo(1).torque
        arrival = neck.move_to(0.3, 0.0)
        clock.set(arrival + 0.01 + slack.settle_s)
        assert neck.state().pan.position == pytest.approx(0.3, abs=RAD_PER_TICK + slack.rest_rad)


# -- time-based profile registers: 0 ~ 32737 ms (e-manual, Profile Velocity 112 / Accel 108) --

def _time_based():
    from neck_driver.profile import TIME_BASED
    return _at(1_000_000, retries=2, profile=TIME_BASED)


def test_a_time_based_move_longer_than_32737_ms_is_refused_before_the_wire(emulated, slack):
    from neck_driver import profile as prof
    from neck_driver.errors import LimitError
    assert prof.time_profile_for_duration(0.5, 32.75, 8.0) is None
    assert prof.time_profile_for_duration(0.5, 32.737, 8.0).velocity == 32737
    url, fake, clock = emulated()
    with Neck.connect(url, _time_based(), clock=clock) as neck:
        n = len(fake.history)
        with pytest.raises(LimitError) as e:
            neck.move_to(0.5, 0.0, duration=32.75)
        assert e.value.allowed[1] == pytest.approx(32.737)
        assert len(fake.history) == n
        arrival = neck.move_to(0.5, 0.0, duration=32.7)
        assert fake.servo(1).get(Reg.PROFILE_VELOCITY) == 32700
        clock.set(arrival + 0.01 + slack.settle_s)
        assert neck.state().pan.position == pytest.approx(0.5, abs=RAD_PER_TICK + slack.rest_rad)


def test_the_emulator_refuses_time_based_profile_registers_above_32737(emulated):
    from neck_driver.bus import DynamixelBus
    from neck_driver.control_table import DRIVE_TIME_BASED
    from neck_driver.errors import ServoError
    url, fake, clock = emulated()
    with DynamixelBus.open(url) as bus:
        bus.write(1, Reg.PROFILE_VELOCITY, 32767)          # velocity-based: 0 ~ 32767
        bus.write(1, Reg.DRIVE_MODE, DRIVE_TIME_BASED)
        for reg in (Reg.PROFILE_VELOCITY, Reg.PROFILE_ACCELERATION):
            bus.write(1, reg, 32737)
            with pytest.raises(ServoError) as e:
                bus.write(1, reg, 32738)
            assert e.value.error == 4                      # Data Range Error


# -- broadcast Ping: each servo waits its turn, a status packet and a Return Delay per ID ------

def _broadcast_ping_slots_include_return_delay(fake, monkeypatch):
    # The e-manual only says the servos answer "according to their arranged order"; the
    # SDK's broadcastPing budgets ~3 ms per ID, i.e. a 14-byte status at 57600 (2.4 ms)
    # plus the factory Return Delay (0.5 ms) for every ID below. Model that here.
    from neck_driver import protocol as p
    plain = fake._emit

    def emit(packet, earliest, baud):
        last = fake.history[-1].instruction
        if last.id == p.BROADCAST_ID and last.instruction == p.PING:
            sid = packet[4]
            earliest += sid * fake.servo(sid).return_delay
        return plain(packet, earliest, baud)

    monkeypatch.setattr(fake, "_emit", emit)


def test_scan_listens_a_return_delay_per_id_for_broadcast_ping_answers(emulated, monkeypatch):
    from neck_driver.bus import DynamixelBus
    from neck_driver.fake import EmulatedServo
    url, fake, clock = emulated([EmulatedServo(1), EmulatedServo(40)])   # factory 500 us
    _broadcast_ping_slots_include_return_delay(fake, monkeypatch)
    with DynamixelBus.open(url) as bus:
        assert [s.id for s in bus.scan()] == [1, 40]
        assert [s.id for s in bus.scan([1, 40])] == [1, 40]


# -- Drive Mode bit 3 (Torque On by Goal Update) would turn torque on behind torque_off() ------

def test_connect_clears_torque_on_by_goal_update_so_torque_off_stays_off(emulated):
    # e-manual, Drive Mode (10) bit 3: with it set, a goal written while Torque Enable is 0
    # switches torque on. stop() and torque_on() write goals; torque_off() must mean off.
    from neck_driver.control_table import DRIVE_TORQUE_ON_GOAL
    from neck_driver.fake import EmulatedServo
    bit3 = {Reg.DRIVE_MODE: DRIVE_TORQUE_ON_GOAL}
    url, fake, clock = emulated([EmulatedServo(1, registers=bit3), EmulatedServo(2)])
    with Neck.connect(url, clock=clock) as neck:
        assert fake.servo(1).get(Reg.DRIVE_MODE) & DRIVE_TORQUE_ON_GOAL == 0
        neck.torque_off()
        neck.stop()
        assert not fake.servo(1).torque and not fake.servo(2).torque


@pytest.mark.parametrize("duration", [1e305, 1.797693134862316e+305, 1e9])
def test_a_huge_finite_time_based_duration_is_a_limit_error_not_an_overflow(emulated, duration):
    """A duration whose milliseconds overflow to inf is refused like any over-long one."""
    from neck_driver import profile as prof
    from neck_driver.errors import LimitError
    assert prof.time_profile_for_duration(3.14, duration, 0.4) is None
    url, fake, clock = emulated()
    with Neck.connect(url, _time_based(), clock=clock) as neck:
        n = len(fake.history)
        with pytest.raises(LimitError) as e:
            neck.move_to(0.5, 0.0, duration=duration)
        assert "32.737" in str(e.value)
        assert len(fake.history) == n
