"""``profile_scenario.py micro``: per-message costs in isolation (us), and executor experiments.

``deserialize_message`` / ``serialize_message`` of the scenario's messages (the conversions a take
and a publish do), message constructors, array assignments, and what a raw CDR parse / build with
``struct`` would cost instead; then (unless ``--no-ros``) the executor experiments: CPU of a
process spinning an EventsExecutor as the nodes do with no work, with a 1 kHz timer, publishing at
1 kHz, and of a receiving process (deserializing or raw), each side a ``micro-child`` process of
``profile_scenario.py`` (:func:`micro_child`).  Writes ``DIR/micro.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from typing import Any, Dict, List, Tuple

from benchmarks.common import PROFILE_SCRIPT, run_children


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--no-ros", action="store_true", help="only the conversions, no executor experiments")
    p.add_argument("--duration", type=float, default=3.0)


def command(args: argparse.Namespace) -> int:
    """Per-message costs in isolation (us, median of batches, ``time.thread_time``): the
    conversions a take and a publish do, what a raw (CDR) parse or build would cost instead, and
    the array assignments of the hot paths."""
    import array
    import statistics
    import struct

    from rclpy.serialization import deserialize_message, serialize_message
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    def bench(fn, n: int = 2000, batches: int = 15) -> float:
        res = []
        for _ in range(batches):
            t0 = time.thread_time()
            for _ in range(n):
                fn()
            res.append((time.thread_time() - t0) / n * 1e6)
        return statistics.median(res)

    js = JointState()
    js.name = ["joint1", "joint2"]
    js.header.stamp.sec, js.header.stamp.nanosec = 1797186113, 50216152
    js.position, js.velocity, js.effort = [0.46, -0.89], [0.1, -0.2], [12.0, 3.0]
    js_raw = serialize_message(js)
    fm2, fm8 = Float64MultiArray(), Float64MultiArray()
    fm2.data, fm8.data = [1.0, 2.0], [float(i) for i in range(8)]
    fm20 = Float64MultiArray()
    fm20.data = [float(i) for i in range(20)]
    raw2, raw8 = serialize_message(fm2), serialize_message(fm8)
    lst2, lst8 = [1.0, 2.0], [float(i) for i in range(8)]
    arr2 = array.array("d", lst2)

    def parse_js(raw: bytes = js_raw) -> Tuple[Any, ...]:
        # CDR little endian: 4-byte encapsulation, stamp, frame_id, names, then three float64 sequences
        sec, nsec, flen = struct.unpack_from("<iII", raw, 4)
        off = 16 + flen
        off += -off % 4
        (n,) = struct.unpack_from("<I", raw, off)
        off += 4
        names = []
        for _ in range(n):
            (ln,) = struct.unpack_from("<I", raw, off)
            names.append(raw[off + 4:off + 3 + ln])
            off += 4 + ln
            off += -off % 4
        seqs = []
        for _ in range(3):
            off += -off % 4
            (m,) = struct.unpack_from("<I", raw, off)
            off += 4
            off += -(off - 4) % 8  # float64 aligned to 8 in the CDR body (after the 4-byte header)
            seqs.append(struct.unpack_from(f"<{m}d", raw, off))
            off += 8 * m
        return sec, nsec, names, seqs

    def build_fm(values=lst2, tag: int = 0) -> bytes:
        # encapsulation, layout.dim [] , layout.data_offset, len(data), pad to 8 in the body, the doubles
        n = len(values)
        return b"\x00\x01\x00\x00" + struct.pack(f"<III4x{n}d", 0, tag, n, *values)

    # the real serializer leaves the 4 padding bytes unset: compare what the bytes decode to
    assert list(deserialize_message(build_fm(), Float64MultiArray).data) == lst2
    assert bytes(raw2)[:16] == build_fm()[:16] and bytes(raw2)[20:] == build_fm()[20:]
    got = parse_js()
    assert got[0] == 1797186113 and got[2] == [b"joint1", b"joint2"] and list(got[3][2]) == [12.0, 3.0], got

    rows = {
        "deserialize_message JointState (2 joints): CDR -> C -> Python, as a take": bench(
            lambda: deserialize_message(js_raw, JointState)),
        "serialize_message JointState (2 joints): Python -> C -> CDR, as a publish": bench(
            lambda: serialize_message(js)),
        "deserialize_message Float64MultiArray (2)": bench(lambda: deserialize_message(raw2, Float64MultiArray)),
        "deserialize_message Float64MultiArray (8)": bench(lambda: deserialize_message(raw8, Float64MultiArray)),
        "serialize_message Float64MultiArray (2)": bench(lambda: serialize_message(fm2)),
        "serialize_message Float64MultiArray (8)": bench(lambda: serialize_message(fm8)),
        "serialize_message Float64MultiArray (20)": bench(lambda: serialize_message(fm20)),
        "JointState() constructor": bench(JointState),
        "Float64MultiArray() constructor": bench(Float64MultiArray),
        "msg.data = list of 2 floats (array('d') conversion)": bench(lambda: setattr(fm2, "data", lst2)),
        "msg.data = list of 8 floats": bench(lambda: setattr(fm8, "data", lst8)),
        "msg.data = array('d') of 2 (no conversion)": bench(lambda: setattr(fm2, "data", arr2)),
        "raw parse of a JointState CDR with struct (names, 3 sequences)": bench(parse_js),
        "raw build of a Float64MultiArray CDR (2) with struct": bench(build_fm),
        "msg1 == msg2 Float64MultiArray (8), equal": bench(lambda: fm8 == deserialize_message(raw8, Float64MultiArray)),
    }
    for k, v in rows.items():
        print(f"| {k} | {v:.2f} |")
    doc: Dict[str, Any] = {"conversions_us": rows, "load_avg_1min_before": os.getloadavg()[0]}
    if not args.no_ros:
        print("\n| executor experiment (EventsExecutor, spin_once(0.05) loop) | CPU, % of a core |\n|---|---|")
        doc["executor"] = _executor_experiments(args.duration)
    doc["load_avg_1min_after"] = os.getloadavg()[0]
    os.makedirs(args.out, exist_ok=True)
    with open(os.path.join(args.out, "micro.json"), "w") as f:
        json.dump(doc, f, indent=1)
    return 0


def micro_child(argv: List[str]) -> int:
    """One side of an executor experiment of ``micro``: ``send`` (a 1 kHz timer on the
    EventsExecutor, publishing ``--type`` none | fm (Float64MultiArray of 8) | js (JointState of
    2 joints), ``--raw``: pre-serialized bytes) or ``recv`` (a subscription, ``--raw``: raw bytes),
    each spun as ``node_common.run_node`` spins (``spin_once(timeout_sec=0.05)``); process CPU over
    ``--duration`` s after the traffic started, as JSON in ``--out``."""
    ap = argparse.ArgumentParser()
    ap.add_argument("role", choices=("send", "recv", "idle"))
    ap.add_argument("--type", default="none")
    ap.add_argument("--raw", type=int, default=0)
    ap.add_argument("--rate", type=float, default=1000.0)
    ap.add_argument("--wait-sub", type=int, default=0)
    ap.add_argument("--duration", type=float, default=3.0)
    ap.add_argument("--out", required=True)
    a = ap.parse_args(argv)
    import rclpy
    from rclpy.experimental import EventsExecutor
    from rclpy.node import Node
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from constrained_smc_ros.ros.node_common import QOS_ANY, QOS_STREAM

    rclpy.init()
    node = Node("micro_" + a.role)
    ex = EventsExecutor()
    ex.add_node(node)
    msg_type = JointState if a.type == "js" else Float64MultiArray
    count = [0]
    if a.type == "js":
        msg = JointState()
        msg.name = ["joint1", "joint2"]
        msg.position, msg.velocity, msg.effort = [0.46, -0.89], [0.1, -0.2], [12.0, 3.0]
    else:
        msg = Float64MultiArray()
        msg.data = [float(i) for i in range(8)]
    raw = serialize_message(msg)
    if a.role == "send":
        pub = node.create_publisher(msg_type, "micro", QOS_STREAM)

        def tick() -> None:
            count[0] += 1
            if a.type == "none":
                return
            if a.type == "js":
                msg.header.stamp.nanosec = count[0]
            pub.publish(raw if a.raw else msg)

        node.create_timer(1.0 / a.rate, tick)
    elif a.role == "recv":
        def on_msg(_m) -> None:
            count[0] += 1
        node.create_subscription(msg_type, "micro", on_msg, QOS_ANY, raw=bool(a.raw))

    def spin_until(pred, timeout: float) -> None:
        t_end = time.monotonic() + timeout
        while not pred() and time.monotonic() < t_end:
            ex.spin_once(timeout_sec=0.05)

    if a.role == "send" and a.wait_sub:
        spin_until(lambda: pub.get_subscription_count() >= a.wait_sub, 20.0)
    if a.role == "recv":
        spin_until(lambda: count[0] > 0, 30.0)
    spin_until(lambda: False, 0.5)  # warm-up
    n0, c0, t0 = count[0], time.process_time(), time.monotonic()
    spin_until(lambda: False, a.duration)
    n1, c1, t1 = count[0], time.process_time(), time.monotonic()
    if a.role == "send":
        spin_until(lambda: False, 1.0)  # the receiver's window ends before the traffic stops
    with open(a.out, "w") as f:
        json.dump({"cpu_pct": 100.0 * (c1 - c0) / (t1 - t0), "events_per_s": (n1 - n0) / (t1 - t0)}, f)
    ex.shutdown()
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


def _executor_experiments(duration: float) -> Dict[str, Any]:
    """The ``micro`` executor experiments: CPU (% of a core) of a sender and a receiver process."""
    out: Dict[str, Any] = {}
    cases = [
        ("spin loop only, no timer, no traffic", [["idle"]]),
        ("1 kHz timer, empty callback", [["send", "--type", "none"]]),
        ("1 kHz timer publishing Float64MultiArray(8), no subscriber", [["send", "--type", "fm"]]),
        ("1 kHz Float64MultiArray(8) -> subscription", [["recv", "--type", "fm"],
                                                        ["send", "--type", "fm", "--wait-sub", "1"]]),
        ("1 kHz Float64MultiArray(8) -> raw subscription", [["recv", "--type", "fm", "--raw", "1"],
                                                            ["send", "--type", "fm", "--wait-sub", "1"]]),
        ("1 kHz JointState(2) -> subscription", [["recv", "--type", "js"],
                                                 ["send", "--type", "js", "--wait-sub", "1"]]),
        ("1 kHz JointState(2) -> raw subscription", [["recv", "--type", "js", "--raw", "1"],
                                                     ["send", "--type", "js", "--wait-sub", "1"]]),
        ("1 kHz JointState(2) published pre-serialized -> subscription",
         [["recv", "--type", "js"], ["send", "--type", "js", "--raw", "1", "--wait-sub", "1"]]),
    ]
    for name, sides in cases:
        # a role may appear once per case (send, recv): the row is keyed by role
        row = run_children(PROFILE_SCRIPT, "csmc_micro_",
                           [(side[0], ["micro-child", *side, "--duration", str(duration)]) for side in sides],
                           duration + 60)
        out[name] = row
        print(f"| {name} | " + " | ".join(f"{r}: {v.get('cpu_pct', float('nan')):.1f} % at "
                                          f"{v.get('events_per_s', float('nan')):.0f}/s" for r, v in row.items())
              + " |", flush=True)
    return out
