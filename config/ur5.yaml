# Preset: a Universal Robots UR5 (example-robot-data's ur5_robot.urdf), its 6 joints controlled.
# Used by
#   launch/arm_scenario.sh --robot ur5      and      python -m sim_node.offline_arm --robot ur5
# with config/ur5_waypoints.yaml.  Units: rad, rad/s, rad/s^2, N m, kg m^2, s, Hz.
# What a user adapts for another arm: docs/your_robot.md.

/**/constrained_smc_controller:
  ros__parameters:
    model: urdf                 # robot_description: the launch script passes the URDF
    joints: [shoulder_pan_joint, shoulder_lift_joint, elbow_joint, wrist_1_joint, wrist_2_joint, wrist_3_joint]
    rate_hz: 1000.0
    trigger: state
    # The drives' rotor inertia reflected through the gears, which a URDF cannot express; 0.1 kg m^2
    # per joint is what MuJoCo Menagerie's UR5e model uses.  Without it the wrist's 0.017 kg m^2
    # makes any unknown friction tens of rad/s^2 (docs/studies/guarantee_limits.md).
    armature: [0.1]
    compensate_urdf_friction: true
    payload_link: tool0         # the manager announces the payload picked up at B: compensated
    # Gains from what is stated about the robot (docs/theory.md, "Robustness a user can state")
    uncertainty:
      derive: true
      mass_error: 0.1           # links' masses and inertias within 10 %
      joint_friction_nm: [0.1]  # unknown Coulomb friction per joint
      joint_damping_nm_s: [0.1] # unknown viscous friction per joint
      payload_kg: 0.0           # nothing unannounced
      samples: 256
    robustness_check: refuse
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
    max_velocity: [1.0]         # an always-on ceiling above the funnels' peak (0.63 rad/s here)
    effort_limits: urdf         # saturate at the URDF's <limit effort> (150 / 28 N m)
    required_bound_sources: [velocity_bounds]
    state_timeout: 0.05
    # The simulator here runs in lock-step (sync: lockstep): its world waits for each command, so
    # there is no delay to compensate, and its stamps are simulated time.  A real robot, or
    # `--sync realtime` in the launch scripts: true (the node's default), with actuation_delay.
    delay_compensation: false

/**/mujoco_sim:
  ros__parameters:
    command_joints: [shoulder_pan_joint, shoulder_lift_joint, elbow_joint, wrist_1_joint, wrist_2_joint, wrist_3_joint]
    initial_positions: [0.0, -1.571, 1.571, -1.571, -1.571, 0.0]   # the waypoint file's start
    armature: [0.1]             # physical: the controller's model has it too
    timestep: 0.001
    integrator: implicitfast   # MuJoCo's implicit-in-velocity integrator: 4x faster than rk4 here, same results (docs/your_robot.md)
    publish_rate_hz: 1000.0
    payload_link: tool0
    # the true robot differs from the URDF (the controller does not know this)
    mismatch:
      mass_scale: 1.1
      friction_loss: [0.1]
      damping: [0.1]
      armature: [0.0]

/**/waypoint_manager:
  ros__parameters:
    status_period: 1.0
