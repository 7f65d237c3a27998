"""The mathematics stays ROS-free: every module under core/, models/, formats/, parameters/ and
analysis/ imports in a Python where rclpy (and the ROS message packages) cannot be imported.

Each layer's modules are imported in one fresh interpreter whose first ``sys.meta_path`` finder
refuses the ROS packages; a module that needs one fails the test with its name and the import
it tried.  Missing optional dependencies (pinocchio for models/urdf.py, rosbags and matplotlib
for analysis/) skip that module instead.
"""

from __future__ import annotations

import json
import pkgutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
PACKAGE = REPO / "constrained_smc_ros"
LAYERS = ("core", "models", "formats", "parameters", "analysis")
#: import roots that belong to ROS: the client library and the message packages it brings
ROS_ROOTS = ("rclpy", "rcl_interfaces", "std_msgs", "sensor_msgs", "geometry_msgs", "diagnostic_msgs",
             "builtin_interfaces", "rosgraph_msgs", "rosidl_runtime_py", "rpyutils")
OPTIONAL = ("pinocchio", "rosbags", "matplotlib", "mujoco", "yaml")

CHILD = r"""
import importlib, importlib.abc, json, sys, traceback

ROS_ROOTS = set(sys.argv[1].split(","))
OPTIONAL = set(sys.argv[2].split(","))
MARK = "ROS import refused by test_layers: "


class RefuseRos(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in ROS_ROOTS:
            raise ImportError(MARK + name, name=name)
        return None


sys.meta_path.insert(0, RefuseRos())
results = {}
for module in sys.argv[3:]:
    try:
        importlib.import_module(module)
    except BaseException as exc:
        text = "".join(traceback.format_exception(exc))
        missing = getattr(exc, "name", None) if isinstance(exc, ModuleNotFoundError) else None
        if MARK in text:
            refused = text[text.index(MARK) + len(MARK):].split()[0].strip("'\"")
            results[module] = ("ros", refused)
        elif missing and missing.split(".")[0] in OPTIONAL:
            results[module] = ("optional", missing)
        else:
            results[module] = ("error", text.strip().splitlines()[-1])
    else:
        results[module] = ("ok", "")
leaked = sorted(m for m in sys.modules if m.split(".")[0] in ROS_ROOTS)
print(json.dumps({"results": results, "leaked": leaked}))
"""


def layer_modules(layer: str) -> list:
    """Every module of ``constrained_smc_ros.<layer>``, the package itself first."""
    prefix = f"constrained_smc_ros.{layer}"
    found = [m.name for m in pkgutil.walk_packages([str(PACKAGE / layer)], prefix + ".")]
    return [prefix] + sorted(found)


@pytest.mark.parametrize("layer", LAYERS)
def test_layer_imports_without_ros(layer: str) -> None:
    modules = layer_modules(layer)
    assert len(modules) > 1, f"no modules found under constrained_smc_ros/{layer}"
    proc = subprocess.run([sys.executable, "-c", CHILD, ",".join(ROS_ROOTS), ",".join(OPTIONAL), *modules],
                          cwd=REPO, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    report = json.loads(proc.stdout.strip().splitlines()[-1])
    results = report["results"]
    needs_ros = [f"{m} (imports {what})" for m, (kind, what) in results.items() if kind == "ros"]
    assert not needs_ros, "modules that need ROS: " + ", ".join(needs_ros)
    errors = [f"{m}: {what}" for m, (kind, what) in results.items() if kind == "error"]
    assert not errors, "modules that fail to import: " + "; ".join(errors)
    assert not report["leaked"], f"ROS modules imported anyway: {report['leaked']}"
    skipped = [f"{m} (no {what})" for m, (kind, what) in results.items() if kind == "optional"]
    if skipped:
        pytest.skip("optional dependencies missing: " + ", ".join(skipped))


def test_the_check_names_a_module_that_needs_ros(tmp_path: Path) -> None:
    """The child reports the module and the refused import (checked on a module written here)."""
    (tmp_path / "needs_ros.py").write_text("import rclpy.node\n")
    (tmp_path / "pure.py").write_text("import math\n")
    proc = subprocess.run([sys.executable, "-c", CHILD, ",".join(ROS_ROOTS), ",".join(OPTIONAL), "needs_ros",
                           "pure"],
                          cwd=tmp_path, capture_output=True, text=True, timeout=60,
                          env={"PYTHONPATH": str(tmp_path)})
    results = json.loads(proc.stdout.strip().splitlines()[-1])["results"]
    assert results == {"needs_ros": ["ros", "rclpy"], "pure": ["ok", ""]}  # rclpy.node imports rclpy first
