"""The emulated Dynamixel bus: an independent model of X-series servos on the wire.

Modules, bottom up: ``motion`` (profile timing, the closed-form joint), ``memory`` (the
control table and its write rules), ``frame`` (servo-frame ticks), ``model`` (what a
dynamics model gives the servo), ``ideal`` and ``motor`` (the two models; ``plant`` holds
the motor's constants) chosen by name in ``dynamics``, ``servo`` (one servo composed of
those), ``instructions`` (what one servo does with a packet), ``faults``, ``replies`` and
``group`` (pieces of the line), ``bus`` (the shared line), ``registry`` (named buses,
``fake://`` options), ``protocol_fake`` (the pyserial face), ``pty_bridge`` (a
pseudo-terminal for other processes; ``neck emulate`` runs it) and ``control`` (fault
injection by text commands).

Importing this package adds it to ``serial.protocol_handler_packages``, so
``serial.serial_for_url("fake://demo")`` works; ``neck_driver.port`` registers it as well.
It never imports ``dynamixel_sdk``: tests of the driver against it check our wire behaviour
against an implementation that does not share the SDK's code.
"""

from __future__ import annotations

import serial

from neck_driver.fake.bus import FakeBus, GoalEntry, HistoryEntry
from neck_driver.fake.faults import Faults
from neck_driver.fake.motion import profile_time
from neck_driver.fake.plant import LOADS, Load, Supply
from neck_driver.fake.registry import build_bus, demo_bus, get_bus, register_bus, unregister_bus
from neck_driver.fake.servo import EmulatedServo, ServoFault

if __name__ not in serial.protocol_handler_packages:
    serial.protocol_handler_packages.append(__name__)

__all__ = [
    "LOADS", "EmulatedServo", "FakeBus", "Faults", "GoalEntry", "HistoryEntry", "Load",
    "ServoFault", "Supply", "build_bus", "demo_bus", "get_bus", "profile_time", "register_bus",
    "unregister_bus",
]
