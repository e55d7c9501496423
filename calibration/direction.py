"""Step 3, ``direction``: does a positive angle turn the head left (pan) and up (tilt)? A small
slow move per joint and the person's answer; a reversed joint gets ``reverse`` and a
mirrored range in the file, never Drive Mode bit 0 (``docs/design.md``, Calibration:
direction).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace

from neck_driver.bus import DynamixelBus
from neck_driver.clock import Clock
from neck_driver.config import JOINTS, HeadConfig, JointConfig
from neck_driver.control_table import DRIVE_REVERSE, Reg
from neck_driver.units import RAD_PER_TICK, acceleration_cap_units, velocity_cap_units

from .errors import Aborted, CalibrationError
from .interaction import Interaction, Progress
from .servo_io import ServoIO, connect_head, head_ios, preserved

STEP = "direction"
QUESTIONS = {
    "pan": ("Did the head turn LEFT (counter-clockwise seen from above)?",
            "Did it turn RIGHT?", "left", "right"),
    "tilt": ("Did the head tilt UP?", "Did it tilt DOWN?", "up", "down"),
}


@dataclass(frozen=True)
class JointDirection:
    reverse: bool
    previous_reverse: bool
    observed: str            # "left"/"right" (pan), "up"/"down" (tilt), or "assumed"
    test_move_deg: float
    method: str = "confirmed"

    def record(self) -> dict:
        return {"reverse": self.reverse, "previous_reverse": self.previous_reverse,
                "observed": self.observed, "test_move_deg": self.test_move_deg,
                "method": self.method}


@dataclass(frozen=True)
class DirectionResult:
    joints: dict[str, JointDirection] = field(default_factory=dict)

    def apply(self, cfg: HeadConfig) -> HeadConfig:
        new = {}
        rest = list(cfg.rest) if cfg.rest is not None else None
        for k, name in enumerate(JOINTS):
            d = self.joints.get(name)
            j = cfg.joint(name)
            if d is None or d.reverse == j.reverse:
                continue
            new[name] = replace(j, reverse=d.reverse, min=-j.max, max=-j.min)
            if rest is not None:
                rest[k] = -rest[k]
        return replace(cfg, rest=(rest[0], rest[1]) if rest is not None else None,
                       pan=new.get("pan", cfg.pan), tilt=new.get("tilt", cfg.tilt))


def assumed(cfg: HeadConfig) -> DirectionResult:
    """The unattended run cannot see the head: it keeps the configuration's directions."""
    return DirectionResult({n: JointDirection(cfg.joint(n).reverse, cfg.joint(n).reverse,
                                              "assumed", 0.0, "assumed") for n in JOINTS})


def check_drive_mode(io: ServoIO, step: str) -> None:
    if io.read(Reg.DRIVE_MODE) & DRIVE_REVERSE:
        raise CalibrationError(f"the {io.joint} servo has Drive Mode bit 0 (reverse) set; the "
                               f"stack keeps directions in the configuration: run "
                               f"`neck calibrate zero` first (it clears the bit)",
                               step=step, joint=io.joint, servo_id=io.id)


def calibrate_direction(bus: DynamixelBus, cfg: HeadConfig, ia: Interaction, clock: Clock, *,
                        move_deg: float = 10.0, velocity: float = 0.2, acceleration: float = 1.0,
                        poll_s: float = 0.02) -> DirectionResult:
    """Move each joint ``move_deg`` positive, ask, move back (see the module)."""
    if not 0.5 <= move_deg <= 30.0:
        raise ValueError(f"move_deg {move_deg} outside [0.5, 30] degrees")
    connect_head(bus, cfg)
    ios = head_ios(bus, cfg, clock)
    out: dict[str, JointDirection] = {}
    v, a = velocity_cap_units(velocity), acceleration_cap_units(acceleration)
    step_ticks = round(math.radians(move_deg) / RAD_PER_TICK)
    timeout = math.radians(move_deg) / velocity + velocity / acceleration + 2.0
    for name in JOINTS:
        io, j = ios[name], cfg.joint(name)
        check_drive_mode(io, STEP)
        with preserved([io], (Reg.PROFILE_VELOCITY, Reg.PROFILE_ACCELERATION)):
            start = io.position()
            goal = start + (-step_ticks if j.reverse else step_ticks)
            lo, hi = io.read(Reg.MIN_POSITION_LIMIT), io.read(Reg.MAX_POSITION_LIMIT)
            if not lo <= goal <= hi:
                raise CalibrationError(f"the {name} joint is too close to the end of its range "
                                       f"for a {move_deg:g} degree test move; turn it towards "
                                       f"the middle", step=STEP, joint=name, servo_id=io.id)
            ia.report(Progress(STEP, f"moving the {name} joint {move_deg:g} degrees in its "
                                     f"positive direction, slowly", joint=name))
            io.torque_on()
            io.move(goal, v, a)
            io.wait_until_at(goal, timeout, poll_s=poll_s, on_poll=_readout(ia, name, j))
            first, second, yes_word, no_word = QUESTIONS[name]
            as_configured = ia.confirm(first, observation=True)
            reversed_ = not as_configured and ia.confirm(second, observation=True)
            io.move(start, v, a)   # back first, whatever the answer
            io.wait_until_at(start, timeout, poll_s=poll_s)
            if not (as_configured or reversed_):
                raise Aborted(f"the {name} direction was not confirmed; nothing changed",
                              step=STEP, joint=name)
            observed = yes_word if as_configured else no_word
            reverse = j.reverse if as_configured else not j.reverse
        out[name] = JointDirection(reverse, j.reverse, observed, move_deg)
        ia.report(Progress(STEP, f"{name}: positive is {yes_word} "
                                 + ("(as configured)" if reverse == j.reverse
                                    else "after reversing"), joint=name))
    return DirectionResult(out)


def _readout(ia: Interaction, name: str, j: JointConfig) -> Callable[[int], None]:
    """The live readout of joint ``name`` in degrees, from its Present Position ticks."""
    return lambda ticks: ia.readout({name: math.degrees(j.units.to_rad(ticks))})
