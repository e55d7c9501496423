"""neck_driver: everything that touches the serial line and the Dynamixel servos.

Bottom up: ``protocol``, ``control_table``, ``units``, ``profile``, ``trajectory`` and
``moves`` are pure; ``port`` and ``bus`` are the only modules that import ``dynamixel_sdk``
and ``serial``; ``neck`` is the head in SI units (``docs/design.md``, Driver: layers and
owners). ``fake`` is the emulator, an independent model of the servo side. The public names
below load on first use, so ``import neck_driver`` never imports the SDK or pyserial.
"""

from __future__ import annotations

import importlib

from . import errors

_LAZY = {
    "Neck": "neck", "NeckState": "neck", "JointState": "neck",
    "HeadConfig": "config", "JointConfig": "config", "BusConfig": "config",
    "Geometry": "config", "CameraConfig": "config", "load_config": "config",
    "save_config": "config", "default_config": "config",
    "DynamixelBus": "bus", "ServoInfo": "bus", "NeckPort": "port",
}

__all__ = sorted(_LAZY) + ["errors"]


def __getattr__(name: str):
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'neck_driver' has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value
    return value


def __dir__():
    return __all__
