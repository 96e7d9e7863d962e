"""The ``controller`` section: the servo controller's type and its settings, each sub-section
validated by its controller (:data:`cnc_ilc.servo.controllers.REGISTRY`)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class ControllerCfg:
    """The servo controller: ``type`` (a name of :data:`cnc_ilc.servo.controllers.REGISTRY`) and the
    validated settings of that type's sub-section (frozen; None for ``cascade``)."""

    type: str
    settings: Any = None
