"""Bitfield-selected response headers shared by the Yost 3-Space protocols.

A 3-Space response header is a run of fixed-width fields; a bitfield chooses which of them are
present, and the present ones follow each other in bit order with no padding. Gen 2 and Gen 3
differ only in the field table and the byte order, which the protocol modules pass in.
"""

from __future__ import annotations

import struct
from collections.abc import Callable, Sequence
from typing import Generic, NamedTuple, TypeVar


class HeaderField(NamedTuple):
    """One header field: its bit in the bitfield, its name and its ``struct`` code."""

    bit: int
    name: str
    fmt: str


H = TypeVar("H")


class BitfieldHeaderLayout(Generic[H]):
    """The byte layout that a header bitfield implies.

    Parameters
    ----------
    bits : int
        The header bitfield; a bit the table does not know raises ``ValueError``.
    fields : sequence of HeaderField
        Every field of the protocol, in wire (bit) order.
    byte_order : str
        ``">"`` (big-endian) or ``"<"`` (little-endian).
    header_type : callable
        The NamedTuple class :meth:`unpack` returns; its field names are the table's, and a field the
        bitfield leaves out is ``None`` there.
    label : str
        Names the header in the error for unknown bits.
    """

    def __init__(
        self,
        bits: int,
        *,
        fields: Sequence[HeaderField],
        byte_order: str,
        header_type: Callable[..., H],
        label: str,
    ) -> None:
        known = 0
        for f in fields:
            known |= f.bit
        if bits & ~known:
            raise ValueError(f"unknown {label} bits in 0x{bits:02X}")
        present = [f for f in fields if bits & f.bit]
        self.bits = bits
        self.names = tuple(f.name for f in present)
        self.struct = struct.Struct(byte_order + "".join(f.fmt for f in present))
        self.size = self.struct.size
        #: Byte offset of each present field inside the header.
        self.offsets: dict[str, int] = {}
        off = 0
        for f in present:
            self.offsets[f.name] = off
            off += struct.calcsize(byte_order + f.fmt)
        self._header_type = header_type

    def offset(self, name: str) -> int | None:
        """Byte offset of a field inside the header, ``None`` if the bitfield leaves it out."""
        return self.offsets.get(name)

    def unpack(self, data: bytes | bytearray | memoryview, offset: int = 0) -> H:
        """Decode the header at ``data[offset:]``; absent fields are ``None``."""
        values = self.struct.unpack_from(data, offset)
        return self._header_type(**dict(zip(self.names, values, strict=True)))

    def pack(self, header: H) -> bytes:
        """Encode the present fields of ``header``; a ``None`` among them is sent as 0."""
        values = (getattr(header, n) for n in self.names)
        return self.struct.pack(*(0 if v is None else v for v in values))
