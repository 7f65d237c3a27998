#!/usr/bin/env bash
# Run a joint-space scenario of an arm from its URDF as ROS 2 nodes: URDF publisher, MuJoCo simulator,
# controller, manager (and the recorder).
#
#   launch/arm_scenario.sh --robot panda|ur5 [OPTIONS]
#   launch/arm_scenario.sh --urdf FILE --waypoints FILE [--params FILE] [OPTIONS]
#   OPTIONS: [--namespace NS] [--domain-id N] [--rate-hz HZ] [--params FILE]
#            [--mass-scale S] [--joint-friction-nm F] [--joint-damping D]
#            [--bag DIR | --no-bag] [--any-host] [--timeout S]
#            [--sync lockstep|realtime] [--actuation-delay-ms MS] [--jitter-ms MS] [--sensor-delay-ms MS]
#            [--transport-ms MS] [--delay-compensation on|off] [--rt auto|on|off] [--live [PORT]]
#
# --robot: config/ROBOT.yaml and config/ROBOT_waypoints.yaml, the URDF from example-robot-data.
# --urdf/--waypoints: your arm; parameters config/arm_defaults.yaml unless --params (docs/your_robot.md).
# The waypoint file gives the controlled joints (the controller's joints, the simulator's
# command_joints), the simulator's initial positions (start) and the payload link; the URDF's
# <limit velocity> of those joints goes to the manager.  The true plant's mismatch (defaults: the
# parameter file's): --mass-scale S (links' mass and inertia x S), --joint-friction-nm F (dry
# friction, N m), --joint-damping D (viscous, N m s/rad), on every commanded joint.
# --rate-hz sets the controller rate and the simulator's joint-state rate (default 1000).
# --sync and the emulated fieldbus as in launch/paper_scenario.sh: lockstep (default) pauses the
# simulated world for a late controller, realtime never waits (an expired command brakes); a
# command acts --actuation-delay-ms (+ 0..--jitter-ms) after it arrives, a joint state is
# published --sensor-delay-ms after it is sampled; the controller's actuation_delay is the
# actuation delay plus the jitter (plus --transport-ms in realtime), its delay_compensation off
# in lockstep, on in realtime unless --delay-compensation off.
# --rt: real-time scheduling of the controller, the simulator and the manager (SCHED_FIFO 10, as
# ros2_control runs its loop): auto (default; CSMC_RT=1 means on, CSMC_RT=0 off) where the machine permits it
# and the kernel throttles real-time processes, else normal scheduling; the run's third line
# says which and why.  on: exit 2 where it cannot; off: normal scheduling.
# --people FILE: people around the arm (docs/separation.md): a simulated tracker publishes them and
#   the separation monitor bounds the joints by their distance (velocity_bounds_separation);
#   --no-separation-monitor: the people only (to see what the arm does without it).
# --live [PORT]: also run the live view (a Foxglove WebSocket server on ws://localhost:PORT,
# default 8765; docs/plots.md) at normal priority; the run's fourth line says where to connect.
# The URDF reaches the nodes on the latched robot_description topic (description_publisher, as
# robot_state_publisher publishes it).  Discovery stays on localhost unless --any-host.  Waits for
# the manager to finish, stops every node with SIGINT (also on Ctrl-C or when a node dies),
# prints a summary and exits 0 only if every waypoint was reached with |qdot_j| < min(l_j,
# limit_j) throughout (the summary adds the simulator's real-time factor and time paused); 2 on a
# bad argument.  Python: $CSMC_PYTHON, else the checkout's .venv, else python3.
set -u -o pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
source "$here/common.sh"
csmc_defaults
robot=""
urdf=""
waypoints=""
config=""
mass_scale=""
friction=""
damping=""
people=""
separation=1

usage() { awk 'NR > 1 && /^#/ { sub(/^# ?/, ""); print; next } NR > 1 { exit }' "${BASH_SOURCE[0]}"; }
fail() { echo "error: $*" >&2; exit 2; }
value() { [ -n "${2:-}" ] || fail "$1 needs a value (see --help)"; }
while [ $# -gt 0 ]; do
  csmc_bus_option "$@" && { shift 2; continue; }
  case "$1" in
    --robot) value "$@"; robot="$2"; shift 2 ;;
    --urdf) value "$@"; urdf="$2"; shift 2 ;;
    --waypoints) value "$@"; waypoints="$2"; shift 2 ;;
    --params) value "$@"; config="$2"; shift 2 ;;
    --namespace) value "$@"; ns="$2"; shift 2 ;;
    --domain-id) value "$@"; domain="$2"; shift 2 ;;
    --rate-hz) value "$@"; rate="$2"; shift 2 ;;
    --mass-scale) value "$@"; mass_scale="$2"; shift 2 ;;
    --joint-friction-nm) value "$@"; friction="$2"; shift 2 ;;
    --joint-damping) value "$@"; damping="$2"; shift 2 ;;
    --bag) value "$@"; bag="$2"; record=1; shift 2 ;;
    --no-bag) record=0; shift ;;
    --any-host) any_host=1; shift ;;
    --live) csmc_live_option "$@"; shift "$live_shift" ;;
    --timeout) value "$@"; timeout_s="$2"; shift 2 ;;
    --people) value "$@"; people="$2"; shift 2 ;;
    --no-separation-monitor) separation=0; shift ;;
    -h|--help) usage; exit 0 ;;
    *) fail "unknown argument '$1' (see --help)" ;;
  esac
done
if [ -n "$robot" ]; then
  [ -z "$urdf$waypoints" ] || fail "give --robot NAME, or --urdf FILE with --waypoints FILE, not both"
  case "$robot" in
    panda|ur5) ;;
    *) fail "unknown robot '$robot': the presets are panda and ur5 (or give --urdf FILE --waypoints FILE)" ;;
  esac
  waypoints="$share/config/${robot}_waypoints.yaml"
  config="${config:-$share/config/$robot.yaml}"
elif [ -n "$urdf" ] && [ -n "$waypoints" ]; then
  config="${config:-$share/config/arm_defaults.yaml}"
elif [ -n "$urdf" ]; then
  fail "--urdf needs --waypoints FILE too (the joint-space waypoints of your arm)"
elif [ -n "$waypoints" ]; then
  fail "--waypoints needs --urdf FILE too (your arm's URDF)"
else
  fail "give --robot panda|ur5, or --urdf FILE --waypoints FILE (see --help)"
fi
[ -z "$urdf" ] || [ -f "$urdf" ] || fail "URDF file $urdf not found"
[ -f "$waypoints" ] || fail "waypoint file $waypoints not found"
[ -f "$config" ] || fail "parameter file $config not found"
[ -z "$people" ] || [ -f "$people" ] || fail "people file $people not found"
[ "$separation" = 1 ] || [ -n "$people" ] || fail "--no-separation-monitor needs --people FILE"
case "$domain" in ''|*[!0-9]*) fail "--domain-id must be a number 0..232, got '$domain'" ;; esac
case "$timeout_s" in ''|*[!0-9]*) fail "--timeout must be whole seconds, got '$timeout_s'" ;; esac
csmc_bus_args
if [ -n "$ns" ]; then
  case "$ns" in /*) ;; *) ns="/$ns" ;; esac
fi

csmc_python

# --- the robot: files, joints, limits, mismatch; every check before any node starts ----------
read -r -d '' setup_code <<'EOF'
import json, math, os, shlex, sys
import xml.etree.ElementTree as ET
from constrained_smc_ros.models.presets import preset_urdf_path
from constrained_smc_ros.formats.waypoint_file import load_joint_waypoints
from sim_node.loops.arm import CONTROLLER_NODE, SIM_NODE, ros_parameters

robot, urdf, waypoints, config, mass_scale, friction, damping, rate = sys.argv[1:9]
def fail(text):
    print(f"error: {text}", file=sys.stderr)
    sys.exit(2)
def number(flag, text, low, strict):
    try:
        v = float(text)
    except ValueError:
        v = math.nan
    if not math.isfinite(v) or v < low or (strict and v == low):
        fail(f"{flag} must be a number {'>' if strict else '>='} {low:g}, got {text!r}")
    return v
try:
    urdf = os.path.abspath(urdf or preset_urdf_path(robot))
    task = load_joint_waypoints(waypoints)
    root = ET.parse(urdf).getroot()
except (OSError, ValueError, ET.ParseError) as exc:
    fail(str(exc))
if root.tag != "robot":
    fail(f"{urdf} is not a URDF (root <{root.tag}>)")
joints = list(task.joints)
movable = {j.get("name"): j for j in root.findall("joint") if j.get("type") not in ("fixed", "floating", "planar")}
missing = [j for j in joints if j not in movable]
if missing:
    fail(f"joints {missing} of {waypoints} are not movable joints of {urdf} (its joints: {sorted(movable)})")
def limit(joint, key):
    lim = movable[joint].find("limit")
    try:
        v = float(lim.get(key)) if lim is not None and lim.get(key) is not None else 0.0
    except ValueError:
        v = 0.0
    return v if math.isfinite(v) and v > 0.0 else 0.0
for node, key in ((CONTROLLER_NODE, "joints"), (SIM_NODE, "command_joints")):
    given = ros_parameters(config, node).get(key)
    if given is not None and list(given) != joints:
        fail(f"{config}: {node}'s {key} {list(given)} differ from the joints {joints} of {waypoints}")
sim = ros_parameters(config, SIM_NODE)
mismatch = {"mass_scale": sim.get("mismatch.mass_scale", 1.0), "friction_loss": sim.get("mismatch.friction_loss", [0.0]),
            "damping": sim.get("mismatch.damping", [0.0])}
sim_args = []
if mass_scale:
    mismatch["mass_scale"] = number("--mass-scale", mass_scale, 0.0, True)
    sim_args += ["-p", f"mismatch.mass_scale:={mismatch['mass_scale']!r}"]
if friction:
    mismatch["friction_loss"] = [number("--joint-friction-nm", friction, 0.0, False)]
    sim_args += ["-p", f"mismatch.friction_loss:={mismatch['friction_loss']!r}"]
if damping:
    mismatch["damping"] = [number("--joint-damping", damping, 0.0, False)]
    sim_args += ["-p", f"mismatch.damping:={mismatch['damping']!r}"]
if rate:
    number("--rate-hz", rate, 0.0, True)
payload = task.payload
link = payload.link if payload is not None else None
names = json.dumps(joints)
ctrl_args = ["-p", "model:=urdf", "-p", f"joints:={names}"] + (["-p", f"payload_link:={link}"] if link else [])
sim_args = ["-p", f"command_joints:={names}", "-p", f"initial_positions:={[float(v) for v in task.start]!r}"] + (
    ["-p", f"payload_link:={link}"] if link else []) + sim_args
velocity = [limit(j, "velocity") for j in joints]
effort = [limit(j, "effort") or None for j in joints]
mgr_args = ["-p", f"waypoints_file:={os.path.abspath(waypoints)}", "-p", f"velocity_limits:={velocity!r}"]
ctrl = ros_parameters(config, CONTROLLER_NODE)
if ctrl.get("position_limits.enabled", True):  # the range the controller keeps: goals checked here
    from constrained_smc_ros.core.position_limits import PositionRange
    from constrained_smc_ros.formats.urdf_limits import position_range
    try:
        with open(urdf, encoding="utf-8") as f:
            lower, upper = position_range(f.read(), joints)
        margin = float(ctrl.get("position_limits.margin", 0.005))
        PositionRange(joints, lower, upper, margin).check_waypoints([(w.name, w.q) for w in task.goals])
    except (OSError, ValueError) as exc:
        fail(f"{waypoints}: {exc}")
    mgr_args += ["-p", f"position_lower:={[v if math.isfinite(v) else 0.0 for v in lower]!r}",
                 "-p", f"position_upper:={[v if math.isfinite(v) else 0.0 for v in upper]!r}",
                 "-p", f"position_margin:={margin!r}"]
out = {"urdf": urdf, "joints_json": names, "effort_json": json.dumps(effort), "robot_line":
       f"robot: {root.get('name')} ({urdf}), joints {joints}; waypoints {os.path.abspath(waypoints)}; parameters "
       f"{os.path.abspath(config)}; true plant: mass x {mismatch['mass_scale']:g}, friction {mismatch['friction_loss']} "
       f"N m, damping {mismatch['damping']} N m s/rad" + (f"; payload {payload.mass_kg:g} kg at {link} from "
                                                          f"{payload.at}" if link else "")}
for key, value in out.items():
    print(f"{key}={shlex.quote(value)}")
from constrained_smc_ros.core.position_limits import law_floor
from constrained_smc_ros.parameters.shared import ARM_DEFAULTS, SMC_DEFAULTS
floor = law_floor([float(ctrl.get("bound_margin", ARM_DEFAULTS["bound_margin"]))],
                  [float(ctrl.get("eta_min", SMC_DEFAULTS["eta_min"]))])[0]
maxv = ctrl.get("max_velocity", [3.141592653589793])
maxv = [float(x) for x in (maxv if isinstance(maxv, list) else [maxv])]
sep_args = ["-p", f"floor_bound:={floor!r}", "-p", f"max_velocity:={maxv!r}"]
if link:
    sep_args += ["-p", f"control_links:={json.dumps([link])}"]
for key, values in (("ctrl_args", ctrl_args), ("sim_args", sim_args), ("mgr_args0", mgr_args), ("sep_args", sep_args)):
    print(f"{key}=(" + " ".join(shlex.quote(v) for v in values) + ")")
EOF
setup="$("$py" -c "$setup_code" "$robot" "$urdf" "$waypoints" "$config" "$mass_scale" "$friction" "$damping" \
  "$rate")" || exit 2
eval "$setup"
if [ -n "$people" ]; then  # a bad people file: one line, before any node starts
  "$py" -c 'import sys
from constrained_smc_ros.formats.people_file import load_people
try:
    load_people(sys.argv[1])
except (OSError, ValueError) as exc:
    sys.exit(f"error: {exc}")' "$people" || exit 2
fi

csmc_environment
ros_args=(--ros-args --params-file "$config")
remap=()
[ -n "$ns" ] && remap=(-r "__ns:=$ns") && ros_args+=("${remap[@]}")
if [ -n "$rate" ]; then  # controller rate and joint-state rate together
  ctrl_args+=(-p "rate_hz:=$rate")
  sim_args+=(-p "publish_rate_hz:=$rate")
fi
ctrl_args+=("${ctrl_bus_args[@]}")
sim_args+=("${sim_bus_args[@]}")

csmc_processes
echo "$robot_line"
if [ "$record" = 1 ]; then
  csmc_start_recorder "[joint_states, effort_controller/commands, controller_state, brake, /diagnostics, robot_description]"
fi
# the URDF, latched: the simulator and the controller build their models when it arrives
csmc_start description constrained_smc_ros.ros.description_publisher --ros-args "${remap[@]}" -p "urdf_file:=$urdf"
[ "$live" = 1 ] && csmc_start_live --ros-args "${remap[@]}" -p "joints:=$joints_json"
csmc_start_rt sim sim_node.ros.mujoco_sim_node "${ros_args[@]}" "${sim_args[@]}"
csmc_start_rt controller constrained_smc_ros.ros.controller_node "${ros_args[@]}" "${ctrl_args[@]}"
csmc_recorder_gate
if [ -n "$people" ]; then  # the tracker's people and the monitor's bounds (docs/separation.md)
  csmc_start people sim_node.ros.people_publisher --ros-args "${remap[@]}" -p "people_file:=$people"
  if [ "$separation" = 1 ]; then
    csmc_start_rt separation constrained_smc_ros.ros.separation_monitor --ros-args "${remap[@]}" \
      -p "joints:=$joints_json" "${sep_args[@]}"
  fi
fi
csmc_start_rt manager constrained_smc_ros.ros.manager_node "${ros_args[@]}" "${mgr_args0[@]}" -p "summary_path:=$summary" \
  "${mgr_args[@]}"
csmc_wait_manager

read -r -d '' report <<'EOF'
import json, sys
d = json.load(open(sys.argv[1]))
effort = json.loads(sys.argv[2])
for name in d["waypoints"]:
    t = d["reached"].get(name)
    print(f"  {name}: " + (f"reached at {t:7.3f} s" if t is not None else "not reached"))
r = d["max_velocity_ratio"]
peak = d["peak_torque_nm"] or [None] * len(r)
w = max(len(j) for j in d["joints"] + ["joint"])
print(f"  {'joint':<{w}}  max |qdot_j| / min(l_j, limit_j)   peak |tau_j| / URDF effort limit")
for name, ratio, p, lim in zip(d["joints"], r, peak, effort):
    torque = "no effort in joint_states" if p is None else f"{p:8.3f} / " + ("none" if lim is None else f"{lim:g} N m")
    if p is not None and lim is not None and p > lim * (1 + 1e-9):
        torque += "  ABOVE THE LIMIT"
    elif p is not None and lim is not None and p >= lim * (1 - 1e-6):
        torque += "  at the limit (saturated)"
    print(f"  {name:<{w}}  " + f"{ratio:.4f}{'  VIOLATION' if ratio >= 1 else ''}".ljust(33) + torque)
print("  result: " + ("completed without bound violation" if d["completed"] else "NOT completed"))
sys.exit(0 if d["completed"] else 1)
EOF
csmc_report joints.png "$report" "$effort_json"
