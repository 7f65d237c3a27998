"""Where the presets' URDFs are: example-robot-data (PyPI) installs real arms' URDFs under
``<site-packages>/cmeel.prefix/share/example-robot-data/robots/``.  No ROS; reads files only."""

from __future__ import annotations

import site
import sysconfig
from pathlib import Path
from typing import Dict, List

#: preset name -> URDF path inside the example-robot-data robots folder
PRESET_URDFS: Dict[str, str] = {
    "panda": "panda_description/urdf/panda.urdf",
    "ur5": "ur_description/urdf/ur5_robot.urdf",
}
#: the controlled joints of each preset, command order
PRESET_JOINTS: Dict[str, List[str]] = {
    "panda": [f"panda_joint{i}" for i in range(1, 8)],
    "ur5": ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint", "wrist_2_joint",
            "wrist_3_joint"],
}


def robots_dir() -> Path:
    """The example-robot-data robots folder; ``FileNotFoundError`` says how to install it."""
    roots = [sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]] + list(site.getsitepackages())
    for root in roots:
        path = Path(root) / "cmeel.prefix" / "share" / "example-robot-data" / "robots"
        if path.is_dir():
            return path
    raise FileNotFoundError("example-robot-data is not installed: pip install -r requirements-arm.txt")


def preset_urdf_path(name: str) -> Path:
    """The URDF file of a preset (``panda``, ``ur5``)."""
    if name not in PRESET_URDFS:
        raise ValueError(f"unknown robot preset {name!r}; presets: {sorted(PRESET_URDFS)}")
    return robots_dir() / PRESET_URDFS[name]


def preset_urdf(name: str) -> str:
    """The URDF text of a preset."""
    return preset_urdf_path(name).read_text()
