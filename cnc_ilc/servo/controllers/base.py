"""The controller interface: one compiled step function per controller, and its Python side.

Every servo period the loop (:mod:`cnc_ilc.servo.loop`) reads every axis's
encoder, calls the controller's ``step`` once for all axes, and hands the
commands to the plant's drives. ``step`` has one fixed signature (python-control's
``updfcn`` habit), :data:`STEP_SIG`::

    step(k, Ts, ref, geo, enc, par, st, cmd) -> None

k : int
    Servo period index (0 at the contour start).
Ts : float, s
    Servo period.
ref : ndarray (K, n, 3), mm and rad
    The whole reference of the contour: per period and axis, position,
    velocity (mm/s) and acceleration (mm/s²). Rows past the end hold the last
    position at rest. The controller may look ahead (a CNC interpolator knows
    the path in advance).
geo : ndarray (K, 9)
    The path's unit tangent, normal and binormal per period, in workpiece
    frame (the frame the controller chose in :attr:`ControllerType.geometry`).
enc : ndarray (n,), mm and rad
    Encoder readings this period.
par : ndarray (P,)
    The controller's parameters (:attr:`ControllerType.params`).
st : ndarray (S,)
    The controller's state, updated in place.
cmd : ndarray (n,)
    Output: the drive command per axis: a velocity (mm/s or rad/s) for the
    velocity drive, a force in the axis's force unit for the current drive.

The loop is compiled once against the function *type*, so adding a
controller compiles (and caches) only its own step.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import types

STEP_SIG = types.void(types.int64, types.float64, types.float64[:, :, ::1], types.float64[:, ::1],
                      types.float64[::1], types.float64[::1], types.float64[::1], types.float64[::1])
STEP_TYPE = types.FunctionType(STEP_SIG)


def no_geometry(settings: Any, geo: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
    """Default frame choice: the path's own tangent, normal and binormal, no frame cost."""
    return geo, None


@dataclass(frozen=True)
class ControllerType:
    """One entry of the controller registry.

    Attributes
    ----------
    name : str
        The ``controller.type`` value.
    summary : str
        One line for ``--help`` and the docs.
    drive : str
        ``velocity`` (the drive closes a PI velocity loop on the command) or
        ``current`` (the command is the drive force).
    parse : callable(section, axes) -> settings
        Validates the ``controller.<name>`` sub-section into frozen settings.
    check : callable(settings, cfg) -> None
        Raises ConfigError when the controller does not fit the machine.
    params : callable(settings, cfg) -> ndarray (P,)
    initial_state : callable(settings, cfg, q0) -> ndarray (S,)
        The controller's own state with the axes at rest at q0 (what the S values are is the
        controller's; the plant's state is :func:`~cnc_ilc.servo.plant.initial_plant_state`).
    step : numba function of :data:`STEP_SIG`
    geometry : callable(settings, geo) -> (geo, frame_cost or None)
        Chooses the moving frame from the path's Frenet frame (K, 9).
    kinematics : tuple of str
        The ``kinematics.type`` values the controller fits (empty: any machine).
    needs : str
        What a fitting machine is, for the error message.
    """

    name: str
    summary: str
    drive: str
    parse: Callable
    check: Callable
    params: Callable
    initial_state: Callable
    step: Any
    geometry: Callable = no_geometry
    kinematics: tuple[str, ...] = ()
    needs: str = ""
