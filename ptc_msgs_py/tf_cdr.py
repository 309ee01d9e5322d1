"""``tf2_msgs/msg/TFMessage`` as CDR bytes, encoded by hand (no tf2_msgs wheel exists on PyPI,
so rclpy cannot serialize it; the recorder writes the bytes itself).

Layout (XCDR1, little endian; alignment relative to the byte after the 4-byte encapsulation
header ``00 01 00 00``)::

    uint32 count                                 # geometry_msgs/TransformStamped[] transforms
    per transform:
      int32 sec, uint32 nanosec                  # header.stamp
      uint32 len, bytes, NUL                     # header.frame_id (len counts the NUL)
      uint32 len, bytes, NUL                     # child_frame_id
      pad to 8; float64 x, y, z                  # transform.translation
      float64 x, y, z, w                         # transform.rotation
"""
from __future__ import annotations

import struct

TYPE = 'tf2_msgs/msg/TFMessage'    # its schema text: definitions.BUNDLED + installed deps

HEADER = b'\x00\x01\x00\x00'
_U32 = struct.Struct('<I')
_STAMP = struct.Struct('<iI')
_POSE = struct.Struct('<7d')


def _string(out: bytearray, text: str) -> None:
    _pad(out, 4)
    raw = text.encode()
    out += _U32.pack(len(raw) + 1)
    out += raw + b'\x00'


def _pad(out: bytearray, alignment: int) -> None:
    out += b'\x00' * (-(len(out) - len(HEADER)) % alignment)


def encode(stamp_ns: int, transforms) -> bytes:
    """The CDR payload of a TFMessage: ``transforms`` (link_tf.Transform-like: parent, child,
    translation xyz, rotation xyzw), all stamped ``stamp_ns``."""
    sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
    out = bytearray(HEADER)
    out += _U32.pack(len(transforms))
    for t in transforms:
        _pad(out, 4)
        out += _STAMP.pack(sec, nanosec)
        _string(out, t.parent)
        _string(out, t.child)
        _pad(out, 8)
        out += _POSE.pack(*t.translation, *t.rotation)
    return bytes(out)
