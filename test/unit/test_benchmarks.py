"""Smoke test of benchmarks/run.py: the quick report runs and its JSON is complete (no speed asserts).

The quick report includes sections 3, 3b and 4, which start ROS 2 processes in their own domain for
about 2 s per configuration; the whole test takes well under a minute.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from typing import Any, Iterator

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

SECTIONS = ("host_floor", "control_law", "offline", "node_loop", "latency", "time_to_finish", "baselines",
            "robustness", "delay", "bound_sources")


def _numbers(obj: Any) -> Iterator[float]:
    if isinstance(obj, bool):
        return
    if isinstance(obj, (int, float)):
        yield float(obj)
    elif isinstance(obj, dict):
        for v in obj.values():
            yield from _numbers(v)
    elif isinstance(obj, (list, tuple)):
        for v in obj:
            yield from _numbers(v)


def test_quick_report_json(tmp_path: Any) -> None:
    out = tmp_path / "bench.json"
    proc = subprocess.run(
        # every section but 3b (the node loop with a recorder), 8 (arms: two offline presets and a
        # 7-joint ROS loop), 9 (scenario CPU per node: full launch runs) and 11 (free-running launch
        # runs); run them with `benchmarks/run.py --sections 3b,8,9,11`: the suite's time budget
        [sys.executable, os.path.join(ROOT, "benchmarks", "run.py"), "--quick", "--json", str(out),
         "--sections", "0,1,2,3,4,5,6,7,10,12"],
        cwd=ROOT, capture_output=True, text=True, timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    assert "## 1. Cost of the control law" in proc.stdout
    doc = json.loads(out.read_text())
    assert doc["meta"]["quick"] is True
    for key in SECTIONS:
        assert key in doc["sections"], key
        nums = list(_numbers(doc["sections"][key]))
        assert nums, key
        assert all(math.isfinite(v) for v in nums), key
    s = doc["sections"]
    for row in s["control_law"]["rows"].values():
        assert row["median_us"] > 0.0 and row["p99_us"] >= row["median_us"]
    assert s["offline"]["real_time_factor_median"] > 0.0
    tm = s["time_to_finish"]["t_min"]
    assert 0.0 < tm["t_min_switch_s"] <= tm["t_min_zero_s"]
    assert set(s["time_to_finish"]["runs"]) == {"paper", "tuned"}
    assert s["bound_sources"]["separation_update_us"] > 0.0 and s["bound_sources"]["separation_control_points"] == 15
    assert len(s["baselines"]["rows"]) >= 3
    cells = s["robustness"]["cells"]
    assert cells and all("outside_assumptions" in c and 0.0 < c["max_abs_psi"] < math.inf for c in cells)
    delay = s["delay"]["cells"]  # 3 ms breaks the bound, the prediction keeps it
    assert delay["D=3 J=0 off"]["violation_plant_steps"] > 0 and delay["D=3 J=0 upper"]["max_velocity_ratio"] < 1.0
    assert delay["D=3 J=0 upper"]["horizon_ms"] == 3.0 and s["delay"]["predict_cost_us"]["panda"]["3"] > 0.0
    # ROS sections: the measurements exist and are consistent (never how fast they are)
    loop = s["node_loop"]
    assert loop["runs"] and all("error" not in r for r in loop["runs"]), loop["runs"]
    assert set(loop["per_executor"]) == {"single", "events"}
    for r in loop["per_executor"].values():
        p = r["period"]
        assert p["n"] > 0 and 0.0 < p["median_ms"] <= p["p99_ms"] <= p["max_ms"]
        assert 0 <= r["missed_periods"] <= p["n"]
        assert r["cpu_controller_pct"] > 0.0 and r["cpu_system_pct"] >= r["cpu_controller_pct"]
    lat = s["latency"]["rows"]
    assert {"timer, events", "state, events"} <= set(lat)
    for row in lat.values():
        assert "error" not in row, row
        assert row["matched"] > 0 and row["total"]["n"] == row["matched"]
        assert row["total"]["median_ms"] > 0.0


def test_proc_cpu_reads_this_process_and_shares_a_window_over_its_threads() -> None:
    sys.path.insert(0, ROOT)
    from benchmarks.proc_cpu import proc_cpu_s, snapshot, thread_cpu_s, window_cpu

    pid = os.getpid()
    assert proc_cpu_s(pid) is not None and proc_cpu_s(pid) >= 0.0
    assert pid in thread_cpu_s(pid)  # the main thread's tid is the pid
    assert proc_cpu_s(2 ** 22 + 1) is None and thread_cpu_s(2 ** 22 + 1) == {}
    s0 = {"n": {"pid": 10, "cpu_s": 1.0, "threads": {10: ("main", 0.5), 11: ("dds.rc1", 0.5)}}}
    s1 = {"n": {"pid": 10, "cpu_s": 2.0, "threads": {10: ("main", 1.0), 11: ("dds.rc1", 0.75), 12: ("dds.rc2", 0.25)}}}
    w = window_cpu(s0, s1, 2.0)["n"]
    assert w["cpu_pct"] == 50.0 and w["main_thread_pct"] == 25.0 and w["other_threads_pct"] == 25.0
    assert w["threads_pct"] == {"dds.rc#": 25.0}
    assert window_cpu(s0, {"n": {"cpu_s": None}}, 2.0) == {"n": None}
    assert set(snapshot({"me": pid})["me"]) == {"pid", "cpu_s", "threads"}


def test_profile_scenario_offers_every_documented_command() -> None:
    for cmd, option in (("run", "--nodes"), ("report", "--out"), ("perf", "--reuse"), ("micro", "--no-ros"),
                        ("floor", "--states-only")):
        proc = subprocess.run([sys.executable, os.path.join(ROOT, "benchmarks", "profile_scenario.py"), cmd, "--help"],
                              cwd=ROOT, capture_output=True, text=True, timeout=60)
        assert proc.returncode == 0 and option in proc.stdout, (cmd, proc.stderr)
