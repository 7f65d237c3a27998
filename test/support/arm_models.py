"""The example-robot-data arms the tests use, and Pinocchio views of them."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from constrained_smc_ros.models.presets import PRESET_JOINTS, preset_urdf

PANDA = preset_urdf("panda")
UR5 = preset_urdf("ur5")
PANDA_ARM = PRESET_JOINTS["panda"]
UR5_ARM = PRESET_JOINTS["ur5"]
PANDA_Q0 = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]


def pin_model(urdf: str):
    model = pin.buildModelFromXML(urdf)
    return model, model.createData()


def pin_q(model, names, values) -> np.ndarray:
    """A Pinocchio configuration from joint values by name (every joint here has nq = 1)."""
    q = pin.neutral(model)
    for name, v in zip(names, values):
        q[model.joints[model.getJointId(name)].idx_q] = v
    return q


def pin_v_index(model, names):
    return [model.joints[model.getJointId(n)].idx_v for n in names]
