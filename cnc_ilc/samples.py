"""The sample paths of seed-notes §7, written as axis-coordinate G01 programs.

Both paths lie on the saddle surface z = (x² − y²)/160 (mm, workpiece frame)
with the tool axis along its unit normal (−x/80, y/80, 1)/‖·‖.

- saddle ([L] Fig. 8): the curve over the circle of radius 40 mm,
  x = 40 cos θ, y = 40 sin θ, z = 10 cos 2θ, θ ∈ [0, 2π].
- butterfly ([L] Fig. 12): the closed, periodic, cubic NURBS of
  :data:`BUTTERFLY_CTRL` / :data:`BUTTERFLY_W` (uniform knots), projected on
  the saddle surface.

Knots are placed at equal arc length of the curve, with a chord step of
``step_mm`` (default 0.5 mm), as a CAM post-processor with a fixed chord
step would write them.
"""

from __future__ import annotations

import numpy as np
from scipy.interpolate import BSpline

from . import __version__
from .config import Config
from .gcode import format_move
from .machine import Machine

SADDLE_R_MM = 40.0
SADDLE_K = 160.0   # z = (x² − y²) / SADDLE_K

#: Butterfly control points (x, y) in mm, workpiece frame: the body along the
#: y axis, a large upper and a smaller lower pair of wings; listed clockwise
#: from the head notch at the top of the body.
BUTTERFLY_CTRL = np.array([
    [0.0, 7.0], [5.0, 16.0], [16.0, 34.0], [37.0, 40.0], [40.0, 20.0], [27.0, 8.0],
    [9.0, 2.0], [22.0, -6.0], [33.0, -22.0], [25.0, -35.0], [11.0, -27.0], [3.0, -12.0],
    [0.0, -8.0],
    [-3.0, -12.0], [-11.0, -27.0], [-25.0, -35.0], [-33.0, -22.0], [-22.0, -6.0],
    [-9.0, 2.0], [-27.0, 8.0], [-40.0, 20.0], [-37.0, 40.0], [-16.0, 34.0], [-5.0, 16.0],
])
#: NURBS weights: heavier at the four wing tips, which makes them tight.
BUTTERFLY_W = np.array([1.0, 1.0, 1.0, 3.0, 1.0, 1.0, 1.0, 1.0, 1.0, 3.0, 1.0, 1.0,
                        1.0, 1.0, 1.0, 3.0, 1.0, 1.0, 1.0, 1.0, 1.0, 3.0, 1.0, 1.0])
BUTTERFLY_DEGREE = 3


def surface_normal(P: np.ndarray) -> np.ndarray:
    """Unit normal (N, 3) of the saddle surface at points P (N, 3), mm."""
    n = np.stack([-P[:, 0] * 2 / SADDLE_K, P[:, 1] * 2 / SADDLE_K, np.ones(len(P))], axis=1)
    return n / np.linalg.norm(n, axis=1)[:, None]


def saddle_curve(theta: np.ndarray) -> np.ndarray:
    """Saddle tool-tip points (N, 3) mm for angles θ (N,) rad."""
    x = SADDLE_R_MM * np.cos(theta)
    y = SADDLE_R_MM * np.sin(theta)
    return np.stack([x, y, (x**2 - y**2) / SADDLE_K], axis=1)


def saddle_length_mm() -> float:
    """Arc length of the saddle curve, ∫ sqrt(R² + (20 sin 2θ)²) dθ, by adaptive quadrature."""
    from scipy.integrate import quad

    val, _ = quad(lambda t: np.sqrt(SADDLE_R_MM**2 + (2 * SADDLE_R_MM**2 / SADDLE_K
                                                       * np.sin(2 * t))**2),
                  0.0, 2 * np.pi, epsabs=1e-12, epsrel=1e-12, limit=200)
    return float(val)


def butterfly_curve(u: np.ndarray) -> np.ndarray:
    """Butterfly tool-tip points (N, 3) mm for the periodic NURBS parameter u ∈ [0, 1)."""
    k = BUTTERFLY_DEGREE
    n = len(BUTTERFLY_CTRL)
    ctrl = np.vstack([BUTTERFLY_CTRL, BUTTERFLY_CTRL[:k]])
    w = np.concatenate([BUTTERFLY_W, BUTTERFLY_W[:k]])
    knots = np.arange(-k, n + k + 1, dtype=float) / n       # uniform, periodic
    hom = BSpline(knots, np.column_stack([ctrl * w[:, None], w]), k)
    # the periodic curve lives on [knots[k], knots[n + k]] = [0, 1]
    h = hom(np.asarray(u) % 1.0)
    xy = h[:, :2] / h[:, 2:3]
    return np.column_stack([xy, (xy[:, 0]**2 - xy[:, 1]**2) / SADDLE_K])


def _resample(curve, step_mm: float, closed=True, dense=200_000):
    u = np.linspace(0.0, 1.0, dense + 1)
    P = curve(u)
    seg = np.linalg.norm(np.diff(P, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    n = max(int(np.ceil(s[-1] / step_mm)), 8)
    us = np.interp(np.linspace(0.0, s[-1], n + 1), s, u)
    return curve(us)


def sample_path(name: str, step_mm: float = 0.5) -> tuple[np.ndarray, np.ndarray]:
    """Knots of a sample path: tool tips P (N, 3) mm and axes O (N, 3), workpiece frame."""
    if name == "saddle":
        P = _resample(lambda u: saddle_curve(2 * np.pi * u), step_mm)
    elif name == "butterfly":
        P = _resample(butterfly_curve, step_mm)
    else:
        raise ValueError(name)
    return P, surface_normal(P)


def sample_program(name: str, cfg: Config, feed_mm_min: float, step_mm: float = 0.5) -> str:
    """A complete axis-coordinate G01 program for a sample path.

    The tool rapids to the start of the path and follows it once, at
    ``feed_mm_min``, with the tilt axis on its positive branch.
    """
    machine = Machine(cfg.kinematics)
    P, O = sample_path(name, step_mm)
    if cfg.kinematics.five_axis:
        q = machine.ik(P, O, q_prev=np.array([0, 0, 0, 0.1, 0.0]))
    else:   # a three-axis machine follows the tool tip only
        q = P.copy()
    axes = cfg.kinematics.axes
    d = cfg.decimals
    lines = [
        "%",
        f"( {name} sample path of cncilc {__version__}: seed-notes section 7 )",
        f"( tool tip on z = [x^2 - y^2]/160, tool axis along the surface normal; "
        f"chord step {step_mm:g} mm )",
        f"( axis coordinates for machine: {cfg.name.replace('(', '[').replace(')', ']')} )",
        f"( config: {cfg.source.replace('(', '[').replace(')', ']')} sha256 {cfg.sha256} )",
        "G21 G90 G94 G17 G40 G54",
        "M3 S8000",
        format_move(axes, q[0], d, True, prefix="G0"),
    ]
    fw = f"F{feed_mm_min:g}"
    for j in range(1, len(q)):
        lines.append(format_move(axes, q[j], d, True, fw if j == 1 else None,
                                 "G1" if j == 1 else ""))
    lines += ["M5", "M30", "%"]
    return "\n".join(lines) + "\n"
