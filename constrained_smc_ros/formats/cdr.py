"""The 1 kHz streams' messages read straight from their serialized (CDR) bytes.

rclpy builds a Python message object for every message it takes (a ``JointState``, its
``Header``, ``Time`` and arrays; a ``Float64MultiArray`` with its layout), a large part of what
a 1 kHz stream costs a receiving node (docs/studies/cpu_profile.md).  A raw subscription hands the
callback the serialized bytes instead, and this module takes from them what the nodes use:

* :class:`JointStateReader`: the stamp, the names (parsed once per distinct name list and cached
  with whatever the caller derives from them, e.g. the indices of its joints) and the position /
  velocity / effort arrays of a ``sensor_msgs/JointState``;
* :func:`read_float64_multi_array`: the data, ``layout.data_offset`` and the first dimension's
  label of a ``std_msgs/Float64MultiArray`` (a torque command, its state tag and its validity).

Format (OMG CDR, XCDR1, as Fast DDS writes it): a 4-byte encapsulation header (byte 1: 1 =
little endian, 0 = big endian), then the fields in order, each aligned to its size counted from
the end of that header.  A string is a uint32 length (with the terminating NUL) and the bytes; a
sequence a uint32 count and its elements (float64: after padding to 8).  JointState:
``header.stamp`` (int32 sec, uint32 nanosec), ``header.frame_id``, ``name`` (strings),
``position``, ``velocity``, ``effort``.  Float64MultiArray: ``layout.dim`` (each: string label,
uint32 size, uint32 stride), uint32 ``layout.data_offset``, ``data``.

No ROS and no I/O in this module.
"""

from __future__ import annotations

import struct
from typing import Any, Callable, Dict, Optional, Tuple

_ORIGIN = 4  # alignment counts from the end of the encapsulation header
_U32 = {True: struct.Struct("<I"), False: struct.Struct(">I")}
_STAMP = {True: struct.Struct("<iI"), False: struct.Struct(">iI")}


class MalformedMessage(ValueError):
    """The bytes are not a serialized message of the type (truncated, bad lengths, unknown encoding)."""


def _encoding(buf: bytes, least: int) -> bool:
    """Little endian (True) or big; raises :class:`MalformedMessage` unless a CDR header."""
    if len(buf) < least or buf[0] != 0 or buf[1] not in (0, 1):
        raise MalformedMessage("not a CDR message (encapsulation header)")
    return buf[1] == 1


def _doubles(buf: bytes, off: int, little: bool) -> Tuple[Tuple[float, ...], int]:
    """A sequence<float64> at ``off``: its values and the offset after it."""
    off += -(off - _ORIGIN) % 4
    (n,) = _U32[little].unpack_from(buf, off)
    off += 4
    if not n:
        return (), off
    off += -(off - _ORIGIN) % 8
    st = _STRUCTS.get((little, n))
    if st is None:
        if 8 * n > len(buf):
            raise MalformedMessage(f"an array of {n} doubles in {len(buf)} bytes")
        if len(_STRUCTS) >= 64:  # a stream has one or two lengths
            _STRUCTS.clear()
        st = _STRUCTS[(little, n)] = struct.Struct(("<" if little else ">") + f"{n}d")
    return st.unpack_from(buf, off), off + st.size


#: unpackers of float64 arrays by (little endian, length)
_STRUCTS: Dict[Tuple[bool, int], struct.Struct] = {}


def _string(buf: bytes, off: int, little: bool) -> Tuple[str, int]:
    """A string at ``off``: its text and the offset after it."""
    off += -(off - _ORIGIN) % 4
    (n,) = _U32[little].unpack_from(buf, off)
    end = off + 4 + n
    if n < 1 or end > len(buf) or buf[end - 1] != 0:
        raise MalformedMessage("a string without its terminating NUL")
    return bytes(buf[off + 4:end - 1]).decode("utf-8", errors="replace"), end


def read_float64_multi_array(buf: bytes) -> Tuple[Tuple[float, ...], int, Optional[str]]:
    """``(data, layout.data_offset, layout.dim[0].label or None)`` of a serialized
    ``std_msgs/Float64MultiArray`` (raises :class:`MalformedMessage`)."""
    try:
        little = _encoding(buf, 12)
        u32 = _U32[little]
        (count,) = u32.unpack_from(buf, 4)
        off = 8
        label = None
        for k in range(count):
            text, off = _string(buf, off, little)
            if k == 0:
                label = text
            off += -(off - _ORIGIN) % 4 + 8  # size, stride
        off += -(off - _ORIGIN) % 4
        (data_offset,) = u32.unpack_from(buf, off)
        data, _ = _doubles(buf, off + 4, little)
    except struct.error as exc:
        raise MalformedMessage(f"truncated: {exc}") from None
    return data, data_offset, label


def header_stamp(buf: bytes) -> Tuple[int, int]:
    """``(sec, nanosec)`` of a serialized message that starts with a ``std_msgs/Header`` (a
    JointState), without parsing the rest (raises :class:`MalformedMessage`)."""
    little = _encoding(buf, 12)
    return _STAMP[little].unpack_from(buf, 4)


class JointState:
    """What :meth:`JointStateReader.read` found (plain attributes; arrays are tuples of float).

    ``derived`` is what the reader's ``derive`` callback returned for these names (cached).
    """

    __slots__ = ("sec", "nanosec", "name", "position", "velocity", "effort", "derived")

    def __init__(self) -> None:
        self.sec = 0
        self.nanosec = 0
        self.name: Tuple[str, ...] = ()
        self.position: Tuple[float, ...] = ()
        self.velocity: Tuple[float, ...] = ()
        self.effort: Tuple[float, ...] = ()
        self.derived: Any = None


class JointStateReader:
    """Parses serialized JointStates; the name list and ``derive(names)`` are cached per distinct
    serialized name list (at most ``max_cached``; a stream has one or a few).

    :meth:`read` fills and returns one reused :class:`JointState`, valid until the next call.
    """

    def __init__(self, derive: Optional[Callable[[Tuple[str, ...]], Any]] = None, max_cached: int = 16) -> None:
        self._derive = derive
        self._cache: Dict[bytes, Tuple[Tuple[str, ...], Any]] = {}
        self._max_cached = max_cached
        self._out = JointState()

    def read(self, buf: bytes) -> JointState:
        """The JointState in ``buf`` (raises :class:`MalformedMessage`)."""
        try:
            little = _encoding(buf, 16)
            u32 = _U32[little]
            out = self._out
            out.sec, out.nanosec = _STAMP[little].unpack_from(buf, 4)
            (n,) = u32.unpack_from(buf, 12)  # frame_id length, NUL included
            off = 16 + n
            off += -(off - _ORIGIN) % 4
            start = off
            (count,) = u32.unpack_from(buf, off)
            off += 4
            for _ in range(count):  # skip the names: their bytes are the cache key
                off += -(off - _ORIGIN) % 4
                (n,) = u32.unpack_from(buf, off)
                off += 4 + n
            if off > len(buf):
                raise MalformedMessage("the names run past the end")
            key = buf[start:off]
            hit = self._cache.get(key)
            if hit is None:
                hit = self._names(buf, start, count, little)
            out.name, out.derived = hit
            out.position, off = _doubles(buf, off, little)
            out.velocity, off = _doubles(buf, off, little)
            out.effort, off = _doubles(buf, off, little)
        except struct.error as exc:
            raise MalformedMessage(f"truncated: {exc}") from None
        return out

    def _names(self, buf: bytes, start: int, count: int, little: bool) -> Tuple[Tuple[str, ...], Any]:
        off = start + 4
        names = []
        for _ in range(count):
            name, off = _string(buf, off, little)
            names.append(name)
        key = tuple(names)
        hit = (key, self._derive(key) if self._derive is not None else None)
        if len(self._cache) >= self._max_cached:
            self._cache.clear()
        self._cache[bytes(buf[start:off])] = hit
        return hit
