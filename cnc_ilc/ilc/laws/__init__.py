"""Learning laws: one small interface (:class:`~.base.LearningLaw`: state, update, program text),
one module per law, and one registry that the CLI, the config and ``compensate`` list them from.

The registry is keyed by :data:`CATALOGUE`, every law's name and where it is defined. The config
validates ``ilc.method`` against those names without importing the laws (they import the
config); a law's module is imported when the law is first looked up. To add a law: a module here
that defines a :class:`~.base.LearningLaw`, and its line in :data:`CATALOGUE`.
"""

from __future__ import annotations

import importlib
from collections.abc import Iterator, Mapping

from .base import LearnContext, LearningLaw

#: name -> (module of this package, attribute): the laws, in the order ``--help`` lists them
CATALOGUE: dict[str, tuple[str, str]] = {
    "silc": ("silc", "SILC"),
    "tracking": ("tracking", "TRACKING"),
    "tracking-g94": ("tracking", "TRACKING_G94"),
    "model-silc": ("model", "MODEL_SILC"),
}


class _Registry(Mapping):
    """name -> :class:`LearningLaw`, each imported from its module when first looked up."""

    def __getitem__(self, name: str) -> LearningLaw:
        module, attr = CATALOGUE[name]
        law = getattr(importlib.import_module(f"{__name__}.{module}"), attr)
        if law.name != name:
            raise RuntimeError(f"laws.CATALOGUE: {name!r} names the law {law.name!r}")
        return law

    def __iter__(self) -> Iterator[str]:
        return iter(CATALOGUE)

    def __len__(self) -> int:
        return len(CATALOGUE)


REGISTRY: Mapping[str, LearningLaw] = _Registry()


def model_laws() -> list[str]:
    """The laws that simulate a model of the machine (and so take a learning model)."""
    return [n for n, law in REGISTRY.items() if law.uses_model]


def check_model(method: str, model) -> None:
    """Refuse a learning model (``--model-config`` / ``--model-set``) for a law that uses none:
    it would be ignored without a word."""
    from ...errors import ConfigError

    if model is not None and not REGISTRY[method].uses_model:
        raise ConfigError(f"--model-config / --model-set: method {method} uses no model of the machine; "
                          f"only {', '.join(model_laws())} does")


def learned_state(method: str, original, current) -> list:
    """What program K carries, per contour, as the law ``method`` learns from it: sILC, for every
    original desired point, the nearest point of program K's reference path (and its tool axis) —
    the path the controller was given, with any tangential re-timing removed; tracking ILC,
    program K's joint reference at the original sample times (its G93 blocks keep that time base).
    ``original``, ``current``: the two programs' :class:`~cnc_ilc.reference.feed.Reference`."""
    return [learned_state_contour(method, o, c)
            for o, c in zip(original.contours, current.contours, strict=True)]


def learned_state_contour(method: str, o, c):
    """:func:`learned_state` of one contour (original ``o``, program K's ``c``), by the law ``method``."""
    return REGISTRY[method].state(o, c)


def update_contour(method: str, state, run_c, cfg, alpha: float, ctx=None):
    """One learning step for one contour, by the law ``method`` (``ctx``: a
    :class:`LearnContext`, for a model-based law)."""
    return REGISTRY[method].update(state, run_c, cfg, alpha, ctx)


def update(method: str, states, run, cfg, alpha: float, ctxs=None) -> list:
    """Apply one learning step to every contour of ``run`` (``ctxs``: one LearnContext per contour)."""
    ctxs = ctxs if ctxs is not None else [None] * len(states)
    return [update_contour(method, st, rc, cfg, alpha, cx)
            for st, rc, cx in zip(states, run.contours, ctxs, strict=True)]


def contour_text(method: str, program, c, st, cfg, machine, what: str):
    """Replacement blocks (:class:`~cnc_ilc.gcode.ContourText`) for one contour of the original
    program, by the law ``method``."""
    return REGISTRY[method].text(program, c, st, cfg, machine, what)


def contour_texts(method: str, program, original, states, cfg, machine, what: str) -> dict:
    """Replacement blocks for every contour of the original program: contour index -> ContourText."""
    return {c.index: contour_text(method, program, c, st, cfg, machine, what)
            for c, st in zip(original.contours, states, strict=True)}


__all__ = ["CATALOGUE", "REGISTRY", "LearnContext", "LearningLaw", "check_model", "contour_text",
           "contour_texts", "learned_state", "learned_state_contour", "model_laws", "update",
           "update_contour"]
