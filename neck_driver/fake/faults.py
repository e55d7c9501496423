"""Fault knobs of the emulated line: what can happen to a reply packet on its way back.

Each probability applies independently to every reply; ``mangle`` draws from the bus's
seeded generator, so a seed replays the same faults.
"""

from __future__ import annotations

import random
from dataclasses import dataclass


@dataclass
class Faults:
    """Fault probabilities, each applied independently to every reply packet."""

    drop: float = 0.0      # the reply never arrives
    corrupt: float = 0.0   # one bit of one byte flips
    garbage: float = 0.0   # 1..8 noise bytes arrive before the reply
    truncate: float = 0.0  # the reply is cut short

    def __post_init__(self) -> None:
        for name in ("drop", "corrupt", "garbage", "truncate"):
            value = getattr(self, name)
            if not 0.0 <= value <= 1.0:
                raise ValueError(f"fault probability {name}={value} outside 0..1")

    def any(self) -> bool:
        return bool(self.drop or self.corrupt or self.garbage or self.truncate)


def mangle(faults: Faults, rng: random.Random, packet: bytes) -> bytes | None:
    """The reply as the host receives it (None: dropped)."""
    f = faults
    if f.drop and rng.random() < f.drop:
        return None
    out = bytearray(packet)
    if f.truncate and rng.random() < f.truncate:
        del out[rng.randrange(1, len(out)):]
    if f.corrupt and rng.random() < f.corrupt:
        out[rng.randrange(len(out))] ^= 1 << rng.randrange(8)
    if f.garbage and rng.random() < f.garbage:
        out[0:0] = bytes(rng.randrange(0xFF) for _ in range(rng.randint(1, 8)))
    return bytes(out)
