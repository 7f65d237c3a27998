#!/usr/bin/env bash
# Run the paper's scenario (Section IV) as three ROS 2 nodes: simulator, controller, manager.
#
#   launch/paper_scenario.sh [--namespace NS] [--domain-id N] [--rate-hz HZ] [--params FILE]
#   (--rate-hz sets the controller rate and the simulator's joint-state rate; default 1000)
#                            [--bag DIR | --no-bag] [--any-host] [--timeout S]
#                            [--sync lockstep|realtime] [--actuation-delay-ms MS] [--jitter-ms MS]
#                            [--sensor-delay-ms MS]
#                            [--transport-ms MS] [--delay-compensation on|off] [--rt auto|on|off]
#                            [--live [PORT]]
#
# --sync: lockstep (default) pauses the simulated world for a late controller; realtime runs it
# on the wall clock, never waiting (a command past the validity it carries brakes until a valid
# one; docs/timing.md).  The emulated fieldbus (default 0): a command takes effect
# --actuation-delay-ms after it arrives, plus a random 0..--jitter-ms; a joint state is
# published --sensor-delay-ms after it is sampled, stamped with its sample time.  The
# controller's actuation_delay is the actuation delay plus the jitter plus, in realtime,
# --transport-ms (default 0.5: a command's way to the drive on one host; ~1 across hosts); in
# lockstep its delay_compensation is off (the world waits for each command; stamps are
# simulated time), in realtime on unless --delay-compensation off.
# Starts the nodes with config/two_link.yaml, limits discovery to localhost (unless --any-host),
# waits for the manager to finish, stops every node with SIGINT (also on Ctrl-C or when a node
# dies), prints a summary (with the simulator's real-time factor and time paused) and exits 0
# only if every waypoint was reached without a bound violation; 2 on a bad argument.
# --rt: real-time scheduling of the controller, the simulator and the manager (SCHED_FIFO 10, as
# ros2_control runs its loop): auto (default; CSMC_RT=1 means on, CSMC_RT=0 off) where the machine permits it
# and the kernel throttles real-time processes, else normal scheduling; the run's third line
# says which and why.  on: exit 2 where it cannot; off: normal scheduling.
# --live [PORT]: also run the live view (a Foxglove WebSocket server on ws://localhost:PORT,
# default 8765; docs/plots.md) at normal priority; the run's fourth line says where to connect.
# Python: $CSMC_PYTHON, else the checkout's .venv (created on first use), else python3.
set -u -o pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
source "$here/common.sh"
csmc_defaults
config="$share/config/two_link.yaml"

usage() { awk 'NR > 1 && /^#/ { sub(/^# ?/, ""); print; next } NR > 1 { exit }' "${BASH_SOURCE[0]}"; }
while [ $# -gt 0 ]; do
  csmc_bus_option "$@" && { shift 2; continue; }
  case "$1" in
    --namespace) ns="${2:?--namespace needs a value}"; shift 2 ;;
    --domain-id) domain="${2:?--domain-id needs a value}"; shift 2 ;;
    --rate-hz) rate="${2:?--rate-hz needs a value}"; shift 2 ;;
    --params) config="${2:?--params needs a file}"; shift 2 ;;
    --bag) bag="${2:?--bag needs a directory}"; record=1; shift 2 ;;
    --no-bag) record=0; shift ;;
    --any-host) any_host=1; shift ;;
    --live) csmc_live_option "$@"; shift "$live_shift" ;;
    --timeout) timeout_s="${2:?--timeout needs seconds}"; shift 2 ;;
    -h|--help) usage; exit 0 ;;
    *) echo "error: unknown argument '$1' (see --help)" >&2; exit 2 ;;
  esac
done
case "$domain" in ''|*[!0-9]*) echo "error: --domain-id must be a number 0..232, got '$domain'" >&2; exit 2 ;; esac
csmc_bus_args
[ -f "$config" ] || { echo "error: parameter file $config not found" >&2; exit 2; }
if [ -n "$ns" ]; then
  case "$ns" in /*) ;; *) ns="/$ns" ;; esac
fi

csmc_python
csmc_environment

ros_args=(--ros-args --params-file "$config")
[ -n "$ns" ] && ros_args+=(-r "__ns:=$ns")
ctrl_args=("${ctrl_bus_args[@]}")
sim_args=("${sim_bus_args[@]}")
if [ -n "$rate" ]; then  # controller rate and joint-state rate together
  ctrl_args+=(-p "rate_hz:=$rate")
  sim_args+=(-p "publish_rate_hz:=$rate")
fi

csmc_processes
if [ "$record" = 1 ]; then
  csmc_start_recorder "[joint_states, effort_controller/commands, controller_state, brake, /diagnostics]"
fi
if [ "$live" = 1 ]; then
  live_args=(--ros-args -p "urdf_file:=$share/config/two_link_visual.urdf")
  [ -n "$ns" ] && live_args+=(-r "__ns:=$ns")
  csmc_start_live "${live_args[@]}"
fi
csmc_start_rt sim sim_node.ros.two_link_sim_node "${ros_args[@]}" "${sim_args[@]}"
csmc_start_rt controller constrained_smc_ros.ros.controller_node "${ros_args[@]}" "${ctrl_args[@]}"
csmc_recorder_gate
csmc_start_rt manager constrained_smc_ros.ros.manager_node "${ros_args[@]}" -p "summary_path:=$summary" "${mgr_args[@]}"
csmc_wait_manager

read -r -d '' report <<'EOF'
import json, sys
d = json.load(open(sys.argv[1]))
for name in d["waypoints"]:
    t = d["reached"].get(name)
    print(f"  {name}: " + (f"reached at {t:7.3f} s" if t is not None else "not reached"))
r = d["max_velocity_ratio"]
print(f"  max |qdot_j| / l_j: joint 1 {r[0]:.4f}, joint 2 {r[1]:.4f}" + ("" if max(r) < 1 else "  VIOLATION"))
print("  result: " + ("completed without bound violation" if d["completed"] else "NOT completed"))
sys.exit(0 if d["completed"] else 1)
EOF
csmc_report fig2.png "$report"
