"""Step 2, ``zero``: the tick at which each joint looks straight ahead and level, stored in
Homing Offset where it takes effect, else as the file's ``zero_offset``; the limits are
rewritten in the new frame (``docs/design.md``, Calibration: zero). Torque ends as found.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

from neck_driver.bus import DynamixelBus
from neck_driver.clock import Clock
from neck_driver.config import HeadConfig, JointConfig
from neck_driver.control_table import DRIVE_REVERSE, MODE_POSITION, Reg
from neck_driver.units import CENTER_TICK, MAX_TICK, RAD_PER_TICK, ticks_to_rad

from .errors import Aborted, CalibrationError
from .interaction import Interaction, Progress
from .servo_io import ServoIO, connect_head, head_ios, preserved

STEP = "zero"
HOMING_OFFSET_REACH = 1024     # e-manual: the offsets single-turn Position mode applies
CHECK_TOLERANCE_TICKS = 2


@dataclass(frozen=True)
class JointZero:
    method: str              # "homing_offset" or "zero_offset"
    raw_ticks: int           # the straight pose in the servo's own ticks (no offset)
    homing_offset: int
    zero_offset: int
    present_after: int       # Present Position read back after writing
    residual_ticks: int      # present_after - (2048 + zero_offset): the check
    previous_homing_offset: int
    previous_zero_offset: int
    limit_ticks: tuple[int, int]
    min: float
    max: float

    def record(self) -> dict:
        return {"method": self.method, "raw_ticks": self.raw_ticks,
                "homing_offset": self.homing_offset, "zero_offset": self.zero_offset,
                "present_after": self.present_after, "residual_ticks": self.residual_ticks,
                "previous_homing_offset": self.previous_homing_offset,
                "previous_zero_offset": self.previous_zero_offset,
                "limit_ticks": list(self.limit_ticks)}


@dataclass(frozen=True)
class ZeroResult:
    joints: dict[str, JointZero] = field(default_factory=dict)

    def apply(self, cfg: HeadConfig) -> HeadConfig:
        """``cfg`` with the new zero_offset (and the range clamped into the new reach)."""
        return with_joints(cfg, {n: replace(cfg.joint(n), zero_offset=z.zero_offset,
                                            min=z.min, max=z.max)
                                 for n, z in self.joints.items()})


def with_joints(cfg: HeadConfig, joints: dict[str, JointConfig]) -> HeadConfig:
    """``cfg`` with new joint tables, its rest pose clamped into their ranges (the
    configuration refuses a rest pose outside them)."""
    pan, tilt = joints.get("pan", cfg.pan), joints.get("tilt", cfg.tilt)
    rest = cfg.rest
    if rest is not None:
        rest = (min(max(rest[0], pan.min), pan.max), min(max(rest[1], tilt.min), tilt.max))
    return replace(cfg, rest=rest, pan=pan, tilt=tilt)


def reach(reverse: bool, zero_offset: int) -> tuple[float, float]:
    """The joint angles (rad) single-turn Position mode can reach (ticks 0..4095)."""
    a = ticks_to_rad(0, reverse=reverse, zero_offset=zero_offset)
    b = ticks_to_rad(MAX_TICK, reverse=reverse, zero_offset=zero_offset)
    return (min(a, b), max(a, b))


def range_in_reach(j: JointConfig, zero_offset: int) -> tuple[float, float]:
    """``j``'s range clamped to what the new zero reaches (all of it if nothing is left)."""
    lo, hi = reach(j.reverse, zero_offset)
    a, b = max(j.min, lo), min(j.max, hi)
    if b - a < 4 * RAD_PER_TICK:
        a, b = lo, hi
    return a, b


def effective_homing_offset(io: ServoIO) -> int:
    offset = io.read(Reg.HOMING_OFFSET)
    if io.read(Reg.OPERATING_MODE) == MODE_POSITION and abs(offset) > HOMING_OFFSET_REACH:
        return 0
    return offset


def live_readout(ios: dict[str, ServoIO], cfg: HeadConfig, ia: Interaction, clock: Clock,
                 poll_s: float) -> None:
    """Readouts in degrees (of the present configuration) until the person is done."""
    while True:
        ia.readout({n: math.degrees(cfg.joint(n).units.to_rad(io.position()))
                    for n, io in ios.items()})
        if ia.should_stop():
            return
        clock.sleep(poll_s)


def calibrate_zero(bus: DynamixelBus, cfg: HeadConfig, ia: Interaction, clock: Clock, *,
                   poll_s: float = 0.05, tolerance_ticks: int = CHECK_TOLERANCE_TICKS
                   ) -> ZeroResult:
    """Torque off, live readout, confirmation, zero stored and checked (see the module)."""
    connect_head(bus, cfg)
    ios = head_ios(bus, cfg, clock)
    result: dict[str, JointZero] = {}
    kept = (Reg.DRIVE_MODE, Reg.HOMING_OFFSET, Reg.MIN_POSITION_LIMIT, Reg.MAX_POSITION_LIMIT)
    # On success only torque goes back as it was; on any error every register does.
    with preserved(list(ios.values()), kept) as saved:
        for io in ios.values():
            io.torque_off()
            drive = io.read(Reg.DRIVE_MODE)
            if drive & DRIVE_REVERSE:
                io.write_eeprom({Reg.DRIVE_MODE: drive & ~DRIVE_REVERSE})
        ia.report(Progress(STEP, "torque is off: place the head straight ahead and level by "
                                 "hand, then press Enter"))
        live_readout(ios, cfg, ia, clock, poll_s)
        if not ia.confirm("Is the head straight ahead and level? Its zero will be stored "
                          "here."):
            raise Aborted("zero not confirmed; nothing was changed", step=STEP)
        for name, io in ios.items():
            result[name] = _store_zero(io, cfg.joint(name), tolerance_ticks)
            z = result[name]
            ia.report(Progress(STEP, f"{name} zero stored as {z.method.replace('_', ' ')} "
                                     f"(residual {z.residual_ticks} ticks)", joint=name))
        for snap in saved.values():
            for reg in kept:
                snap.pop(reg)
    return ZeroResult(result)


def _store_zero(io: ServoIO, j: JointConfig, tolerance_ticks: int) -> JointZero:
    present = io.position()
    old = io.read(Reg.HOMING_OFFSET)
    actual = present - effective_homing_offset(io)
    if not 0 <= actual <= MAX_TICK:
        raise CalibrationError(f"the {io.joint} servo counts {actual} ticks, beyond one turn; "
                               f"reboot it (or power it off and on) and try again",
                               step=STEP, joint=io.joint, servo_id=io.id)
    offset = CENTER_TICK - actual
    if abs(offset) <= HOMING_OFFSET_REACH:
        method, homing, zero = "homing_offset", offset, 0
    else:
        method, homing, zero = "zero_offset", 0, max(-2047, min(2047, actual - CENTER_TICK))
    lo, hi = range_in_reach(j, zero)
    limits = replace(j, zero_offset=zero, min=lo, max=hi).units.tick_range(lo, hi)
    io.write_eeprom({Reg.HOMING_OFFSET: homing, Reg.MIN_POSITION_LIMIT: limits[0],
                     Reg.MAX_POSITION_LIMIT: limits[1]})
    after = io.position()
    residual = after - (CENTER_TICK + zero)
    if abs(residual) > tolerance_ticks:
        raise CalibrationError(f"the {io.joint} servo reads {after} after storing its zero, "
                               f"expected {CENTER_TICK + zero} (was the head moved?)",
                               step=STEP, joint=io.joint, servo_id=io.id)
    return JointZero(method, actual, homing, zero, after, residual, old, j.zero_offset,
                     limits, lo, hi)
