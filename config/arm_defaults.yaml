# Generic defaults for an arm this package was never tuned on: the parameter file of
#   launch/arm_scenario.sh --urdf FILE --waypoints FILE          (no --params)
#   python -m sim_node.offline_arm --urdf FILE --waypoints FILE  (no --params)
# It is config/panda.yaml without anything robot-specific: the joints (the controller's `joints`,
# the simulator's `command_joints` and `initial_positions`) and the payload link come from the
# waypoint file (`joints`, `start`, the payload's `link`); arm_scenario.sh passes them to the nodes.
# Units: rad, rad/s, rad/s^2, N m, kg m^2, s, Hz.
#
# What you adapt for your robot, and why:
# - armature (both sections): PUT YOUR DRIVES' VALUE HERE (rotor inertia times gear ratio squared,
#   per joint, from the drive's data sheet).  A URDF cannot state it; 0.1 kg m^2 is what a geared arm
#   joint typically has (MuJoCo Menagerie's Panda and UR5e use it).  It is physical: the controller's
#   model and the simulated robot have it both.  Without it a wrist's few 1e-3 kg m^2 turn any unknown
#   friction into tens of rad/s^2, and the start-up robustness check refuses the gains
#   (docs/studies/guarantee_limits.md).
# - uncertainty.*: what you know about your robot's errors, in your units (docs/theory.md, "Robustness
#   a user can state"); the gains are derived from them and checked at start-up (robustness_check).
# - mismatch.* (simulator only): how the simulated robot differs from the URDF; the controller does
#   not know it.  arm_scenario.sh --mass-scale, --joint-friction-nm, --joint-damping override it.
# - max_velocity: an always-on ceiling; the URDF's <limit velocity> wins where it is lower.  1 rad/s is
#   above the funnels' peak for waypoints up to ~1.3 rad apart (eq. 61 with a = 26.26, b = 10).

/**/constrained_smc_controller:
  ros__parameters:
    model: urdf                 # robot_description: the launch script publishes the URDF
    # joints: from the waypoint file (arm_scenario.sh passes them)
    rate_hz: 1000.0
    trigger: state
    armature: [0.1]             # kg m^2 per joint: put your drives' reflected rotor inertia here
    compensate_urdf_friction: true   # the URDF's <dynamics damping friction> is known: compensated
    # payload_link: from the waypoint file's payload (the manager announces it: compensated)
    uncertainty:
      derive: true
      mass_error: 0.1           # links' masses and inertias within 10 %
      joint_friction_nm: [0.1]  # unknown Coulomb friction per joint
      joint_damping_nm_s: [0.1] # unknown viscous friction per joint
      payload_kg: 0.0           # nothing unannounced
      samples: 256
    robustness_check: refuse    # gains that do not fit k T < margin or the effort limits: no start
    mu_r: 3.0
    mu_c: 2.0
    eta_dot_max: 6.0
    eta_min: 0.1
    mu_a: 0.01
    eps_r: 0.05
    eps_b: 0.1
    eps_c: 0.005
    eps_q: 0.1
    bound_margin: 0.06981317007977318   # 4 deg/s, eq. (66), as in the paper
    max_velocity: [1.0]         # rad/s, an always-on ceiling (the URDF's limit wins where lower)
    effort_limits: urdf         # saturate at the URDF's <limit effort>
    required_bound_sources: [velocity_bounds]
    state_timeout: 0.05
    # The simulator here runs in lock-step (sync: lockstep): its world waits for each command, so
    # there is no delay to compensate, and its stamps are simulated time.  A real robot, or
    # `--sync realtime` in the launch scripts: true (the node's default), with actuation_delay.
    delay_compensation: false

/**/mujoco_sim:
  ros__parameters:
    # command_joints, initial_positions, payload_link: from the waypoint file (arm_scenario.sh)
    armature: [0.1]             # kg m^2, physical: the same value as the controller's
    timestep: 0.001
    integrator: implicitfast
    publish_rate_hz: 1000.0
    # the simulated robot differs from the URDF (the controller does not know this)
    mismatch:
      mass_scale: 1.1
      friction_loss: [0.1]
      damping: [0.1]
      armature: [0.0]

/**/waypoint_manager:
  ros__parameters:
    status_period: 1.0
