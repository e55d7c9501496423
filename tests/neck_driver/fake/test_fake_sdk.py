"""The real dynamixel_sdk against fake://: every instruction and every error the model makes."""

from __future__ import annotations

from dynamixel_sdk import (
    COMM_RX_CORRUPT,
    COMM_RX_TIMEOUT,
    COMM_SUCCESS,
    GroupBulkRead,
    GroupBulkWrite,
    GroupSyncRead,
    GroupSyncWrite,
)

from neck_driver import protocol as p
from neck_driver.control_table import Reg
from neck_driver.fake import EmulatedServo

TORQUE, GOAL, PRESENT = 64, 116, 132
ERR_INSTRUCTION, ERR_CRC, ERR_RANGE, ERR_LENGTH, ERR_LIMIT, ERR_ACCESS = 2, 3, 4, 5, 6, 7


def raw_exchange(port, ph, packet: bytes):
    """Send raw bytes and read one status with the SDK's own receiver."""
    port.clearPort()
    port.writePort(packet)
    port.setPacketTimeout(100)
    return ph.rxPacket(port, False)


# ------------------------------------------------------------------ ping, read, write
def test_ping_and_broadcast_ping(dxl):
    bus, port, ph = dxl
    assert ph.ping(port, 1) == (1060, COMM_SUCCESS, 0)
    assert ph.ping(port, 2) == (1060, COMM_SUCCESS, 0)
    assert ph.ping(port, 3)[1] == COMM_RX_TIMEOUT
    assert ph.broadcastPing(port) == ({1: [1060, 48], 2: [1060, 48]}, COMM_SUCCESS)


def test_xm430_answers_with_its_model_number_and_current_register(make_bus, sdk):
    bus, url = make_bus(EmulatedServo(5, "xm430-w350", return_delay=0))
    port, ph = sdk(url)
    assert ph.ping(port, 5) == (1020, COMM_SUCCESS, 0)
    assert ph.read2ByteTxRx(port, 5, 126) == (0, COMM_SUCCESS, 0)   # Present Current
    assert ph.read4ByteTxRx(port, 5, 44) == (200, COMM_SUCCESS, 0)  # Velocity Limit


def test_reads_and_writes_of_every_size(dxl):
    bus, port, ph = dxl
    assert ph.write1ByteTxRx(port, 1, 65, 1) == (COMM_SUCCESS, 0)              # LED
    assert ph.read1ByteTxRx(port, 1, 65) == (1, COMM_SUCCESS, 0)
    assert ph.write2ByteTxRx(port, 1, 84, 900) == (COMM_SUCCESS, 0)            # P gain
    assert ph.read2ByteTxRx(port, 1, 84) == (900, COMM_SUCCESS, 0)
    assert ph.write4ByteTxRx(port, 1, 112, 77) == (COMM_SUCCESS, 0)            # Profile Vel
    assert ph.read4ByteTxRx(port, 1, 112) == (77, COMM_SUCCESS, 0)
    assert ph.read2ByteTxRx(port, 1, 0) == (1060, COMM_SUCCESS, 0)
    assert ph.read1ByteTxRx(port, 1, 6) == (48, COMM_SUCCESS, 0)


def test_a_read_may_span_registers_and_reserved_gaps(dxl):
    bus, port, ph = dxl
    data, result, error = ph.readTxRx(port, 1, 0, 147)         # the whole table
    assert (result, error, len(data)) == (COMM_SUCCESS, 0, 147)
    assert data[0] | data[1] << 8 == 1060 and data[7] == 1 and data[8] == 3
    assert data[14:20] == [0] * 6                                # reserved
    assert data[132] | data[133] << 8 == 2048


def test_signed_registers_round_trip(dxl):
    bus, port, ph = dxl
    assert ph.write4ByteTxRx(port, 1, 20, -500 & 0xFFFFFFFF) == (COMM_SUCCESS, 0)
    assert bus[1].get(Reg.HOMING_OFFSET) == -500
    assert ph.read4ByteTxRx(port, 1, 20)[0] == -500 & 0xFFFFFFFF


# ------------------------------------------------------------------ errors
def test_read_only_register_is_an_access_error(dxl):
    bus, port, ph = dxl
    assert ph.write2ByteTxRx(port, 1, 0, 1020) == (COMM_SUCCESS, ERR_ACCESS)   # Model Number
    assert ph.write4ByteTxRx(port, 1, PRESENT, 5) == (COMM_SUCCESS, ERR_ACCESS)
    assert ph.read2ByteTxRx(port, 1, 0)[0] == 1060


def test_eeprom_is_locked_while_torque_is_on(dxl):
    bus, port, ph = dxl
    assert ph.write1ByteTxRx(port, 1, TORQUE, 1) == (COMM_SUCCESS, 0)
    assert ph.write4ByteTxRx(port, 1, 48, 3000) == (COMM_SUCCESS, ERR_ACCESS)   # Max Pos Limit
    assert ph.write1ByteTxRx(port, 1, 11, 4) == (COMM_SUCCESS, ERR_ACCESS)      # Operating Mode
    assert ph.read4ByteTxRx(port, 1, 48)[0] == 4095
    assert ph.write1ByteTxRx(port, 1, TORQUE, 0) == (COMM_SUCCESS, 0)
    assert ph.write4ByteTxRx(port, 1, 48, 3000) == (COMM_SUCCESS, 0)
    assert ph.read4ByteTxRx(port, 1, 48)[0] == 3000


def test_undefined_addresses_are_access_errors(dxl):
    bus, port, ph = dxl
    assert ph.write1ByteTxRx(port, 1, 14, 1) == (COMM_SUCCESS, ERR_ACCESS)   # reserved
    rx, result = raw_exchange(port, ph, p.encode_instruction(1, p.READ, p.u16(146) + p.u16(4)))
    assert result == COMM_SUCCESS and rx == list(p.encode_status(1, ERR_ACCESS))  # no data


def test_values_outside_the_range_are_data_range_errors(dxl):
    bus, port, ph = dxl
    assert ph.write1ByteTxRx(port, 1, 7, 253) == (COMM_SUCCESS, ERR_RANGE)      # ID
    assert ph.write1ByteTxRx(port, 1, 11, 0) == (COMM_SUCCESS, ERR_RANGE)       # no current mode on XL430
    assert ph.write1ByteTxRx(port, 1, 68, 3) == (COMM_SUCCESS, ERR_RANGE)       # Status Return Level
    assert ph.write4ByteTxRx(port, 1, 112, 40000) == (COMM_SUCCESS, ERR_RANGE)  # Profile Velocity
    assert ph.read1ByteTxRx(port, 1, 7)[0] == 1


def test_goal_outside_position_limits_is_a_data_limit_error_and_ignored(dxl, clock):
    bus, port, ph = dxl
    ph.write4ByteTxRx(port, 1, 48, 3000)
    ph.write4ByteTxRx(port, 1, 52, 1000)
    ph.write1ByteTxRx(port, 1, TORQUE, 1)
    assert ph.write4ByteTxRx(port, 1, GOAL, 3500) == (COMM_SUCCESS, ERR_LIMIT)
    assert ph.write4ByteTxRx(port, 1, GOAL, 999) == (COMM_SUCCESS, ERR_LIMIT)
    clock.advance(1)
    assert ph.read4ByteTxRx(port, 1, GOAL)[0] == 2048
    assert ph.read4ByteTxRx(port, 1, PRESENT)[0] == 2048
    assert ph.write4ByteTxRx(port, 1, GOAL, 3000) == (COMM_SUCCESS, 0)
    assert [g.goal for g in bus.goal_history] == [3000]
    # Goal Velocity beyond Velocity Limit is a Data Limit Error too.
    assert ph.write4ByteTxRx(port, 1, 104, 300) == (COMM_SUCCESS, ERR_LIMIT)


def test_partial_register_is_a_data_length_error(dxl):
    bus, port, ph = dxl
    assert ph.write2ByteTxRx(port, 1, GOAL, 100) == (COMM_SUCCESS, ERR_LENGTH)
    assert ph.write1ByteTxRx(port, 1, 119, 1) == (COMM_SUCCESS, ERR_LENGTH)
    # A write with no data and a read with the wrong parameter count.
    assert raw_exchange(port, ph, p.encode_instruction(1, p.WRITE, p.u16(65)))[0][8] == ERR_LENGTH
    assert raw_exchange(port, ph, p.encode_instruction(1, p.READ, b"\x84\x00"))[0][8] == ERR_LENGTH


def test_unknown_instruction_is_an_instruction_error(dxl):
    bus, port, ph = dxl
    tx = [0] * 10
    tx[4], tx[5], tx[6], tx[7] = 1, 3, 0, 0x77
    rx, result, error = ph.txRxPacket(port, tx)
    assert (result, error) == (COMM_SUCCESS, ERR_INSTRUCTION)


def test_action_without_reg_write_is_an_instruction_error(dxl):
    bus, port, ph = dxl
    rx, result = raw_exchange(port, ph, p.encode_instruction(1, p.ACTION))
    assert result == COMM_SUCCESS and rx[8] == ERR_INSTRUCTION


def test_bad_crc_is_answered_with_crc_error_by_the_addressed_servo(dxl):
    bus, port, ph = dxl
    packet = bytearray(p.encode_instruction(1, p.WRITE, p.u16(65) + b"\x01"))
    packet[-1] ^= 0x55
    rx, result = raw_exchange(port, ph, bytes(packet))
    assert result == COMM_SUCCESS and rx == list(p.encode_status(1, ERR_CRC))
    assert bus[1].get(Reg.LED) == 0
    assert bus.corrupt_instructions == 1
    # Broadcast packets with a bad CRC are dropped silently.
    packet = bytearray(p.encode_instruction(0xFE, p.PING))
    packet[-2] ^= 1
    assert raw_exchange(port, ph, bytes(packet))[1] == COMM_RX_TIMEOUT


def test_clear_while_moving_is_result_fail(dxl, clock):
    bus, port, ph = dxl
    ph.write1ByteTxRx(port, 1, TORQUE, 1)
    ph.write4ByteTxRx(port, 1, GOAL, 4000)
    assert ph.clearMultiTurn(port, 1) == (COMM_SUCCESS, 1)
    clock.advance(2)
    assert ph.clearMultiTurn(port, 1) == (COMM_SUCCESS, 0)


# ------------------------------------------------------------------ status return, ids
def test_status_return_level(dxl):
    bus, port, ph = dxl
    # The new level already decides whether this very write is answered.
    assert ph.write1ByteTxRx(port, 1, 68, 1)[0] == COMM_RX_TIMEOUT
    assert ph.write1ByteTxRx(port, 1, 65, 1)[0] == COMM_RX_TIMEOUT     # write: no status
    assert ph.read1ByteTxRx(port, 1, 65) == (1, COMM_SUCCESS, 0)         # read: status
    ph.write1ByteTxOnly(port, 1, 68, 0)
    assert ph.read1ByteTxRx(port, 1, 65)[1] == COMM_RX_TIMEOUT          # read: none
    assert ph.ping(port, 1) == (1060, COMM_SUCCESS, 0)                  # ping: always


def test_id_change_takes_effect_after_the_status(dxl):
    bus, port, ph = dxl
    port.clearPort()
    assert ph.write1ByteTxRx(port, 1, 7, 9) == (COMM_SUCCESS, 0)        # answered as ID 1
    assert ph.ping(port, 1)[1] == COMM_RX_TIMEOUT
    assert ph.ping(port, 9) == (1060, COMM_SUCCESS, 0)


def test_baud_change_takes_effect_after_the_status_and_mismatch_is_silence(dxl):
    bus, port, ph = dxl
    assert ph.write1ByteTxRx(port, 1, 8, 1) == (COMM_SUCCESS, 0)        # 57600, answered at 1M
    assert ph.ping(port, 1)[1] == COMM_RX_TIMEOUT
    assert ph.ping(port, 2)[1] == COMM_SUCCESS
    assert port.setBaudRate(57600)
    assert ph.ping(port, 1) == (1060, COMM_SUCCESS, 0)
    assert ph.ping(port, 2)[1] == COMM_RX_TIMEOUT


def test_secondary_id_obeys_without_answering(dxl):
    bus, port, ph = dxl
    ph.write1ByteTxRx(port, 1, 12, 20)
    ph.write1ByteTxRx(port, 2, 12, 20)
    assert ph.write1ByteTxRx(port, 20, 65, 1)[0] == COMM_RX_TIMEOUT
    assert bus[1].get(Reg.LED) == 1 and bus[2].get(Reg.LED) == 1


def test_broadcast_write_gets_no_status(dxl):
    bus, port, ph = dxl
    assert ph.write1ByteTxRx(port, 0xFE, 65, 1) == (COMM_SUCCESS, 0)
    assert port.getBytesAvailable() == 0
    assert bus[1].get(Reg.LED) == 1 and bus[2].get(Reg.LED) == 1


# ------------------------------------------------------------------ reg write / action
def test_reg_write_then_action(dxl, clock):
    bus, port, ph = dxl
    for sid in (1, 2):
        ph.write1ByteTxRx(port, sid, TORQUE, 1)
        assert ph.regWriteTxRx(port, sid, GOAL, 4, list(p.u32(3000))) == (COMM_SUCCESS, 0)
        assert ph.read1ByteTxRx(port, sid, 69)[0] == 1
    assert ph.read4ByteTxRx(port, 1, GOAL)[0] == 2048      # not yet applied
    assert ph.action(port, 0xFE) == COMM_SUCCESS            # both at once
    assert ph.read1ByteTxRx(port, 1, 69)[0] == 0
    assert [(g.servo_id, g.goal) for g in bus.goal_history] == [(1, 3000), (2, 3000)]
    assert bus[1].arrival_time == bus[2].arrival_time


def test_reg_write_with_a_bad_value_is_refused_at_once(dxl):
    bus, port, ph = dxl
    assert ph.regWriteTxRx(port, 1, 7, 1, [253]) == (COMM_SUCCESS, ERR_RANGE)
    assert ph.read1ByteTxRx(port, 1, 69)[0] == 0


# ------------------------------------------------------------------ groups
def test_group_sync_write_and_sync_read(dxl, clock):
    bus, port, ph = dxl
    for sid in (1, 2):
        ph.write1ByteTxRx(port, sid, TORQUE, 1)
    sw = GroupSyncWrite(port, ph, GOAL, 4)
    sw.addParam(1, list(p.u32(1000)))
    sw.addParam(2, list(p.u32(3000)))
    assert sw.txPacket() == COMM_SUCCESS
    clock.advance(1)
    sr = GroupSyncRead(port, ph, PRESENT, 4)
    sr.addParam(1)
    sr.addParam(2)
    assert sr.txRxPacket() == COMM_SUCCESS
    assert (sr.getData(1, PRESENT, 4), sr.getData(2, PRESENT, 4)) == (1000, 3000)
    assert [g[1:] for g in bus.goal_history] == [(1, 1000), (2, 3000)]


def test_fast_sync_read_matches_the_layout_the_sdk_expects(dxl, clock):
    bus, port, ph = dxl
    bus[1].move_by_hand(to=111)
    bus[2].move_by_hand(to=3999)
    sr = GroupSyncRead(port, ph, PRESENT, 4)
    sr.addParam(2)
    sr.addParam(1)
    assert sr.fastSyncRead() == COMM_SUCCESS
    assert (sr.getData(1, PRESENT, 4), sr.getData(2, PRESENT, 4)) == (111, 3999)
    reply = p.encode_fast_sync_reply([p.FastSlot(2, 0, p.u32(3999)), p.FastSlot(1, 0, p.u32(111))])
    port.clearPort()
    assert sr.fastSyncReadTxPacket() == COMM_SUCCESS
    assert bytes(port.ser.read(64)) == reply


def test_fast_sync_read_with_a_missing_servo_is_corrupt(dxl):
    bus, port, ph = dxl
    sr = GroupSyncRead(port, ph, PRESENT, 4)
    sr.addParam(1)
    sr.addParam(7)
    assert sr.fastSyncRead() == COMM_RX_CORRUPT


def test_bulk_read_and_bulk_write(dxl):
    bus, port, ph = dxl
    bw = GroupBulkWrite(port, ph)
    bw.addParam(1, 65, 1, [1])
    bw.addParam(2, 112, 4, list(p.u32(321)))
    assert bw.txPacket() == COMM_SUCCESS
    br = GroupBulkRead(port, ph)
    br.addParam(1, 65, 1)
    br.addParam(2, 112, 4)
    assert br.txRxPacket() == COMM_SUCCESS
    assert (br.getData(1, 65, 1), br.getData(2, 112, 4)) == (1, 321)
    assert br.fastBulkRead() == COMM_SUCCESS
    assert (br.getData(1, 65, 1), br.getData(2, 112, 4)) == (1, 321)


def test_sync_read_alert_bit_reaches_the_status(dxl):
    bus, port, ph = dxl
    bus[2].trip_alert(0x20)
    ph.syncReadTx(port, PRESENT, 4, [1, 2], 2, False)
    assert ph.readRx(port, 1, 4)[2] == 0
    assert ph.readRx(port, 2, 4)[2] == 0x80


# ------------------------------------------------------------------ reboot, reset, clear
def test_reboot_resets_ram_and_keeps_eeprom(dxl):
    bus, port, ph = dxl
    ph.write4ByteTxRx(port, 1, 48, 3500)        # EEPROM
    ph.write4ByteTxRx(port, 1, 112, 99)         # RAM
    ph.write1ByteTxRx(port, 1, TORQUE, 1)
    assert ph.reboot(port, 1) == (COMM_SUCCESS, 0)
    assert ph.read4ByteTxRx(port, 1, 48)[0] == 3500
    assert ph.read4ByteTxRx(port, 1, 112)[0] == 0
    assert ph.read1ByteTxRx(port, 1, TORQUE)[0] == 0


def test_factory_reset_options(dxl, sdk):
    bus, port, ph = dxl
    ph.write1ByteTxRx(port, 2, 9, 0)
    ph.write4ByteTxRx(port, 2, 48, 3500)
    assert ph.factoryReset(port, 2, 0x02) == (COMM_SUCCESS, 0)     # keeps ID and baud
    assert ph.read4ByteTxRx(port, 2, 48)[0] == 4095
    assert ph.read1ByteTxRx(port, 2, 9)[0] == 250                   # Return Delay back to 500 us
    assert ph.factoryReset(port, 2, 0x01) == (COMM_SUCCESS, 0)     # keeps ID, baud to 57600
    assert ph.ping(port, 2)[1] == COMM_RX_TIMEOUT
    port.setBaudRate(57600)
    assert ph.ping(port, 2)[1] == COMM_SUCCESS
    assert ph.factoryReset(port, 2, 0xFF) == (COMM_SUCCESS, 0)     # everything: ID 1 too
    assert ph.ping(port, 2)[1] == COMM_RX_TIMEOUT
    assert sorted(s.id for s in bus.servos) == [1, 1]
    assert ph.factoryReset(port, 1, 0x03)[1] in (0, ERR_RANGE)     # two ID-1 servos answer


def test_factory_reset_refused_with_torque_on_and_bad_option(dxl):
    bus, port, ph = dxl
    assert ph.factoryReset(port, 1, 0x07) == (COMM_SUCCESS, ERR_RANGE)
    ph.write1ByteTxRx(port, 1, TORQUE, 1)
    assert ph.factoryReset(port, 1, 0xFF) == (COMM_SUCCESS, ERR_ACCESS)
    assert ph.ping(port, 1)[1] == COMM_SUCCESS


def test_broadcast_factory_reset_all_is_ignored(dxl):
    bus, port, ph = dxl
    ph.write4ByteTxRx(port, 1, 48, 3500)
    port.writePort(p.encode_instruction(0xFE, p.FACTORY_RESET, b"\xff"))
    assert ph.read4ByteTxRx(port, 1, 48)[0] == 3500


def test_clear_multi_turn_drops_whole_turns(dxl):
    bus, port, ph = dxl
    ph.write1ByteTxRx(port, 1, 11, 4)                               # Extended Position
    bus[1].move_by_hand(to=4096 + 4096 + 100)
    assert ph.read4ByteTxRx(port, 1, PRESENT)[0] == 8292
    assert ph.clearMultiTurn(port, 1) == (COMM_SUCCESS, 0)
    assert ph.read4ByteTxRx(port, 1, PRESENT)[0] == 100
    assert bus[1].physical_position == 8292                         # the horn did not move


# ------------------------------------------------------------------ watchdog, tick
def test_bus_watchdog_stops_and_refuses_goals_until_cleared(dxl, clock):
    bus, port, ph = dxl
    ph.write1ByteTxRx(port, 1, TORQUE, 1)
    ph.write1ByteTxRx(port, 1, 98, 5)                                # 100 ms
    ph.write4ByteTxRx(port, 1, GOAL, 4000)
    clock.advance(0.09)
    assert ph.read1ByteTxRx(port, 1, 98)[0] == 5                     # traffic keeps it fed
    clock.advance(0.15)
    assert ph.read1ByteTxRx(port, 1, 98)[0] == 0xFF                  # expired: -1
    held = ph.read4ByteTxRx(port, 1, PRESENT)[0]
    clock.advance(1)
    assert ph.read4ByteTxRx(port, 1, PRESENT)[0] == held              # stopped
    assert ph.write4ByteTxRx(port, 1, GOAL, 2048) == (COMM_SUCCESS, ERR_RANGE)
    assert ph.write1ByteTxRx(port, 1, 98, 0) == (COMM_SUCCESS, 0)
    assert ph.write4ByteTxRx(port, 1, GOAL, 2048) == (COMM_SUCCESS, 0)


def test_realtime_tick_counts_milliseconds(dxl, clock):
    bus, port, ph = dxl
    clock.set(40.1234)
    assert ph.read2ByteTxRx(port, 1, 120)[0] == 40123 % 32768
