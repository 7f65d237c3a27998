"""Spin a node until SIGINT or SIGTERM and shut down cleanly.

rclpy's own signal handlers are off; SIGINT and SIGTERM set a flag, the spin loop returns, the
node's ``on_exit()`` runs while the context is still valid (so the controller can send a last
safe command), then everything is destroyed.  Exit status 0 unless the node says otherwise; a
bad parameter at start-up prints one ``error:`` line naming it and exits 2.
"""

from __future__ import annotations

import gc
import signal
import sys
from typing import Callable, List, Optional

import rclpy
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

from constrained_smc_ros.parameters.checks import ParameterError


def make_executor(kind: str):
    """``events`` (rclpy.experimental.EventsExecutor, the default: fewer missed periods and less
    CPU, benchmarks/REPORT.md) or ``single`` (SingleThreadedExecutor)."""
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
        # rclpy's own signal handlers are off, so only this function shuts the context down: no
        # rclpy.ok() per event (a lock and a lookup on every message); spin_once raises if the
        # context goes away all the same
        spin = executor.spin_once
        has_stop = hasattr(node, "stop_requested")
        while stop["signal"] is None and not (has_stop and node.stop_requested):
            spin(timeout_sec=0.05)
        code = int(getattr(node, "exit_code", 0))
        on_exit = getattr(node, "on_exit", None)
        if on_exit is not None:
            on_exit()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if executor is not None:
            executor.shutdown(timeout_sec=0.5)
        if node is not None:
            node.destroy_node()
        # a node whose constructor raised (a bad parameter) is garbage with live rcl handles:
        # destroy it now, while its context is valid, not at some later collection (in a process
        # that starts another node after this one, that collection can come inside the next
        # rclpy.init)
        gc.collect()
        rclpy.try_shutdown()
    return code
