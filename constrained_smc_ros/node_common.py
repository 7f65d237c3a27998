"""What the three nodes share: QoS profiles, parameter declaration, and a clean spin/shutdown.

Shutdown: rclpy's own signal handlers are off; SIGINT and SIGTERM set a flag, the spin loop
returns, the node's ``on_exit()`` runs while the context is still valid (so the controller can
send a last safe command), then everything is destroyed.  Exit status 0 unless the node says
otherwise; a bad parameter at start-up prints one ``error:`` line naming it and exits 2.
"""

from __future__ import annotations

import math
import signal
import sys
from typing import Any, Callable, List, Optional, Sequence

import rclpy
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

#: joint_states, velocity_bounds, controller_state: reliable, keep last 10
QOS_STREAM = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)
#: inputs of the control loop (joint_states, velocity_bounds): reliable, keep last 1, so a node
#: that fell behind computes from the newest sample instead of working through a queue of old ones
QOS_LATEST = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)
#: commands: reliable, keep last 1 (only the newest torque matters)
QOS_COMMAND = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)
#: joint_reference, velocity_bounds_override, payload, brake, manager_status: latched
QOS_LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)


class ParameterError(ValueError):
    """A parameter value that the node cannot run with; the message names the parameter."""


def declare(node: Node, name: str, default: Any, description: str, read_only: bool = False) -> Any:
    """Declare a parameter with a description and return its value.

    Numeric parameters accept integers as well as floats (``-p rate_hz:=500`` works); the
    node's own checks then reject anything that is not a valid number.
    """
    numeric = isinstance(default, float) or (
        isinstance(default, list) and default and all(isinstance(v, float) for v in default))
    node.declare_parameter(name, default, ParameterDescriptor(
        description=description, read_only=read_only, dynamic_typing=bool(numeric)))
    return node.get_parameter(name).value


def check_positive(name: str, value: Any) -> float:
    """``value`` as a float > 0, else :class:`ParameterError`."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"parameter '{name}' must be a number, got {value!r}") from None
    if not math.isfinite(v) or v <= 0.0:
        raise ParameterError(f"parameter '{name}' must be > 0, got {value!r}")
    return v


def check_non_negative(name: str, value: Any) -> float:
    """``value`` as a float >= 0, else :class:`ParameterError`."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"parameter '{name}' must be a number, got {value!r}") from None
    if not math.isfinite(v) or v < 0.0:
        raise ParameterError(f"parameter '{name}' must be >= 0, got {value!r}")
    return v


def check_joints(name: str, value: Sequence[str], expected: Optional[int] = None) -> List[str]:
    """Joint names: non-empty, unique, and ``expected`` many if given."""
    joints = [str(j) for j in value]
    if not joints or any(not j for j in joints):
        raise ParameterError(f"parameter '{name}' must list non-empty joint names, got {joints}")
    if len(set(joints)) != len(joints):
        raise ParameterError(f"parameter '{name}' has duplicate joint names: {joints}")
    if expected is not None and len(joints) != expected:
        raise ParameterError(f"parameter '{name}' must name {expected} joints for the two-link model, got {joints}")
    return joints


def check_array(name: str, value: Sequence[float], length: int, positive: bool = True) -> List[float]:
    """A float array of ``length`` finite values (> 0 if ``positive``)."""
    values = [float(v) for v in value]
    if len(values) != length or not all(math.isfinite(v) for v in values) or (
            positive and not all(v > 0.0 for v in values)):
        rule = "positive" if positive else "finite"
        raise ParameterError(f"parameter '{name}' must be {length} {rule} numbers, got {values}")
    return values


def make_executor(kind: str):
    """``events`` (rclpy.experimental.EventsExecutor, the default: fewer missed periods and
    a third of the CPU, see benchmarks/REPORT.md) or ``single`` (SingleThreadedExecutor)."""
    if kind == "events":
        from rclpy.experimental import EventsExecutor

        return EventsExecutor()
    if kind == "single":
        from rclpy.executors import SingleThreadedExecutor

        return SingleThreadedExecutor()
    raise ParameterError(f"parameter 'executor' must be 'events' or 'single', got {kind!r}")


def run_node(factory: Callable[[], Node], args: Optional[List[str]] = None) -> int:
    """Init rclpy, build the node, spin until SIGINT/SIGTERM or ``node.stop_requested``.

    The node may define ``executor_kind`` (str), ``stop_requested`` (bool), ``exit_code`` (int)
    and ``on_exit()`` (called before destruction, context still valid).
    """
    rclpy.init(args=args if args is not None else sys.argv,
               signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    stop = {"signal": None}

    def on_signal(signum, _frame) -> None:
        stop["signal"] = signum

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    node = None
    executor = None
    code = 0
    try:
        try:
            node = factory()
        except ParameterError as exc:
            print(f"error: {exc}", file=sys.stderr, flush=True)
            return 2
        except (InvalidParameterTypeException, InvalidParameterValueException) as exc:
            print(f"error: {exc}", file=sys.stderr, flush=True)
            return 2
        executor = make_executor(getattr(node, "executor_kind", "events"))
        executor.add_node(node)
        while stop["signal"] is None and not getattr(node, "stop_requested", False) and rclpy.ok():
            executor.spin_once(timeout_sec=0.05)
        code = int(getattr(node, "exit_code", 0))
        on_exit = getattr(node, "on_exit", None)
        if on_exit is not None:
            on_exit()
    except KeyboardInterrupt:
        pass
    finally:
        if executor is not None:
            executor.shutdown(timeout_sec=0.5)
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return code
