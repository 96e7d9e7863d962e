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

from .. import __version__
from ..config import Config
from ..gcode import format_move
from ..machine.kinematics import Machine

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


#: Guitar (a cutaway acoustic body, [Z] §3.4.2, Fig. 32 lost): control points (x, y) mm of a
#: closed, periodic, uniform cubic B-spline, workpiece frame, in the plane z = 0; the neck joint
#: at the top, the cutaway horn on the +x (treble) side, listed clockwise. 31 × 38 mm: it fits the
#: micro mill's ±50 mm travel. Fixed from cncilc 0.2 on: every figure quoted refers to it.
GUITAR_CTRL = 0.5 * np.array([
    [0.0, 16.0], [4.0, 16.0], [5.0, 11.0], [8.0, 13.0], [12.0, 10.0], [11.0, 4.0], [9.0, 1.0],
    [12.0, -4.0], [15.0, -11.0], [12.0, -18.0], [4.0, -21.0], [0.0, -21.0], [-4.0, -21.0],
    [-12.0, -18.0], [-15.0, -11.0], [-12.0, -4.0], [-9.0, 1.0], [-11.0, 5.0], [-12.0, 11.0],
    [-8.0, 16.0], [-4.0, 16.0],
])
#: Dog bone ([Z] §3.4.3, Fig. 35 lost): two round lobes joined by a narrow neck, symmetric about
#: both axes; control points (x, y) mm of a closed periodic uniform cubic B-spline, listed
#: clockwise from the left end. 36 × 18 mm. The neck's concave sides make four inflection points.
DOGBONE_CTRL = 0.5 * np.array([
    [-18.0, 0.0], [-18.0, 8.0], [-17.0, 9.0], [-11.0, 9.0], [-10.0, 8.0], [-9.0, 3.0], [0.0, 3.0],
    [9.0, 3.0], [10.0, 8.0], [11.0, 9.0], [17.0, 9.0], [18.0, 8.0], [18.0, 0.0], [18.0, -8.0],
    [17.0, -9.0], [11.0, -9.0], [10.0, -8.0], [9.0, -3.0], [0.0, -3.0], [-9.0, -3.0], [-10.0, -8.0],
    [-11.0, -9.0], [-17.0, -9.0], [-18.0, -8.0],
])
#: The 3-D dog bone of [Z] §4.6 (Fig. 45 lost): the planar dog bone with the z of each control
#: point altered: z = DOGBONE3D_DZ · sin(2π i / 24) mm for control point i, one slow wave in z
#: around the loop.
DOGBONE3D_DZ = 2.0
#: The circle of [Z] eq 85 (as corrected in zhao-spec §3): x = R sin(ωt), y = R cos(ωt) − R,
#: R = 2 mm, ω = 6π rad/s (37.699 mm/s), centre (0, −R), clockwise from the origin; 3 laps
#: (eq 85 runs at least 2.25 in [Z]'s 0.75 s).
CIRCLE_R_MM = 2.0
CIRCLE_OMEGA = 6.0 * np.pi
CIRCLE_LAPS = 3


def periodic_bspline(ctrl: np.ndarray, u: np.ndarray, degree: int = 3) -> np.ndarray:
    """Points (N, d) of the closed uniform B-spline of control points ctrl (n, d) at u ∈ [0, 1)."""
    n = len(ctrl)
    c = np.vstack([ctrl, ctrl[:degree]])
    knots = np.arange(-degree, n + degree + 1, dtype=float) / n
    return BSpline(knots, c, degree)(np.asarray(u) % 1.0)


def guitar_curve(u: np.ndarray) -> np.ndarray:
    xy = periodic_bspline(GUITAR_CTRL, u)
    return np.column_stack([xy, np.zeros(len(xy))])


def dogbone_curve(u: np.ndarray) -> np.ndarray:
    xy = periodic_bspline(DOGBONE_CTRL, u)
    return np.column_stack([xy, np.zeros(len(xy))])


def dogbone3d_curve(u: np.ndarray) -> np.ndarray:
    n = len(DOGBONE_CTRL)
    z = DOGBONE3D_DZ * np.sin(2 * np.pi * np.arange(n) / n)
    return periodic_bspline(np.column_stack([DOGBONE_CTRL, z]), u)


def circle_curve(u: np.ndarray, radius: float = CIRCLE_R_MM) -> np.ndarray:
    """[Z] eq 85 over CIRCLE_LAPS laps for u ∈ [0, 1]."""
    a = 2 * np.pi * CIRCLE_LAPS * np.asarray(u)
    return np.column_stack([radius * np.sin(a), radius * np.cos(a) - radius, np.zeros(len(a))])


#: default feed per sample, mm/min: [Z] ran its planar paths at 20 and 30 mm/s, the circle at 37.699
DEFAULT_FEED = {"saddle": 1000.0, "butterfly": 1500.0, "guitar": 1200.0, "dogbone": 1200.0,
                "dogbone3d": 1200.0, "circle": CIRCLE_R_MM * CIRCLE_OMEGA * 60.0}
#: default chord step per sample, mm
DEFAULT_STEP = {"saddle": 0.5, "butterfly": 0.5, "guitar": 0.1, "dogbone": 0.1, "dogbone3d": 0.1,
                "circle": 0.05}
SAMPLES = tuple(DEFAULT_FEED)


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


def sample_path(name: str, step_mm: float = 0.5, radius_mm: float = CIRCLE_R_MM
                ) -> tuple[np.ndarray, np.ndarray]:
    """Knots of a sample path: tool tips P (N, 3) mm and axes O (N, 3), workpiece frame.

    The saddle and butterfly carry the saddle's surface normal; the planar
    paths and the 3-D dog bone a vertical tool (+Z).
    """
    curves = {"saddle": lambda u: saddle_curve(2 * np.pi * u), "butterfly": butterfly_curve,
              "guitar": guitar_curve, "dogbone": dogbone_curve, "dogbone3d": dogbone3d_curve,
              "circle": lambda u: circle_curve(u, radius_mm)}
    if name not in curves:
        raise ValueError(name)
    P = _resample(curves[name], step_mm)
    if name in ("saddle", "butterfly"):
        return P, surface_normal(P)
    return P, np.tile([0.0, 0.0, 1.0], (len(P), 1))


_ORIGIN = {"saddle": "seed-notes section 7", "butterfly": "seed-notes section 7",
           "guitar": "Zhao 2014 section 3.4.2, defined by cncilc", "dogbone": "Zhao 2014 section 3.4.3, "
           "defined by cncilc", "dogbone3d": "Zhao 2014 section 4.6, defined by cncilc",
           "circle": "Zhao 2014 eq 85"}
_SHAPE = {"saddle": "tool tip on z = [x^2 - y^2]/160, tool axis along the surface normal",
          "butterfly": "tool tip on z = [x^2 - y^2]/160, tool axis along the surface normal",
          "guitar": "cutaway guitar body, z = 0, tool along +Z",
          "dogbone": "dog bone, z = 0, tool along +Z", "dogbone3d": "dog bone with z altered, tool along +Z",
          "circle": f"circle x = R sin, y = R cos - R, {CIRCLE_LAPS} laps clockwise, tool along +Z"}


def sample_program(name: str, cfg: Config, feed_mm_min: float | None = None, step_mm: float | None = None,
                   radius_mm: float = CIRCLE_R_MM) -> str:
    """A complete axis-coordinate G01 program for a sample path.

    The tool rapids to the start of the path and follows it once, at
    ``feed_mm_min`` (default :data:`DEFAULT_FEED`), with the tilt axis on its
    positive branch.
    """
    machine = Machine(cfg.kinematics)
    feed_mm_min = DEFAULT_FEED[name] if feed_mm_min is None else feed_mm_min
    step_mm = DEFAULT_STEP[name] if step_mm is None else step_mm
    P, O = sample_path(name, step_mm, radius_mm)
    if cfg.kinematics.five_axis:
        q = machine.ik(P, O, q_prev=np.array([0, 0, 0, 0.1, 0.0]))
    else:   # a three-axis machine follows the tool tip only
        q = P.copy()
    axes = cfg.kinematics.axes
    d = cfg.decimals
    lines = [
        "%",
        f"( {name} sample path of cncilc {__version__}: {_ORIGIN[name]} )",
        f"( {_SHAPE[name]}; chord step {step_mm:g} mm )",
        f"( axis coordinates for machine: {cfg.name.replace('(', '[').replace(')', ']')} )",
        f"( config: {cfg.source.replace('(', '[').replace(')', ']')} sha256 {cfg.sha256} )",
        "G21 G90 G94 G17 G40 G54",
        "M3 S8000",
        format_move(axes, q[0], d, True, prefix="G0"),
    ]
    fw = f"F{feed_mm_min:.4f}".rstrip("0").rstrip(".")
    for j in range(1, len(q)):
        lines.append(format_move(axes, q[j], d, True, fw if j == 1 else None,
                                 "G1" if j == 1 else ""))
    lines += ["M5", "M30", "%"]
    return "\n".join(lines) + "\n"
