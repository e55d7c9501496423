"""What the neck keeps per joint, and what that record alone can tell (no bus traffic).

Owns ``Joint`` (configuration, unit conversion, limits in ticks, register caps, the predicted
motion of the latest command, the latest state read, torque), ``make_joint`` that derives it
from a ``JointConfig``, and the questions answered from it: is a target inside the joint's
limits (``check_target``), the goal tick of a target (``goal_ticks``), whether a position
read from the servo lies inside the limits the joint may hold (``check_hold``), and where
the joint is, how fast, and whether it still moves at a given time (``present``).

It does not talk to the servos, plan moves (``moves``, ``profile``) or hold the two-joint
logic (``neck``, ``motion``). Internal to the neck: not a public name of the package.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from . import trajectory as tr
from .config import JointConfig
from .control_table import MODELS
from .errors import LimitError, OutsideLimits
from .units import JointUnits, acceleration_cap_units, velocity_cap_units

SEEN_MOVING_S = 0.5                   # a state() read this recent that saw motion counts


@dataclass
class Joint:
    """What the neck keeps per joint: configuration, conversions, register caps, motion."""

    name: str
    cfg: JointConfig
    units: JointUnits
    tick_lo: int
    tick_hi: int
    v_cap: int              # velocity units of max_velocity (also the Velocity Limit)
    a_cap: int              # acceleration units of max_acceleration
    has_current: bool
    # the predicted motion of the latest command (ticks, seconds on the neck's clock)
    motion: tr.Motion = tr.Motion.rest(0.0, 2048.0)
    # the latest state() read: (clock time, moving or profile ongoing, velocity tick/s)
    seen: tuple[float, bool, float] = (-math.inf, False, 0.0)
    torque: bool = False


def make_joint(name: str, cfg: JointConfig) -> Joint:
    units = cfg.units
    lo, hi = units.tick_range(cfg.min, cfg.max)
    return Joint(name, cfg, units, lo, hi, velocity_cap_units(cfg.max_velocity),
                 acceleration_cap_units(cfg.max_acceleration),
                 MODELS[cfg.model_number].has_current)


def check_target(j: Joint, value) -> float:
    lo, hi = j.cfg.min, j.cfg.max
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
            or not lo <= value <= hi:
        raise LimitError(f"{j.name} target {value!r} rad is outside the allowed range "
                         f"[{lo:g}, {hi:g}] rad", servo_id=j.cfg.id, joint=j.name,
                         value=value if isinstance(value, (int, float)) else None,
                         allowed=(lo, hi))
    return float(value)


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
    if j.tick_lo - HOLD_SLACK_TICKS <= ticks <= j.tick_hi + HOLD_SLACK_TICKS:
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


def present(j: Joint, now: float) -> tuple[float, float, bool]:
    """(position ticks, velocity tick/s, still moving) of joint ``j`` at ``now``, from
    the record of what it was last commanded (no bus traffic)."""
    m = j.motion
    if m.moves and now < m.end + j.cfg.timing_excess_s:
        x, v = m.at(now)
        return x, v, True
    t_seen, seen_moving, v_seen = j.seen
    if seen_moving and t_seen >= m.end and now - t_seen < SEEN_MOVING_S:
        # Read moving after its predicted arrival (a real servo lags its profile, or
        # something else moved it): trust the reading's velocity.
        return m.target, v_seen, True
    return m.target, 0.0, False
