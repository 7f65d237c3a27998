"""CPU time of processes and their threads from ``/proc`` (Linux), no ROS.

``/proc/<pid>/stat`` fields 14 and 15 (utime, stime) in clock ticks (``SC_CLK_TCK`` per s); the
main thread of a process has ``tid == pid``.  Used by the scenario CPU section, the profiles and
the node-timing helpers.
"""

from __future__ import annotations

import os
import re
from typing import Any, Dict, Optional, Tuple

CLK_TCK = os.sysconf("SC_CLK_TCK")


def _stat_cpu(path: str) -> Optional[Tuple[str, float]]:
    """(name, utime + stime in s) from a ``/proc/.../stat`` file, ``None`` if it is gone."""
    try:
        with open(path) as f:
            text = f.read()
    except OSError:
        return None
    head, tail = text.rsplit(")", 1)
    fields = tail.split()
    return head.split("(", 1)[1], (int(fields[11]) + int(fields[12])) / CLK_TCK


def proc_cpu_s(pid: int) -> Optional[float]:
    """utime + stime (s) of a process (all its threads), ``None`` if it is gone."""
    got = _stat_cpu(f"/proc/{pid}/stat")
    return None if got is None else got[1]


def thread_cpu_s(pid: int) -> Dict[int, Tuple[str, float]]:
    """Per thread of ``pid``: (name, utime + stime in s); the main thread has tid == pid."""
    try:
        tids = os.listdir(f"/proc/{pid}/task")
    except OSError:
        return {}
    out = {int(tid): _stat_cpu(f"/proc/{pid}/task/{tid}/stat") for tid in tids}
    return {tid: v for tid, v in out.items() if v is not None}


def snapshot(pids: Dict[str, int]) -> Dict[str, Dict[str, Any]]:
    """CPU (s) of each node process and of each of its threads, now."""
    return {name: {"pid": pid, "cpu_s": proc_cpu_s(pid), "threads": thread_cpu_s(pid)} for name, pid in pids.items()}


def window_cpu(s0: Dict[str, Dict[str, Any]], s1: Dict[str, Dict[str, Any]], wall_s: float) -> Dict[str, Any]:
    """% of one core per node between two snapshots, with its main thread, its other threads
    together, and the other threads by name (threads of the same name summed)."""
    out: Dict[str, Any] = {}
    for name, a in s0.items():
        b = s1.get(name, {})
        if a.get("cpu_s") is None or b.get("cpu_s") is None:
            out[name] = None
            continue
        pid_threads0, pid_threads1 = a["threads"], b["threads"]
        main = other = 0.0
        by_name: Dict[str, float] = {}
        main_tid = a["pid"]  # the main thread's tid is the pid
        for tid, (tname, c1) in pid_threads1.items():
            d = c1 - pid_threads0.get(tid, (tname, 0.0))[1]
            if tid == main_tid:
                main += d
            else:
                other += d
                key = re.sub(r"\d+", "#", tname)
                by_name[key] = by_name.get(key, 0.0) + d
        out[name] = {"cpu_pct": 100.0 * (b["cpu_s"] - a["cpu_s"]) / wall_s,
                     "main_thread_pct": 100.0 * main / wall_s, "other_threads_pct": 100.0 * other / wall_s,
                     "threads_pct": {k: round(100.0 * v / wall_s, 2) for k, v in
                                     sorted(by_name.items(), key=lambda kv: -kv[1]) if v > 0.0}}
    return out

