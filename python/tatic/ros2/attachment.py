"""The attachment rmw_zenoh puts on every published sample (docs/design.md, "Publishers").

    int64 sequence number, little-endian
    int64 source timestamp, ns since the UNIX epoch, little-endian
    u8    length of the publisher GID (always 16)
    16 B  the publisher GID

That is zenoh-ext's serialization of (i64, i64, [u8; 16]): a sequence is prefixed by its
LEB128 length, which is one byte for 16.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

GID_SIZE = 16
SIZE = 8 + 8 + 1 + GID_SIZE


@dataclass(frozen=True)
class Attachment:
    sequence_number: int
    source_timestamp_ns: int
    gid: bytes

    def encode(self) -> bytes:
        if len(self.gid) != GID_SIZE:
            raise ValueError(f"a GID has {GID_SIZE} bytes, not {len(self.gid)}")
        return struct.pack("<qqB", self.sequence_number, self.source_timestamp_ns,
                           GID_SIZE) + bytes(self.gid)

    @classmethod
    def decode(cls, data: bytes) -> Attachment:
        if len(data) != SIZE or data[16] != GID_SIZE:
            raise ValueError(f"not an rmw_zenoh attachment ({len(data)} bytes)")
        seq, ts, _ = struct.unpack_from("<qqB", data)
        return cls(seq, ts, bytes(data[17:]))
