"""Emulated heads for the reliability tests (and ``tools/soak.py``).

``make_rig(config, **bus_kwargs)`` registers a ``FakeBus`` with the configuration's two
servos on a fresh ``SimClock`` under a unique ``fake://`` name and returns a ``Rig``;
``rig(...)`` is the same as a context manager that unregisters it afterwards.
"""

from __future__ import annotations

import itertools
import os
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass

from neck_driver.clock import SimClock
from neck_driver.config import HeadConfig, default_config

_names = itertools.count()


@dataclass
class Rig:
    url: str
    name: str
    bus: object
    clock: SimClock
    config: HeadConfig

    def close(self) -> None:
        from neck_driver.fake import unregister_bus

        unregister_bus(self.name)


def make_rig(config: HeadConfig | None = None, *, servo_options=None, clock=None,
             **bus_kwargs) -> Rig:
    from neck_driver.fake import EmulatedServo, FakeBus, register_bus

    config = config or default_config()
    clock = clock or SimClock()
    opts = servo_options or {}
    servos = [EmulatedServo(j.id, j.model, baud=config.bus.baud, **opts.get(name, {}))
              for name, j in config.joints.items()]
    bus = FakeBus(servos, clock=clock, **bus_kwargs)
    name = f"rel-{os.getpid()}-{next(_names)}"
    register_bus(name, bus)
    return Rig(f"fake://{name}", name, bus, clock, config)


@contextmanager
def rig(config: HeadConfig | None = None, **kwargs) -> Iterator[Rig]:
    r = make_rig(config, **kwargs)
    try:
        yield r
    finally:
        r.close()
