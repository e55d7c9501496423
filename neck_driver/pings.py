"""The ping exchanges the bus makes itself, on the port (the SDK's pings drop the firmware
byte, wait ~800 ms for a broadcast and keep one reply per ID).

Each function writes one Ping and listens only as long as the answers it waits for need,
decoding with ``protocol.StreamDecoder``; what the answers mean is the bus's
(``status.servo_info``). No SDK here: the port's snake_case methods only.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from . import protocol as p
from .port import NeckPort
from .status import PING_PARAMS

PING_REPLY_BYTES = 14           # header 4, id, len 2, inst, err, model 2, fw, crc 2


@dataclass
class Heard:
    """What a ping brought back: the statuses in arrival order, whether anything did not
    decode (replies colliding, noise), and whether the packet left at all."""

    statuses: list[p.Status] = field(default_factory=list)
    garbled: bool = False
    sent: bool = True


def _feed(heard: Heard, dec: p.StreamDecoder, chunk: bytes) -> list[p.Status]:
    new = []
    for item in dec.feed(chunk) if chunk else ():
        if isinstance(item, p.DecodeError):
            heard.garbled = True
        elif isinstance(item, p.Status):
            new.append(item)
    heard.statuses += new
    return new


def ping_one(port: NeckPort, servo_id: int) -> Heard:
    """Ping ``servo_id``; stop at its first status."""
    packet = p.encode_instruction(servo_id, p.PING)
    dec = p.StreamDecoder()
    heard = Heard()
    with port.transaction(replies=1):
        port.discard_input()
        if port.send(packet) != len(packet):
            heard.sent = False
            return heard
        port.set_timeout(port.timeout_for(PING_REPLY_BYTES, 1, len(packet)))
        while True:
            chunk = port.receive(max(1, PING_REPLY_BYTES - dec.pending()))
            if any(s.id == servo_id for s in _feed(heard, dec, chunk)):
                return heard
            if port.timed_out():
                break
    heard.garbled = heard.garbled or any(isinstance(i, p.DecodeError) for i in dec.flush())
    return heard


def ping_broadcast(port: NeckPort, wanted: list[int]) -> Heard:
    """One broadcast Ping, listened to until every ID in ``wanted`` answered or the highest
    one's slot passed: ID k answers after k slots of a status packet's wire time plus the
    Return Delay Time (the port's)."""
    packet = p.encode_instruction(p.BROADCAST_ID, p.PING)
    dec = p.StreamDecoder()
    heard = Heard()
    missing = set(wanted)
    with port.transaction(replies=1):
        slot = PING_REPLY_BYTES * 10.0 / port.baudrate + port.return_delay_us * 1e-6
        port.discard_input()
        port.send(packet)
        port.set_timeout(port.timeout_for(PING_REPLY_BYTES, 1, len(packet))
                         + (max(wanted) + 1) * slot)
        while missing:
            chunk = port.receive(PING_REPLY_BYTES)
            for s in _feed(heard, dec, chunk):
                if len(s.params) == PING_PARAMS:
                    missing.discard(s.id)
            if port.timed_out():
                break
    if any(isinstance(i, p.DecodeError) for i in dec.flush()) or dec.skipped:
        heard.garbled = True
    return heard


def ping_listening(port: NeckPort, servo_id: int) -> Heard:
    """Ping ``servo_id`` and listen for the whole budget of two replies, to tell several
    servos sharing the ID (a second status, or replies that collided)."""
    packet = p.encode_instruction(servo_id, p.PING)
    dec = p.StreamDecoder()
    heard = Heard()
    with port.transaction(replies=2):
        port.discard_input()
        port.send(packet)
        port.set_timeout(port.timeout_for(2 * PING_REPLY_BYTES, 2, len(packet)))
        data = port.read_until_deadline(4 * PING_REPLY_BYTES)
    items = dec.feed(data) + dec.flush()
    heard.statuses = [i for i in items if isinstance(i, p.Status)]
    heard.garbled = bool(dec.skipped) or any(isinstance(i, p.DecodeError) for i in items)
    return heard
