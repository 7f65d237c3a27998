# Parameters of the paper's scenario (Section IV) for all three nodes.
# The "/**/node_name" keys match the node in any namespace, so this file works unchanged under
# --ros-args -r __ns:=/robot1.  Units: rad, rad/s, rad/s^2, N m, N, m, s, Hz.

/**/constrained_smc_controller:
  ros__parameters:
    joints: [joint1, joint2]
    rate_hz: 1000.0
    executor: events
    autostart: true
    # state: a control step on every joint state (the simulator's 1 kHz), so each torque is built
    # from the newest sample and applied within the same period; the timer at rate_hz then only
    # watches for a lost state stream.  timer: a step every 1/rate_hz on the newest state.
    trigger: state
    # Algorithm 1, Section IV values
    mu_r: 3.0
    mu_c: 2.0
    psi_max: 1.0
    gamma_min: 0.2
    gamma_max: 2.0
    eta_dot_max: 6.0
    eta_min: 0.1
    mu_a: 0.01
    a0: 0.0                     # 0 = eta_dot_max / eta_min + mu_a = 60.01 1/s (eq. 15)
    # boundary layers (docs/studies/eps_sweep.md)
    eps_r: 0.05
    eps_b: 0.1
    eps_c: 0.005
    eps_q: 0.1
    bound_margin: 0.06981317007977318   # 4 deg/s, eq. (66)
    max_velocity: [3.141592653589793, 3.141592653589793]
    fallback_velocity_bound: 0.2
    # until each of these has sent its first bound it counts as fallback_velocity_bound (so does
    # any bound topic with a publisher): the manager's funnel may come after the set-point
    required_bound_sources: [velocity_bounds]
    velocity_bounds_timeout: 0.1
    velocity_bounds_override_timeout: 0.0
    state_timeout: 0.05
    # The simulator here runs in lock-step (sync: lockstep): its world waits for each command, so
    # there is no delay to compensate, and its stamps are simulated time.  A real robot, or
    # `--sync realtime` in the launch scripts: true (the node's default), with actuation_delay.
    delay_compensation: false
    effort_limits: [0.0, 0.0]   # 0 = no saturation
    state_publish_divider: 10
    model:                      # nominal model, Table II
      b1: 131.5
      b2: 6.0
      b3: 13.0
      b4: 3.0
      b5: 112.0
      c1: 3.0
      g1: 309.0
      g2: 98.1
      d1: 0.6
      d2: 0.4

/**/two_link_sim:
  ros__parameters:
    joints: [joint1, joint2]
    executor: events
    initial_positions: [0.4627067204584885, -0.8956647938578648]   # WP-A
    plant_step: 0.0001
    publish_rate_hz: 1000.0
    command_timeout: 0.5        # watchdog (wall clock): brake after 0.5 s without a command
    max_command_hold: 0.0       # 0 = 1 period: a late controller pauses the simulated world
    max_catch_up: 0.003         # longer scheduling gaps of the simulator pause the simulated world
    brake_deceleration: 20.0
    payload_sign: 1.0
    friction:
      f_v: 0.2
      f_s: 0.4
    model:                      # true model, Table II
      b1: 131.5
      b2: 6.0
      b3: 13.0
      b4: 3.0
      b5: 112.0
      c1: 3.0
      g1: 309.0
      g2: 98.1
      d1: 0.6
      d2: 0.4

/**/waypoint_manager:
  ros__parameters:
    joints: [joint1, joint2]
    executor: events
    waypoint_names: [A, B, C]
    waypoints_x: [0.9, -0.7, 0.1]
    waypoints_y: [0.1, 0.5, 0.4]
    switch_distance: 0.005
    funnel_a_c: 26.26
    funnel_b_c: 10.0
    payload_at: B
    payload_force: 784.8        # 80 kg x 9.81 m/s^2
    keep_running: false
    wait_for_brake_release: true
    status_period: 1.0
    model:
      d1: 0.6
      d2: 0.4
