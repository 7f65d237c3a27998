"""The mesh files a URDF names (``package://PKG/path`` and ``file://`` URIs) and where they are.

A ``package://PKG/rest`` URI resolves to ``ROOT/PKG/rest`` for the first ``ROOT`` of the search
roots that holds it: the given roots, then ``share`` of each prefix in ``AMENT_PREFIX_PATH`` (a
ROS install) and of the Python environment's ``cmeel.prefix`` (example-robot-data's meshes).
Only URIs the URDF names are served (:class:`UrdfAssets`), so a client cannot read other files.
No ROS in this module.
"""

from __future__ import annotations

import os
import re
import site
import sysconfig
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Iterable, List, Optional, Set

_MESH_FILENAME = re.compile(r"^(package|file)://")


def mesh_uris(urdf_xml: str) -> Set[str]:
    """The ``package://`` and ``file://`` URIs of the ``<mesh filename=...>`` elements of a URDF."""
    try:
        root = ET.fromstring(urdf_xml)
    except ET.ParseError:
        return set()
    return {m.get("filename", "") for m in root.iter("mesh") if _MESH_FILENAME.match(m.get("filename", ""))}


def default_roots() -> List[Path]:
    """``share`` of each ``AMENT_PREFIX_PATH`` prefix and of the environment's ``cmeel.prefix``."""
    roots = [Path(p) / "share" for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    libs = [sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]] + list(site.getsitepackages())
    roots += [Path(lib) / "cmeel.prefix" / "share" for lib in dict.fromkeys(libs)]
    return [r for r in roots if r.is_dir()]


def resolve(uri: str, roots: Iterable[Path]) -> Optional[Path]:
    """The file of a ``package://`` or ``file://`` URI (None if not found)."""
    if uri.startswith("file://"):
        path = Path(uri[len("file://"):])
        return path if path.is_file() else None
    if not uri.startswith("package://"):
        return None
    rest = uri[len("package://"):]
    if ".." in Path(rest).parts:
        return None
    for root in roots:
        path = Path(root) / rest
        if path.is_file():
            return path
    return None


class UrdfAssets:
    """The asset handler of one URDF: the bytes of a mesh it names, None for any other URI."""

    def __init__(self, roots: Iterable[Path] = ()) -> None:
        self.roots = [Path(r) for r in roots] + default_roots()
        self.uris: Set[str] = set()
        self.served = 0

    def set_urdf(self, urdf_xml: str) -> None:
        self.uris = mesh_uris(urdf_xml)

    def __call__(self, uri: str) -> Optional[bytes]:
        if uri not in self.uris:
            return None
        path = resolve(uri, self.roots)
        if path is None:
            return None
        self.served += 1
        return path.read_bytes()
