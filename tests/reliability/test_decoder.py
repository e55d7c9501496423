"""Decoder robustness: whatever the "servo" side sends, a transaction ends in a value that a
well-formed reply really carried, or in a typed error, within the port's computed timeout.

The servo side is scripted two ways, both under a real clock (the port's deadlines are
``time.monotonic``) with the driver's real budgets (a few ms at 1 Mbps):

* through ``FakeBus.reply_filter``: every reply of the emulated servos is replaced by bytes
  built from a hypothesis recipe - noise, the genuine reply truncated or with a bit flipped
  or a bad CRC, the genuine reply re-addressed to another ID, replies of someone else,
  forged but well-formed replies of the right servo, floods of foreign packets, stray
  headers - for a read, a write, a ping, a plain Sync Read and a Fast Sync Read;
* through a small pyserial-compatible object that never stops talking (endless noise, an
  endless flood of other servos' replies, endless truncated headers), the one stream the
  emulator cannot produce: a transaction must still end at its deadline.

The oracle: a value returned must be the data of a CRC-correct status packet from the
addressed servo with exactly the requested length (anything else - another servo's reply,
a longer or shorter one - is not an answer to this request); otherwise the call raises
``ServoTimeout``, ``CorruptPacket`` or ``ServoError``. Elapsed time is compared with the
budgets the port computed (``port.last_timeout_s``), with slack for Python.
"""

from __future__ import annotations

import threading
import time

import heads
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from neck_driver import protocol as p
from neck_driver.bus import DynamixelBus, ServoInfo
from neck_driver.clock import RealClock
from neck_driver.control_table import Reg
from neck_driver.errors import CorruptPacket, ServoError, ServoTimeout
from neck_driver.port import NeckPort

TYPED = (ServoTimeout, CorruptPacket, ServoError)
SLACK_S = 0.25          # Python's own time on top of the budgets (parsing a flood, GC)

# -- recipes -----------------------------------------------------------------------------------

_ids = st.one_of(st.sampled_from([1, 2]), st.integers(0, 252))
_params = st.one_of(st.binary(min_size=2, max_size=6), st.binary(max_size=40))
_error = st.one_of(st.just(0), st.just(0x80), st.integers(0, 255))
segment = st.one_of(
    st.tuples(st.just("genuine")),
    st.tuples(st.just("noise"), st.binary(min_size=1, max_size=60)),
    st.tuples(st.just("truncated"), st.integers(1, 200)),
    st.tuples(st.just("flip"), st.integers(0, 200), st.integers(0, 7)),
    st.tuples(st.just("bad_crc"),),
    st.tuples(st.just("reid"), _ids),
    st.tuples(st.just("foreign"), _ids, _error, _params),
    st.tuples(st.just("forged"), _error, _params),
    st.tuples(st.just("flood"), st.integers(2, 300), _ids),
    st.tuples(st.just("header"), st.binary(max_size=6)),
)
recipe = st.lists(segment, max_size=6)


def build(rec, genuine: bytes, target: int) -> bytes:
    out = bytearray()
    for seg in rec:
        kind = seg[0]
        if kind == "genuine":
            out += genuine
        elif kind == "noise":
            out += seg[1]
        elif kind == "truncated":
            out += genuine[:seg[1] % len(genuine)]
        elif kind == "flip":
            g = bytearray(genuine)
            g[seg[1] % len(g)] ^= 1 << seg[2]
            out += g
        elif kind == "bad_crc":
            out += genuine[:-1] + bytes((genuine[-1] ^ 0x5A,))
        elif kind == "reid":
            st_ = p.decode_one(genuine)
            assert isinstance(st_, p.Status)
            out += p.Status(seg[1], st_.error, st_.params).encode()
        elif kind == "foreign":
            out += p.Status(seg[1], seg[2], seg[3]).encode()
        elif kind == "forged":
            out += p.Status(target, seg[1], seg[2]).encode()
        elif kind == "flood":
            out += p.Status(seg[2], 0, b"\x00\x08\x00\x00").encode() * seg[1]
        elif kind == "header":
            out += p.HEADER + seg[1]
    return bytes(out)


def well_formed(stream: bytes, target: int) -> list[p.Status]:
    """Every CRC-correct status packet from ``target`` found at any offset of ``stream``."""
    found = []
    i = stream.find(p.HEADER)
    while i >= 0:
        if i + 7 <= len(stream):
            n = stream[i + 5] | stream[i + 6] << 8
            raw = stream[i:i + 7 + n]
            if n >= 3 and len(raw) == 7 + n and raw[4] == target:
                try:
                    pkt = p.decode_one(raw)
                except ValueError:
                    pkt = None
                if isinstance(pkt, p.Status):
                    found.append(pkt)
        i = stream.find(p.HEADER, i + 1)
    return found


class Script:
    """A reply filter: the n-th reply is replaced by ``recipes[n]`` (then genuine replies)."""

    def __init__(self, recipes, target_of):
        self.recipes = list(recipes)
        self.target_of = target_of
        self.sent: list[bytes] = []

    def __call__(self, packet: bytes, ready: float) -> bytes:
        n = len(self.sent)
        if n < len(self.recipes):
            packet = build(self.recipes[n], packet, self.target_of(packet))
        self.sent.append(packet)
        return packet


# -- the fake bus under a real clock ---------------------------------------------------------------

@pytest.fixture(scope="module")
def line():
    r = heads.make_rig(clock=RealClock(), servo_options={"pan": {"return_delay": 0},
                                                          "tilt": {"return_delay": 0}})
    bus = DynamixelBus.open(r.url, retries=0)
    bus.ping(1)
    bus.ping(2)
    yield r, bus
    bus.close()
    r.close()


TRUE_SERVOS = {i: ServoInfo(i, 1060, 48, 1_000_000) for i in (1, 2)}


def _target_of(packet: bytes) -> int:
    return packet[4]


OPS = {
    # name: (call, expected data length, ids answering)
    "read": (lambda b: b.read_block(1, 132, 4), 4, (1,)),
    "write": (lambda b: b.write(1, Reg.LED, 1), 0, (1,)),
    "ping": (lambda b: b.ping(1), 3, (1,)),
    "sync_read": (lambda b: b.sync_read((1, 2), 132, 4, fast=False), 4, (1, 2)),
    "fast_sync_read": (lambda b: b.sync_read((1, 2), 132, 4, fast=True), None, (1, 2)),
}


def _check_result(op, result, streams):
    """``result`` must be what some well-formed reply of the right servo carried."""
    _, length, ids = OPS[op]
    joined = b"".join(streams)
    if op == "fast_sync_read":
        # One status from 0xFE with every slot; its CRC covers them all.
        packets = [s for s in well_formed(joined, p.BROADCAST_ID)
                   if len(s.params) == 2 * (4 + 4) - 3]
        slots = {(sl.id, sl.data) for s in packets for sl in p.parse_fast_sync_reply(s, 4)}
        # A failed fast read falls back to a plain Sync Read (ordinary statuses).
        slots |= {(sid, bytes(s.params)) for sid in ids for s in well_formed(joined, sid)
                  if len(s.params) == 4 and not s.error & 0x7F}
        for sid, reply in result.items():
            assert (sid, reply.data) in slots, (sid, reply.data)
        return
    if op == "sync_read":
        for sid, reply in result.items():
            ok = {bytes(s.params) for s in well_formed(joined, sid)
                  if len(s.params) == length and not s.error & 0x7F}
            assert reply.data in ok, (sid, reply.data, ok)
        return
    packets = [s for s in well_formed(joined, 1) if not s.error & 0x7F]
    if op == "read":
        assert result.data in {bytes(s.params) for s in packets if len(s.params) == length}
    elif op == "ping":
        assert (result.model_number, result.firmware) in {
            (s.params[0] | s.params[1] << 8, s.params[2]) for s in packets if len(s.params) == 3}
    elif op == "write":
        assert any(len(s.params) == 0 for s in packets), "a write acknowledged by a non-ack"


@settings(max_examples=800, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(op=st.sampled_from(sorted(OPS)), recipes=st.lists(recipe, min_size=1, max_size=3))
def test_any_reply_stream_ends_in_a_true_value_or_a_typed_error_in_time(line, op, recipes):
    r, bus = line
    script = Script(recipes, _target_of)
    call = OPS[op][0]
    before = bus.counters["transactions"]
    bus.alerts.clear()
    bus.servos.update(TRUE_SERVOS)  # a forged ping of an earlier example may have changed them
    r.bus.reply_filter = script
    t0 = time.monotonic()
    try:
        result = call(bus)
    except TYPED:
        result = None
    finally:
        elapsed = time.monotonic() - t0
        r.bus.reply_filter = None
    transactions = bus.counters["transactions"] - before
    assert elapsed <= max(transactions, 1) * max(bus.port.last_timeout_s, 0.01) + SLACK_S
    if result is not None:
        _check_result(op, result, script.sent)
    # The line is usable again at once: the next transaction gets the true answer.
    assert bus.read_block(2, 0, 2).data == (1060).to_bytes(2, "little")


# -- a servo side that never stops ------------------------------------------------------------------

class Endless:
    """A pyserial-compatible port whose other end talks forever (no emulated form)."""

    def __init__(self, chunk: bytes):
        self.chunk = chunk
        self.timeout = 0
        self.baudrate = 1_000_000
        self.is_open = True
        self._buf = b""

    @property
    def in_waiting(self) -> int:
        return 4096

    def read(self, n: int = 1) -> bytes:
        while len(self._buf) < n:
            self._buf += self.chunk
        out, self._buf = self._buf[:n], self._buf[n:]
        return out

    def write(self, data) -> int:
        return len(data)

    def reset_input_buffer(self) -> None:
        self._buf = b""

    def close(self) -> None:
        self.is_open = False


STREAMS = {
    "noise": bytes(range(7, 250, 3)),
    "foreign flood": p.Status(7, 0, b"\x00\x08\x00\x00").encode(),
    "truncated headers": p.HEADER + b"\x01\xff\x00\x55",
    "stuffed headers": b"\xff\xff\xfd\xfd" * 8,
}


@pytest.mark.parametrize("stream", sorted(STREAMS))
@pytest.mark.parametrize("op", sorted(OPS))
def test_an_endless_stream_cannot_hold_a_transaction_past_its_deadline(stream, op):
    port = NeckPort("loop://")
    port.openPort()
    port.ser.close()
    port.ser = Endless(STREAMS[stream])
    bus = DynamixelBus(port, retries=0)
    bus.servos = dict(TRUE_SERVOS)
    outcome: list = []

    def run():
        t0 = time.monotonic()
        try:
            outcome.append(OPS[op][0](bus))
        except TYPED as exc:
            outcome.append(exc)
        except BaseException as exc:  # anything else is a failure, reported below
            outcome.append(("untyped", exc))
        outcome.append(time.monotonic() - t0)

    worker = threading.Thread(target=run, name=f"endless-{op}", daemon=True)
    worker.start()
    worker.join(5.0)
    try:
        assert not worker.is_alive(), f"{op} still running 5 s into an endless {stream}"
        result, elapsed = outcome
        assert isinstance(result, TYPED), result
        assert elapsed <= port.last_timeout_s + SLACK_S
    finally:
        port.ser = Silent()  # a stuck worker then times out and ends


class Silent(Endless):
    def __init__(self):
        super().__init__(b"")

    @property
    def in_waiting(self) -> int:
        return 0

    def read(self, n: int = 1) -> bytes:
        return b""


# -- regressions: a well-formed status of the wrong size is not the answer --------------------------

@pytest.mark.parametrize("op, params", [("read", b"\x01\x02"), ("read", b"\x01\x02\x03\x04\x05"),
                                        ("sync_read", b"\x01"), ("write", b"\x07"),
                                        ("ping", b"\x64\x04\x30\x00")])
def test_a_stale_reply_of_another_size_is_corrupt_not_data(line, op, params):
    # E.g. the late status of an earlier, shorter read of the same servo: before, a 2-byte
    # status answered a 4-byte read with its two bytes and its CRC.
    r, bus = line
    bus.servos.update(TRUE_SERVOS)
    r.bus.reply_filter = Script([[("forged", 0, params)]], _target_of)
    try:
        with pytest.raises(CorruptPacket):
            OPS[op][0](bus)
    finally:
        r.bus.reply_filter = None
