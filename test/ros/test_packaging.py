"""The package builds with colcon (full ``ros2 run`` layout) and installs with pip."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from rosutil import REPO, NodeProcess, Probe, wait_for

pytestmark = pytest.mark.ros

EXECUTABLES = {"controller_node": "constrained_smc_controller", "sim_node": "two_link_sim",
               "manager_node": "waypoint_manager"}
COLCON = Path(sys.executable).parent / "colcon"


def _copy_source(dst: Path) -> Path:
    src = dst / "src" / "constrained_smc_ros"
    shutil.copytree(REPO, src, ignore=shutil.ignore_patterns(
        ".venv", ".git", "build", "install", "log", "runs", "__pycache__", "*.egg-info", ".pytest_cache",
        ".hypothesis", "*.so"))  # the build compiles its own _algorithm1
    return src


def _ros2_run_path(prefix_env: str, package: str, exe: str, env) -> Path:
    """Resolve an executable exactly as ``ros2 run`` does: ament index prefix + lib/PKG/EXE."""
    code = ("from ament_index_python.packages import get_package_prefix; "
            f"print(get_package_prefix('{package}'))")
    out = subprocess.run([sys.executable, "-c", code], env={**env, "AMENT_PREFIX_PATH": prefix_env},
                         capture_output=True, text=True, check=True)
    return Path(out.stdout.strip()) / "lib" / package / exe


def test_colcon_build_gives_ros2_run_layout_and_nodes_join_the_graph(tmp_path, node_env, domain_id):
    assert COLCON.exists(), "colcon is missing: requirements-dev.txt installs it"
    ws = tmp_path / "ws"
    _copy_source(ws)
    env = dict(node_env)
    env.pop("PYTHONPATH", None)  # the installed package, not the checkout
    build = subprocess.run([str(COLCON), "build", "--base-paths", "src"], cwd=ws, env=env,
                           capture_output=True, text=True, timeout=300)
    assert build.returncode == 0, build.stdout[-3000:] + build.stderr[-3000:]
    install = ws / "install"
    share = install / "constrained_smc_ros" / "share" / "constrained_smc_ros"
    assert (share / "package.xml").is_file()
    assert (share / "config" / "two_link.yaml").is_file()
    assert os.access(share / "launch" / "paper_scenario.sh", os.X_OK)
    site = next((install / "constrained_smc_ros" / "lib").glob("python3*/site-packages"))
    assert list((site / "constrained_smc_ros" / "core").glob("_algorithm1.*.so")), "the compiled loop was not built"
    probe = Probe(domain_id)
    procs = []
    try:
        for exe, node_name in EXECUTABLES.items():
            path = _ros2_run_path(str(install / "constrained_smc_ros"), "constrained_smc_ros", exe, env)
            assert path.is_file() and os.access(path, os.X_OK), path
            run_env = {**env, "AMENT_PREFIX_PATH": str(install / "constrained_smc_ros"),
                       "PYTHONPATH": str(site)}
            procs.append(
                NodeProcess(
                    exe,
                    [
                        str(path),
                        "--ros-args",
                        "--params-file",
                        str(share / "config" / "two_link.yaml"),
                        "-p",
                        "keep_running:=true",
                    ]
                    if exe == "manager_node"
                    else [str(path), "--ros-args", "--params-file", str(share / "config" / "two_link.yaml")],
                    run_env,
                    tmp_path,
                )
            )
        wait_for(
            lambda: set(EXECUTABLES.values()) <= set(probe.node.get_node_names()),
            30,
            "the three installed nodes in the graph",
            procs=procs,
        )
    finally:
        for p in procs:
            p.stop()
            p.close()
        probe.close()


def test_pip_install_puts_index_marker_package_xml_config_and_scripts(tmp_path):
    prefix = tmp_path / "prefix"
    res = subprocess.run(
        [sys.executable, "-m", "pip", "install", "--no-deps", "--quiet", "--prefix", str(prefix), str(REPO)],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=tmp_path,
    )
    assert res.returncode == 0, res.stderr[-3000:]
    share = prefix / "share"
    assert (share / "ament_index" / "resource_index" / "packages" / "constrained_smc_ros").is_file()
    assert (share / "constrained_smc_ros" / "package.xml").is_file()
    assert (share / "constrained_smc_ros" / "config" / "two_link.yaml").is_file()
    for exe in list(EXECUTABLES) + ["recorder_node", "plot_run", "offline_scenario", "mujoco_sim", "offline_arm",
                                   "live_view"]:
        assert (prefix / "bin" / exe).is_file(), f"console script {exe} missing"
    assert list(prefix.glob("lib/python3*/site-packages/constrained_smc_ros/core/_algorithm1.*.so")), (
        "the compiled loop was not built"
    )
