"""Shared fixtures: an exclusive ROS domain and a log folder per test."""

from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent / "support"))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

# The test process's own rclpy contexts: localhost discovery, logs out of $HOME.
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.pop("ROS_LOCALHOST_ONLY", None)
os.environ.setdefault("ROS_LOG_DIR", os.path.join(tempfile.gettempdir(), "csmc_ros_test_logs"))
# ... and of every node process (ros_env copies this environment): participants announce
# themselves every 0.5 s, not 3 s, so a missed first discovery costs no test 3 s
os.environ.setdefault(
    "FASTRTPS_DEFAULT_PROFILES_FILE", str(Path(__file__).resolve().parent / "support" / "fastdds_discovery.xml")
)

from rosutil import DomainLease, ros_env  # noqa: E402


@pytest.fixture
def domain_id():
    lease = DomainLease()
    try:
        yield lease.domain_id
    finally:
        lease.release()


@pytest.fixture
def node_env(domain_id, tmp_path):
    """Environment for node processes in this test's domain."""
    log_dir = tmp_path / "ros_logs"
    log_dir.mkdir()
    return ros_env(domain_id, log_dir)
