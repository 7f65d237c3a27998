#!/usr/bin/env bash
# Run the paper's scenario (Section IV) as three ROS 2 nodes: simulator, controller, manager.
#
#   launch/paper_scenario.sh [--namespace NS] [--domain-id N] [--rate-hz HZ] [--params FILE]
#   (--rate-hz sets the controller rate and the simulator's joint-state rate; default 1000)
#                            [--bag DIR | --no-bag] [--any-host] [--timeout S]
#
# Starts the nodes with config/two_link.yaml, limits discovery to localhost (unless --any-host),
# waits for the manager to finish, stops every node with SIGINT (also on Ctrl-C or when a node
# dies), prints a summary and exits 0 only if every waypoint was reached without a bound
# violation.  Python: $CSMC_PYTHON, else the checkout's .venv (created on first use), else python3.
set -u -o pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
share="$(cd "$here/.." && pwd)"
config="$share/config/two_link.yaml"
ns=""
domain="${ROS_DOMAIN_ID:-0}"
rate=""
record=1
bag=""
any_host=0
timeout_s=120

usage() { sed -n '2,11p' "${BASH_SOURCE[0]}" | sed 's/^# \{0,1\}//'; }
while [ $# -gt 0 ]; do
  case "$1" in
    --namespace) ns="${2:?--namespace needs a value}"; shift 2 ;;
    --domain-id) domain="${2:?--domain-id needs a value}"; shift 2 ;;
    --rate-hz) rate="${2:?--rate-hz needs a value}"; shift 2 ;;
    --params) config="${2:?--params needs a file}"; shift 2 ;;
    --bag) bag="${2:?--bag needs a directory}"; record=1; shift 2 ;;
    --no-bag) record=0; shift ;;
    --any-host) any_host=1; shift ;;
    --timeout) timeout_s="${2:?--timeout needs seconds}"; shift 2 ;;
    -h|--help) usage; exit 0 ;;
    *) echo "error: unknown argument '$1' (see --help)" >&2; exit 2 ;;
  esac
done
case "$domain" in ''|*[!0-9]*) echo "error: --domain-id must be a number 0..232, got '$domain'" >&2; exit 2 ;; esac
[ -f "$config" ] || { echo "error: parameter file $config not found" >&2; exit 2; }
if [ -n "$ns" ]; then
  case "$ns" in /*) ;; *) ns="/$ns" ;; esac
fi

# --- Python with the package ------------------------------------------------------------------
if [ -n "${CSMC_PYTHON:-}" ]; then
  py="$CSMC_PYTHON"
elif [ -f "$share/setup.py" ] && [ -d "$share/constrained_smc_ros" ]; then
  "$share/tools/ensure_venv.sh" >&2 || { echo "error: could not create the Python environment" >&2; exit 2; }
  py="$share/.venv/bin/python"
  export PYTHONPATH="$share${PYTHONPATH:+:$PYTHONPATH}"
else
  py="python3"
fi

export ROS_DOMAIN_ID="$domain"
if [ "$any_host" = 0 ]; then
  export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
fi
unset ROS_LOCALHOST_ONLY
stamp="$(date +%Y%m%d-%H%M%S)"
run_dir="${CSMC_RUN_DIR:-$PWD/runs/$stamp${ns//\//_}}"
mkdir -p "$run_dir"
export ROS_LOG_DIR="${ROS_LOG_DIR:-$run_dir/ros_logs}"
summary="$run_dir/summary.json"
rm -f "$summary"

ros_args=(--ros-args --params-file "$config")
[ -n "$ns" ] && ros_args+=(-r "__ns:=$ns")
ctrl_args=()
sim_args=()
if [ -n "$rate" ]; then  # controller rate and joint-state rate together
  ctrl_args+=(-p "rate_hz:=$rate")
  sim_args+=(-p "publish_rate_hz:=$rate")
fi

# CSMC_RT=1: real-time priority (SCHED_FIFO 10) for the nodes, as ros2_control's loops use on an
# RT kernel (needs root or CAP_SYS_NICE).  Off by default: on a machine without spare cores a
# FIFO node that falls behind its timer starves everything else.
prio=""
if [ "${CSMC_RT:-0}" = 1 ]; then
  if command -v chrt >/dev/null && chrt -f 10 true 2>/dev/null; then prio="chrt -f 10"
  else echo "warning: CSMC_RT=1 but real-time priority is not allowed here; normal scheduling" >&2; fi
fi
pids=()
names=()
start() {  # name module args...
  local name="$1" module="$2"; shift 2
  $prio "$py" -m "$module" "$@" > >(tee -a "$run_dir/$name.log" | sed -u "s/^/[$name] /") 2>&1 &
  pids+=($!)
  names+=("$name")
}
stop_all() {
  local p
  for p in "${pids[@]}"; do kill -INT "$p" 2>/dev/null; done
  local deadline=$((SECONDS + 5))
  for p in "${pids[@]}"; do
    while kill -0 "$p" 2>/dev/null && [ $SECONDS -lt $deadline ]; do sleep 0.05; done
    kill -KILL "$p" 2>/dev/null
  done
  wait 2>/dev/null
}
interrupted=0
trap 'interrupted=1' INT TERM

echo "run folder: $run_dir (ROS_DOMAIN_ID=$ROS_DOMAIN_ID${ns:+, namespace $ns})"
if [ "$record" = 1 ]; then
  bag="${bag:-$run_dir/bag}"
  if [ -e "$bag" ]; then echo "error: bag folder $bag exists already" >&2; exit 2; fi
  start recorder constrained_smc_ros.recorder_node "${ros_args[@]}" -p "bag_path:=$bag" \
    -p "wait_for_topics:=[joint_states, effort_controller/commands, controller_state, brake, /diagnostics]"
  # the recorder subscribes before anything moves, so the bag holds the whole run
  ready_deadline=$((SECONDS + 30))
  until grep -q "recording .* topics into" "$run_dir/recorder.log" 2>/dev/null; do
    if ! kill -0 "${pids[0]}" 2>/dev/null || [ $SECONDS -ge $ready_deadline ] || [ "$interrupted" = 1 ]; then
      echo "error: the recorder did not start (see $run_dir/recorder.log)" >&2
      stop_all
      exit 1
    fi
    sleep 0.05
  done
fi
start sim sim_node.two_link_sim_node "${ros_args[@]}" "${sim_args[@]}"
start controller constrained_smc_ros.controller_node "${ros_args[@]}" "${ctrl_args[@]}"
mgr_args=()
if [ "$record" = 1 ]; then
  # the bag holds the run from its first sample: the recorder has matched the simulator's and
  # the controller's publishers, and the manager starts the motion once the recorder and the
  # controller both subscribe to its set-point and bounds
  match_deadline=$((SECONDS + 20))
  until grep -q "publishers matched on" "$run_dir/recorder.log" 2>/dev/null; do
    if [ $SECONDS -ge $match_deadline ] || [ "$interrupted" = 1 ]; then
      echo "warning: the recorder has not seen every publisher yet; starting anyway" >&2
      break
    fi
    sleep 0.05
  done
  mgr_args+=(-p "min_subscribers:=2")
fi
start manager constrained_smc_ros.manager_node "${ros_args[@]}" -p "summary_path:=$summary" "${mgr_args[@]}"
manager_pid="${pids[-1]}"

# Wait for the manager to finish, a node to die, Ctrl-C, or the timeout.
deadline=$((SECONDS + timeout_s))
reason=""
while [ -z "$reason" ]; do
  if [ "$interrupted" = 1 ]; then reason="interrupted"; break; fi
  if ! kill -0 "$manager_pid" 2>/dev/null; then reason="manager finished"; break; fi
  for i in "${!pids[@]}"; do
    if ! kill -0 "${pids[$i]}" 2>/dev/null; then reason="${names[$i]} died"; break; fi
  done
  [ -n "$reason" ] && break
  if [ $SECONDS -ge $deadline ]; then reason="timeout after ${timeout_s} s"; break; fi
  sleep 0.1
done
manager_rc=0
if [ "$reason" = "manager finished" ]; then
  wait "$manager_pid"; manager_rc=$?
fi
stop_all
trap - INT TERM

echo "---------------------------------------------------------------------------"
echo "stopped: $reason"
[ "$record" = 1 ] && echo "bag: $bag  (open the .mcap in Foxglove or PlotJuggler; figure: $py -m constrained_smc_ros.plot_run $bag --out fig2.png)"
if [ -f "$summary" ]; then
  "$py" - "$summary" <<'EOF'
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
  ok=$?
  if [ "$record" = 1 ] && [ "$(dirname "$bag")" != "$run_dir" ]; then
    cp "$summary" "${bag%/}_summary.json" && summary="${bag%/}_summary.json"
  fi
  echo "summary: $summary"
else
  echo "  no summary: the scenario did not finish"
  ok=1
fi
if [ "$interrupted" = 1 ] || [ "$manager_rc" != 0 ]; then ok=1; fi
exit $ok
