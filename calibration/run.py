"""The whole calibration in order, unattended (``neck calibrate --auto --output FILE``), for a
head already on one bus with two distinct IDs. It returns the configuration and record and
never writes the file (``docs/design.md``, Calibration: the unattended run).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from neck_driver.bus import DynamixelBus, ServoInfo
from neck_driver.clock import Clock
from neck_driver.config import JOINTS, BusConfig, HeadConfig
from neck_driver.control_table import MODELS, Reg
from neck_driver.units import RAD_S_PER_VELOCITY_UNIT

from . import record as rec
from .direction import assumed
from .errors import CalibrationError
from .interaction import Interaction, Progress
from .ranges import DEFAULT_MARGIN_DEG, ProbeSettings, RangeResult, probe_range
from .servo_io import head_ios, preserved
from .setup import FoundServo, check_models, find_servos, setup_found
from .timing import measure_timing
from .verify import Check, verify_head
from .zero import calibrate_zero

STEP = "auto"


@dataclass
class Calibrated:
    config: HeadConfig
    record: dict
    checks: list[Check]
    ranges: RangeResult | None = None   # the probe's result: e.g. ends without a stop

    @property
    def ok(self) -> bool:
        return all(c.ok for c in self.checks)


def servo_record(info: ServoInfo | FoundServo, baud: int | None = None) -> dict:
    m = MODELS.get(info.model_number)
    return {"id": info.id, "model": m.name if m else None, "model_number": info.model_number,
            "firmware": info.firmware, "baud": baud if baud is not None else info.baud}


def with_servos(cfg: HeadConfig, servos: dict[str, FoundServo], baud: int) -> HeadConfig:
    """``cfg`` for these servos: their IDs and models, the baud; a max_velocity beyond a new
    model's Velocity Limit is lowered to it."""
    new = {}
    for name in JOINTS:
        s, j = servos[name], cfg.joint(name)
        model = MODELS[s.model_number]
        vmax = round(model.velocity_limit * RAD_S_PER_VELOCITY_UNIT, 3)
        new[name] = replace(j, id=s.id, model=model.name,
                            max_velocity=min(j.max_velocity, vmax))
    bus = replace(cfg.bus, baud=baud) if isinstance(cfg.bus, BusConfig) else cfg.bus
    return replace(cfg, bus=bus, pan=new["pan"], tilt=new["tilt"])


def eeprom_settings(table) -> tuple[Reg, ...]:
    """The EEPROM registers a calibration may change: every writable one but the bus
    identity (ID, Baud Rate, Protocol Type), which setup owns."""
    return tuple(r.reg for r in sorted(table, key=lambda r: r.address)
                 if r.eeprom and r.writable
                 and r.reg not in (Reg.ID, Reg.BAUD_RATE, Reg.PROTOCOL_TYPE))


def calibrate_all(bus: DynamixelBus, ia: Interaction, clock: Clock, *, template: HeadConfig,
                  margin_deg: float = DEFAULT_MARGIN_DEG, baud: int | None = None,
                  settings: ProbeSettings | None = None) -> Calibrated:
    """Every step in order without questions (``ia`` still gets progress and readouts)."""
    settings = settings if settings is not None else ProbeSettings()
    baud = baud or template.bus.baud
    found = find_servos(bus, ia)
    check_models(found)
    if len(found) != 2 or any(s.shared for s in found) or len({s.id for s in found}) != 2:
        raise CalibrationError(
            "--auto needs the two servos of the head on the bus with distinct IDs; found "
            + ("; ".join(s.describe() + (" (shared ID)" if s.shared else "") for s in found)
               or "none")
            + ". Run `neck calibrate setup` first", step=STEP)
    by_id = {s.id: s for s in found}
    if {template.pan.id, template.tilt.id} == set(by_id):
        ids = {"pan": template.pan.id, "tilt": template.tilt.id}
    else:
        lo, hi = sorted(by_id)
        ids = {"pan": lo, "tilt": hi}
    ia.report(Progress(STEP, f"pan is ID {ids['pan']}, tilt is ID {ids['tilt']}"))
    setup = setup_found(bus, ia, clock, found, ids, baud)
    if setup is None:
        raise CalibrationError("setup was declined", step=STEP)
    record = rec.new_record()
    rec.stamp(record, "setup", setup.record())
    for name in JOINTS:
        rec.stamp(record, "servo", servo_record(setup.servos[name], baud), name)
    cfg = with_servos(template, setup.servos, baud)

    ios = head_ios(bus, cfg, clock)
    kept = eeprom_settings(ios["pan"].table)
    # The steps below write EEPROM as they go (zero: Homing Offset and limits, range:
    # limits, timing: the file's settings). Until the last of them succeeded none of it
    # is kept: an error or a signal puts every EEPROM setting back as setup left it.
    with preserved(list(ios.values()), kept) as saved:
        zero = calibrate_zero(bus, cfg, ia, clock)
        cfg = zero.apply(cfg)
        direction = assumed(cfg)
        ranges = probe_range(bus, cfg, ia, clock, margin_deg=margin_deg, settings=settings)
        cfg = ranges.apply(cfg)
        timing = measure_timing(bus, cfg, ia, clock)
        cfg = timing.apply(cfg)
        for name in JOINTS:
            rec.stamp(record, "zero", zero.joints[name].record(), name)
            rec.stamp(record, "direction", direction.joints[name].record(), name)
            rec.stamp(record, "range", ranges.joints[name].record(), name)
            rec.stamp(record, "timing", timing.joints[name].record(), name)
        ia.report(Progress(STEP, "verifying the head against the new configuration"))
        checks = verify_head(bus, cfg, record, clock, ia, check_timing=False)
        rec.stamp(record, "verify", {"ok": all(c.ok for c in checks),
                                     "checks": len(checks),
                                     "failed": [c.message for c in checks if not c.ok]})
        if all(c.ok for c in checks):   # else no file is written: the servos go back too
            for snap in saved.values():
                for reg in kept:
                    snap.pop(reg)
    return Calibrated(cfg, record, checks, ranges)


__all__ = ["Calibrated", "calibrate_all", "servo_record", "with_servos"]
