"""The ideal dynamics model: the horn follows its profile exactly (``dynamics=ideal``).

Motion is ``motion.Joint``'s closed form, so a simulated clock gives exact answers at any
time and predicted arrivals match to rounding. Load and current are bookkeeping: full
load while pushing against a hard stop, 3 % while a profile runs, none at rest.
Temperature and input voltage are whatever the test hooks last set. Overload latches
after ``overload_time`` seconds of continuous pushing, when Shutdown enables it.
"""

from __future__ import annotations

from neck_driver.control_table import HW_OVERLOAD, Reg
from neck_driver.fake.memory import ControlMemory
from neck_driver.fake.model import Reading, ServoFault
from neck_driver.fake.motion import Joint, Profile, Trajectory

_MOVING_LOAD = 30     # 0.1 % units while a profile runs
_PUSH_LOAD = 1000


class IdealDynamics:
    """Closed-form motion of one horn between two hard stops (servo frame)."""

    def __init__(self, position: float, lo: float, hi: float, *, overload_time: float,
                 temperature: int, voltage: int):
        self.joint = Joint(position, lo, hi)
        self.overload_time = float(overload_time)
        self._temperature = int(temperature)
        self._voltage = int(voltage)        # 0.1 V
        self._overload_armed = True
        self._current_limit: int | None = None

    @property
    def torque(self) -> bool:
        return self.joint.torque

    @property
    def arrival(self) -> float:
        return self.joint.arrival

    def configure(self, memory: ControlMemory) -> None:
        self._overload_armed = bool(memory.get(Reg.SHUTDOWN) & HW_OVERLOAD)
        has_current = Reg.PRESENT_CURRENT in memory
        self._current_limit = memory.get(Reg.CURRENT_LIMIT) if has_current else None

    def advance(self, t: float) -> tuple[float, int] | None:
        """Meet the hard stops up to ``t``; the overload alarm if it comes first."""
        j = self.joint
        while True:
            crossing = j.next_event()
            over = (j.push[0] + self.overload_time
                    if j.push is not None and self._overload_armed else None)
            if crossing is not None and crossing <= t and (over is None or crossing <= over):
                j.advance(crossing)
                continue
            if over is not None and over <= t:
                return over, HW_OVERLOAD
            return None

    def state(self, t: float) -> tuple[float, float]:
        return self.joint.state(t)

    def report(self, t: float) -> Reading:
        j = self.joint
        x, v = j.state(t)
        tx, tv = j.traj.at(t)
        push = j.push_direction()
        ongoing = j.profile_ongoing(t)
        if push:
            load = _PUSH_LOAD * push
        elif ongoing:
            load = _MOVING_LOAD if v >= 0 else -_MOVING_LOAD
        else:
            load = 0
        current = load * self._current_limit // 1000 if self._current_limit is not None else 0
        return Reading(x, v, tx, tv, int(load * 0.885), load, current, ongoing,
                       j.torque and not ongoing and not push, bool(push),
                       j.traj.kind if j.torque else 0, self._voltage, self._temperature)

    def profile_ongoing(self, t: float) -> bool:
        return self.joint.profile_ongoing(t)

    def pushing_since(self) -> float | None:
        return self.joint.push[0] if self.joint.push is not None else None

    def rest_position(self) -> float:
        return self.joint.traj.target

    def place(self, t: float, x: float, lo: float, hi: float) -> None:
        self.joint.traj = Trajectory.hold(t, x)
        self.joint.set_bounds(lo, hi)

    def release(self, t: float) -> None:
        self.joint.release(t)

    def hold(self, t: float) -> None:
        self.joint.hold(t)

    def move_to(self, t: float, target: float, profile: Profile) -> None:
        self.joint.move_to(t, target, profile)

    def nudge(self, delta: float) -> None:
        self.joint.nudge(delta)

    def set_temperature(self, celsius: float) -> None:
        self._temperature = int(celsius)

    def set_supply(self, volts: float) -> None:
        self._voltage = int(round(volts * 10))

    def set_external_torque(self, newton_metres: float) -> None:
        raise ServoFault("the ideal model has no torques; build the servo with "
                         "dynamics='motor'")
