"""cdr: a JointState read from its serialized bytes equals rclpy's own deserialization."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from constrained_smc_ros.formats.cdr import JointStateReader, MalformedMessage, header_stamp, read_float64_multi_array

names = st.lists(st.text(st.characters(codec="utf-8", exclude_characters="\x00"), max_size=12), max_size=9)
doubles = st.floats(allow_nan=True, allow_infinity=True, width=64)


def _msg(name, pos, vel, eff, frame="", sec=0, nanosec=0) -> JointState:
    m = JointState()
    m.header.frame_id = frame
    m.header.stamp.sec = sec
    m.header.stamp.nanosec = nanosec
    m.name = list(name)
    m.position = [float(x) for x in pos]
    m.velocity = [float(x) for x in vel]
    m.effort = [float(x) for x in eff]
    return m


def _same(a, b) -> bool:
    return len(a) == len(b) and all(x == y or (math.isnan(x) and math.isnan(y)) for x, y in zip(a, b))


@settings(max_examples=200, deadline=None)
@given(names, st.lists(doubles, max_size=9), st.lists(doubles, max_size=9), st.lists(doubles, max_size=9),
       st.text(st.characters(codec="utf-8", exclude_characters="\x00"), max_size=7),
       st.integers(-2**31, 2**31 - 1), st.integers(0, 2**32 - 1))
def test_every_field_read_from_the_bytes_equals_the_message(name, pos, vel, eff, frame, sec, nanosec):
    reader = JointStateReader(derive=lambda n: ("derived", n))
    out = reader.read(serialize_message(_msg(name, pos, vel, eff, frame, sec, nanosec)))
    assert (out.sec, out.nanosec) == (sec, nanosec)
    assert header_stamp(serialize_message(_msg(name, pos, vel, eff, frame, sec, nanosec))) == (sec, nanosec)
    assert out.name == tuple(name) and out.derived == ("derived", tuple(name))
    assert _same(out.position, pos) and _same(out.velocity, vel) and _same(out.effort, eff)


def test_the_names_are_derived_once_per_distinct_list():
    calls = []
    reader = JointStateReader(derive=lambda n: calls.append(n) or len(calls))
    a = serialize_message(_msg(["j1", "j2"], [1.0, 2.0], [3.0, 4.0], []))
    b = serialize_message(_msg(["j2", "j1", "finger"], [1.0, 2.0, 0.0], [3.0, 4.0, 0.0], []))
    got = [reader.read(m).derived for m in (a, a, b, a, b)]
    assert got == [1, 1, 2, 1, 2] and calls == [("j1", "j2"), ("j2", "j1", "finger")]
    assert reader.read(a).position == (1.0, 2.0) and reader.read(b).position == (1.0, 2.0, 0.0)


@pytest.mark.parametrize("cut", [0, 3, 15, 20, 40, -1])
def test_truncated_or_foreign_bytes_raise_malformed_message(cut):
    raw = serialize_message(_msg(["joint1", "joint2"], [0.1, 0.2], [0.3, 0.4], [0.5, 0.6]))
    with pytest.raises(MalformedMessage):
        JointStateReader().read(raw[:cut])
    with pytest.raises(MalformedMessage):
        JointStateReader().read(b"\x07" + raw[1:])  # not a CDR encapsulation


def test_a_huge_array_count_is_malformed_not_a_memory_error():
    raw = bytearray(serialize_message(_msg(["j"], [1.0], [2.0], [])))
    # the position count sits right after the one name ("j\0": length 2, padded to 4)
    i = raw.index(b"j\x00") + 4
    raw[i:i + 4] = (2**31).to_bytes(4, "little")
    with pytest.raises(MalformedMessage):
        JointStateReader().read(bytes(raw))


@settings(max_examples=200, deadline=None)
@given(st.lists(doubles, max_size=9), st.integers(0, 2**32 - 1),
       st.lists(st.tuples(st.text(st.characters(codec="utf-8", exclude_characters="\x00"), max_size=20),
                          st.integers(0, 2**32 - 1), st.integers(0, 2**32 - 1)), max_size=3))
def test_a_float64_multi_array_read_from_the_bytes_equals_the_message(data, offset, dims):
    m = Float64MultiArray()
    m.data = [float(x) for x in data]
    m.layout.data_offset = offset
    m.layout.dim = [MultiArrayDimension(label=lb, size=sz, stride=sd) for lb, sz, sd in dims]
    got, got_offset, label = read_float64_multi_array(serialize_message(m))
    assert _same(got, data) and got_offset == offset
    assert label == (dims[0][0] if dims else None)


def test_a_truncated_float64_multi_array_is_malformed():
    m = Float64MultiArray(data=[1.0, 2.0])
    m.layout.dim = [MultiArrayDimension(label="valid_for_us=2000", size=2, stride=2)]
    raw = serialize_message(m)
    for cut in (0, 5, 12, 30, len(raw) - 1):
        with pytest.raises(MalformedMessage):
            read_float64_multi_array(raw[:cut])
