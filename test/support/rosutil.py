"""Helpers for rclpy integration tests: isolated domains, node processes, a probe node.

Every test group gets its own ROS_DOMAIN_ID, reserved machine-wide with a lock file so that
concurrent pytest sessions never share one, and discovery limited to localhost.
"""

from __future__ import annotations

import fcntl
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Callable, Dict, List, Optional, Sequence

REPO = Path(__file__).resolve().parents[2]
PYTHON = sys.executable
CONFIG = REPO / "config" / "two_link.yaml"
_LOCK_DIR = Path(tempfile.gettempdir()) / "csmc_ros_domains"
_DOMAIN_RANGE = range(1, 102)  # safe ROS_DOMAIN_ID range with default ports


class DomainLease:
    """A ROS_DOMAIN_ID held exclusively (machine-wide) until :meth:`release`."""

    def __init__(self) -> None:
        _LOCK_DIR.mkdir(exist_ok=True)
        start = (os.getpid() * 7) % len(_DOMAIN_RANGE)
        for k in range(len(_DOMAIN_RANGE)):
            domain = _DOMAIN_RANGE[(start + k) % len(_DOMAIN_RANGE)]
            fd = os.open(_LOCK_DIR / f"{domain}.lock", os.O_CREAT | os.O_RDWR, 0o666)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                os.close(fd)
                continue
            self.domain_id = domain
            self._fd: Optional[int] = fd
            return
        raise RuntimeError("no free ROS_DOMAIN_ID")

    def release(self) -> None:
        if self._fd is not None:
            fcntl.flock(self._fd, fcntl.LOCK_UN)
            os.close(self._fd)
            self._fd = None


def ros_env(domain_id: int, log_dir: Path, extra: Optional[Dict[str, str]] = None) -> Dict[str, str]:
    """Environment for a node process: own domain, localhost discovery, logs in ``log_dir``."""
    env = dict(os.environ)
    # A child started from a ROS-wheel Python must redo the wheel bootstrap itself.
    env.pop("_ROS_WHEELS_BOOTSTRAP_COMPLETE", None)
    env.pop("LD_LIBRARY_PATH", None)
    env["ROS_DOMAIN_ID"] = str(domain_id)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env.pop("ROS_LOCALHOST_ONLY", None)
    env["ROS_LOG_DIR"] = str(log_dir)
    env["PYTHONUNBUFFERED"] = "1"
    env["PYTHONPATH"] = str(REPO) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    if extra:
        env.update(extra)
    return env


class NodeProcess:
    """A node (or script) in its own process, output captured to a file."""

    def __init__(self, name: str, argv: Sequence[str], env: Dict[str, str], log_dir: Path) -> None:
        self.name = name
        self.argv = list(argv)
        self.log_path = log_dir / f"{name}.out"
        self._log = open(self.log_path, "wb")
        self.proc = subprocess.Popen(self.argv, env=env, stdout=self._log, stderr=subprocess.STDOUT,
                                     cwd=str(REPO), start_new_session=True)

    @classmethod
    def module(cls, name: str, module: str, env: Dict[str, str], log_dir: Path,
               ros_args: Sequence[str] = (), params_file: Optional[Path] = CONFIG,
               prefix: Sequence[str] = ()) -> "NodeProcess":
        """Start ``[prefix] python -m module --ros-args [--params-file F] ros_args`` (``prefix``:
        e.g. ``ip netns exec NS``)."""
        argv = [*prefix, PYTHON, "-m", module, "--ros-args"]
        if params_file is not None:
            argv += ["--params-file", str(params_file)]
        argv += list(ros_args)
        return cls(name, argv, env, log_dir)

    @property
    def returncode(self) -> Optional[int]:
        return self.proc.poll()

    def alive(self) -> bool:
        return self.proc.poll() is None

    def send(self, sig: int = signal.SIGINT) -> None:
        if self.alive():
            self.proc.send_signal(sig)

    def wait(self, timeout: float) -> int:
        return self.proc.wait(timeout=timeout)

    def stop(self, sig: int = signal.SIGINT, timeout: float = 5.0) -> int:
        """Signal, wait; SIGKILL the whole session if it does not exit in time."""
        self.send(sig)
        try:
            return self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            os.killpg(self.proc.pid, signal.SIGKILL)
            return self.proc.wait(timeout=5.0)

    def output(self) -> str:
        if not self._log.closed:
            self._log.flush()
        return self.log_path.read_text(errors="replace")

    def close(self) -> None:
        if self.alive():
            self.stop(signal.SIGKILL)
        self._log.close()


class Probe:
    """An rclpy node in the test process, in the test's domain, spun by a background thread.

    ``fifo_priority`` > 0: the spinning thread runs at that SCHED_FIFO priority where allowed (an
    observer of 1 kHz streams beside a real-time control loop; the launch scripts' recorder has 5).
    ``executor``: ``single`` (SingleThreadedExecutor) or ``events`` (rclpy's EventsExecutor, the
    nodes' default)."""

    def __init__(self, domain_id: int, name: str = "test_probe", fifo_priority: int = 0,
                 executor: str = "single") -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.experimental import EventsExecutor
        from rclpy.node import Node

        self.rclpy = rclpy
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id,
                   signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
        self.node = Node(name, context=self.context)
        executors = {"single": SingleThreadedExecutor, "events": EventsExecutor}
        self.executor = executors[executor](context=self.context)
        self.executor.add_node(self.node)
        self.lock = threading.Lock()
        self.subscriptions: Dict[str, object] = {}
        self._stop = False
        self._fifo_priority = fifo_priority
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        if self._fifo_priority > 0:
            try:  # 0: this thread (Linux)
                os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(self._fifo_priority))
            except (PermissionError, OSError):
                pass  # normal scheduling, as the launch scripts' nodes then have too
        while not self._stop and self.context.ok():
            try:
                self.executor.spin_once(timeout_sec=0.05)
            except Exception:  # context shut down under us
                if self._stop:
                    return
                raise

    def collect(self, msg_type, topic: str, qos=10, transform: Optional[Callable] = None) -> List:
        """Subscribe and append every message (or ``transform(msg)``) to the returned list."""
        out: List = []

        def cb(msg) -> None:
            item = transform(msg) if transform else msg
            with self.lock:
                out.append(item)

        self.subscriptions[topic] = self.node.create_subscription(msg_type, topic, cb, qos)
        return out

    def wait_matched(self, topic: str, timeout: float = 30.0, procs: Sequence["NodeProcess"] = ()) -> float:
        """Wait until the subscription made by :meth:`collect` on ``topic`` has matched a
        publisher (discovery of a new process can take seconds); return the seconds it took."""
        sub = self.subscriptions[topic]
        return wait_for(lambda: sub.get_publisher_count() > 0, timeout, f"probe matched on {topic}", procs=procs)

    def close(self) -> None:
        self._stop = True
        self._thread.join(timeout=2.0)
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        self.rclpy.try_shutdown(context=self.context)


def wait_for(predicate: Callable[[], bool], timeout: float, what: str, poll_s: float = 0.01,
             procs: Sequence[NodeProcess] = ()) -> float:
    """Poll ``predicate`` until true; return the seconds it took.  Fails early if a process died."""
    t0 = time.monotonic()
    while True:
        if predicate():
            return time.monotonic() - t0
        for p in procs:
            if not p.alive():
                raise AssertionError(f"{p.name} exited with {p.returncode} while waiting for {what}:\n"
                                     f"{p.output()[-3000:]}")
        if time.monotonic() - t0 > timeout:
            raise AssertionError(f"timed out after {timeout} s waiting for {what}")
        time.sleep(poll_s)
