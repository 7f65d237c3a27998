"""The compiled hot loop (``_algorithm1.c``), or ``None`` where it was not built.

``_algorithm1`` runs Algorithm 1 for all channels of a controller step in C, with the same
double operations in the same order as the Python reference (:func:`smc.law_step` and the loop
of :meth:`controller.ConstrainedController.step`), so both give the same torques bit for bit.
It is built by ``tools/ensure_venv.sh`` (in the checkout) or by ``setup.py`` (``colcon build``,
``pip install``); without a C compiler the package runs the Python reference (the same torques,
more CPU per step).  ``CSMC_PURE_PYTHON=1`` in the environment selects the Python reference.
"""

from __future__ import annotations

import os
from types import ModuleType
from typing import Optional


def load() -> Optional[ModuleType]:
    """The compiled module, or ``None`` if it is missing or ``CSMC_PURE_PYTHON`` is set."""
    if os.environ.get("CSMC_PURE_PYTHON", "") not in ("", "0"):
        return None
    try:
        from constrained_smc_ros.core import _algorithm1
    except ImportError:
        return None
    return _algorithm1


ALGORITHM1: Optional[ModuleType] = load()
