"""Tests of the joint lookup by name (constrained_smc_ros.core.joint_names)."""

from __future__ import annotations

import pytest

from constrained_smc_ros.core.joint_names import joint_indices


def test_joint_indices_selects_by_name_with_extra_joints() -> None:
    assert joint_indices(["f1", "j2", "j1", "f2"], ["j1", "j2"]) == (2, 1)
    with pytest.raises(ValueError, match=r"\['j3'\] are missing"):
        joint_indices(["j1", "j2"], ["j1", "j3"])
    with pytest.raises(ValueError, match="'j1' is named 2 times"):
        joint_indices(["j1", "j2", "j1"], ["j1", "j2"])
    assert joint_indices(["j1", "j1", "j2"], ["j2"]) == (2,)  # a repeated joint that is not controlled
