"""Servo simulation: a plant per axis (:mod:`.plant`), a controller for all axes (:mod:`.controllers`),
and the loop that runs them together (:mod:`.loop`)."""

from __future__ import annotations

from .controllers import REGISTRY
from .loop import ServoResult, frenet_frames, reference_rows, sampled_frames, simulate

__all__ = ["REGISTRY", "ServoResult", "frenet_frames", "reference_rows", "sampled_frames", "simulate"]
