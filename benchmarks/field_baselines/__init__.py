"""What the field uses instead of this controller, driving the same plants (issue 21).

* :mod:`.tracking`: the nominal tracking torque all baselines share (PD in computed torque);
* :mod:`.ruckig_ct`: Ruckig's online trajectory under the bounds in force, tracked by computed torque;
* :mod:`.cbf_qp`: the nominal torque filtered by a control-barrier-function QP (proxsuite);
* :mod:`.limiters`: the effort rules of ros2_control's ``JointSaturationLimiter`` and ``JointSoftLimiter``;
* :mod:`.toppra_limit`: TOPP-RA's time-optimal timing of the joint-space path, the time limit;
* :mod:`.cases`: the robots and cases (bound cut, asymmetric bounds, payload, delay);
* :mod:`.loop`: the closed loop and the metrics of every method; :mod:`.methods`: the registry.

Units: rad, rad/s, rad/s^2, N m, s.
"""
