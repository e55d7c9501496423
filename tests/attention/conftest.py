"""Fixtures of the attention tests: ``sim_head`` (emulated heads on a SimClock), and this
directory importable for the shared rig (``import system_rig``)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

_HERE = str(Path(__file__).resolve().parent)
if _HERE not in sys.path:
    sys.path.insert(0, _HERE)

import system_rig  # noqa: E402 - on sys.path above


@pytest.fixture
def sim_head():
    """Factory: (neck, bus, clock) on a fresh SimClock fake:// bus; closed after the test."""
    heads = system_rig.SimHeads()
    yield heads
    heads.close()
