"""``controller_node``: Algorithm 1 with computed torque, as a ROS 2 lifecycle node.

Node name ``constrained_smc_controller``.  Subscribes ``joint_states``, ``joint_reference``,
``velocity_bounds``, ``velocity_bounds_override`` and ``velocity_bounds_separation`` (the
separation monitor's); publishes torques on
``effort_controller/commands`` (Float64MultiArray in ``joints`` order, as ros2_control's effort
forward controllers expect) from a timer at ``rate_hz`` using the newest state, its internal
state on ``controller_state`` and health on ``/diagnostics``.

Joints: ``joints`` (any number, the command order), read by name from ``joint_states``
(:mod:`~constrained_smc_ros.core.joint_inputs`).  Model: ``two_link`` (Appendix I) or ``urdf``
(Pinocchio, from the ``robot_description`` parameter or the latched topic; uncontrolled joints
locked at their first measured positions; ``<limit velocity>`` always obeyed, ``<limit effort>``
checked, and with ``effort_limits: urdf`` saturating).  Parameters: docs/parameters.md.

Inputs take publishers of any usual QoS (:class:`~constrained_smc_ros.ros.inputs.InputTopic`).
A bound topic named in ``required_bound_sources``, or with a publisher (the graph is read every
``GRAPH_PERIOD_S`` and before the first command of an activation), counts as
``fallback_velocity_bound`` until its first valid message: a bound not heard yet is never "no
bound".  Publishers of a wrong message type are reported as ERROR in ``/diagnostics``.

Lifecycle: configure reads and checks the parameters, activate starts commanding, deactivate
sends the safe command and stops; ``autostart`` (default true) goes to active by itself.

Safe command (deactivate, shutdown, no valid state for ``state_timeout``): gravity compensation
at the last valid pose (:meth:`~constrained_smc_ros.core.control_loop.ControlLoop.safe_torque`).
"""

from __future__ import annotations

import math
import time
from array import array
from functools import partial
from typing import Dict, List, Optional

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Wrench
from rcl_interfaces.msg import SetParametersResult
from rclpy.duration import Duration
from rclpy.lifecycle import Node as LifecycleNode
from rclpy.lifecycle import State, TransitionCallbackReturn
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, String

from constrained_smc_ros.core.build import build_model
from constrained_smc_ros.core.control_loop import ControlLoop
from constrained_smc_ros.core.controller_health import HealthSnapshot, controller_health, loop_periods
from constrained_smc_ros.core.controller_state import STATE_FIELDS
from constrained_smc_ros.core.joint_inputs import JointInputs, StateWatchdog
from constrained_smc_ros.formats.cdr import JointStateReader, MalformedMessage
from constrained_smc_ros.parameters.checks import ParameterError
from constrained_smc_ros.parameters.controller import CONTROLLER, GAINS, SOURCES, ControllerConfig, controller_config
from constrained_smc_ros.ros.inputs import (
    InputTopic,
    Rejections,
    WrongTypes,
    destroy_entities,
    diagnostic_array,
    log_lines,
)
from constrained_smc_ros.ros.params import declare_params, parameter_overrides
from constrained_smc_ros.ros.qos import (
    QOS_COMMAND,
    QOS_STREAM,
    VALID_FOR_PREFIX,
    QosIncidents,
    command_message,
    rows_message,
)
from constrained_smc_ros.ros.spin import run_node

#: how often the ROS graph is read for bound publishers and wrong-typed publishers (s)
GRAPH_PERIOD_S = 0.1


class ConstrainedSmcController(LifecycleNode):
    """Thin ROS shell around :class:`~constrained_smc_ros.core.control_loop.ControlLoop`."""

    def __init__(self) -> None:
        super().__init__("constrained_smc_controller")
        d = declare_params(self, CONTROLLER.params)
        joints = [str(j) for j in (d["joints"] or [])]
        overrides = GAINS.expand(parameter_overrides(self), joints)  # gains.<joint>.<name>, where given
        declare_params(self, overrides)
        self._override_names: List[str] = [p.name for p in overrides]
        self.executor_kind = str(d["executor"])
        self._trigger_state = CONTROLLER.check("trigger", d["trigger"]) == "state"
        self.joints = joints
        self.loop: Optional[ControlLoop] = None  # what configure builds
        self._model_error = ""  # why the urdf model is not built yet (diagnostics)
        self._active = False
        self._timer = self._diag_timer = self._graph_timer = None
        self._inp = JointInputs(joints)  # newest accepted state and set-point
        self._t_state = -math.inf  # monotonic time of the newest accepted state (s)
        self._state_reader = JointStateReader(derive=self._inp.index)  # joint_states from its bytes
        self._reject = Rejections(self.get_logger(), ("joint_states", "joint_reference", *SOURCES,
                                                      "robot_description", "payload"))
        self.rejected = self._reject.counts
        self._inputs: Dict[str, InputTopic] = {}
        self._first_pending = False  # the first command of an activation: read the graph, log the bounds
        self._wrong_types = WrongTypes(self.get_logger())  # wrong-typed publishers of the inputs, now
        self._watchdog = StateWatchdog()  # no valid joint state for state_timeout: safe hold
        self._tick_count = 0
        self._ticks = array("d", [0.0] * 4096)
        self._pending_params: Optional[ControllerConfig] = None
        self._diag_prev = (0, 0, 0)  # (tick, saturation, clamp) counts at the previous report
        self._io = []  # publishers and subscriptions made by configure, destroyed by cleanup
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self._starting = bool(d["autostart"])
        if d["autostart"]:
            if self.trigger_configure() != TransitionCallbackReturn.SUCCESS:
                raise ParameterError(self._config_error)
            self.trigger_activate()
        self._starting = False

    # -- parameters ---------------------------------------------------------------------------
    def _config(self, changes: Optional[Dict[str, object]] = None) -> ControllerConfig:
        values = {name: self.get_parameter_or(name).value for name in self._parameters}
        values.update(changes or {})
        return controller_config(values, self._override_names)

    def _on_set_parameters(self, params) -> SetParametersResult:
        changes = {p.name: p.value for p in params}
        if self.loop is None:  # not configured yet: configure will check them
            return SetParametersResult(successful=True)
        bad = CONTROLLER.runtime_problem(changes, self._override_names)
        if bad:
            return SetParametersResult(successful=False, reason=bad)
        try:  # the same derivation and check as at start-up
            self._pending_params = self.loop.runtime_config(self._config(changes))  # applied at the next step
        except (ParameterError, ValueError) as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _fail(self, text: str) -> TransitionCallbackReturn:
        self._config_error = text
        if not self._starting:  # at start-up, run_node prints the one error line
            self.get_logger().error(text)
        return TransitionCallbackReturn.FAILURE

    # -- lifecycle ----------------------------------------------------------------------------
    def on_configure(self, state: State) -> TransitionCallbackReturn:
        """Read and check every parameter; build the controller, the bound arbiter and the I/O."""
        try:
            cfg = self._config()
        except ParameterError as exc:
            return self._fail(str(exc))
        n = len(self.joints)
        self.loop = loop = ControlLoop(cfg, self._inp)
        self._model_error = ""
        if cfg.kind == "two_link" or cfg.description:
            try:
                log_lines(self.get_logger(), loop.install_model(build_model(cfg, cfg.description)))
            except (ValueError, ImportError) as exc:
                self.loop = None
                return self._fail(f"model {cfg.kind}: {exc}")
        else:
            self._model_error = "waiting for robot_description"
        self.incidents = inc = QosIncidents(self.get_logger())
        self._cmd_pub = self.create_publisher(Float64MultiArray, "effort_controller/commands", QOS_COMMAND)
        self._state_pub = self.create_publisher(Float64MultiArray, "controller_state", QOS_STREAM)
        self._diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", QOS_STREAM)
        # inputs take publishers of any usual QoS (docs/topics.md); a latched one reaches us late too
        state = dict(latched=True, reliable=True, incidents=inc)
        self._inputs = {
            # the 1 kHz stream read from its bytes (cdr.py: no message objects built)
            "joint_states": InputTopic(self, JointState, "joint_states", self._on_state, raw=True, incidents=inc),
            "joint_reference": InputTopic(self, JointState, "joint_reference", self._on_reference, **state),
            # best effort: a lost message of the manager's send-on-delta stream is replaced by
            # its next heartbeat (20 ms)
            "velocity_bounds": InputTopic(self, Float64MultiArray, "velocity_bounds",
                                          partial(self._on_bounds, "velocity_bounds"), latched=True, incidents=inc),
            "velocity_bounds_override": InputTopic(self, Float64MultiArray, "velocity_bounds_override",
                                                   partial(self._on_bounds, "velocity_bounds_override"), **state),
            "velocity_bounds_separation": InputTopic(self, Float64MultiArray, "velocity_bounds_separation",
                                                     partial(self._on_bounds, "velocity_bounds_separation"),
                                                     latched=True, incidents=inc),
        }
        if loop.model is None:
            self._inputs["robot_description"] = InputTopic(self, String, "robot_description", self._on_description,
                                                           **state)
        if cfg.payload_link:
            self._inputs["payload"] = InputTopic(self, Wrench, "payload", self._on_payload, **state)
        self._io = [self._cmd_pub, self._state_pub, self._diag_pub] + [
            s for topic in self._inputs.values() for s in topic.subscriptions]
        self._cmd, self._valid_dim = command_message(n)  # the command's validity travels in its layout
        self._state_msg = rows_message(n, STATE_FIELDS)
        self._state_buf = [0.0] * (n * len(STATE_FIELDS))
        self.get_logger().info("configured: " + loop.describe())
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: State) -> TransitionCallbackReturn:
        """Start the control timer and diagnostics."""
        self._active = True
        self._first_pending = True
        self.loop.activate()
        self._timer = self.create_timer(self.loop.cfg.timer_period, self._tick)
        self._diag_timer = self.create_timer(self.loop.cfg.diag_period, self._publish_diagnostics)
        self._graph_timer = self.create_timer(GRAPH_PERIOD_S, self._poll_graph)
        self.get_logger().info("active: commanding torques")
        return TransitionCallbackReturn.SUCCESS

    def on_deactivate(self, state: State) -> TransitionCallbackReturn:
        """Stop commanding; send the safe command once."""
        self._stop_timers()
        self.send_safe_command()
        self.get_logger().info("inactive: safe command sent")
        return TransitionCallbackReturn.SUCCESS

    def on_cleanup(self, state: State) -> TransitionCallbackReturn:
        """Forget the configuration: destroy the I/O and the core objects (configure builds them again)."""
        destroy_entities(self, self._io)
        self._io = []
        self._inputs = {}
        self.loop = None
        self._inp.reset()
        self._t_state = -math.inf
        self._watchdog = StateWatchdog()
        self.get_logger().info("unconfigured")
        return TransitionCallbackReturn.SUCCESS

    def _stop_timers(self) -> None:
        self._active = False
        for t in (self._timer, self._diag_timer, self._graph_timer):
            if t is not None:
                self.destroy_timer(t)
        self._timer = self._diag_timer = self._graph_timer = None

    def on_exit(self) -> None:
        """Shutdown: a last safe command while the context is still valid."""
        if self._active:
            self._stop_timers()
            self.send_safe_command()
            # the process exits next: give reliable readers (a ros2_control effort controller)
            # the chance to acknowledge it, else a lost sample could not be repaired
            self._cmd_pub.wait_for_all_acked(Duration(seconds=0.2))

    def send_safe_command(self) -> None:
        """Gravity compensation at the last valid pose (nothing if no state was ever received)."""
        tau = self.loop.safe_torque() if self.loop is not None else None
        if tau is None:
            return
        self._cmd.data = tau
        self._cmd.layout.data_offset = 0  # not built from a state
        self._cmd_pub.publish(self._cmd)
        self.loop.record(time.time(), tau)  # it acts like any other command

    # -- inputs -------------------------------------------------------------------------------
    def _on_state(self, raw: bytes) -> None:
        try:
            msg = self._state_reader.read(raw)
        except MalformedMessage as exc:
            return self._reject("joint_states", str(exc))
        # msg.derived: JointInputs.index(msg.name), cached per name list
        why = self._inp.accept_state(msg.name, msg.position, msg.velocity, msg.derived, msg.sec, msg.nanosec)
        if why:
            return self._reject("joint_states", why)
        if self.loop is not None and self.loop.locks_pending:
            log_lines(self.get_logger(), (self.loop.lock_joints(msg.name, msg.position),))
        self._t_state = time.monotonic()
        self._watchdog.fed()
        if self._trigger_state and self._active and self._inp.w is not None:
            if self._watchdog.resume():
                self.get_logger().info("joint states are back: control resumed")
            self._control(self._t_state)

    def _on_reference(self, msg: JointState) -> None:
        why = self._inp.accept_reference(msg.name, msg.position, msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec)
        if why:
            self._reject("joint_reference", why)
        else:
            self.loop.clamp_reference()

    def _on_bounds(self, source: str, msg: Float64MultiArray) -> None:
        try:
            self.loop.arbiter.update(source, time.monotonic(), msg.data, self._inp.stamp_state)
        except ValueError as exc:
            self._reject(source, str(exc))

    def _on_description(self, msg: String) -> None:
        """The latched URDF: build the model once (a later change needs cleanup + configure)."""
        if self.loop.model is not None:
            if msg.data != getattr(self, "_description", None):
                self.get_logger().warn("robot_description changed: ignored until cleanup and configure",
                                       throttle_duration_sec=10.0)
            return
        try:
            log_lines(self.get_logger(), self.loop.install_model(build_model(self.loop.cfg, msg.data)))
        except (ValueError, ImportError) as exc:
            self._model_error = f"robot_description rejected: {exc}"
            return self._reject("robot_description", str(exc))
        self._description = msg.data
        self._model_error = ""
        self._first_pending = True

    def _on_payload(self, msg: Wrench) -> None:
        """An announced payload: a world-frame force (N) at ``payload_link``, compensated."""
        f = (msg.force.x, msg.force.y, msg.force.z)
        if not all(math.isfinite(x) for x in f):
            return self._reject("payload", "non-finite force")
        try:
            if self.loop.set_payload(f):
                self.get_logger().info(f"payload {[round(x, 3) for x in f]} N at {self.loop.cfg.payload_link}: "
                                       "compensated")
        except ValueError as exc:
            self._reject("payload", str(exc))

    # -- control loop (hot path) --------------------------------------------------------------
    def _tick(self) -> None:
        """Timer at rate_hz: the control step (trigger 'timer'); or only the watchdog ('state'),
        every 5 ms (or a fifth of state_timeout)."""
        if not self._active:  # a tick queued before deactivate destroyed the timer
            return
        now = time.monotonic()
        loop = self.loop
        if self._pending_params is not None:
            loop.apply(self._pending_params)
            self._pending_params = None
        if self._inp.q is None or self._inp.w is None or loop.ctrl is None:
            return
        change = self._watchdog.tick(loop.cfg.stale_steps)
        if self._watchdog.stale:
            if change:
                self.get_logger().error(
                    f"no valid joint state for {loop.cfg.state_timeout} s: holding gravity compensation")
            self.send_safe_command()
            return
        if change is False:
            self.get_logger().info("joint states are back: control resumed")
        if not self._trigger_state:
            self._control(now)

    def _control(self, now: float) -> None:
        """One control step from the newest state, reference and bounds; publish the torque."""
        loop = self.loop
        if loop is None or loop.ctrl is None:
            return
        first = self._first_pending
        if first:  # the first command of an activation: know who publishes bounds right now
            self._first_pending = False
            self._poll_graph(everything=True)
        self._ticks[self._tick_count & 4095] = now
        self._tick_count += 1
        t_wall = time.time()  # ROS time of the stamps: the system clock (synchronised across hosts)
        tau = loop.step(now, t_wall)
        if first:
            self.get_logger().info("first command: " + loop.describe_bounds())
        if not math.isfinite(math.fsum(tau)):  # cannot happen with finite inputs
            self.get_logger().error("non-finite torque computed: safe command instead", throttle_duration_sec=1.0)
            self.send_safe_command()
            return
        self._cmd.data = tau
        self._cmd.layout.data_offset = self._inp.tag
        self._valid_dim.label = f"{VALID_FOR_PREFIX}{loop.valid_us}"  # docs/timing.md
        self._cmd_pub.publish(self._cmd)
        loop.record(t_wall, tau)
        if self._tick_count % loop.cfg.divider == 0:
            loop.pack_state(self._state_buf, tau)
            self._state_msg.data = self._state_buf
            self._state_pub.publish(self._state_msg)

    def _poll_graph(self, everything: bool = False) -> None:
        """Who publishes on the bound topics (on every input with ``everything``): a bound topic with
        a publisher is expected (its fallback until its first bound), a wrong-typed one is an incident."""
        if self.loop is None:
            return
        required = self.loop.cfg.required
        for topic, inp in self._inputs.items():
            if not everything and topic not in SOURCES:
                continue
            count, wrong = inp.publishers(self)
            if topic in SOURCES:
                self.loop.arbiter.expect(topic, topic in required or count > 0)
            self._wrong_types.update(topic, inp.msg_type, wrong)

    # -- diagnostics --------------------------------------------------------------------------
    def _publish_diagnostics(self) -> None:
        """The status of :func:`~constrained_smc_ros.core.controller_health.controller_health` on /diagnostics."""
        self._poll_graph(everything=True)
        now, loop = time.monotonic(), self.loop
        ctrl = loop.ctrl
        snap = HealthSnapshot(
            joints=tuple(self.joints), state_received=self._inp.q is not None, stale=self._watchdog.stale,
            reference_received=self._inp.w is not None, state_age_s=now - self._t_state,
            sources=loop.source_health(SOURCES, now), fallback=loop.arbiter.fallback,
            incidents=self._wrong_types.texts() + tuple(self.incidents.summary()), model_error=self._model_error,
            law=loop.law_health(), ticks=self._tick_count, saturations=ctrl.saturation_count if ctrl else 0,
            clamps=ctrl.clamp_count if ctrl else 0, prev=self._diag_prev,
            loop=loop_periods(self._ticks, self._tick_count),
            prediction=loop.prediction_health(), rejected=tuple(self.rejected.items()),
            position_clamps=loop.position_clamps(), clamped_now=tuple(self.joints[j] for j in loop.clamped))
        health = controller_health(snap)
        self._diag_prev = (snap.ticks, snap.saturations, snap.clamps)
        if snap.prediction is not None:
            loop.stale_logged = snap.prediction.stale_age_count
        log_lines(self.get_logger(), health.log)
        self._diag_pub.publish(diagnostic_array(self, health.level, f"{self.get_name()}: constrained SMC",
                                                health.message, health.values))


def main(args: Optional[List[str]] = None) -> int:
    """``ros2 run constrained_smc_ros controller_node``."""
    return run_node(ConstrainedSmcController, args)


if __name__ == "__main__":
    raise SystemExit(main())
