"""A serialized ``sensor_msgs/JointState`` read for the live intake: stamp, names and positions, no message object.

At 1 kHz the recognizer spent more time turning each received JointState into an rclpy message (a Python
object per message, header and stamp included, 32 new strings) than reading it: ~45 µs of ~190 µs per message
on its main thread. The node therefore subscribes raw (rclpy hands over the serialized bytes) and reads the
three fields it uses from them with :class:`JointStateReader`:

* the stream sends the same joint names in every message (one list per publisher): the names' bytes are
  compared with the ones already decoded, and the same tuple of names comes back (decoded only once);
* the positions are a NumPy view of the message's doubles;
* velocities, efforts and the frame id are not read.

Why not a library's reader: per 32-joint message (process CPU, 20k messages, one process, 18 Dec), rclpy's
``deserialize_message`` takes 18 µs and rosbags' ``Typestore.deserialize_cdr`` 35 µs (it also refuses the
bytes rclpy hands over, whose tail carries the middleware's padding, unless they are cut to the message's own
size); this reader takes 3 µs. At 1 kHz that difference is 1.5 % to 3 % of a core, against a 25 % budget for
the whole intake.

The layout is OMG CDR (XCDR1, as ``rmw_fastrtps`` and ``rmw_cyclonedds`` send it), little or big endian, after
the 4-byte encapsulation header; alignment is relative to the end of that header::

    int32 sec, uint32 nanosec, string frame_id, sequence<string> name, sequence<double> position, ...

A string is ``uint32`` length (NUL included) then its bytes; a sequence is ``uint32`` count (aligned to 4) then
its elements (doubles aligned to 8). Anything else (another encapsulation, a message cut short, a count beyond
the message's size) raises :class:`CdrError`: the caller falls back to the middleware's own deserialisation
(``rclpy.serialization.deserialize_message``), which reads every encoding the middleware sends.
"""

from __future__ import annotations

import struct

import numpy as np

ENCAPSULATIONS = {b"\x00\x00": ">", b"\x00\x01": "<"}  # CDR_BE, CDR_LE
HEADER_BYTES = 4  # encapsulation id (2) + options (2)
MAX_NAME_SETS = 16  # distinct joint-name lists remembered (one per publisher of a split stream)
MIN_STRING_BYTES = 5  # uint32 length + at least the NUL


class CdrError(ValueError):
    """The bytes are not a JointState this reader handles (the caller falls back to the middleware's reader)."""


class JointStateReader:
    """Reads ``(stamp [ns], names, positions)`` from serialized JointStates (see the module docstring).

    ``names`` is a tuple shared by every message with the same name bytes; ``positions`` is a read-only
    float64 view of the message (copy it to keep it beyond the message's life, or to write to it).
    """

    def __init__(self) -> None:
        self._name_sets: list[tuple[bytes, tuple[str, ...]]] = []  # (serialized name sequence, names)

    def read(self, raw: bytes) -> tuple[int, tuple[str, ...], np.ndarray]:
        order = ENCAPSULATIONS.get(bytes(raw[:2]))
        if order is None or len(raw) < HEADER_BYTES + 16:
            msg = f"not a CDR JointState (encapsulation {bytes(raw[:2]).hex() or 'missing'}, {len(raw)} bytes)"
            raise CdrError(msg)
        try:
            sec, nanosec, frame_bytes = struct.unpack_from(order + "iII", raw, HEADER_BYTES)
            offset = _align(12 + frame_bytes, 4)  # the name sequence, relative to the end of the header
            names, offset = self._names(raw, offset, order)
            offset = _align(offset, 4)
            (count,) = struct.unpack_from(order + "I", raw, HEADER_BYTES + offset)
            offset += 4
            if count:
                offset = _align(offset, 8)
            if HEADER_BYTES + offset + 8 * count > len(raw):
                msg = f"{count} positions in a {len(raw)}-byte message"
                raise CdrError(msg)
            positions = np.frombuffer(raw, dtype=order + "f8", count=count, offset=HEADER_BYTES + offset)
        except struct.error as err:
            msg = f"JointState cut short ({len(raw)} bytes): {err}"
            raise CdrError(msg) from err
        return sec * 1_000_000_000 + nanosec, names, positions

    def _names(self, raw: bytes, offset: int, order: str) -> tuple[tuple[str, ...], int]:
        """The name sequence at ``offset``: the known tuple if its bytes are known, else decoded (and kept)."""
        start = HEADER_BYTES + offset
        for serialized, names in self._name_sets:
            if raw[start:start + len(serialized)] == serialized:
                return names, offset + len(serialized)
        (count,) = struct.unpack_from(order + "I", raw, start)
        if count * MIN_STRING_BYTES > len(raw) - start:
            msg = f"{count} joint names in a {len(raw)}-byte message"
            raise CdrError(msg)
        offset += 4
        decoded = []
        for _ in range(count):
            offset = _align(offset, 4)
            (length,) = struct.unpack_from(order + "I", raw, HEADER_BYTES + offset)
            begin = HEADER_BYTES + offset + 4
            end = begin + length
            if length < 1 or end > len(raw) or raw[end - 1] != 0:
                msg = f"joint name {len(decoded)} malformed (length {length} in a {len(raw)}-byte message)"
                raise CdrError(msg)
            try:
                decoded.append(bytes(raw[begin:end - 1]).decode("utf-8"))
            except UnicodeDecodeError as err:
                msg = f"joint name {len(decoded)} is not UTF-8"
                raise CdrError(msg) from err
            offset += 4 + length
        names = tuple(decoded)
        if len(self._name_sets) >= MAX_NAME_SETS:
            self._name_sets.pop(0)
        self._name_sets.append((bytes(raw[start:HEADER_BYTES + offset]), names))
        return names, offset


def _align(offset: int, size: int) -> int:
    return (offset + size - 1) & ~(size - 1)
