"""Step 5, ``timing``: how much later than the driver's prediction each joint arrives, stored as
``timing_excess_s`` (``docs/design.md``, Calibration: timing). The head is left where it
started, torque as found.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

from neck_driver.bus import DynamixelBus
from neck_driver.clock import Clock
from neck_driver.config import JOINTS, HeadConfig
from neck_driver.control_table import MS_IN_POSITION, MS_PROFILE_ONGOING, Reg
from neck_driver.neck import Neck
from neck_driver.units import RAD_PER_TICK

from .errors import CalibrationError
from .interaction import Interaction, Progress
from .servo_io import connect_head, head_ios, preserved

STEP = "timing"
DEFAULT_SIZES_DEG = (5.0, 15.0, 45.0, 90.0)
MAX_EXCESS_S = 1.0


@dataclass(frozen=True)
class Move:
    start: float          # rad
    goal: float           # rad
    predicted_s: float
    measured_s: float

    @property
    def distance(self) -> float:
        return abs(self.goal - self.start)

    @property
    def excess_s(self) -> float:
        return self.measured_s - self.predicted_s

    def record(self) -> dict:
        return {"start_rad": round(self.start, 6), "goal_rad": round(self.goal, 6),
                "distance_deg": round(math.degrees(self.distance), 3),
                "predicted_s": round(self.predicted_s, 6), "measured_s": round(self.measured_s, 6),
                "excess_s": round(self.excess_s, 6)}


@dataclass(frozen=True)
class JointTiming:
    moves: tuple[Move, ...]
    poll_s: float

    @property
    def excess_s(self) -> float:
        worst = max((m.excess_s for m in self.moves), default=0.0)
        return min(max(worst, 0.0), MAX_EXCESS_S)

    def record(self) -> dict:
        return {"excess_s": round(self.excess_s, 6), "poll_s": self.poll_s,
                "moves": [m.record() for m in self.moves]}


@dataclass(frozen=True)
class TimingResult:
    joints: dict[str, JointTiming] = field(default_factory=dict)

    def apply(self, cfg: HeadConfig) -> HeadConfig:
        new = {n: replace(cfg.joint(n), timing_excess_s=round(t.excess_s, 4))
               for n, t in self.joints.items()}
        return replace(cfg, pan=new.get("pan", cfg.pan), tilt=new.get("tilt", cfg.tilt))


def plan_moves(lo: float, hi: float, sizes_deg) -> tuple[float, list[float]]:
    """(start, goals) for one joint: out and back from the middle, each size that fits."""
    centre = min(max(0.0, lo), hi) if lo < 0.0 < hi else (lo + hi) / 2.0
    goals = []
    for k, size in enumerate(sizes_deg):
        d = math.radians(size)
        sign = 1.0 if k % 2 == 0 else -1.0
        for s in (sign, -sign):
            if lo <= centre + s * d <= hi:
                goals += [centre + s * d, centre]
                break
    return centre, goals


def _arrive(neck: Neck, name: str, goal: float, t0: float, timeout_s: float, poll_s: float,
            tolerance: float) -> float:
    """Measured duration of the move started at ``t0`` (see the module): until the profile
    ended and the joint rests within ``tolerance`` of ``goal`` or where its servo reports
    In-Position (a horn held by friction short of the goal is there for its firmware)."""
    clock = neck.clock
    prev = t0
    while True:
        st = neck.state()
        js = st.joint(name)
        there = abs(js.position - goal) <= tolerance or js.moving_status & MS_IN_POSITION
        if there and not js.moving and not js.moving_status & MS_PROFILE_ONGOING:
            return (prev + st.timestamp) / 2.0 - t0
        if st.timestamp - t0 > timeout_s:
            raise CalibrationError(f"the {name} joint did not arrive at {goal:.3f} rad within "
                                   f"{timeout_s:.1f} s", step=STEP, joint=name)
        prev = st.timestamp
        clock.sleep(poll_s)


def measure_timing(bus: DynamixelBus, cfg: HeadConfig, ia: Interaction, clock: Clock, *,
                   sizes_deg=DEFAULT_SIZES_DEG, poll_s: float = 0.005,
                   in_position_ticks: int = 3, settle_s: float = 0.1,
                   joints: tuple[str, ...] = JOINTS
                   ) -> TimingResult:
    """Time moves of ``sizes_deg`` on each joint against the prediction (see the module)."""
    connect_head(bus, cfg)
    bare = replace(cfg, pan=replace(cfg.pan, timing_excess_s=0.0),
                   tilt=replace(cfg.tilt, timing_excess_s=0.0))
    neck = Neck(bus, bare, clock=clock)
    neck.handshake()
    ios = head_ios(bus, cfg, clock)
    tolerance = in_position_ticks * RAD_PER_TICK
    out: dict[str, JointTiming] = {}
    neck.apply_configuration()   # the file's own settings, as every driver session does
    with preserved(list(ios.values()), (Reg.PROFILE_VELOCITY, Reg.PROFILE_ACCELERATION)):
        neck.torque_on()
        pose = [min(max(h, cfg.joint(n).min), cfg.joint(n).max)
                for n, h in zip(JOINTS, neck.state().position)]
        home = (pose[0], pose[1])
        for name in joints:
            k = JOINTS.index(name)
            j = cfg.joint(name)
            centre, goals = plan_moves(j.min, j.max, sizes_deg)
            moves = []
            for i, goal in enumerate([centre] + goals):
                start = pose[k]
                pose[k] = goal
                clock.sleep(settle_s)
                t0 = clock.now()
                arrival = neck.move_to(*pose)
                predicted = arrival - t0
                measured = _arrive(neck, name, goal, t0, predicted + 2.0, poll_s, tolerance)
                if i > 0:   # the first move only brings the joint to the middle
                    moves.append(Move(start, goal, predicted, measured))
                    ia.report(Progress(STEP, f"{name}: {math.degrees(abs(goal - start)):.0f} "
                                             f"degrees in {measured * 1000:.0f} ms (predicted "
                                             f"{predicted * 1000:.0f} ms)", joint=name,
                                       fraction=i / len(goals)))
            out[name] = JointTiming(tuple(moves), poll_s)
        neck.move_to(*home)
        neck.wait(timeout=10.0)
    return TimingResult(out)
