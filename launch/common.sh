# Shared by launch/paper_scenario.sh and launch/arm_scenario.sh (sourced, not run): the Python
# with the package, the ROS environment and the run folder, starting and stopping the node
# processes, the recorder's start gate, the wait for the manager, and the end of the summary.
#
# The sourcing script calls csmc_defaults first: share (the package folder), ns (namespace, "" or
# /NAME), domain, rate, any_host (0/1), record (0/1), bag ("" = in the run folder), timeout_s,
# sync (lockstep/realtime), act_ms, jitter_ms, sensor_ms (the emulated fieldbus, ms), rt
# (auto/on/off: real-time scheduling), live (0/1), live_port, which its options then change
# (csmc_bus_option parses --sync, --actuation-delay-ms, --jitter-ms, --sensor-delay-ms and --rt;
# csmc_live_option --live [PORT]).  After parsing them it calls, in this order:
#   csmc_bus_args          -> sim_bus_args, ctrl_bus_args (-p ... for the simulator and controller),
#                             bus_line; exits 2 on a bad value
#   csmc_python            -> py (and PYTHONPATH for a checkout)
#   csmc_environment       -> ROS_DOMAIN_ID, discovery range, run_dir, ROS_LOG_DIR, summary
#   (ros_args=(--ros-args --params-file FILE ...), the ctrl/sim arguments)
#   csmc_processes         -> rt_prio (csmc_realtime), csmc_start, csmc_start_rt, csmc_stop_all, the
#                             INT/TERM trap, the "run folder:", bus and "real-time:" lines
#   csmc_start_recorder TOPICS   (if record=1; TOPICS the recorder's wait_for_topics)
#   csmc_start_live ARGS...      (if live=1: the live view, normal priority; ARGS its -p/-r)
#   csmc_start NAME MODULE ARGS...  for each node
#   csmc_recorder_gate     -> mgr_args (min_subscribers 2 when recording)
#   csmc_start manager ...; csmc_wait_manager  -> reason, manager_rc (every node stopped)
#   csmc_report FIGURE CODE ARGS...  prints the summary (CODE: Python run on the summary JSON,
#                          its exit status 0 = completed) and exits with the scenario's status

csmc_defaults() {  # the options both scripts share, before parsing
  share="$(cd "$here/.." && pwd)"
  ns=""
  domain="${ROS_DOMAIN_ID:-0}"
  rate=""
  record=1
  bag=""
  any_host=0
  timeout_s=120
  sync=lockstep
  act_ms=0
  jitter_ms=0
  sensor_ms=0
  transport_ms=0.5
  compensation=on
  live=0
  live_port=8765
  case "${CSMC_RT:-}" in 1) rt=on ;; 0) rt=off ;; *) rt=auto ;; esac
}

csmc_bus_option() {  # option value: --sync, --actuation-delay-ms, --jitter-ms, --sensor-delay-ms,
  case "$1" in      # --transport-ms, --delay-compensation, --rt (returns 1 if $1 is none of them)
    --sync) sync="${2:-}" ;;
    --actuation-delay-ms) act_ms="${2:-}" ;;
    --jitter-ms) jitter_ms="${2:-}" ;;
    --sensor-delay-ms) sensor_ms="${2:-}" ;;
    --transport-ms) transport_ms="${2:-}" ;;
    --delay-compensation) compensation="${2:-}" ;;
    --rt) rt="${2:-}" ;;
    *) return 1 ;;
  esac
  [ -n "${2:-}" ] || { echo "error: $1 needs a value (see --help)" >&2; exit 2; }
}

csmc_live_option() {  # "$@" from --live: live=1, live_port (the next argument if it is a number),
  live=1            # live_shift: the arguments taken (1 or 2)
  live_shift=1
  case "${2:-}" in
    ''|-*) ;;
    *[!0-9]*) echo "error: --live takes a TCP port number, got '$2'" >&2; exit 2 ;;
    *) live_port="$2"; live_shift=2 ;;
  esac
  if [ "$live_port" -gt 65535 ]; then echo "error: --live port must be 0..65535, got '$live_port'" >&2; exit 2; fi
}

csmc_ms_to_s() {  # flag value -> seconds (6 decimals) on stdout; exits 2 unless a number >= 0
  case "$2" in
    ''|.|*[!0-9.]*|*.*.*) echo "error: $1 must be a number of milliseconds >= 0, got '$2'" >&2; exit 2 ;;
  esac
  awk -v ms="$2" 'BEGIN { printf "%.6f", ms / 1000.0 }'
}

csmc_bus_args() {  # the simulator's sync mode and fieldbus, the controller's horizon
  case "$sync" in
    lockstep|realtime) ;;
    *) echo "error: --sync must be lockstep or realtime, got '$sync'" >&2; exit 2 ;;
  esac
  case "$rt" in
    auto|on|off) ;;
    *) echo "error: --rt must be auto, on or off, got '$rt'" >&2; exit 2 ;;
  esac
  case "$compensation" in
    on|off) ;;
    *) echo "error: --delay-compensation must be on or off, got '$compensation'" >&2; exit 2 ;;
  esac
  local act jitter sensor transport horizon max_horizon
  act="$(csmc_ms_to_s --actuation-delay-ms "$act_ms")" || exit 2
  transport="$(csmc_ms_to_s --transport-ms "$transport_ms")" || exit 2
  jitter="$(csmc_ms_to_s --jitter-ms "$jitter_ms")" || exit 2
  sensor="$(csmc_ms_to_s --sensor-delay-ms "$sensor_ms")" || exit 2
  # realtime: the command's own way to the drive (ROS transport and the simulator's dispatch,
  # --transport-ms, measured ~0.3-0.5 ms on one host) is part of the delay too; lockstep waits
  [ "$sync" = realtime ] || transport=0
  horizon="$(awk -v a="$act" -v j="$jitter" -v t="$transport" 'BEGIN { printf "%.6f", a + j + t }')"
  sim_bus_args=(-p "sync:=$sync" -p "actuation_delay_s:=$act" -p "actuation_jitter_s:=$jitter"
                -p "sensor_delay_s:=$sensor")
  # the controller's horizon: the upper estimate of the actuation delay, and a prediction bound
  # (max_prediction_horizon, default 20 ms) that covers it plus the sensor delay and 10 ms of
  # lateness.  In lockstep the world waits for each command and the stamps are simulated time:
  # nothing to compensate; in realtime compensate (the parameter files say false: lock-step).
  # actuation_delay_min: the bus's fixed delay, the earliest a command can act (its validity
  # counts from there: command_validity.py)
  ctrl_bus_args=(-p "actuation_delay:=$horizon" -p "actuation_delay_min:=$act")
  max_horizon="$(awk -v h="$horizon" -v s="$sensor" 'BEGIN { m = h + s + 0.01; if (m > 0.02) printf "%.6f", m }')"
  [ -n "$max_horizon" ] && ctrl_bus_args+=(-p "max_prediction_horizon:=$max_horizon")
  [ "$sync" = lockstep ] && compensation=off
  if [ "$compensation" = off ]; then
    ctrl_bus_args+=(-p "delay_compensation:=false")
  else
    ctrl_bus_args+=(-p "delay_compensation:=true")
  fi
  bus_line="sync $sync; fieldbus: actuation delay $act_ms ms + jitter 0..$jitter_ms ms, sensor delay $sensor_ms ms; controller actuation_delay $horizon s, delay compensation $compensation"
}

csmc_python() {  # $CSMC_PYTHON, else the checkout's .venv (created on first use), else python3
  if [ -n "${CSMC_PYTHON:-}" ]; then
    py="$CSMC_PYTHON"
  elif [ -f "$share/setup.py" ] && [ -d "$share/constrained_smc_ros" ]; then
    "$share/tools/ensure_venv.sh" >&2 || { echo "error: could not create the Python environment" >&2; exit 2; }
    py="$share/.venv/bin/python"
    export PYTHONPATH="$share${PYTHONPATH:+:$PYTHONPATH}"
  else
    py="python3"
  fi
}

csmc_environment() {
  export ROS_DOMAIN_ID="$domain"
  if [ "$any_host" = 0 ]; then
    export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
  fi
  unset ROS_LOCALHOST_ONLY
  local stamp
  stamp="$(date +%Y%m%d-%H%M%S)"
  run_dir="${CSMC_RUN_DIR:-$PWD/runs/$stamp${ns//\//_}}"
  mkdir -p "$run_dir"
  export ROS_LOG_DIR="${ROS_LOG_DIR:-$run_dir/ros_logs}"
  summary="$run_dir/summary.json"
  rm -f "$summary"
}

csmc_realtime() {  # rt (auto/on/off) -> rt_prio (the controller's and the simulator's prefix), rt_line
  # SCHED_FIFO 10 for the processes of the control loop, as ros2_control runs its loop: the
  # controller, the simulated drive and the manager (the source of the funnel bounds, which the
  # simulated world does not wait for); SCHED_FIFO 5 for the recorder (below the loop, above the
  # rest of the machine: the bag is the record of every joint state); the description publisher
  # keeps normal scheduling.  auto: where the machine allows it (root, CAP_SYS_NICE or RLIMIT_RTPRIO
  # >= 10) and the kernel keeps time for normal processes from real-time ones
  # (sched_rt_runtime_us not -1: a FIFO process that cannot keep up is throttled, it does not
  # freeze the machine); on: the same, or exit 2; off: normal scheduling.
  rt_prio=""
  rt_prio_recorder=""
  if [ "$rt" = off ]; then
    rt_line="real-time: off (--rt off or CSMC_RT=0); normal scheduling"
    return 0
  fi
  local why="" runtime
  runtime="$(cat /proc/sys/kernel/sched_rt_runtime_us 2>/dev/null || true)"
  if ! command -v chrt >/dev/null; then
    why="chrt is not installed (util-linux)"
  elif [ -z "$runtime" ] || [ "$runtime" = -1 ]; then
    why="the kernel does not throttle real-time processes (sched_rt_runtime_us ${runtime:-missing})"
  elif ! chrt -f 10 true 2>/dev/null; then
    why="not permitted (needs root, CAP_SYS_NICE or an RLIMIT_RTPRIO of at least 10)"
  fi
  if [ -z "$why" ]; then
    rt_prio="chrt -f 10"
    rt_prio_recorder="chrt -f 5"
    rt_line="real-time: controller, simulator and manager at SCHED_FIFO priority 10, recorder 5 (the kernel keeps $((1000000 - runtime)) us/s for other processes)"
  elif [ "$rt" = on ]; then
    echo "error: --rt on: real-time scheduling is $why" >&2
    exit 2
  else
    rt_line="real-time: off: $why; normal scheduling"
  fi
}

csmc_processes() {
  csmc_realtime
  pids=()
  names=()
  interrupted=0
  trap 'interrupted=1' INT TERM
  echo "run folder: $run_dir (ROS_DOMAIN_ID=$ROS_DOMAIN_ID${ns:+, namespace $ns})"
  echo "$bus_line"
  echo "$rt_line"
  if [ "$live" = 1 ]; then
    echo "live view: connect Foxglove to ws://localhost:$live_port (layout $share/config/foxglove_layout.json; docs/plots.md)"
  fi
}

csmc_start() {  # name module args...: the node's output goes to the run folder and, prefixed, here
  local name="$1" module="$2"; shift 2
  ${start_prio:-} "$py" -m "$module" "$@" > >(tee -a "$run_dir/$name.log" | sed -u "s/^/[$name] /") 2>&1 &
  pids+=($!)
  names+=("$name")
}

csmc_start_live() {  # args: the live view's --ros-args; normal scheduling, its own process; returns
  # once its server listens, so that a client sees the run from its start
  start_prio="" csmc_start live_view constrained_smc_ros.ros.live_view "$@" -p "port:=$live_port"
  csmc_wait_started live_view "live view on ws://" "the live view"
}

csmc_wait_started() {  # name pattern what: wait (30 s at most) for the last node started to log
  # pattern in run_dir/name.log; if it dies or does not, stop every node and exit 1
  local pid="${pids[-1]}" ready_deadline=$((SECONDS + 30))
  until grep -q "$2" "$run_dir/$1.log" 2>/dev/null; do
    if ! kill -0 "$pid" 2>/dev/null || [ $SECONDS -ge $ready_deadline ] || [ "$interrupted" = 1 ]; then
      echo "error: $3 did not start (see $run_dir/$1.log)" >&2
      csmc_stop_all
      exit 1
    fi
    sleep 0.05
  done
}

csmc_start_rt() {  # csmc_start with real-time priority where csmc_realtime allows it
  start_prio="$rt_prio" csmc_start "$@"
}

csmc_stop_all() {  # SIGINT to every node but the recorder, SIGKILL to those alive after 5 s; then
  # the recorder, which writes what its readers still hold before it closes the bag (15 s at most)
  local i
  local -a others=() recorder=()
  for i in "${!pids[@]}"; do
    if [ "${names[$i]}" = recorder ]; then recorder+=("${pids[$i]}"); else others+=("${pids[$i]}"); fi
  done
  csmc_stop_pids 5 "${others[@]}"
  csmc_stop_pids 15 "${recorder[@]}"
  wait 2>/dev/null
}

csmc_stop_pids() {  # seconds pid...: SIGINT to each pid, SIGKILL to those still alive after seconds
  local p deadline=$((SECONDS + $1))
  shift
  for p in "$@"; do kill -INT "$p" 2>/dev/null; done
  for p in "$@"; do
    while kill -0 "$p" 2>/dev/null && [ $SECONDS -lt $deadline ]; do sleep 0.05; done
    kill -KILL "$p" 2>/dev/null
  done
}

csmc_start_recorder() {  # wait_for_topics: the recorder subscribes before anything moves
  bag="${bag:-$run_dir/bag}"
  if [ -e "$bag" ]; then echo "error: bag folder $bag exists already" >&2; exit 2; fi
  start_prio="${rt_prio_recorder:-}" csmc_start recorder constrained_smc_ros.ros.recorder_node "${ros_args[@]}" -p "bag_path:=$bag" \
    -p "wait_for_topics:=$1"
  # the recorder subscribes before anything moves, so the bag holds the whole run
  csmc_wait_started recorder "recording .* topics into" "the recorder"
}

csmc_recorder_gate() {
  mgr_args=()
  if [ "$record" = 1 ]; then
    # the bag holds the run from its first sample: the recorder has matched the simulator's and
    # the controller's publishers, and the manager starts the motion once the recorder and the
    # controller both subscribe to its set-point and bounds
    local match_deadline=$((SECONDS + 20))
    until grep -q "publishers matched on" "$run_dir/recorder.log" 2>/dev/null; do
      if [ $SECONDS -ge $match_deadline ] || [ "$interrupted" = 1 ]; then
        echo "warning: the recorder has not seen every publisher yet; starting anyway" >&2
        break
      fi
      sleep 0.05
    done
    mgr_args+=(-p "min_subscribers:=2")
  fi
}

csmc_wait_manager() {  # the manager is the last process started
  local manager_pid="${pids[-1]}" i
  # Wait for the manager to finish, a node to die, Ctrl-C, or the timeout.
  local deadline=$((SECONDS + timeout_s))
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
  csmc_stop_all
  trap - INT TERM
}

csmc_report() {  # figure code args...
  local figure="$1" code="$2" ok
  shift 2
  echo "---------------------------------------------------------------------------"
  echo "stopped: $reason"
  [ "$record" = 1 ] && echo "bag: $bag  (open the .mcap in Foxglove or PlotJuggler; figure: $py -m constrained_smc_ros.plot_run $bag --out $figure)"
  if [ -f "$summary" ]; then
    "$py" -c "$code" "$summary" "$@"
    ok=$?
    "$py" -c "$csmc_simulator_report" "$summary"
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
}

# The summary's simulator line: its newest sim_status (in the manager's summary).
read -r -d '' csmc_simulator_report <<'EOF'
import json, sys
s = json.load(open(sys.argv[1])).get("simulator")
if not s:
    print("  simulator: no sim_status received")
    sys.exit(0)
rtf = s["real_time_factor"]
print(f"  simulator: sync {s['sync']}, real-time factor " + ("n/a" if rtf is None else f"{rtf:.4f}")
      + f", paused {s['paused_s']:.3f} s (for commands {s['paused_for_commands_s']:.3f} s, scheduling gaps "
      f"{s['paused_in_gaps_s']:.3f} s) in {s['wall_s']:.3f} s since its {s['since']}; command expiries "
      f"{s['command_expiries']} (braked {s['braked_on_expiry_s']:.3f} s; {s['stale_commands']} stale commands)")
EOF
