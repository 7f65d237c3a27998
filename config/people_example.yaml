# A person for the Panda preset (launch or offline: --people config/people_example.yaml; docs/separation.md).
# Positions in the robot's base frame (m), times from the start of the motion (s). The visitor walks
# toward the arm's path at 1.6 m/s (the speed ISO 13855 assumes), stands outside the protective
# distance of the stopped arm, then leaves.
tracker: {rate_hz: 30, latency_s: 0.05}
people:
  - name: visitor
    radius_m: 0.25
    height_m: 1.8
    path:
      - {t: 0.0, x: 2.6, y: -0.2}
      - {t: 1.0, x: 0.93, y: -0.2}
      - {t: 4.0, x: 0.93, y: -0.2}
      - {t: 5.0, x: 2.6, y: -1.0}
