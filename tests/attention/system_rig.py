"""The embedded system's test rig: small scenes, scripted faults at clock times, a run.

Shared by ``test_system.py`` and ``test_system_faults.py`` (``tests/attention/conftest.py``
makes this directory importable and provides the ``sim_head`` fixture).
"""

from __future__ import annotations

import itertools
import os

from attention import AttentionSystem
from attention.trials.scenario_file import parse_scenario
from kg import Graph
from neck_driver.clock import SimClock
from neck_driver.fake import EmulatedServo, FakeBus, register_bus, unregister_bus
from neck_driver.neck import Neck

bus_names = itertools.count()   # unique fake:// names in this process


def scene(duration=30.0, tables=(("t1", (2.0, 0.0, 0.0)),), objects=()):
    nodes = [{"id": "robot", "type": "robot"}]
    edges = []
    for kind, items in (("table", tables), ("object", objects)):
        for name, xyz in items:
            nodes.append({"id": name, "type": kind})
            edges.append({"source": "robot", "target": name, "xyz": list(xyz)})
            edges.append({"source": "robot", "target": name, "content": "want_see"})
    return parse_scenario({"schema": 1, "duration": duration, "robot": "robot",
                           "nodes": nodes, "edges": edges})


class Script:
    """A tick hook that calls ``fn(bus)`` once the clock reaches each time (from t0)."""

    def __init__(self, bus, *steps):
        self.bus = bus
        self.steps = sorted(steps, key=lambda s: s[0])
        self.t0 = None
        self.fired: list[float] = []

    def __call__(self, now):
        if self.t0 is None:
            self.t0 = now
        while self.steps and now - self.t0 >= self.steps[0][0] - 1e-9:
            _, fn = self.steps.pop(0)
            fn(self.bus)
            self.fired.append(now - self.t0)

    def next_due(self):
        return self.t0 + self.steps[0][0] if self.steps and self.t0 is not None else float("inf")


def run_with(neck, bus, steps=(), duration=10.0, sc=None, **kw):
    sc = sc or scene()
    script = Script(bus, *steps)
    system = AttentionSystem(sc.build_graph(), neck, scenario=sc, hooks=[script], **kw)
    summary = system.run(duration)
    return system, summary, script


def demo_graph():
    g = Graph()
    g.add_node("robot", "robot")
    g.add_node("cup", "object")
    g.set_transform("robot", "cup", xyz=(1.0, 0.3, 0.2))
    g.add_edge("robot", "cup", "want_see")
    return g


class SimHeads:
    """Makes (neck, bus, clock) on a fresh SimClock fake:// bus; :meth:`close` closes them."""

    def __init__(self) -> None:
        self.made: list[tuple[str, Neck]] = []

    def __call__(self, config=None, pan=None, tilt=None):
        clock = SimClock()
        bus = FakeBus([EmulatedServo(1, **(pan or {})), EmulatedServo(2, **(tilt or {}))],
                      clock=clock)
        name = f"sys-{os.getpid()}-{next(bus_names)}"
        register_bus(name, bus)
        neck = Neck.connect(f"fake://{name}", config, clock=clock)
        self.made.append((name, neck))
        return neck, bus, clock

    def close(self) -> None:
        for name, neck in self.made:
            neck.close()
            unregister_bus(name)
