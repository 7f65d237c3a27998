"""Profiles of the nodes of ``launch/paper_scenario.sh`` during the motion (issue 12, docs/cpu_profile.md).

Not part of the report (``run.py`` does not import it).  Three commands:

``run [--nodes controller,sim,manager,recorder] [--out DIR] [--no-bag] [--timer thread|wall]``
    For each node in turn, the default scenario (one robot, recording unless ``--no-bag``) with
    that one node under cProfile, the others as usual: ``$CSMC_PYTHON`` is a small shell wrapper
    that starts only that node's module through ``wrap`` below.  The profiler is switched on at the
    manager's ``motion started`` line (SIGUSR1 to the node) and off at ``reached C`` (SIGUSR2,
    which also writes ``DIR/<node>.prof`` and ``DIR/<node>.json``: the window's wall time and the
    CPU of each thread).  The window's CPU of every node (``section_scenario_cpu.run_launches``)
    goes to ``DIR/<node>_run.json``.  Timer ``thread`` (default): ``time.thread_time``, CPU time of
    the node's main thread (the executor and every Python callback run there), so time the
    thread waits or is not scheduled is not counted.
``report [--out DIR]``
    Per profiled node: own time by category (executor, message objects, publish, core
    computation, node callbacks, logging, graph queries, bag writing, ...; C builtins such as
    ``math.fsum`` are counted in their callers' category), the top functions by own time with
    their share, and per-callback cost (cumulative us per call).  Prints Markdown, writes
    ``DIR/report.json``.
``perf [--out DIR] [--no-bag]``
    One unprofiled default run with ``perf record`` sampling every node process over the motion
    window (``perf record -F 997 -p ...``, if ``perf`` works here), then ``perf script`` samples
    grouped per node by shared object and symbol (``DIR/perf_report.json``, Markdown on stdout):
    where the native time of each process goes (libpython, i.e. all Python code; rclpy's C++
    executor; the message type support; Fast DDS; libc; the kernel).  ``--reuse``: analyse
    ``DIR/perf.data`` again.

``floor [--out DIR] [--runs N] [--duration S]``
    The scenario's message flow with nothing computed: four processes that only move the 1 kHz
    streams as the scenario does (a 1 kHz timer publishing ``joint_states`` to three subscribers,
    each state answered by a command to two), raw and pre-serialized, on the EventsExecutor.  Its
    CPU per process is the least the design's streams cost in rclpy on this machine
    (``DIR/floor.json``).
``micro [--out DIR]``
    Per-message costs in isolation (us): ``deserialize_message`` / ``serialize_message`` of the
    scenario's messages (the conversions a take and a publish do), message constructors, array
    assignments, and what a raw CDR parse / build with ``struct`` would cost instead; then the
    executor experiments: CPU of a process spinning an EventsExecutor as the nodes do with no work,
    with a 1 kHz timer, publishing at 1 kHz, and of a receiving process (deserializing or raw).

``wrap OUTPREFIX MODULE ARGS...`` runs inside the node process (started by the wrapper): the
node's module as ``__main__`` with SIGUSR1 / SIGUSR2 handlers that start / stop the profiler.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import signal
import subprocess
import sys
import time
from typing import Any, Dict, List, Optional, Tuple

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))


# ----------------------------------------------------------------------------- inside the node


def _thread_cpu() -> Dict[str, Any]:
    from benchmarks.section_scenario_cpu import proc_cpu_s, thread_cpu_s  # imported by wrap() already

    pid = os.getpid()
    return {"t": time.monotonic(), "cpu_s": proc_cpu_s(pid),
            "threads": {str(k): list(v) for k, v in thread_cpu_s(pid).items()}}


def wrap(prefix: str, module: str, args: List[str], timer: str) -> int:
    """Run ``module`` as ``__main__`` (argv ``[module] + args``); SIGUSR1 starts cProfile,
    SIGUSR2 stops it and writes ``prefix.prof`` and ``prefix.json``."""
    import cProfile
    import runpy

    import benchmarks.section_scenario_cpu  # noqa: F401  (before the window: /proc readers)

    clock = time.thread_time if timer == "thread" else time.perf_counter
    state: Dict[str, Any] = {"prof": None, "start": None}

    def on_start(_sig, _frame) -> None:
        if state["prof"] is None:
            state["start"] = _thread_cpu()
            state["prof"] = cProfile.Profile(clock)
            state["prof"].enable()

    def on_stop(_sig, _frame) -> None:
        prof = state["prof"]
        if prof is None or state.get("stopped"):
            return
        prof.disable()
        state["stopped"] = True
        end = _thread_cpu()
        prof.dump_stats(prefix + ".prof")
        with open(prefix + ".json", "w") as f:
            json.dump({"module": module, "timer": timer, "pid": os.getpid(), "start": state["start"], "end": end},
                      f, indent=1)

    signal.signal(signal.SIGUSR1, on_start)
    signal.signal(signal.SIGUSR2, on_stop)
    sys.argv = [module] + list(args)
    try:
        runpy.run_module(module, run_name="__main__", alter_sys=False)
    except SystemExit as exc:
        return int(exc.code or 0) if not isinstance(exc.code, str) else 1
    return 0


# ----------------------------------------------------------------------------- the runs


def _wrapper_script(out: str, node: str, module: str, timer: str) -> str:
    """A ``$CSMC_PYTHON`` that starts ``module`` through ``wrap`` and runs anything else as is."""
    path = os.path.join(out, f"python_{node}.sh")
    py, me = sys.executable, os.path.abspath(__file__)
    prefix = os.path.join(out, node)
    with open(path, "w") as f:
        f.write("#!/bin/sh\n"
                f'if [ "$1" = "-m" ] && [ "$2" = "{module}" ]; then\n'
                "  shift 2\n"
                f'  exec "{py}" "{me}" wrap --timer {timer} "{prefix}" "{module}" "$@"\n'
                "fi\n"
                f'exec "{py}" "$@"\n')
    os.chmod(path, 0o755)
    return path


def cmd_run(args: argparse.Namespace) -> int:
    from benchmarks.section_scenario_cpu import NODES, run_launches

    os.makedirs(args.out, exist_ok=True)
    for node in args.nodes.split(","):
        module = NODES[node]
        for ext in (".prof", ".json"):
            if os.path.exists(os.path.join(args.out, node + ext)):
                os.unlink(os.path.join(args.out, node + ext))
        wrapper = _wrapper_script(args.out, node, module, args.timer)

        def on_window(launch, kind: str, node: str = node) -> None:
            pid = launch.find_nodes().get(node)
            if pid is not None:
                os.kill(pid, signal.SIGUSR1 if kind == "start" else signal.SIGUSR2)

        print(f"profiling {node} ({module}) ...", flush=True)
        row = run_launches(("",), not args.no_bag, False, python=wrapper, on_window=on_window)
        with open(os.path.join(args.out, f"{node}_run.json"), "w") as f:
            json.dump(row, f, indent=1, default=str)
        cpu = row.get("cpu_pct") or {}
        print(f"  load {row.get('load_avg_1min')}, CPU (% of a core) " +
              ", ".join(f"{k} {v:.1f}" for k, v in cpu.items()) + (f"; error {row['error'][:300]}" if "error" in row
                                                                    else ""), flush=True)
    return 0


#: shared object -> what runs there (first match)
_DSO_GROUPS: List[Tuple[str, str]] = [
    ("libpython", "Python interpreter (every Python function: callbacks, message classes, rclpy's Python)"),
    ("_rclpy_pybind11", "rclpy C++ (EventsExecutor, pybind11 glue, take / publish wrappers)"),
    ("rosidl", "message type support (C <-> Python conversion, CDR)"),
    ("__rosidl", "message type support (C <-> Python conversion, CDR)"),
    ("_s.cpython", "message type support (C <-> Python conversion, CDR)"),
    ("libfastrtps", "Fast DDS"), ("libfastcdr", "Fast DDS"), ("libfastdds", "Fast DDS"),
    ("librmw", "rcl / rmw"), ("librcl", "rcl / rmw"), ("librcutils", "rcl / rmw"), ("librcpputils", "rcl / rmw"),
    ("libc.so", "libc (malloc / free, memcpy, locks, semaphores)"), ("libstdc++", "C++ runtime (libstdc++)"),
    ("kernel", "kernel (system calls: futex, shared memory, scheduling)"), ("libm.so", "libm (sin, cos)"),
    ("vdso", "vdso (clock reads)"), ("cpython-311", "Python C modules (math, array, _struct, ...)"),
]


def _perf_samples(data: str) -> List[Tuple[int, int, str, str]]:
    """(pid, tid, dso, symbol) of every sample in a ``perf.data``."""
    res = subprocess.run(["perf", "script", "-i", data, "-F", "pid,tid,ip,sym,dso"], capture_output=True, text=True)
    out = []
    pat = re.compile(r"^\s*(\d+)/(\d+)\s+[0-9a-f]+\s+(.*?)\s+\((.*)\)\s*$")
    for line in res.stdout.splitlines():
        m = pat.match(line)
        if m:
            out.append((int(m.group(1)), int(m.group(2)), os.path.basename(m.group(4)), m.group(3)))
    return out


def perf_breakdown(data: str, pids: Dict[str, int], window_s: float) -> Dict[str, Any]:
    """Per node: samples by shared-object group and the top symbols, % of the node's samples and
    (scaled by the samples' count, 997 Hz) % of a core; main thread and others apart."""
    samples = _perf_samples(data)
    out: Dict[str, Any] = {}
    for node, pid in pids.items():
        mine = [x for x in samples if x[0] == pid]
        n = len(mine) or 1
        groups: Dict[str, int] = {}
        groups_main: Dict[str, int] = {}
        syms: Dict[str, int] = {}
        for _, tid, dso, sym in mine:
            g = next((name for key, name in _DSO_GROUPS if key in dso), dso)
            groups[g] = groups.get(g, 0) + 1
            if tid == pid:
                groups_main[g] = groups_main.get(g, 0) + 1
            k = f"{sym} [{dso}]"
            syms[k] = syms.get(k, 0) + 1
        out[node] = {
            "samples": len(mine), "cpu_pct_from_samples": 100.0 * len(mine) / 997.0 / window_s,
            "main_thread_share_pct": 100.0 * sum(1 for x in mine if x[1] == pid) / n,
            "groups_pct": {g: 100.0 * c / n for g, c in sorted(groups.items(), key=lambda kv: -kv[1])},
            "groups_main_thread_pct": {g: 100.0 * c / n for g, c in sorted(groups_main.items(), key=lambda kv: -kv[1])},
            "top_symbols_pct": {k: 100.0 * c / n for k, c in sorted(syms.items(), key=lambda kv: -kv[1])[:25]},
        }
    return out


def cmd_perf(args: argparse.Namespace) -> int:
    from benchmarks.section_scenario_cpu import run_launches

    os.makedirs(args.out, exist_ok=True)
    data = os.path.join(args.out, "perf.data")
    state: Dict[str, Any] = {}

    def on_window(launch, kind: str) -> None:
        if kind == "start":
            pids = launch.find_nodes()
            state["proc"] = subprocess.Popen(["perf", "record", "-F", "997", "-o", data, "-p",
                                              ",".join(str(p) for p in pids.values())],
                                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        elif "proc" in state:
            state["proc"].send_signal(signal.SIGINT)
            state["proc"].wait(timeout=30)

    if not args.reuse:
        row = run_launches(("",), not args.no_bag, False, on_window=on_window)
        with open(os.path.join(args.out, "perf_run.json"), "w") as f:
            json.dump(row, f, indent=1, default=str)
        if "proc" not in state:
            print("no motion window: " + row.get("error", "")[:500])
            return 1
    row = json.load(open(os.path.join(args.out, "perf_run.json")))
    robot = row["robots"][0]
    res = perf_breakdown(data, robot["pids"], robot["window_s"])
    res["_run"] = {"cpu_pct": row.get("cpu_pct"), "load_avg_1min": row.get("load_avg_1min"),
                   "window_s": robot["window_s"], "paused_pct": robot.get("paused_pct")}
    with open(os.path.join(args.out, "perf_report.json"), "w") as f:
        json.dump(res, f, indent=1)
    print(f"run: load {row.get('load_avg_1min')}, CPU (% of a core) " +
          ", ".join(f"{k} {v:.1f}" for k, v in (row.get("cpu_pct") or {}).items()))
    for node, r in res.items():
        if node.startswith("_"):
            continue
        print(f"\n### {node}: {r['samples']} samples ({r['cpu_pct_from_samples']:.1f} % of a core), main thread "
              f"{r['main_thread_share_pct']:.0f} % of them\n")
        print("| shared object | share (all threads) | main thread |\n|---|---|---|")
        for g, v in r["groups_pct"].items():
            if v >= 0.3:
                print(f"| {g} | {v:.1f} % | {r['groups_main_thread_pct'].get(g, 0.0):.1f} % |")
        print("\n| symbol | share |\n|---|---|")
        for k, v in list(r["top_symbols_pct"].items())[:15]:
            print(f"| `{k}` | {v:.1f} % |")
    return 0


# ----------------------------------------------------------------------------- per-message costs


def cmd_micro(args: argparse.Namespace) -> int:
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
    each spun as ``spin.run_node`` spins (``spin_once(timeout_sec=0.05)``); process CPU over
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

    from constrained_smc_ros.ros.qos import QOS_ANY, QOS_STREAM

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


def _run_children(prefix: str, children: List[Tuple[str, List[str]]], timeout_s: float) -> Dict[str, Any]:
    """Start ``children`` (key, arguments of this script; each gets ``--out FILE`` appended)
    together in one fresh ROS domain, wait for them, and return each one's JSON by key (or
    ``{"error": the end of its stderr}``)."""
    import tempfile
    from pathlib import Path

    from benchmarks.common import load_rosutil

    ru = load_rosutil()
    me = os.path.abspath(__file__)
    lease = ru.DomainLease()
    tmp = tempfile.mkdtemp(prefix=prefix)
    env = ru.ros_env(lease.domain_id, Path(tmp))
    env.pop("COVERAGE_PROCESS_START", None)
    procs = []
    try:
        for k, (key, argv) in enumerate(children):
            path = os.path.join(tmp, f"{k}.json")
            procs.append((key, path, subprocess.Popen([sys.executable, me, *argv, "--out", path], env=env,
                                                      stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)))
        row: Dict[str, Any] = {}
        for key, path, p in procs:
            p.wait(timeout=timeout_s)
            try:
                row[key] = json.load(open(path))
            except (OSError, ValueError):
                row[key] = {"error": (p.stderr.read() if p.stderr else b"").decode(errors="replace")[-300:]}
        return row
    finally:
        for _, _, p in procs:
            if p.poll() is None:
                p.kill()
        lease.release()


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
        row = _run_children("csmc_micro_", [(side[0], ["micro-child", *side, "--duration", str(duration)])
                                            for side in sides], duration + 60)
        out[name] = row
        print(f"| {name} | " + " | ".join(f"{r}: {v.get('cpu_pct', float('nan')):.1f} % at "
                                          f"{v.get('events_per_s', float('nan')):.0f}/s" for r, v in row.items())
              + " |", flush=True)
    return out


# ----------------------------------------------------------------------------- the transport floor

#: the scenario's 1 kHz message flow with nothing computed: role -> (subscribes to, publishes on state)
FLOOR_ROLES = {
    "sim": (("effort_controller/commands",), "joint_states"),  # a 1 kHz timer publishes the state
    "controller": (("joint_states",), "effort_controller/commands"),  # each state answered by a command
    "manager": (("joint_states",), None),
    "recorder": (("joint_states", "effort_controller/commands"), None),
}


def floor_child(argv: List[str]) -> int:
    """One process of ``floor``: the scenario's 1 kHz streams in their cheapest rclpy form (raw
    subscriptions, pre-serialized publishing, the EventsExecutor spun as ``run_node`` spins) and no
    computation; process CPU over ``--duration`` s once every stream flows, JSON in ``--out``."""
    ap = argparse.ArgumentParser()
    ap.add_argument("role", choices=sorted(FLOOR_ROLES))
    ap.add_argument("--duration", type=float, default=6.0)
    ap.add_argument("--states-only", type=int, default=0, help="the recorder takes joint_states only")
    ap.add_argument("--out", required=True)
    a = ap.parse_args(argv)
    import rclpy
    from rclpy.experimental import EventsExecutor
    from rclpy.node import Node
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from constrained_smc_ros.ros.qos import QOS_COMMAND, QOS_STREAM

    types = {"joint_states": JointState, "effort_controller/commands": Float64MultiArray}
    qos = {"joint_states": QOS_STREAM, "effort_controller/commands": QOS_COMMAND}
    js = JointState()
    js.name = ["joint1", "joint2"]
    js.position, js.velocity, js.effort = [0.46, -0.89], [0.1, -0.2], [12.0, 3.0]
    cmd = Float64MultiArray()
    cmd.data = [1.0, 2.0]
    raw = {"joint_states": bytes(serialize_message(js)), "effort_controller/commands": bytes(serialize_message(cmd))}
    subs, out_topic = FLOOR_ROLES[a.role]
    if a.role == "recorder" and a.states_only:
        subs = ("joint_states",)
    rclpy.init()
    node = Node("floor_" + a.role)
    ex = EventsExecutor()
    ex.add_node(node)
    count = {t: 0 for t in subs}
    pub = node.create_publisher(types[out_topic], out_topic, qos[out_topic]) if out_topic else None
    for topic in subs:
        def on_msg(_data: bytes, topic: str = topic) -> None:
            count[topic] += 1
            if pub is not None and a.role == "controller":
                pub.publish(raw[out_topic])
        node.create_subscription(types[topic], topic, on_msg, qos[topic], raw=True)
    if a.role == "sim":
        node.create_timer(0.001, lambda: pub.publish(raw[out_topic]))

    def spin_for(seconds: float, pred=lambda: False) -> None:
        t_end = time.monotonic() + seconds
        while not pred() and time.monotonic() < t_end:
            ex.spin_once(timeout_sec=0.05)

    spin_for(60.0, lambda: all(v > 0 for v in count.values()) and
             (pub is None or pub.get_subscription_count() >= (3 if a.role == "sim" else 1 if a.states_only else 2)))
    spin_for(1.0)  # warm-up: every process sees the whole flow
    n0, c0, t0 = dict(count), time.process_time(), time.monotonic()
    spin_for(a.duration)
    c1, t1 = time.process_time(), time.monotonic()
    rates = {t: (count[t] - n0[t]) / (t1 - t0) for t in subs}
    spin_for(2.0)  # the others' windows end before this process stops its streams
    with open(a.out, "w") as f:
        json.dump({"cpu_pct": 100.0 * (c1 - c0) / (t1 - t0), "received_per_s": rates}, f)
    ex.shutdown()
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


def cmd_floor(args: argparse.Namespace) -> int:
    """The CPU of the scenario's message flow alone: four processes as ``FLOOR_ROLES``, run
    ``--runs`` times; the per-process and total CPU (% of a core), medians."""
    import statistics

    runs: List[Dict[str, Any]] = []
    for _ in range(args.runs):
        row = _run_children("csmc_floor_", [(role, ["floor-child", role, "--duration", str(args.duration),
                                                    "--states-only", str(int(args.states_only))])
                                            for role in FLOOR_ROLES], args.duration + 90)
        row["total_pct"] = sum(r.get("cpu_pct", math.nan) for r in row.values())
        row["load_avg_1min"] = os.getloadavg()[0]
        runs.append(row)
        print(" | ".join(f"{role} {row[role].get('cpu_pct', math.nan):.1f} %" for role in FLOOR_ROLES)
              + f" | total {row['total_pct']:.1f} % | load {row['load_avg_1min']:.2f}", flush=True)
    med = {role: statistics.median(r[role]["cpu_pct"] for r in runs) for role in FLOOR_ROLES}
    med["total"] = statistics.median(r["total_pct"] for r in runs)
    print("medians: " + ", ".join(f"{k} {v:.1f} %" for k, v in med.items()))
    os.makedirs(args.out, exist_ok=True)
    name = "floor_states_only.json" if args.states_only else "floor.json"
    with open(os.path.join(args.out, name), "w") as f:
        json.dump({"runs": runs, "median_pct": med, "recorder_takes_commands": not args.states_only}, f, indent=1)
    return 0


# ----------------------------------------------------------------------------- the report

#: (category, test on (filename, funcname)), first match wins; C builtins not named here are
#: counted in the category of their callers
_RULES: List[Tuple[str, Any]] = [
    ("profiler", lambda f, n: "_lsprof" in n),
    ("executor: spin_once (C++)", lambda f, n: f == "~" and "spin_once" in n),
    ("publish (C: Python->C, CDR, DDS write)", lambda f, n: (f == "~" and "Publisher" in n and "publish" in n)
     or f.endswith("rclpy/publisher.py")),
    ("serialize_message (InputTopic dedup)", lambda f, n: f.endswith("rclpy/serialization.py")
     or (f == "~" and "serialize" in n)),
    ("message objects (Python __init__, properties, __eq__)",
     lambda f, n: re.search(r"/(\w+_msgs|builtin_interfaces|rcl_interfaces)/msg/_\w+\.py$", f) is not None),
    ("logging", lambda f, n: "rcutils_logger" in f or f.endswith("rclpy/logging.py") or (f == "~" and "logging" in n)),
    ("graph queries", lambda f, n: f.endswith("rclpy/topic_endpoint_info.py")
     or (f == "~" and ("get_publishers_info" in n or "get_subscriptions_info" in n or "count_" in n
                       or "get_node_names" in n))
     or (f.endswith("rclpy/node.py")
         and ("info_by_topic" in n or n.startswith("count_") or n.startswith("_get_info")))),
    ("spin loop (Python: run_node, rclpy.ok)", lambda f, n: (f.endswith("spin.py") and n == "run_node")
     or f.endswith("rclpy/utilities.py") or f.endswith("rclpy/context.py")),
    ("rclpy other (Python)", lambda f, n: "/rclpy/" in f),
    ("bag writing (rosbags, Python)", lambda f, n: "/rosbags/" in f or "/mcap" in f or "zstandard" in f),
    ("core computation", lambda f, n: re.search(
        r"constrained_smc_ros/(core|models)/|sim_node/(plants|drive)/", f) is not None),
    ("node callbacks (glue)", lambda f, n: re.search(r"constrained_smc_ros/ros/|sim_node/ros/", f) is not None),
]
BUILTIN_OTHER = "C builtins (callers unknown)"


def calibrate(timer: str, n: int = 200_000) -> Dict[str, float]:
    """cProfile's own cost per profiled call (s), measured here with the profile's timer: the part
    booked on the callee (``callee_*``) and on its caller (``caller_*``), for a Python function
    and for a C builtin.  ``time.thread_time`` is a system call here, about 1.3 us per call in all."""
    import cProfile
    import math
    import pstats

    clock = time.thread_time if timer == "thread" else time.perf_counter

    def f() -> None:
        pass

    def g(n: int) -> None:
        for _ in range(n):
            f()

    def h(n: int) -> None:
        x = 0.5
        for _ in range(n):
            math.cos(x)

    def base(n: int) -> None:
        for _ in range(n):
            pass

    def plain(fn) -> float:
        t0 = time.thread_time()
        fn(n)
        return time.thread_time() - t0

    def profiled(fn) -> Dict[str, float]:
        p = cProfile.Profile(clock)
        p.enable()
        fn(n)
        p.disable()
        return {k[2]: v[2] for k, v in pstats.Stats(p).stats.items()}  # type: ignore[attr-defined]

    t_base = plain(base)
    pg, ph = profiled(g), profiled(h)
    t_f = max(0.0, plain(g) - t_base)  # the calls themselves, unprofiled
    t_cos = max(0.0, plain(h) - t_base)
    cos = next(v for k, v in ph.items() if "math.cos" in k)
    return {"callee_py": max(0.0, (pg["f"] - 0.5 * t_f) / n), "caller_py": max(0.0, (pg["g"] - t_base - 0.5 * t_f) / n),
            "callee_c": max(0.0, (cos - 0.5 * t_cos) / n), "caller_c": max(0.0, (ph["h"] - t_base - 0.5 * t_cos) / n)}


def corrected_own_times(stats: Dict[Any, Any], cal: Dict[str, float]) -> Dict[Any, float]:
    """Own time of every function minus cProfile's cost of its calls (``calibrate``): ncalls x the
    callee part, and for every call it made, the caller part."""
    out: Dict[Any, float] = {}
    made: Dict[Any, float] = {}
    for callee, v in stats.items():
        part = cal["caller_c"] if callee[0] == "~" else cal["caller_py"]
        for caller, cv in v[4].items():
            made[caller] = made.get(caller, 0.0) + cv[1] * part
    for key, v in stats.items():
        callee = cal["callee_c"] if key[0] == "~" else cal["callee_py"]
        out[key] = max(0.0, v[2] - v[1] * callee - made.get(key, 0.0))
    return out


def _category(key: Tuple[str, int, str], stats: Dict[Any, Any], depth: int = 0,
              own: Optional[Dict[Any, float]] = None) -> Dict[str, float]:
    """Own time of ``key`` (``own[key]`` if given, else the profile's) split over categories
    (a builtin's by its callers, in proportion to the time each caller's calls took)."""
    f, _, n = key
    tt = stats[key][2] if own is None else own[key]
    for cat, test in _RULES:
        if test(f, n):
            return {cat: tt}
    if f != "~":
        return {"other (Python)": tt}
    callers = stats[key][4]
    if depth > 3 or not callers:
        return {BUILTIN_OTHER: tt}
    out: Dict[str, float] = {}
    raw = sum(c[2] for c in callers.values()) or 1.0
    for caller, (_, _, ctt, _) in callers.items():
        share = tt * ctt / raw
        if caller not in stats:
            out[BUILTIN_OTHER] = out.get(BUILTIN_OTHER, 0.0) + share
            continue
        for cat in _category(caller, stats, depth + 1):
            out[cat] = out.get(cat, 0.0) + share  # the caller's first category takes it
            break
    return out


def _short(key: Tuple[str, int, str]) -> str:
    f, line, n = key
    if f == "~":
        return n
    parts = f.split("/")
    tail = "/".join(parts[-2:]) if "site-packages" in f or len(parts) > 2 else f
    return f"{tail}:{line}({n})"


#: the callbacks whose per-call cost the report shows: (file suffix, function)
CALLBACKS = [("controller_node.py", "_on_state"), ("controller_node.py", "_tick"), ("controller_node.py", "_control"),
             ("controller_node.py", "_on_bounds"), ("controller_node.py", "_poll_graph"),
             ("controller_node.py", "_publish_diagnostics"), ("inputs.py", "on_message"),
             ("drive_ros.py", "_tick"), ("drive_ros.py", "_on_command"), ("drive.py", "tick"),
             ("plant.py", "advance_steps"), ("manager_node.py", "_on_state"), ("manager_node.py", "_select"),
             ("manager_node.py", "_monitor"), ("waypoints.py", "funnel"), ("waypoints.py", "update"),
             ("recorder_node.py", "on_message"), ("controller.py", "step")]


def _cumulative_ratios(stats: Dict[Any, Any], own: Dict[Any, float]) -> Dict[Any, float]:
    """Per function: corrected / raw cumulative time (its own time and, by the time each call
    took, its callees', recursively; a recursion cycle counts as uncorrected)."""
    callees: Dict[Any, List[Tuple[Any, float]]] = {}
    for callee, v in stats.items():
        for caller, c in v[4].items():
            if caller != callee:
                callees.setdefault(caller, []).append((callee, c[3]))
    memo: Dict[Any, float] = {}
    busy: set = set()

    def ratio(key: Any) -> float:
        if key in memo:
            return memo[key]
        if key in busy:
            return 1.0
        busy.add(key)
        raw, corr = stats[key][2], own[key]
        for callee, t in callees.get(key, ()):
            raw += t
            corr += t * ratio(callee)
        busy.discard(key)
        memo[key] = corr / raw if raw > 0 else 1.0
        return memo[key]

    for key in stats:
        ratio(key)
    return memo


def analyse(prefix: str) -> Dict[str, Any]:
    import pstats

    st = pstats.Stats(prefix + ".prof")
    stats = st.stats  # type: ignore[attr-defined]
    meta = json.load(open(prefix + ".json"))
    wall = meta["end"]["t"] - meta["start"]["t"]
    main = str(meta["pid"])
    main_cpu = meta["end"]["threads"][main][1] - meta["start"]["threads"].get(main, [None, 0.0])[1]
    proc_cpu = meta["end"]["cpu_s"] - meta["start"]["cpu_s"]
    raw_total = sum(v[2] for k, v in stats.items() if "_lsprof" not in k[2])
    cal = calibrate(meta["timer"])
    own = corrected_own_times(stats, cal)
    total = sum(t for k, t in own.items() if "_lsprof" not in k[2])
    cats: Dict[str, float] = {}
    raw_cats: Dict[str, float] = {}
    for key in stats:
        for cat, t in _category(key, stats, own=own).items():
            cats[cat] = cats.get(cat, 0.0) + t
        for cat, t in _category(key, stats).items():
            raw_cats[cat] = raw_cats.get(cat, 0.0) + t
    cats.pop("profiler", None)
    raw_cats.pop("profiler", None)
    top = sorted(((t, k) for k, t in own.items() if "_lsprof" not in k[2]), reverse=True)[:25]
    callbacks = []
    ratios = _cumulative_ratios(stats, own)
    for suffix, name in CALLBACKS:
        for k, v in stats.items():
            if k[0].endswith(suffix) and k[2] == name and v[1] > 0:
                cum = v[3] * ratios[k]
                callbacks.append({"function": _short(k), "calls": v[1], "calls_per_s": v[1] / wall,
                                  "cum_us_per_call": 1e6 * cum / v[1], "own_us_per_call": 1e6 * own[k] / v[1],
                                  "raw_cum_us_per_call": 1e6 * v[3] / v[1],
                                  "cum_pct_of_core": 100.0 * cum / wall})
    return {
        "window_s": wall, "timer": meta["timer"], "calibration_us": {k: 1e6 * v for k, v in cal.items()},
        "calls": sum(v[1] for v in stats.values()),
        "profiled_raw_s": raw_total, "profiled_s": total,
        "main_thread_cpu_pct": 100.0 * main_cpu / wall, "process_cpu_pct": 100.0 * proc_cpu / wall,
        "corrected_main_thread_pct": 100.0 * total / wall,
        "categories_pct_of_profile": {c: 100.0 * t / total for c, t in sorted(cats.items(), key=lambda kv: -kv[1])},
        "categories_pct_of_core": {c: 100.0 * t / wall for c, t in sorted(cats.items(), key=lambda kv: -kv[1])},
        "categories_raw_pct_of_profile": {c: 100.0 * t / raw_total for c, t in
                                          sorted(raw_cats.items(), key=lambda kv: -kv[1])},
        "top": [{"function": _short(k), "own_pct": 100.0 * tt / total, "own_pct_of_core": 100.0 * tt / wall,
                 "raw_own_pct": 100.0 * stats[k][2] / raw_total,
                 "calls": stats[k][1], "own_us_per_call": 1e6 * tt / max(1, stats[k][1])} for tt, k in top],
        "callbacks": callbacks,
        "threads_pct": {f"{v[0]} ({tid})": 100.0 * (v[1] - meta["start"]["threads"].get(tid, [None, 0.0])[1]) / wall
                        for tid, v in meta["end"]["threads"].items()},
    }


def cmd_report(args: argparse.Namespace) -> int:
    from benchmarks.section_scenario_cpu import NODES

    out: Dict[str, Any] = {}
    for node in NODES:
        prefix = os.path.join(args.out, node)
        if not os.path.exists(prefix + ".prof"):
            continue
        a = analyse(prefix)
        try:
            row = json.load(open(os.path.join(args.out, f"{node}_run.json")))
        except (OSError, ValueError):
            row = {}
        a["run_cpu_pct"] = row.get("cpu_pct")
        a["run_load_avg_1min"] = row.get("load_avg_1min")
        a["run_paused_pct"] = [r.get("paused_pct") for r in row.get("robots", [])]
        out[node] = a
        print(f"\n### {node}: window {a['window_s']:.2f} s, process {a['process_cpu_pct']:.1f} % of a core "
              f"(main thread {a['main_thread_cpu_pct']:.1f} %) under the profiler, profiled "
              f"{100 * a['profiled_raw_s'] / a['window_s']:.1f} % raw, {a['corrected_main_thread_pct']:.1f} % "
              f"corrected ({a['calls']} calls, cost per call {a['calibration_us']}); load "
              f"{a['run_load_avg_1min']}, run CPU {row.get('cpu_pct')}\n")
        print("| category | share (corrected) | % of a core (corrected) | share (raw) |\n|---|---|---|---|")
        for c, p in a["categories_pct_of_profile"].items():
            print(f"| {c} | {p:.1f} % | {a['categories_pct_of_core'][c]:.1f} % | "
                  f"{a['categories_raw_pct_of_profile'].get(c, 0.0):.1f} % |")
        print("\n| function (own time) | share (corrected) | share (raw) | calls | us per call (corrected) |\n"
              "|---|---|---|---|---|")
        for t in a["top"][:15]:
            print(f"| `{t['function']}` | {t['own_pct']:.1f} % | {t['raw_own_pct']:.1f} % | {t['calls']} | "
                  f"{t['own_us_per_call']:.2f} |")
        print("\n| callback | calls/s | cum us/call (corrected) | own us/call | cum % of a core | cum us/call raw |\n"
              "|---|---|---|---|---|---|")
        for c in a["callbacks"]:
            print(f"| `{c['function']}` | {c['calls_per_s']:.0f} | {c['cum_us_per_call']:.1f} | "
                  f"{c['own_us_per_call']:.1f} | {c['cum_pct_of_core']:.1f} | {c['raw_cum_us_per_call']:.1f} |")
        print("\nthreads: " + ", ".join(f"{k} {v:.1f} %" for k, v in sorted(a["threads_pct"].items(),
                                                                             key=lambda kv: -kv[1]) if v > 0.05))
    with open(os.path.join(args.out, "report.json"), "w") as f:
        json.dump(out, f, indent=1)
    return 0


def main(argv: Optional[List[str]] = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] == "micro-child":
        return micro_child(argv[1:])
    if argv and argv[0] == "floor-child":
        return floor_child(argv[1:])
    if argv and argv[0] == "wrap":  # inside a node process: no argparse on the node's own arguments
        timer = "thread"
        rest = argv[1:]
        if rest[:1] == ["--timer"]:
            timer, rest = rest[1], rest[2:]
        return wrap(rest[0], rest[1], rest[2:], timer)
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    for name in ("run", "report", "perf", "micro", "floor"):
        p = sub.add_parser(name)
        p.add_argument("--out", default="/tmp/csmc_profiles")
        if name in ("run", "perf"):
            p.add_argument("--no-bag", action="store_true")
        if name == "micro":
            p.add_argument("--no-ros", action="store_true", help="only the conversions, no executor experiments")
            p.add_argument("--duration", type=float, default=3.0)
        if name == "perf":
            p.add_argument("--reuse", action="store_true", help="analyse DIR/perf.data again, no new run")
        if name == "floor":
            p.add_argument("--runs", type=int, default=3)
            p.add_argument("--states-only", action="store_true",
                           help="the recorder takes joint_states only (not the commands)")
            p.add_argument("--duration", type=float, default=6.0)
        if name == "run":
            p.add_argument("--nodes", default="controller,sim,manager,recorder")
            p.add_argument("--timer", choices=("thread", "wall"), default="thread")
    args = ap.parse_args(argv)
    return {"run": cmd_run, "report": cmd_report, "perf": cmd_perf, "micro": cmd_micro, "floor": cmd_floor}[args.cmd](args)


if __name__ == "__main__":
    sys.exit(main())
