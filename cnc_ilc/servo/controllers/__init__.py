"""The contour controllers, one module each, listed from one registry.

``controller.type`` in the YAML (or ``--controller``) picks one of
:data:`REGISTRY`; the CLI and the config list the choices from here.
"""

from __future__ import annotations

from .base import ControllerType
from .cascade import CASCADE
from .dsmcc import DSMCC
from .pid import PID
from .task_frame import TASK_FRAME

#: every controller, by its ``controller.type`` name
REGISTRY: dict[str, ControllerType] = {c.name: c for c in (CASCADE, PID, DSMCC, TASK_FRAME)}

__all__ = ["REGISTRY", "ControllerType"]
