# Joint-space waypoints of a Franka Emika Panda (example-robot-data's panda.urdf) for the manager:
#   python -m constrained_smc_ros.manager_node --ros-args -p waypoints_file:=config/panda_waypoints.yaml
# The seven arm joints are controlled, in this order; the two finger joints are not (the robot's
# joint_states may carry them: the manager and the controller select their joints by name).
#
# The motion: from the usual "ready" pose (start) the arm turns about its base by +0.6 rad and
# opens shoulder (joint2) and elbow (joint4) to B, the wrist turning too; it picks up 2.0 kg at the
# flange (panda_link8) there and carries it to C, turned the other way (-0.3 rad) with the elbow
# bent again.  Every joint moves by
# 0.4 to 0.6 rad towards B and by 0.3 to 0.9 rad from B to C, so each joint's funnel (eq. 61) limits
# its own velocity.  Every position keeps more than 0.5 rad from the URDF's <limit lower upper>:
#   joint1, 3, 5, 7: [-2.8973, 2.8973]; joint2: [-1.7628, 1.7628]; joint4: [-3.0718, -0.0698];
#   joint6: [-0.0175, 3.7525] (rad).
# Units: rad; funnel a in deg/s per rad^2 and b in deg/s (the paper's eq. 61 values); kg.
joints: [panda_joint1, panda_joint2, panda_joint3, panda_joint4, panda_joint5, panda_joint6, panda_joint7]
start: [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]
tolerance_rad: 0.01
funnel: {a: 26.26, b: 10.0}
waypoints:
  - name: B
    #          j1    j2    j3    j4    j5   j6   j7
    positions: [0.6, -0.3, 0.4, -1.8, 0.5, 2.1, 0.2]
    payload: {link: panda_link8, mass_kg: 2.0}
  - name: C
    positions: [-0.3, -0.6, -0.3, -2.3, -0.4, 1.7, 1.1]
