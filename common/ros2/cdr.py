"""OMG CDR (XCDR1), as ROS 2 serialises messages (the rmw's "cdr" format).

A payload starts with the 4-byte encapsulation header: 00 01 (CDR_LE) or 00 00 (CDR_BE), then
two option bytes; every primitive is aligned to its own size relative to the byte after that
header. The writer writes little-endian without options (what ROS 2 on every supported platform
sends); the reader takes either byte order and ignores the options (nothing a plain CDR
reader needs: XCDR1 reserves them, and trailing padding is harmless).
"""
from __future__ import annotations

import struct

ENCAPSULATION_LE = b"\x00\x01\x00\x00"


class CdrWriter:
    def __init__(self) -> None:
        self._body = bytearray()

    def _align(self, size: int) -> None:
        self._body += b"\x00" * (-len(self._body) % size)

    def int32(self, v: int) -> "CdrWriter":
        self._align(4)
        self._body += struct.pack("<i", v)
        return self

    def uint32(self, v: int) -> "CdrWriter":
        self._align(4)
        self._body += struct.pack("<I", v)
        return self

    def float64(self, v: float) -> "CdrWriter":
        self._align(8)
        self._body += struct.pack("<d", v)
        return self

    def string(self, s: str) -> "CdrWriter":
        """uint32 length including the terminating NUL, the UTF-8 bytes, the NUL."""
        data = s.encode("utf-8") + b"\x00"
        self.uint32(len(data))
        self._body += data
        return self

    def sequence_length(self, n: int) -> "CdrWriter":
        return self.uint32(n)

    def payload(self) -> bytes:
        return ENCAPSULATION_LE + bytes(self._body)


class CdrError(ValueError):
    pass


BYTE_ORDERS = {b"\x00\x00": ">", b"\x00\x01": "<"}   # encapsulation kind: CDR_BE, CDR_LE


class CdrReader:
    """Reads a plain CDR payload of either byte order (the encapsulation kind is checked)."""

    def __init__(self, payload: bytes):
        order = BYTE_ORDERS.get(bytes(payload[:2]))
        if order is None or len(payload) < 4:
            raise CdrError(f"not plain CDR (encapsulation header {bytes(payload[:4]).hex()})")
        self._order = order
        self._body = memoryview(payload)[4:]
        self._pos = 0

    def _take(self, fmt: str, size: int):
        self._pos += -self._pos % size
        end = self._pos + size
        if end > len(self._body):
            raise CdrError("payload too short")
        (value,) = struct.unpack_from(self._order + fmt, self._body, self._pos)
        self._pos = end
        return value

    def int32(self) -> int:
        return self._take("i", 4)

    def uint32(self) -> int:
        return self._take("I", 4)

    def float64(self) -> float:
        return self._take("d", 8)

    def string(self) -> str:
        n = self.uint32()
        end = self._pos + n
        if n < 1 or end > len(self._body):
            raise CdrError("bad string length")
        text = bytes(self._body[self._pos:end - 1]).decode("utf-8", errors="replace")
        self._pos = end
        return text
