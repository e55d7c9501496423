"""Fixtures of the replicated-graph tests: replica processes and cuttable relays.

Makes this directory importable (``import kg_replicas``) and stops, after each test,
every process and relay thread the test started.
"""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

_HERE = str(Path(__file__).resolve().parent)
if _HERE not in sys.path:
    sys.path.insert(0, _HERE)

from kg_replicas import Peer, Relay  # noqa: E402


@pytest.fixture
def peers():
    """Factory ``peers(*args) -> Peer``; every peer is stopped after the test."""
    made: list[Peer] = []

    def start(*args: str) -> Peer:
        peer = Peer(*args)
        made.append(peer)
        return peer

    yield start
    for peer in made:
        peer.kill()


@pytest.fixture
def relay():
    made: list[Relay] = []

    def make(target_port: int) -> Relay:
        r = Relay(target_port)
        made.append(r)
        return r

    yield make
    for r in made:
        r.close()


# Zenoh starts its runtime (threads, epoll descriptors) the first time a session is
# used and keeps it for the life of the process: start it now, before any test's
# "before" snapshot, so that the leak check sees only what a test itself leaves open.
try:
    import kg_replicas as _kr

    _kr.warm_up_zenoh()
except ImportError:  # no Zenoh: the tests that need it are skipped
    pass
