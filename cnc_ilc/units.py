"""Axis units, in one place: which axes are rotary, and how their values are shown.

Inside, linear axes are in mm and rotary axes (A, B, C) in rad; G-code, traces,
reports and configs show rotary values in degrees.
"""

from __future__ import annotations

import math

import numpy as np

ROTARY_AXES = ("A", "B", "C")
DEG = math.pi / 180.0


def is_rotary(axis: str) -> bool:
    """Whether the axis letter names a rotary axis."""
    return axis in ROTARY_AXES


def display_unit(axis: str) -> tuple[str, float]:
    """The axis's shown unit and the factor from the internal unit to it: ("deg", 180/π) or ("mm", 1)."""
    return ("deg", 1.0 / DEG) if is_rotary(axis) else ("mm", 1.0)


def display_scale(axes) -> np.ndarray:
    """Factors (n,) from internal units to shown units for axis letters ``axes``."""
    return np.array([display_unit(a)[1] for a in axes])
