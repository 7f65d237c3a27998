"""Joint position ranges read from a URDF's XML (no Pinocchio): ``<limit lower upper>`` and the
``<safety_controller soft_lower_limit soft_upper_limit>`` inside them.

The range a controller keeps a joint in is the soft range where the URDF gives one, else the
hard one; a continuous joint, or a revolute or prismatic joint without a finite ``lower < upper``,
has none (``-inf``, ``inf``).  Units: rad (revolute), m (prismatic).
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from typing import Dict, List, Sequence, Tuple

INF = math.inf


def _joints(urdf_xml: str) -> Dict[str, ET.Element]:
    try:
        root = ET.fromstring(urdf_xml)
    except ET.ParseError as exc:
        raise ValueError(f"the URDF does not parse: {exc}") from None
    return {j.get("name"): j for j in root.findall("joint")}  # not the <transmission>s joints


def _pair(element, low: str, high: str, what: str, name: str) -> Tuple[float, float]:
    if element is None:
        return -INF, INF
    try:
        lo, hi = float(element.get(low, "-inf")), float(element.get(high, "inf"))
    except ValueError:
        raise ValueError(f"joint {name!r}: <{what}> {low}/{high} must be numbers") from None
    # a degenerate pair (both 0: the attributes' defaults, or a continuous joint) says nothing
    return (lo, hi) if math.isfinite(lo) and math.isfinite(hi) and lo < hi else (-INF, INF)


def soft_limits(urdf_xml: str, joints: Sequence[str]) -> Dict[str, Tuple[float, float]]:
    """``<safety_controller soft_lower_limit soft_upper_limit>`` of each of ``joints``;
    ``(-inf, inf)`` where a joint has none.  ``ValueError`` for a value that is not a number."""
    found = _joints(urdf_xml)
    return {n: _pair(found[n].find("safety_controller") if n in found else None, "soft_lower_limit",
                     "soft_upper_limit", "safety_controller", n) for n in joints}


def position_range(urdf_xml: str, joints: Sequence[str]) -> Tuple[List[float], List[float]]:
    """``(lower, upper)`` per joint: the hard ``<limit>`` range narrowed to the soft one, or
    ``-inf``/``inf`` where the joint has no finite range (continuous, or no limits given)."""
    found = _joints(urdf_xml)
    soft = soft_limits(urdf_xml, joints)
    lower, upper = [], []
    for n in joints:
        j = found.get(n)
        if j is None:
            raise ValueError(f"joint {n!r} is not in the URDF")
        lo, hi = (-INF, INF) if j.get("type") == "continuous" else _pair(j.find("limit"), "lower", "upper", "limit", n)
        if math.isfinite(lo):
            lo, hi = max(lo, soft[n][0]), min(hi, soft[n][1])
        lower.append(lo)
        upper.append(hi)
    return lower, upper
