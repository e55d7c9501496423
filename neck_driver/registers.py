"""Registers by ``Reg`` name: values to and from bytes, and the typed methods of a bus.

Values are range-checked and packed before anything is sent (``LimitError``: the servo is
untouched); blocks decode signed-aware. ``RegisterAccess`` gives a bus ``read``, ``write``
and the rest on top of the raw block transactions it declares abstract (template methods:
``DynamixelBus`` implements them). Addresses and ranges are data in ``control_table``.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Iterable, Mapping

from .control_table import ControlTable, Reg, control_table
from .errors import LimitError
from .status import Reply, ServoInfo

HARDWARE_ERROR_STATUS = 70  # e-manual control table; same address on every X-series model


def decode_value(data: bytes, signed: bool) -> int:
    return int.from_bytes(data, "little", signed=signed)


def decode_block(table: ControlTable, address: int, data: bytes) -> dict[Reg, int]:
    """Every register wholly inside ``data`` read from ``address``, decoded (signed aware)."""
    out = {}
    end = address + len(data)
    for r in table.covering(address, len(data)):
        if r.address >= address and r.end <= end:
            off = r.address - address
            out[r.reg] = int.from_bytes(data[off:off + r.size], "little", signed=r.signed)
    return out


def check_value(table: ControlTable, reg: Reg, value: int, servo_id: int | None = None) -> int:
    """``value`` as an int if it fits ``reg``'s range, else ``LimitError`` (nothing sent)."""
    r = table[reg]
    if not r.writable:
        raise LimitError(f"{r.name} ({r.address}) is read-only", servo_id=servo_id,
                         value=value, allowed=(r.minimum, r.maximum))
    if isinstance(value, bool) or not isinstance(value, int):
        given: object = value
        if isinstance(given, float) and given.is_integer():
            value = int(given)
        else:
            raise LimitError(f"{r.name} takes an integer in [{r.minimum}, {r.maximum}], got "
                             f"{value!r}", servo_id=servo_id, value=None,
                             allowed=(r.minimum, r.maximum))
    if not r.in_range(value):
        raise LimitError(f"{r.name} = {value} is outside [{r.minimum}, {r.maximum}]"
                         + (f" (servo {servo_id})" if servo_id is not None else ""),
                         servo_id=servo_id, value=value, allowed=(r.minimum, r.maximum))
    return value


def pack_block(table: ControlTable, values: Mapping[Reg, int], servo_id: int | None = None
               ) -> tuple[int, bytes]:
    """(start address, bytes) of contiguous registers ``values``, each range-checked."""
    regs = sorted((table[reg] for reg in values), key=lambda r: r.address)
    out = bytearray()
    for prev, r in zip([None] + regs[:-1], regs):
        if prev is not None and prev.end != r.address:
            raise ValueError(f"{prev.name} and {r.name} are not contiguous")
        v = check_value(table, r.reg, values[r.reg], servo_id)
        out += v.to_bytes(r.size, "little", signed=v < 0)
    return regs[0].address, bytes(out)


class RegisterAccess(ABC):
    """Registers by name, model-aware and range-checked, over a bus's block transactions."""

    servos: dict[int, ServoInfo]    # what each ID answered to its latest ping

    @abstractmethod
    def ping(self, servo_id: int) -> ServoInfo: ...

    @abstractmethod
    def read_block(self, servo_id: int, address: int, length: int) -> Reply: ...

    @abstractmethod
    def write_block(self, servo_id: int, address: int, data: bytes) -> None: ...

    @abstractmethod
    def write_block_no_reply(self, servo_id: int, address: int, data: bytes) -> None: ...

    @abstractmethod
    def sync_read(self, ids: Iterable[int], address: int, length: int, *,
                  fast: bool | None = None) -> dict[int, Reply]: ...

    @abstractmethod
    def sync_write(self, address: int, length: int, data: Mapping[int, bytes]) -> None: ...

    def table(self, servo_id: int) -> ControlTable:
        """The control table of ``servo_id``'s model (pinging it the first time)."""
        info = self.servos.get(servo_id) or self.ping(servo_id)
        return control_table(info.model_number)

    def read(self, servo_id: int, reg: Reg) -> int:
        r = self.table(servo_id)[reg]
        return decode_value(self.read_block(servo_id, r.address, r.size).data, r.signed)

    def read_regs(self, servo_id: int, first: Reg, last: Reg) -> dict[Reg, int]:
        """Registers ``first``..``last`` (inclusive) in one read, decoded."""
        t = self.table(servo_id)
        start, end = t[first].address, t[last].end
        return decode_block(t, start, self.read_block(servo_id, start, end - start).data)

    def write(self, servo_id: int, reg: Reg, value: int) -> None:
        """Write one register after checking its range (``LimitError``: nothing sent)."""
        address, data = pack_block(self.table(servo_id), {reg: value}, servo_id)
        self.write_block(servo_id, address, data)

    def write_no_reply(self, servo_id: int, reg: Reg, value: int) -> None:
        """Write without waiting for a status (for Status Return Level < 2)."""
        address, data = pack_block(self.table(servo_id), {reg: value}, servo_id)
        self.write_block_no_reply(servo_id, address, data)

    def write_regs(self, servo_id: int, values: Mapping[Reg, int]) -> None:
        address, data = pack_block(self.table(servo_id), values, servo_id)
        self.write_block(servo_id, address, data)

    def hardware_error(self, servo_id: int) -> int:
        """Hardware Error Status (70), read now."""
        reply = self.read_block(servo_id, HARDWARE_ERROR_STATUS, 1)
        return reply.data[0]

    def sync_write_regs(self, values: Mapping[int, Mapping[Reg, int]]) -> None:
        """Sync Write of the same contiguous registers to several servos, range-checked."""
        blocks = {sid: pack_block(self.table(sid), regs, sid) for sid, regs in values.items()}
        addresses = {a for a, _ in blocks.values()}
        lengths = {len(d) for _, d in blocks.values()}
        if len(addresses) != 1 or len(lengths) != 1:
            raise ValueError("sync write needs the same registers on every servo")
        self.sync_write(addresses.pop(), lengths.pop(), {s: d for s, (_, d) in blocks.items()})

    def sync_read_regs(self, ids: Iterable[int], first: Reg, last: Reg, *,
                       fast: bool | None = None) -> dict[int, tuple[Reply, dict[Reg, int]]]:
        ids = tuple(ids)
        tables = {s: self.table(s) for s in ids}
        t0 = tables[ids[0]]
        start, end = t0[first].address, t0[last].end
        replies = self.sync_read(ids, start, end - start, fast=fast)
        return {s: (r, decode_block(tables[s], start, r.data)) for s, r in replies.items()}
