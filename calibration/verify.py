"""Step 6, ``verify``: does the head still match its file? Check by check, each naming what was
expected and found; the timing moves run only when everything else matched
(``docs/design.md``, Calibration: verify).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from neck_driver.bus import DynamixelBus
from neck_driver.clock import Clock
from neck_driver.config import JOINTS, HeadConfig
from neck_driver.control_table import BAUD_CODES, DRIVE_REVERSE, MODE_POSITION, Reg
from neck_driver.errors import CorruptPacket, NeckError, ServoTimeout
from neck_driver.units import RAD_PER_TICK

from .interaction import Interaction, Progress
from .servo_io import ServoIO, preserved
from .timing import measure_timing
from .zero import live_readout

STEP = "verify"


@dataclass(frozen=True)
class Check:
    name: str                 # e.g. "model", "max_position_limit", "timing_excess_s"
    joint: str | None
    ok: bool
    expected: Any = None
    found: Any = None
    message: str = ""

    def record(self) -> dict:
        return {"name": self.name, "joint": self.joint, "ok": self.ok,
                "expected": _plain(self.expected), "found": _plain(self.found),
                "message": self.message}


def _plain(v):
    return list(v) if isinstance(v, tuple) else v


def _cmp(checks: list[Check], name: str, joint: str | None, expected, found,
         ok: bool | None = None, why: str = "") -> bool:
    good = (expected == found) if ok is None else ok
    msg = f"{joint + ' ' if joint else ''}{name}: expected {expected!r}, found {found!r}"
    checks.append(Check(name, joint, good, expected, found,
                        (msg + (f" ({why})" if why and not good else "")) if not good
                        else f"{joint + ' ' if joint else ''}{name} = {found!r}"))
    return good


def verify_head(bus: DynamixelBus, cfg: HeadConfig, record: dict, clock: Clock,
                ia: Interaction | None = None, *, zero_tolerance_deg: float = 1.0,
                timing_tolerance_s: float = 0.03, check_timing: bool = True,
                check_pose: bool = False) -> list[Check]:
    """Every check (``docs/design.md``, Calibration: verify), in order; all ``ok`` means the
    head matches."""
    checks: list[Check] = []
    tol_ticks = max(1, round(math.radians(zero_tolerance_deg) / RAD_PER_TICK))
    alive: dict[str, ServoIO] = {}
    for name in JOINTS:
        j = cfg.joint(name)
        rec = record.get(name, {}) if isinstance(record, dict) else {}
        try:
            info = bus.ping(j.id)
        except (ServoTimeout, CorruptPacket):
            _cmp(checks, "answers", name, f"ID {j.id} at {bus.baud} bps", None, ok=False,
                 why="wrong ID or baud, power, cable")
            continue
        _cmp(checks, "answers", name, f"ID {j.id} at {bus.baud} bps",
             f"ID {j.id} at {bus.baud} bps")
        if not _cmp(checks, "model_number", name, j.model_number, info.model_number,
                    why=f"the file says {j.model}"):
            continue
        servo = rec.get("servo", {})
        if "firmware" in servo:
            _cmp(checks, "firmware", name, servo["firmware"], info.firmware,
                 why="another servo, or updated firmware: calibrate again")
        io = ServoIO(bus, j.id, clock, name)
        alive[name] = io
        try:
            _settings(checks, io, cfg, name, rec, tol_ticks)
        except NeckError as e:
            _cmp(checks, "readable", name, "registers", str(e), ok=False)
    if check_pose and len(alive) == len(JOINTS) and ia is not None:
        _pose(checks, alive, cfg, ia, clock, zero_tolerance_deg)
    if check_timing and len(alive) == len(JOINTS) and all(c.ok for c in checks):
        _timing(checks, bus, cfg, ia, clock, timing_tolerance_s)
    return checks


def _settings(checks, io: ServoIO, cfg: HeadConfig, name: str, rec: dict, tol_ticks: int):
    j = cfg.joint(name)
    _cmp(checks, "baud_rate", name, BAUD_CODES[cfg.bus.baud], io.read(Reg.BAUD_RATE))
    _cmp(checks, "return_delay_time", name, 0, io.read(Reg.RETURN_DELAY_TIME))
    _cmp(checks, "operating_mode", name, MODE_POSITION, io.read(Reg.OPERATING_MODE))
    _cmp(checks, "drive_mode_reverse", name, 0, io.read(Reg.DRIVE_MODE) & DRIVE_REVERSE,
         why="directions are the file's `reverse`")
    lo, hi = j.units.tick_range(j.min, j.max)
    _cmp(checks, "min_position_limit", name, lo, io.read(Reg.MIN_POSITION_LIMIT))
    _cmp(checks, "max_position_limit", name, hi, io.read(Reg.MAX_POSITION_LIMIT))
    zero = rec.get("zero")
    if zero:
        found = io.read(Reg.HOMING_OFFSET)
        want = zero.get("homing_offset", 0)
        _cmp(checks, "homing_offset", name, want, found, ok=abs(found - want) <= tol_ticks)
        _cmp(checks, "zero_offset", name, zero.get("zero_offset", 0), j.zero_offset,
             why="the file was edited after calibration")


def _pose(checks, ios, cfg, ia, clock, tol_deg):
    with preserved(list(ios.values()), []):
        for io in ios.values():
            io.torque_off()
        ia.report(Progress(STEP, "torque is off: place the head straight ahead and level, "
                                 "then press Enter"))
        live_readout(ios, cfg, ia, clock, 0.05)
        for name, io in ios.items():
            deg = math.degrees(cfg.joint(name).units.to_rad(io.position()))
            _cmp(checks, "zero_pose_deg", name, 0.0, round(deg, 2), ok=abs(deg) <= tol_deg)


def _timing(checks, bus, cfg, ia, clock, tol_s):
    from .interaction import Unattended

    result = measure_timing(bus, cfg, ia or Unattended(), clock, sizes_deg=(15.0, 45.0))
    for name, t in result.joints.items():
        want = cfg.joint(name).timing_excess_s
        tol = max(tol_s, 0.5 * want)
        _cmp(checks, "timing_excess_s", name, round(want, 4), round(t.excess_s, 4),
             ok=abs(t.excess_s - want) <= tol)
