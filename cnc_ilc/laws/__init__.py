"""Learning laws: one small interface (:class:`~.base.LearningLaw`: state, update, program text),
one module per law, and one registry that the CLI, the config and ``compensate`` list them from."""

from __future__ import annotations

from .base import LearnContext, LearningLaw
from .model import MODEL_SILC
from .silc import SILC
from .tracking import TRACKING, TRACKING_G94

REGISTRY: dict[str, LearningLaw] = {law.name: law for law in (SILC, TRACKING, TRACKING_G94, MODEL_SILC)}


def model_laws() -> list[str]:
    """The laws that simulate a model of the machine (and so take a learning model)."""
    return [n for n, law in REGISTRY.items() if law.uses_model]


def check_model(method: str, model) -> None:
    """Refuse a learning model (``--model-config`` / ``--model-set``) for a law that uses none:
    it would be ignored without a word."""
    from ..errors import ConfigError

    if model is not None and not REGISTRY[method].uses_model:
        raise ConfigError(f"--model-config / --model-set: method {method} uses no model of the machine; "
                          f"only {', '.join(model_laws())} does")


__all__ = ["REGISTRY", "LearnContext", "LearningLaw", "check_model", "model_laws"]
