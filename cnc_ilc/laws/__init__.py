"""Learning laws: one small interface (:class:`~.base.LearningLaw`: state, update, program text),
one module per law, and one registry that the CLI, the config and ``compensate`` list them from."""

from __future__ import annotations

from .base import LearnContext, LearningLaw
from .model import MODEL_SILC
from .silc import SILC
from .tracking import TRACKING, TRACKING_G94

REGISTRY: dict[str, LearningLaw] = {law.name: law for law in (SILC, TRACKING, TRACKING_G94, MODEL_SILC)}

__all__ = ["REGISTRY", "LearnContext", "LearningLaw"]
