"""DynamixelBus against the emulator: typed errors, retries, alerts, sync-read error bytes."""

from __future__ import annotations

import threading

import pytest

from neck_driver import protocol as p
from neck_driver.bus import DynamixelBus
from neck_driver.control_table import HW_OVERLOAD, Reg
from neck_driver.errors import HardwareAlert, LimitError, ServoError, ServoTimeout


@pytest.fixture
def head(emulated):
    url, fake, clock = emulated()
    bus = DynamixelBus.open(url, retries=2)
    yield bus, fake, clock
    bus.close()


def _codes(fake, since=0):
    return [h.instruction.instruction for h in list(fake.history)[since:]]


def test_ping_gives_model_and_firmware(head):
    bus, fake, _ = head
    info = bus.ping(1)
    assert (info.id, info.model_number, info.firmware, info.baud) == (1, 1060, 48, 1_000_000)
    assert info.model == "xl430-w250"


def test_a_missing_servo_times_out_after_the_retries(head):
    bus, fake, _ = head
    with pytest.raises(ServoTimeout) as e:
        bus.ping(9)
    assert e.value.servo_id == 9 and isinstance(e.value, TimeoutError)
    assert bus.counters["timeouts"] == 3 and bus.counters["retries"] == 2


def test_scan_finds_every_servo_quickly(head):
    bus, fake, clock = head
    t0 = clock.now()
    found = bus.scan()
    assert [(s.id, s.model, s.model_number, s.firmware) for s in found] == \
        [(1, "xl430-w250", 1060, 48), (2, "xl430-w250", 1060, 48)]
    # 253 slots of a ping status (140 us) and the factory Return Delay (500 us); the SDK's
    # broadcastPing waits ~0.8 s
    assert clock.now() - t0 < 0.2
    t0 = clock.now()
    assert [s.id for s in bus.scan([2])] == [2]
    assert clock.now() - t0 < 0.002  # stops as soon as every wanted ID answered
    assert _codes(fake).count(p.PING) == 2


def test_scan_falls_back_to_per_id_pings_when_replies_are_garbled(head):
    bus, fake, _ = head
    fake.faults.garbage = 1.0
    found = bus.scan(range(5))
    assert [s.id for s in found] == [1, 2]
    assert _codes(fake).count(p.PING) > 1  # the broadcast, then IDs one by one


def test_scan_at_every_baud(emulated):
    from neck_driver.fake import EmulatedServo
    url, fake, _ = emulated([EmulatedServo(3, baud=57600), EmulatedServo(4, "xm430-w350")])
    with DynamixelBus.open(url) as bus:
        assert [s.id for s in bus.scan(range(8))] == [4]
        found = bus.scan_bauds(ids=range(8))
        assert sorted((s.id, s.baud, s.model) for s in found) == \
            [(3, 57600, "xl430-w250"), (4, 1_000_000, "xm430-w350")]
        assert bus.baud == 1_000_000


def test_read_and_write_by_register_with_signed_decoding(head):
    bus, fake, _ = head
    bus.write(1, Reg.HOMING_OFFSET, -100)
    assert bus.read(1, Reg.HOMING_OFFSET) == -100
    assert fake.servo(1).get(Reg.HOMING_OFFSET) == -100
    bus.write(2, Reg.LED, 1)
    regs = bus.read_regs(2, Reg.TORQUE_ENABLE, Reg.HARDWARE_ERROR_STATUS)
    assert regs[Reg.LED] == 1 and regs[Reg.TORQUE_ENABLE] == 0


def test_nothing_out_of_range_is_sent(head):
    bus, fake, _ = head
    bus.ping(1)
    n = len(fake.history)
    for reg, value in ((Reg.LED, 2), (Reg.PROFILE_VELOCITY, 40000), (Reg.RETURN_DELAY_TIME, -1),
                       (Reg.LED, 0.5), (Reg.PRESENT_POSITION, 0), (Reg.BUS_WATCHDOG, 128)):
        with pytest.raises(LimitError) as e:
            bus.write(1, reg, value)
        assert e.value.servo_id == 1
    with pytest.raises(LimitError):
        bus.sync_write_regs({1: {Reg.PROFILE_ACCELERATION: 0, Reg.PROFILE_VELOCITY: -1,
                                 Reg.GOAL_POSITION: 0}})
    assert len(fake.history) == n


def test_eeprom_write_with_torque_on_is_an_access_error(head):
    bus, fake, _ = head
    bus.write(1, Reg.TORQUE_ENABLE, 1)
    with pytest.raises(ServoError) as e:
        bus.write(1, Reg.RETURN_DELAY_TIME, 0)
    assert e.value.error == p.ERR_ACCESS and e.value.servo_id == 1
    assert bus.counters["servo_errors"] == 1


@pytest.mark.parametrize("fast", [False, True])
def test_sync_read_keeps_each_servos_error_byte(head, fast):
    bus, fake, _ = head
    bus.scan([1, 2])
    fake.servo(2).trip_alert(HW_OVERLOAD)
    alerts = []
    bus.on_alert = lambda sid, flags: alerts.append((sid, flags))
    replies = bus.sync_read((1, 2), 132, 4, fast=fast)
    assert not replies[1].alert and replies[2].alert
    assert int.from_bytes(replies[2].data, "little", signed=True) == 2048  # data still valid
    assert bus.alerts == {2: HW_OVERLOAD} and alerts == [(2, HW_OVERLOAD)]
    code = p.FAST_SYNC_READ if fast else p.SYNC_READ
    assert code in _codes(fake)
    bus.sync_read((1, 2), 132, 4, fast=fast)
    assert bus.counters["alerts"] == 1  # decoded once while it stays latched


def test_alerts_can_be_raised_instead_of_reported(emulated):
    url, fake, _ = emulated()
    with DynamixelBus.open(url, raise_alerts=True) as bus:
        fake.servo(1).trip_alert(HW_OVERLOAD)
        with pytest.raises(HardwareAlert) as e:
            bus.read(1, Reg.PRESENT_POSITION)
        assert e.value.servo_id == 1 and e.value.flags == HW_OVERLOAD
        assert e.value.names == ("overload",)


def test_fast_sync_read_is_used_only_where_the_firmware_has_it(emulated):
    from neck_driver.fake import EmulatedServo
    url, fake, _ = emulated([EmulatedServo(1, firmware=44), EmulatedServo(2)])
    with DynamixelBus.open(url) as bus:
        bus.scan([1, 2])
        bus.sync_read((1, 2), 122, 25)
        assert _codes(fake)[-1] == p.SYNC_READ
        bus.sync_read((2,), 122, 25)
        assert _codes(fake)[-1] == p.FAST_SYNC_READ


def test_fast_sync_read_falls_back_and_names_the_missing_servo(head):
    bus, fake, _ = head
    bus.scan([1, 2])
    fake.vanish(2)
    with pytest.raises(ServoTimeout) as e:
        bus.sync_read((1, 2), 122, 25)
    assert e.value.servo_id == 2
    assert bus.counters["fast_fallbacks"] == 1
    fake.restore(2)
    assert set(bus.sync_read((1, 2), 122, 25)) == {1, 2}


@pytest.mark.parametrize("fault,counter", [("drop", "timeouts"), ("corrupt", "corrupt"),
                                            ("truncate", None), ("garbage", None)])
def test_communication_errors_are_retried_and_counted(emulated, fault, counter):
    url, fake, _ = emulated(seed=7)
    with DynamixelBus.open(url, retries=6) as bus:
        bus.scan([1, 2])
        setattr(fake.faults, fault, 0.25)
        for _ in range(40):
            assert bus.read(1, Reg.PRESENT_POSITION) == 2048
            assert set(bus.sync_read((1, 2), 122, 25)) == {1, 2}
        if counter:
            assert bus.counters[counter] > 0
        if fault in ("drop", "corrupt", "truncate"):
            assert bus.counters["retries"] > 0


def test_the_port_lock_is_free_after_a_failed_transaction(head):
    bus, fake, _ = head
    with pytest.raises(ServoTimeout):
        bus.ping(7)
    got = []

    def grab():
        ok = bus.port.lock.acquire(timeout=1.0)
        got.append(ok)
        if ok:
            bus.port.lock.release()

    t = threading.Thread(target=grab)
    t.start()
    t.join()
    assert got == [True] and bus.port.is_using is False
    assert bus.ping(1).id == 1


def test_reboot_clears_a_latched_alert(head):
    bus, fake, clock = head
    fake.servo(1).trip_alert(HW_OVERLOAD)
    assert bus.hardware_error(1) == HW_OVERLOAD
    bus.read(1, Reg.PRESENT_POSITION)
    assert bus.alerts == {1: HW_OVERLOAD}
    bus.reboot(1)
    bus.wait_for(1, clock=clock)
    assert bus.hardware_error(1) == 0 and bus.alerts == {}


def test_factory_reset_and_set_baud(head):
    bus, fake, clock = head
    bus.write(1, Reg.RETURN_DELAY_TIME, 0)
    bus.factory_reset(1, 0x02)  # all but ID and baud
    bus.wait_for(1, clock=clock)
    assert bus.read(1, Reg.RETURN_DELAY_TIME) == 250
    with pytest.raises(LimitError):
        bus.factory_reset(1, 0x07)
    with pytest.raises(LimitError):
        bus.set_baud(1, 12345)
    bus.set_baud(2, 57600)
    with pytest.raises(ServoTimeout):
        bus.ping(2)  # still listening at 1 Mbps
    bus.port.setBaudRate(57600)
    assert bus.ping(2).baud == 57600


def test_reads_with_a_wrong_length_or_error_status_are_typed(head):
    bus, fake, _ = head
    with pytest.raises(ServoError) as e:
        bus.read_block(1, 140, 20)  # past the control table: Access Error
    assert e.value.error == p.ERR_ACCESS
    with pytest.raises(ServoError):
        bus.read_block(1, 300, 1)
