"""A joint as the neck sees it: its configuration in ticks and register units, and the
checks that need nothing else (a target inside the limits, the goal tick of a target, a
position the joint may hold). Immutable: what changes as the joint moves is the motion
planner's (``motion``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .config import JointConfig
from .control_table import MODELS
from .errors import LimitError, OutsideLimits
from .moves import JointCaps
from .units import JointUnits, acceleration_cap_units, velocity_cap_units


@dataclass(frozen=True)
class Joint:
    """One joint's configuration with its limits in ticks and its register caps."""

    name: str
    cfg: JointConfig
    units: JointUnits
    tick_lo: int
    tick_hi: int
    v_cap: int              # velocity units of max_velocity (also the Velocity Limit)
    a_cap: int              # acceleration units of max_acceleration
    has_current: bool

    @property
    def caps(self) -> JointCaps:
        c = self.cfg
        return JointCaps(self.name, c.id, c.max_velocity, c.max_acceleration, self.v_cap,
                         self.a_cap, c.timing_excess_s)

    def inside(self, ticks: float, slack: int = 0) -> bool:
        """Whether ``ticks`` lies within the limit ticks, give or take ``slack``."""
        return self.tick_lo - slack <= ticks <= self.tick_hi + slack


def make_joint(name: str, cfg: JointConfig) -> Joint:
    units = cfg.units
    lo, hi = units.tick_range(cfg.min, cfg.max)
    return Joint(name, cfg, units, lo, hi, velocity_cap_units(cfg.max_velocity),
                 acceleration_cap_units(cfg.max_acceleration),
                 MODELS[cfg.model_number].has_current)


def check_target(j: Joint, value: object) -> float:
    """``value`` (rad) as a float if it is a finite number inside the joint's range, else
    ``LimitError``."""
    lo, hi = j.cfg.min, j.cfg.max
    if isinstance(value, (int, float)) and not isinstance(value, bool) \
            and math.isfinite(value) and lo <= value <= hi:
        return float(value)
    raise LimitError(f"{j.name} target {value!r} rad is outside the allowed range "
                     f"[{lo:g}, {hi:g}] rad", servo_id=j.cfg.id, joint=j.name,
                     value=value if isinstance(value, (int, float)) else None,
                     allowed=(lo, hi))


HOLD_REMEDY = ("move it into the range first (`neck look` to an angle inside it, with the "
               "configuration the servos have now), or turn its torque off (a power cycle "
               "does) and move it there by hand, then try again")


# A servo resting at a limit, loaded (tilt against gravity) or just stopped there, commonly
# reads a tick or two past it (steady-state error of its position loop). Within this many
# ticks a joint counts as at the limit: its hold is clamped to the limit (a 1-2 tick
# correction), not refused.
HOLD_SLACK_TICKS = 2


def check_hold(j: Joint, ticks: int, why: str, remedy: str, *, written: bool = False) -> None:
    """``OutsideLimits`` unless Present Position ``ticks`` lies in the joint's limit ticks
    (its Min/Max Position Limit, the configured range rounded inwards), give or take
    ``HOLD_SLACK_TICKS`` (a hold there is clamped to the limit)."""
    if j.inside(ticks, HOLD_SLACK_TICKS):
        return
    rad = j.units.to_rad(ticks)
    lo, hi = j.cfg.min, j.cfg.max
    raise OutsideLimits(f"the {j.name} joint (ID {j.cfg.id}) is at {rad:.3f} rad "
                        f"({math.degrees(rad):.1f} deg), outside its range [{lo:g}, {hi:g}] rad "
                        f"([{math.degrees(lo):.1f}, {math.degrees(hi):.1f}] deg); {why}: {remedy}",
                        servo_id=j.cfg.id, joint=j.name, value=rad, allowed=(lo, hi),
                        ticks=ticks, written=written)


def goal_ticks(j: Joint, rad: float) -> int:
    # Rounding to the nearest tick may cross the inward-rounded limit tick by one.
    return min(max(j.units.to_ticks(rad), j.tick_lo), j.tick_hi)
