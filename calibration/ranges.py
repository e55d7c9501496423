"""Step 4, ``range``: the mechanical stops of each joint (probed with a low PWM Limit, or moved
to by hand) and limits ``margin_deg`` inside them, written to the file and the servos. An
end where no stop was met is reported, never hidden (``docs/design.md``, Calibration: range).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field, replace

from neck_driver.bus import DynamixelBus
from neck_driver.clock import Clock
from neck_driver.config import JOINTS, HeadConfig, JointConfig
from neck_driver.control_table import MODE_POSITION, Reg
from neck_driver.units import (
    CENTER_TICK,
    MAX_TICK,
    RAD_PER_TICK,
    acceleration_cap_units,
    velocity_cap_units,
)

from .direction import check_drive_mode
from .errors import Aborted, CalibrationError
from .interaction import Interaction, Progress
from .servo_io import ServoIO, connect_head, head_ios, preserved
from .zero import with_joints

STEP = "range"
PROBED = (Reg.PWM_LIMIT, Reg.MIN_POSITION_LIMIT, Reg.MAX_POSITION_LIMIT,
          Reg.PROFILE_VELOCITY, Reg.PROFILE_ACCELERATION)
PWM_FULL_SCALE = 885            # e-manual: PWM Limit (36) range 0..885 (100 %)
DEFAULT_MARGIN_DEG = 3.0        # limits lie this far inside the stops (--margin-deg)
# Which way each end of a joint's range is (pan + left, tilt + up).
SIDE_WORDS = {"pan": {"min": "right", "max": "left"}, "tilt": {"min": "down", "max": "up"}}


@dataclass(frozen=True)
class ProbeSettings:
    """How gently and how attentively the stops are probed."""

    pwm_fraction: float = 0.25     # PWM Limit during the probe, of full scale (885)
    velocity: float = 0.3          # rad/s
    acceleration: float = 2.0      # rad/s^2
    poll_s: float = 0.02
    stall_window_s: float = 0.12
    stall_ticks: int = 2
    beyond_ticks: int = 8          # "the goal lies beyond": more than this from the position

    def __post_init__(self) -> None:
        if not 0.02 <= self.pwm_fraction <= 0.6:
            raise ValueError(f"pwm_fraction {self.pwm_fraction} outside [0.02, 0.6]")
        if not 0.02 <= self.velocity <= 1.0:
            raise ValueError(f"probe velocity {self.velocity} rad/s outside [0.02, 1.0]")
        if not 0.1 <= self.acceleration <= 10.0:
            raise ValueError(f"probe acceleration {self.acceleration} outside [0.1, 10]")

    @property
    def pwm_limit(self) -> int:
        return max(1, round(self.pwm_fraction * PWM_FULL_SCALE))

    def record(self) -> dict:
        return {"pwm_limit": self.pwm_limit, "velocity": self.velocity,
                "acceleration": self.acceleration, "stall_window_s": self.stall_window_s,
                "stall_ticks": self.stall_ticks, "poll_s": self.poll_s}


@dataclass(frozen=True)
class JointRange:
    method: str                    # "auto" or "manual"
    stop_ticks: tuple[int, int]    # Present Position at the low / high tick end
    found: tuple[bool, bool]       # a stop was met (False: the end of single-turn reach)
    stops: tuple[float, float]     # the stops in joint radians, ordered
    margin_deg: float
    min: float
    max: float
    limit_ticks: tuple[int, int]   # Min / Max Position Limit written
    probe: ProbeSettings | None = None
    stalled_at: tuple[float, float] | None = None   # clock times the stalls were seen
    unfound: tuple[str, ...] = ()  # "min" / "max": sides where the servo's reach ended it

    def record(self) -> dict:
        out = {"method": self.method, "stop_ticks": list(self.stop_ticks),
               "stops_found": list(self.found), "stops_rad": list(self.stops),
               "stops_deg": [round(math.degrees(s), 3) for s in self.stops],
               "margin_deg": self.margin_deg, "min": self.min, "max": self.max,
               "limit_ticks": list(self.limit_ticks)}
        if self.probe is not None:
            out["probe"] = self.probe.record()
        return out


@dataclass(frozen=True)
class RangeResult:
    joints: dict[str, JointRange] = field(default_factory=dict)

    def apply(self, cfg: HeadConfig) -> HeadConfig:
        return with_joints(cfg, {n: replace(cfg.joint(n), min=r.min, max=r.max)
                                 for n, r in self.joints.items()})

    def unfound(self) -> list[tuple[str, str]]:
        """(joint, side) of every end where no mechanical stop was met: its limit is the
        end of the servo's single-turn reach minus the margin."""
        return [(n, side) for n, r in self.joints.items() for side in r.unfound]


def limits_from_stops(j: JointConfig, stop_ticks: tuple[int, int], margin_deg: float,
                      name: str) -> tuple[tuple[float, float], float, float, tuple[int, int]]:
    """(stops in rad, min, max, limit ticks) of a joint whose stops are at ``stop_ticks``."""
    a, b = (j.units.to_rad(t) for t in stop_ticks)
    lo, hi = min(a, b), max(a, b)
    margin = math.radians(margin_deg)
    jmin, jmax = lo + margin, hi - margin
    if jmax - jmin < math.radians(2.0):
        raise CalibrationError(f"the {name} stops are {math.degrees(hi - lo):.1f} degrees apart:"
                               f" too little for a margin of {margin_deg:g} degrees on each side",
                               step=STEP, joint=name, servo_id=j.id)
    return (lo, hi), jmin, jmax, j.units.tick_range(jmin, jmax)


def write_limits(ios: dict[str, ServoIO], limits: dict[str, tuple[int, int]]) -> None:
    """Min/Max Position Limit of every joint (torque off, read back), all or none: if one
    write fails the others are put back. Torque is then as it was."""
    regs = (Reg.MIN_POSITION_LIMIT, Reg.MAX_POSITION_LIMIT)
    with preserved([ios[n] for n in limits], regs) as saved:
        for n, (lo, hi) in limits.items():
            ios[n].write_eeprom({Reg.MIN_POSITION_LIMIT: lo, Reg.MAX_POSITION_LIMIT: hi})
        for snap in saved.values():
            for reg in regs:
                snap.pop(reg)


def _check_ready(io: ServoIO) -> None:
    check_drive_mode(io, STEP)
    if io.read(Reg.OPERATING_MODE) != MODE_POSITION:
        raise CalibrationError(f"the {io.joint} servo is not in Position mode: run "
                               f"`neck calibrate setup`", step=STEP, joint=io.joint,
                               servo_id=io.id)


# -- auto ------------------------------------------------------------------------------------

def _seek(io: ServoIO, j: JointConfig, goal: int, s: ProbeSettings, v: int, a: int,
          ia: Interaction, clock: Clock) -> tuple[int, bool, float]:
    """Move towards ``goal`` until a stall (True) or arrival (False); hold; (tick, found, t)."""
    io.move(goal, v, a)
    t0 = clock.now()
    ramp = s.velocity / s.acceleration
    distance = abs(goal - io.position()) * RAD_PER_TICK
    deadline = t0 + distance / s.velocity + ramp + 2.0 + 2 * s.stall_window_s
    window: deque[tuple[float, int]] = deque()
    while True:
        clock.sleep(s.poll_s)
        m = io.motion()                       # raises HardwareAlert on an alert
        pos, now = m[Reg.PRESENT_POSITION], clock.now()
        ia.readout({io.joint: math.degrees(j.units.to_rad(pos))})
        if abs(goal - pos) <= s.beyond_ticks:
            io.hold()
            return pos, False, now
        window.append((now, pos))
        # Keep one sample at or beyond the window's start, so the window spans all of it.
        while len(window) > 1 and window[1][0] <= now - s.stall_window_s:
            window.popleft()
        if now - t0 >= ramp + s.stall_window_s and now - window[0][0] >= s.stall_window_s:
            ticks = [p for _, p in window]
            if max(ticks) - min(ticks) <= s.stall_ticks:
                return io.hold(), True, now
        if now > deadline:
            io.hold()
            raise CalibrationError(f"the {io.joint} joint neither stalled nor arrived within "
                                   f"{deadline - t0:.1f} s", step=STEP, joint=io.joint,
                                   servo_id=io.id)


def probe_joint(io: ServoIO, j: JointConfig, ia: Interaction, clock: Clock,
                settings: ProbeSettings = ProbeSettings()) -> tuple[tuple[int, int],
                                                                    tuple[bool, bool],
                                                                    tuple[float, float]]:
    """Find both stops of one joint (ticks, found, stall times); restores its settings."""
    _check_ready(io)
    v = velocity_cap_units(settings.velocity)
    a = acceleration_cap_units(settings.acceleration)
    with preserved([io], PROBED):
        io.write_eeprom({Reg.PWM_LIMIT: settings.pwm_limit, Reg.MIN_POSITION_LIMIT: 0,
                         Reg.MAX_POSITION_LIMIT: MAX_TICK})
        io.torque_on()
        ends, found, times = [], [], []
        for k, goal in enumerate((0, MAX_TICK)):
            ia.report(Progress(STEP, f"{io.joint}: moving slowly towards the "
                                     f"{'low' if goal == 0 else 'high'}-tick stop",
                               joint=io.joint, fraction=k / 2))
            tick, hit, t = _seek(io, j, goal, settings, v, a, ia, clock)
            ends.append(tick)
            found.append(hit)
            times.append(t)
            ia.report(Progress(STEP, f"{io.joint}: " + (f"stop at tick {tick}" if hit else
                                                        f"no stop before tick {tick}"),
                               joint=io.joint, fraction=(k + 1) / 2))
        home = CENTER_TICK + j.zero_offset
        if not ends[0] < home < ends[1]:
            home = (ends[0] + ends[1]) // 2
        io.move(home, v, a)
        io.wait_until_at(home, abs(ends[1] - ends[0]) * RAD_PER_TICK / settings.velocity + 3.0,
                         poll_s=settings.poll_s)
    return (ends[0], ends[1]), (found[0], found[1]), (times[0], times[1])


def probe_range(bus: DynamixelBus, cfg: HeadConfig, ia: Interaction, clock: Clock, *,
                margin_deg: float = DEFAULT_MARGIN_DEG, settings: ProbeSettings = ProbeSettings(),
                joints: tuple[str, ...] = JOINTS) -> RangeResult:
    """``--auto``: probe each joint's stops, then write the limits (see the module)."""
    _check_margin(margin_deg)
    connect_head(bus, cfg)
    ios = head_ios(bus, cfg, clock)
    out = {}
    for name in joints:   # every probe first: no limit changes unless all succeed
        j = cfg.joint(name)
        ticks, found, times = probe_joint(ios[name], j, ia, clock, settings)
        stops, jmin, jmax, limit = limits_from_stops(j, ticks, margin_deg, name)
        out[name] = JointRange("auto", ticks, found, stops, margin_deg, jmin, jmax, limit,
                               settings, times, _unfound_sides(j, ticks, found))
    write_limits(ios, {n: r.limit_ticks for n, r in out.items()})
    return RangeResult(out)


def _unfound_sides(j: JointConfig, ticks: tuple[int, int],
                   found: tuple[bool, bool]) -> tuple[str, ...]:
    """The joint sides (min/max, reverse and zero applied) of the tick ends not found."""
    rad = [j.units.to_rad(t) for t in ticks]
    sides = []
    for k in (0, 1):
        if not found[k]:
            sides.append("min" if rad[k] <= rad[1 - k] else "max")
    return tuple(sorted(sides, key=("min", "max").index))


# -- manual ----------------------------------------------------------------------------------

def record_range(bus: DynamixelBus, cfg: HeadConfig, ia: Interaction, clock: Clock, *,
                 margin_deg: float = DEFAULT_MARGIN_DEG, poll_s: float = 0.05) -> RangeResult:
    """``--manual``: torque off, extremes recorded live until Enter, confirmed, written."""
    _check_margin(margin_deg)
    connect_head(bus, cfg)
    ios = head_ios(bus, cfg, clock)
    for io in ios.values():
        _check_ready(io)
    out = {}
    with preserved(list(ios.values()), []):
        for io in ios.values():
            io.torque_off()
        ia.report(Progress(STEP, "torque is off: move each joint by hand to both of its ends,"
                                 " then press Enter"))
        seen = {n: [io.position()] * 2 for n, io in ios.items()}
        done = False
        while True:   # one more sample after Enter: the pose at that moment counts too
            values = {}
            for n, io in ios.items():
                pos = io.position()
                seen[n] = [min(seen[n][0], pos), max(seen[n][1], pos)]
                units = cfg.joint(n).units
                ends = sorted(math.degrees(units.to_rad(t)) for t in seen[n])
                values.update({n: math.degrees(units.to_rad(pos)), f"{n}_min": ends[0],
                               f"{n}_max": ends[1]})
            ia.readout(values)
            if done:
                break
            done = ia.should_stop()
            if not done:
                clock.sleep(poll_s)
        results = {}
        for n in JOINTS:
            j = cfg.joint(n)
            ticks = (seen[n][0], seen[n][1])
            results[n] = (ticks, *limits_from_stops(j, ticks, margin_deg, n))
        summary = "; ".join(f"{n} {math.degrees(r[2]):.1f} .. {math.degrees(r[3]):.1f} degrees"
                            for n, r in results.items())
        if not ia.confirm(f"Use these joint ranges (the ends seen, minus {margin_deg:g} degrees"
                          f" each side): {summary}?"):
            raise Aborted("range not confirmed; nothing was changed", step=STEP)
        for n, (ticks, stops, jmin, jmax, limit) in results.items():
            out[n] = JointRange("manual", ticks, (True, True), stops, margin_deg, jmin, jmax,
                                limit)
        write_limits(ios, {n: r.limit_ticks for n, r in out.items()})
    return RangeResult(out)


def _check_margin(margin_deg: float) -> None:
    if not (isinstance(margin_deg, (int, float)) and math.isfinite(margin_deg)
            and 0.0 <= margin_deg <= 30.0):
        raise ValueError(f"margin_deg {margin_deg!r} outside [0, 30] degrees")
