"""What the instructions addressed to one servo do: decode their parameters, act, answer.

Functions over an ``EmulatedServo``'s public operations; the instructions that involve
several servos or the line are ``bus``'s (``group`` for sync and bulk).

Where the e-manual is silent: a status that carries an error carries no data. Action
without a registered instruction answers Instruction Error (the e-manual's definition of
that error). Clear with the wrong key answers Instruction Error, and Result Fail while a
profile runs. Factory Reset is refused (Access Error) while torque is on, like any EEPROM
write; an unknown option is a Data Range Error; a broadcast Factory Reset 0xFF is ignored
(the e-manual: reset-all is never carried out on the broadcast ID). Reboot and Factory
Reset answer first (with the alert bit if one is latched), then act.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from neck_driver import protocol as p

if TYPE_CHECKING:
    from neck_driver.fake.servo import EmulatedServo

_CLEAR_KEY = b"\x01\x44\x58\x4c\x22"
_READS = (p.READ, p.SYNC_READ, p.BULK_READ, p.FAST_SYNC_READ, p.FAST_BULK_READ)
_RESET_OPTIONS = (0xFF, 0x01, 0x02)


def _u16(buf: bytes, i: int) -> int:
    return buf[i] | buf[i + 1] << 8


def answers(status_level: int, instruction: int) -> bool:
    """Whether Status Return Level lets a servo answer ``instruction`` (ping: always)."""
    if instruction == p.PING:
        return True
    return status_level >= 2 or (status_level == 1 and instruction in _READS)


def ping_params(servo: EmulatedServo) -> bytes:
    """Model Number (2 bytes) and Firmware Version: a ping's status parameters."""
    return bytes(servo.memory.mem[0:2]) + bytes((servo.firmware,))   # Model Number at 0


def execute(servo: EmulatedServo, inst: p.Instruction, t: float) -> tuple[int, bytes] | None:
    """Run an instruction addressed to ``servo``: (error number, params) of its status, or
    None when there is nothing to answer. Broadcast effects are ``execute_broadcast``'s."""
    servo.sync(t)
    servo.touch(t)
    code, params = inst.instruction, inst.params
    if code == p.PING:
        return 0, ping_params(servo)
    if code == p.READ:
        if len(params) != 4:
            return p.ERR_DATA_LENGTH, b""
        err, data = servo.read_block(_u16(params, 0), _u16(params, 2), t)
        return err, data or b""
    if code == p.WRITE:
        if len(params) < 3:
            return p.ERR_DATA_LENGTH, b""
        return servo.write_block(_u16(params, 0), params[2:], t), b""
    if code == p.REG_WRITE:
        return _reg_write(servo, params), b""
    if code == p.ACTION:
        if params:
            return p.ERR_DATA_LENGTH, b""
        done = servo.action(t)
        return (p.ERR_INSTRUCTION if done is None else done), b""
    if code == p.REBOOT:
        if params:
            return p.ERR_DATA_LENGTH, b""
        return 0, b""  # the reboot itself happens after the status (after_status)
    if code == p.FACTORY_RESET:
        if len(params) != 1:
            return p.ERR_DATA_LENGTH, b""
        if params[0] not in _RESET_OPTIONS:
            return p.ERR_DATA_RANGE, b""
        return (p.ERR_ACCESS if servo.torque else 0), b""
    if code == p.CLEAR:
        return _clear(servo, params, t), b""
    return p.ERR_INSTRUCTION, b""


def after_status(servo: EmulatedServo, inst: p.Instruction, error: int, t: float) -> None:
    """What a servo does once its status is on the wire: reboot, reset, new ID/baud."""
    if error == 0 and inst.instruction == p.REBOOT:
        servo.reboot(t)
    elif error == 0 and inst.instruction == p.FACTORY_RESET:
        servo.factory_reset(inst.params[0], t)
    servo.commit()


def execute_broadcast(servo: EmulatedServo, inst: p.Instruction, t: float) -> None:
    """A broadcast write-type instruction (no status)."""
    servo.sync(t)
    servo.touch(t)
    code, params = inst.instruction, inst.params
    if code == p.WRITE and len(params) >= 3:
        servo.write_block(_u16(params, 0), params[2:], t)
    elif code == p.REG_WRITE:
        _reg_write(servo, params)
    elif code == p.ACTION:
        servo.action(t)
    elif code == p.REBOOT and not params:
        servo.reboot(t)
    elif code == p.FACTORY_RESET and len(params) == 1 and params[0] in (0x01, 0x02) \
            and not servo.torque:
        servo.factory_reset(params[0], t)
    elif code == p.CLEAR:
        _clear(servo, params, t)
    servo.commit()


def _reg_write(servo: EmulatedServo, params: bytes) -> int:
    if len(params) < 3:
        return p.ERR_DATA_LENGTH
    return servo.register_write(_u16(params, 0), params[2:])


def _clear(servo: EmulatedServo, params: bytes, t: float) -> int:
    if len(params) != 5:
        return p.ERR_DATA_LENGTH
    if params != _CLEAR_KEY:
        return p.ERR_INSTRUCTION
    if servo.profile_ongoing(t):
        return p.ERR_RESULT_FAIL
    servo.drop_turns(t)
    return 0
