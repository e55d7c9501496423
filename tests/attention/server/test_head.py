"""The server drives any Head: a kinematic head that is no Neck plugs in, and Neck is one."""

from __future__ import annotations

import math
from dataclasses import dataclass

import pytest

from attention.clients import ObjectClient
from attention.server import AttentionServer, Head, ServerListener
from kg import Graph
from neck_driver.clock import SimClock
from neck_driver.config import default_config
from neck_driver.errors import LimitError
from neck_driver.neck import Neck

pytestmark = pytest.mark.ideal_only("builds no servo")


@dataclass(frozen=True)
class Joint:
    position: float
    velocity: float
    hardware_error: int = 0

    @property
    def alerts(self) -> tuple[str, ...]:
        return ()


@dataclass(frozen=True)
class Reading:
    pan: Joint
    tilt: Joint
    timestamp: float

    @property
    def moving(self) -> bool:
        return self.pan.velocity != 0.0 or self.tilt.velocity != 0.0

    def joint(self, name: str) -> Joint:
        return self.pan if name == "pan" else self.tilt


class KinematicHead:
    """Both joints move linearly at ``speed`` rad/s on the clock; no bus, no servos."""

    def __init__(self, clock: SimClock, speed: float = 2.0):
        self.config = default_config()
        self.clock = clock
        self.speed = speed
        self.counters = {"retries": 0}
        self.goals: list[tuple[float, float]] = []
        self._from = (0.0, 0.0, 0.0)              # (time, pan, tilt) of the move's start
        self._goal = (0.0, 0.0)

    def _pose(self, t: float) -> tuple[float, float, float, float]:
        t0, p0, q0 = self._from
        out = []
        for start, goal in ((p0, self._goal[0]), (q0, self._goal[1])):
            gap = goal - start
            done = min(abs(gap), self.speed * (t - t0))
            pos = start + math.copysign(done, gap)
            out += [pos, 0.0 if done >= abs(gap) else math.copysign(self.speed, gap)]
        return out[0], out[1], out[2], out[3]

    def state(self) -> Reading:
        t = self.clock.now()
        p, vp, q, vq = self._pose(t)
        return Reading(Joint(p, vp), Joint(q, vq), t)

    def move_to(self, pan: float, tilt: float, velocity: float | None = None) -> float:
        cfg = self.config
        if not (cfg.pan.min <= pan <= cfg.pan.max and cfg.tilt.min <= tilt <= cfg.tilt.max):
            raise LimitError(f"({pan}, {tilt}) is outside the limits")
        t = self.clock.now()
        p, _, q, _ = self._pose(t)
        self._from, self._goal = (t, p, q), (pan, tilt)
        self.goals.append((pan, tilt))
        return t + max(abs(pan - p), abs(tilt - q)) / self.speed

    def stop(self) -> Reading:
        s = self.state()
        self._from, self._goal = (s.timestamp, s.pan.position, s.tilt.position), \
            (s.pan.position, s.tilt.position)
        return self.state()

    def wait(self, timeout: float | None = None) -> Reading:
        return self.state()

    def torque_on(self) -> None: ...
    def torque_off(self) -> None: ...
    def apply_configuration(self) -> None: ...

    def recover(self, joint: str | None = None) -> list[str]:
        return []


class Attends(ServerListener):
    def __init__(self) -> None:
        self.ids: list[str] = []

    def on_attend(self, ids, t, how):
        self.ids.extend(ids)


def neck_is_a_head(neck: Neck) -> Head:
    return neck                     # mypy checks that Neck has every member of Head


def test_a_head_that_is_no_neck_is_driven_and_attends_every_point() -> None:
    clock = SimClock()
    head: Head = KinematicHead(clock)
    g = Graph()
    g.add_node("robot", "robot")
    for name, xyz in (("cup", (1.0, 0.6, 0.0)), ("book", (1.0, -0.6, 0.2))):
        g.add_node(name, "object")
        g.set_transform("robot", name, xyz=xyz)
        g.add_edge("robot", name, "want_see")
    attends = Attends()
    with AttentionServer(g, head, policy="paper", listeners=[attends]) as server:
        client = ObjectClient(g, server)
        server.start()
        server.run_until(10.0)
        client.close(remove_points=False)
    assert clock.now() == pytest.approx(10.0)
    assert {"object.cup.0", "object.book.0"} <= set(attends.ids)
    assert server.watchdog_events == 0
    assert isinstance(head, KinematicHead) and len(head.goals) >= 2
    # Every goal was one of the two points' poses: the head turned to each in turn.
    pans = sorted({round(p, 6) for p, _ in head.goals})
    assert len(pans) == 2 and pans[0] < 0 < pans[1]
