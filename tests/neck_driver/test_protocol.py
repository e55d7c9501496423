"""The Protocol 2.0 codec against the e-manual's example packets and random streams."""

from __future__ import annotations

from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from neck_driver import protocol as p

pytestmark = pytest.mark.ideal_only("builds no servo")

GOLDEN = Path(__file__).resolve().parents[1] / "data" / "protocol2_packets.tsv"


def golden_packets() -> list[tuple[str, bytes]]:
    rows = []
    for line in GOLDEN.read_text().splitlines():
        if not line or line.startswith("#") or line.startswith("name\t"):
            continue
        name, hexbytes = line.split("\t")
        rows.append((name, bytes.fromhex(hexbytes)))
    return rows


GOLDEN_ROWS = golden_packets()


def test_golden_file_has_all_19_packets():
    assert len(GOLDEN_ROWS) == 19


def test_crc_check_value():
    assert p.crc16(b"123456789") == 0xFEE8


@pytest.mark.parametrize("name,raw", GOLDEN_ROWS, ids=[r[0] for r in GOLDEN_ROWS])
def test_golden_packet_decodes_and_reencodes_exactly(name, raw):
    packet = p.decode_one(raw)
    assert packet.encode() == raw
    if isinstance(packet, p.Status):
        assert packet.error_number == 0 and not packet.alert


def test_golden_fields():
    rows = dict(GOLDEN_ROWS)
    ping = p.decode_one(rows["ping status id1 (model 1030, fw 38)"])
    assert isinstance(ping, p.Status)
    assert (ping.id, p.bytes_to_int(ping.params[:2]), ping.params[2]) == (1, 1030, 38)
    goal = p.decode_one(rows["write goal position 512 id1"])
    assert goal.instruction == p.WRITE
    assert p.bytes_to_int(goal.params[:2]) == 116 and p.bytes_to_int(goal.params[2:]) == 512
    sw = p.decode_one(rows["sync write goal 150 id1, 170 id2"])
    assert sw.id == p.BROADCAST_ID and sw.instruction == p.SYNC_WRITE
    assert p.encode_instruction(1, p.READ, p.u16(132) + p.u16(4)) == rows["read present position id1"]
    assert p.encode_status(1, 0, p.u32(166)) == rows["read status id1 value 166"]


def test_stuffing_round_trips_and_is_counted_in_length():
    params = b"\x74\x00\xff\xff\xfd\x01"
    raw = p.encode_instruction(1, p.WRITE, params)
    assert b"\xff\xff\xfd\xfd\x01" in raw
    length = raw[5] | raw[6] << 8
    assert length == 1 + len(params) + 1 + 2  # one stuffing byte
    assert p.decode_one(raw) == p.Instruction(1, p.WRITE, params)


@given(st.binary(max_size=64))
def test_stuff_unstuff_inverse(body):
    assert p.unstuff(p.stuff(body)) == body
    stuffed = p.stuff(body)
    # after stuffing no FF FF FD is followed by anything but FD
    i = stuffed.find(b"\xff\xff\xfd")
    while i >= 0:
        assert stuffed[i + 3:i + 4] == b"\xfd"
        i = stuffed.find(b"\xff\xff\xfd", i + 4)


def test_error_byte_alert_and_number():
    s = p.Status(1, p.error_byte(p.ERR_ACCESS, alert=True))
    assert s.alert and s.error_number == 7
    assert p.decode_one(s.encode()) == s


def test_decoder_skips_noise_and_reports_bad_crc():
    good = p.encode_status(1, 0, b"\x01\x02")
    bad = bytearray(p.encode_status(2, 0, b"\x03"))
    bad[-1] ^= 0xFF
    dec = p.StreamDecoder()
    out = dec.feed(b"\x00\x13\xff" + bytes(bad) + b"\xfe" + good)
    assert [type(x) for x in out] == [p.DecodeError, p.Status]
    assert out[0].kind == "crc" and out[0].id == 2
    assert out[1] == p.Status(1, 0, b"\x01\x02")


def test_decoder_byte_by_byte():
    raws = [raw for _, raw in GOLDEN_ROWS]
    dec = p.StreamDecoder()
    got = []
    for b in b"".join(raws):
        got += dec.feed(bytes((b,)))
    assert [g.encode() for g in got] == raws


def test_decoder_truncated_packet_followed_by_good_one():
    first = p.encode_status(1, 0, p.u32(1234))
    second = p.encode_status(2, 0, p.u32(99))
    dec = p.StreamDecoder()
    out = dec.feed(first[:9] + second) + dec.flush()
    kinds = [getattr(x, "kind", "packet") for x in out]
    assert kinds == ["truncated", "packet"]
    assert out[1] == p.Status(2, 0, p.u32(99))


def test_decoder_flush_reports_partial():
    dec = p.StreamDecoder()
    assert dec.feed(p.encode_status(1, 0, b"\x00" * 4)[:-3]) == []
    out = dec.flush()
    assert len(out) == 1 and out[0].kind == "truncated"


def test_decoder_impossible_length():
    dec = p.StreamDecoder()
    out = dec.feed(b"\xff\xff\xfd\x00\x01\x01\x00\x55" + p.encode_status(3))
    assert out[0].kind == "length"
    assert out[-1] == p.Status(3)


def test_fast_sync_reply_round_trip():
    slots = [p.FastSlot(1, 0, p.u32(2048)), p.FastSlot(2, 0x80, b"\xff\xff\xfd\x00")]
    raw = p.encode_fast_sync_reply(slots)
    status = p.decode_one(raw)
    assert status.id == p.BROADCAST_ID
    assert p.parse_fast_sync_reply(status, 4) == slots


packets = st.one_of(
    st.builds(p.Instruction, st.integers(0, 0xFE), st.sampled_from(list(p.INSTRUCTION_NAMES)),
              st.binary(max_size=40)).filter(lambda x: x.instruction != p.STATUS),
    st.builds(p.Status, st.integers(0, 0xFD), st.integers(0, 255), st.binary(max_size=40)),
)


@settings(max_examples=300)
@given(st.lists(st.tuples(st.binary(max_size=12), packets), max_size=6), st.binary(max_size=12),
       st.integers(1, 17))
def test_noise_around_valid_packets(chunks, tail, step):
    stream = b"".join(noise + pkt.encode() for noise, pkt in chunks) + tail
    dec = p.StreamDecoder()
    out = []
    for i in range(0, len(stream), step):
        out += dec.feed(stream[i:i + step])
    out += dec.flush()
    decoded = [x for x in out if not isinstance(x, p.DecodeError)]
    # never a packet that fails its CRC: every decoded packet re-encodes to bytes of the stream
    for pkt in decoded:
        assert _wire_form(pkt) in stream
    if not any(b"\xff" in noise for noise, _ in chunks):
        # noise that cannot start a header never costs a packet
        assert decoded == [pkt for _, pkt in chunks]


def _wire_form(pkt):
    if isinstance(pkt, p.Status) and pkt.id == p.BROADCAST_ID:  # fast replies: unstuffed
        return p._frame(pkt.id, bytes((p.STATUS, pkt.error)) + pkt.params, stuffed=False)
    return pkt.encode()


@settings(max_examples=300)
@given(st.binary(max_size=300), st.integers(1, 50))
def test_random_bytes_never_crash(data, step):
    dec = p.StreamDecoder()
    out = []
    for i in range(0, len(data), step):
        out += dec.feed(data[i:i + step])
    out += dec.flush()
    for x in out:
        if not isinstance(x, p.DecodeError):
            assert _wire_form(x) in data  # only whole, CRC-valid frames come out
    assert dec.pending() == 0
