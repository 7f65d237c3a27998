# Joint-space waypoints of a Universal Robots UR5 (example-robot-data's ur5_robot.urdf) for the manager:
#   python -m constrained_smc_ros.manager_node --ros-args -p waypoints_file:=config/ur5_waypoints.yaml
# All six joints are controlled, in this order.
#
# The motion: from the usual "home" pose (start: shoulder lift, wrist 1 and wrist 2 at -pi/2, elbow at +pi/2)
# the arm turns about its base by +0.7 rad, lifts the upper arm and opens the elbow to B, the wrists
# turning too; it picks up 3.0 kg at the tool flange there (link tool0, fixed to wrist_3_link) and
# carries it to C, turned the other way (-0.3 rad) with the elbow folded further (1.8 rad).
# Every joint moves by 0.47 to 0.7 rad towards B and by 0.5 to 1.0 rad from B
# to C, so each joint's funnel (eq. 61) limits its own velocity.  The URDF's <limit lower upper> are
# [-6.2832, 6.2832] rad except the elbow's [-3.1416, 3.1416]: every position keeps more than 1.3 rad
# from them.
# Units: rad; funnel a in deg/s per rad^2 and b in deg/s (the paper's eq. 61 values); kg.
joints: [shoulder_pan_joint, shoulder_lift_joint, elbow_joint, wrist_1_joint, wrist_2_joint, wrist_3_joint]
start: [0.0, -1.571, 1.571, -1.571, -1.571, 0.0]
tolerance_rad: 0.01
funnel: {a: 26.26, b: 10.0}
waypoints:
  - name: B
    #          pan  lift  elbow  w1    w2    w3
    positions: [0.7, -1.1, 1.0, -1.0, -1.0, 0.5]
    payload: {link: tool0, mass_kg: 3.0}
  - name: C
    positions: [-0.3, -1.6, 1.8, -1.8, -1.5, -0.4]
