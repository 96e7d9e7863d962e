"""``cncilc circle-test``: the circular test of ISO 230-4, simulated or from a real machine's logs.

The test programs: a full circle of radius R about the centre, clockwise (G02) and
counter-clockwise (G03), each entered and left by a tangential half circle of radius R/2 from
and back to the centre (so the measured circle starts and ends at full feed, with no corner).
Only the full circle is measured.

CW and CCW are as seen with the plane's first axis to the right and its second up (XY: X, Y;
XZ: X, Z; YZ: Y, Z).

Definitions used (ISO 230-4:2022, §3), on the tool tip's actual path in the test plane:

- **circular deviation G** (per direction): the least radial separation of two circles,
  concentric with the path's least-squares circle (LSC), that enclose it: max r − min r about
  the LSC centre;
- **bidirectional circular deviation G(b)**: the same for the CW and CCW paths together, about
  their common LSC centre;
- **circular hysteresis H**: the largest radial difference between the CW and CCW paths at one
  angle, both taken about the common LSC centre (on a 0.1° grid);
- **radial deviation F** (max, min): the actual radius minus the nominal R, about the nominal
  centre, over both directions;
- **reversal spike** at each quadrant (0°, 90°, 180°, 270°, where one axis reverses): the
  signed extreme of r − baseline within ±5° of the quadrant angle, the baseline being the median
  of r over 5°–15° on both sides (about the LSC centre, per direction).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..config import Config
from ..errors import CncIlcError
from ..units import display_unit

PLANES = {"XY": ("X", "Y", "G17"), "XZ": ("Z", "X", "G18"), "YZ": ("Y", "Z", "G19")}
#: the spike window and its baseline, degrees either side of a quadrant angle
SPIKE_WINDOW_DEG = 5.0
SPIKE_BASE_DEG = 15.0
QUADRANTS_DEG = (0, 90, 180, 270)


def _plane_axes(plane: str) -> tuple[str, str, str]:
    """(first, second) axes of the plane as cncilc draws the circle, and its G code. For XZ the
    circle is drawn in X (first) and Z (second)."""
    try:
        a, b, g = PLANES[plane]
    except KeyError:
        raise CncIlcError(f"--plane {plane}: one of {', '.join(PLANES)}") from None
    return (a, b, g) if plane != "XZ" else ("X", "Z", g)


def circle_program(cfg: Config, radius_mm: float, feed_mm_min: float, plane: str = "XY",
                   center: tuple[float, float] = (0.0, 0.0), cw: bool = False) -> str:
    """G-code of one test circle with its lead-in and lead-out half circles (mm, G21)."""
    a, b, g = _plane_axes(plane)
    axes = cfg.kinematics.axes
    for name in (a, b):
        if name not in axes:
            raise CncIlcError(f"--plane {plane}: the machine has no axis {name}")
    rest = {n: 0.0 for n in axes if n not in (a, b)}
    for n in rest:
        lo, hi = cfg.axis(n).travel
        rest[n] = min(max(0.0, lo), hi)
    ca, cb = center
    R = radius_mm
    gm = "G2" if cw else "G3"
    # the circle's parameters in the plane's own (first, second) order for I J K
    pos = {a: ca, b: cb, **{n: v * display_unit(n)[1] for n, v in rest.items()}}
    words = " ".join(f"{n}{pos[n]:.6f}" for n in axes)

    def at(x, y):
        return f"{a}{x:.6f} {b}{y:.6f}"

    off = {"X": "I", "Y": "J", "Z": "K"}
    # in G18 LinuxCNC's arc plane is (Z, X): the sense of G02/G03 is taken there
    if plane == "XZ":
        gm = "G3" if cw else "G2"
    lines = [
        "%",
        f"(cncilc circle test, ISO 230-4: {'CW' if cw else 'CCW'}, R {R:g} mm, F{feed_mm_min:g}, plane {plane}, "
        f"centre {ca:g} {cb:g})",
        f"G21 G90 G94 {g} G40 G49 G80 G91.1",
        f"G0 {words}",
        f"F{feed_mm_min:g}",
        f"{gm} {at(ca + R, cb)} {off[a]}{R / 2:.6f} {off[b]}0",          # lead-in half circle
        f"{gm} {at(ca + R, cb)} {off[a]}{-R:.6f} {off[b]}0",             # the measured circle
        f"{gm} {at(ca, cb)} {off[a]}{-R / 2:.6f} {off[b]}0",             # lead-out half circle
        "M30",
        "%",
    ]
    return "\n".join(lines) + "\n"


@dataclass
class CirclePath:
    """One direction's measured circle: the actual tool-tip points (N, 2) in the test plane, mm
    (first, second axis of the plane)."""

    cw: bool
    pts: np.ndarray


def lsq_circle(pts: np.ndarray) -> tuple[np.ndarray, float]:
    """Least-squares circle (centre (2,), radius) of points (N, 2): the algebraic (Kåsa) fit,
    refined by Gauss–Newton on the geometric distances (scipy.optimize.least_squares)."""
    from scipy.optimize import least_squares

    A = np.column_stack([2 * pts, np.ones(len(pts))])
    sol, *_ = np.linalg.lstsq(A, np.sum(pts**2, axis=1), rcond=None)
    c0 = sol[:2]
    r0 = math.sqrt(max(sol[2] + c0 @ c0, 0.0))

    def res(p):
        return np.hypot(pts[:, 0] - p[0], pts[:, 1] - p[1]) - p[2]

    fit = least_squares(res, np.array([*c0, r0]), xtol=1e-15, ftol=1e-15, gtol=1e-15)
    return fit.x[:2], float(fit.x[2])


def _polar(pts, centre):
    d = pts - centre
    return np.arctan2(d[:, 1], d[:, 0]) % (2 * np.pi), np.hypot(d[:, 0], d[:, 1])


def _on_grid(theta, r, grid):
    """Radius interpolated at grid angles (periodic)."""
    o = np.argsort(theta)
    t, rr = theta[o], r[o]
    t = np.concatenate([t[-1:] - 2 * np.pi, t, t[:1] + 2 * np.pi])
    rr = np.concatenate([rr[-1:], rr, rr[:1]])
    return np.interp(grid, t, rr)


def spikes(theta: np.ndarray, r: np.ndarray) -> dict:
    """Reversal spike height (µm, signed) at each quadrant angle; see the module docstring."""
    out = {}
    for q in QUADRANTS_DEG:
        d = np.degrees((theta - math.radians(q) + np.pi) % (2 * np.pi) - np.pi)
        win = np.abs(d) <= SPIKE_WINDOW_DEG
        base = (np.abs(d) > SPIKE_WINDOW_DEG) & (np.abs(d) <= SPIKE_BASE_DEG)
        if not win.any() or not base.any():
            out[str(q)] = 0.0
            continue
        dev = r[win] - float(np.median(r[base]))
        out[str(q)] = float(dev[np.argmax(np.abs(dev))] * 1e3)
    return out


@dataclass
class CircleTestResult:
    """The figures of ISO 230-4 for one circular test (µm)."""

    radius_mm: float
    feed_mm_min: float
    plane: str
    center: tuple[float, float]
    G_cw_um: float
    G_ccw_um: float
    G_b_um: float
    H_um: float
    F_max_um: float
    F_min_um: float
    spikes_um: dict
    source: str = "simulated"
    paths: list = field(default_factory=list, repr=False)
    lsc_center: tuple[float, float] = (0.0, 0.0)
    machine: str = ""             # the config's name and file: the machine simulated, or whose logs these are

    def to_dict(self) -> dict:
        return {
            "radius_mm": self.radius_mm, "feed_mm_min": self.feed_mm_min, "plane": self.plane,
            "center_mm": list(self.center), "source": self.source, "machine": self.machine,
            "circular_deviation_um": {"cw": self.G_cw_um, "ccw": self.G_ccw_um, "bidirectional": self.G_b_um},
            "circular_hysteresis_um": self.H_um,
            "radial_deviation_um": {"max": self.F_max_um, "min": self.F_min_um},
            "reversal_spikes_um": self.spikes_um,
            "lsc_center_mm": list(self.lsc_center),
        }

    def to_text(self) -> str:
        sp = self.spikes_um
        lines = [
            f"circular test (ISO 230-4), {self.source}: R {self.radius_mm:g} mm, F{self.feed_mm_min:g}, "
            f"plane {self.plane}, centre {self.center[0]:g} {self.center[1]:g}",
            f"machine: {self.machine}",
            "",
            f"circular deviation G     CW {self.G_cw_um:8.3f} um   CCW {self.G_ccw_um:8.3f} um",
            f"bidirectional G(b)          {self.G_b_um:8.3f} um",
            f"circular hysteresis H       {self.H_um:8.3f} um",
            f"radial deviation F      max {self.F_max_um:+8.3f} um   min {self.F_min_um:+8.3f} um",
            "reversal spikes [um]       0 deg     90 deg    180 deg    270 deg",
            *(f"  {d.upper():<4}                 " + "   ".join(f"{sp[d][q]:+8.3f}" for q in ("0", "90", "180", "270"))
              for d in ("cw", "ccw") if d in sp),
        ]
        return "\n".join(lines)


def analyse(paths: list[CirclePath], radius_mm: float, center: tuple[float, float]) -> dict:
    """The ISO 230-4 figures of a CW and a CCW path (either order)."""
    c_nom = np.asarray(center, float)
    fig: dict = {}
    both = np.vstack([p.pts for p in paths])
    cb, _ = lsq_circle(both)
    grid = np.radians(np.arange(0.0, 360.0, 0.1))
    radii = {}
    sp = {}
    for p in paths:
        key = "cw" if p.cw else "ccw"
        c, _ = lsq_circle(p.pts)
        _, r = _polar(p.pts, c)
        fig[f"G_{key}_um"] = float((r.max() - r.min()) * 1e3)
        th_b, r_b = _polar(p.pts, cb)
        radii[key] = _on_grid(th_b, r_b, grid)
        sp[key] = spikes(*_polar(p.pts, c))
    _, rb = _polar(both, cb)
    fig["G_b_um"] = float((rb.max() - rb.min()) * 1e3)
    fig["H_um"] = float(np.max(np.abs(radii["cw"] - radii["ccw"])) * 1e3) if len(radii) == 2 else 0.0
    _, rn = _polar(both, c_nom)
    fig["F_max_um"] = float((rn.max() - radius_mm) * 1e3)
    fig["F_min_um"] = float((rn.min() - radius_mm) * 1e3)
    fig["spikes_um"] = sp
    fig["lsc_center"] = (float(cb[0]), float(cb[1]))
    return fig


def _measured_circle(run, plane: str, radius_mm: float, cw: bool) -> CirclePath:
    """The samples of a run that lie on the measured full circle (by the desired arc length)."""
    a, b, _ = _plane_axes(plane)
    ia, ib = "XYZ".index(a), "XYZ".index(b)
    c = run.contours[0]
    lead = math.pi * radius_mm / 2.0                       # the lead-in half circle of radius R/2
    sel = (c.s[: c.n_des] >= lead) & (c.s[: c.n_des] <= lead + 2 * math.pi * radius_mm)
    pts = c.Pa[: c.n_des][sel][:, [ia, ib]]
    if len(pts) < 360:
        raise CncIlcError(f"circle test: only {len(pts)} samples on the circle; lower the feed or raise the radius")
    return CirclePath(cw, pts)


def circle_test(cfg: Config, radius_mm: float = 40.0, feed_mm_min: float = 1000.0, plane: str = "XY",
                center: tuple[float, float] = (0.0, 0.0), logs: tuple[str, str] | None = None,
                write_dir=None) -> CircleTestResult:
    """Run (or read the logs of) the CW and CCW test circles and compute the ISO 230-4 figures."""
    from ..gcode import parse_text
    from ..machine.kinematics import Machine
    from ..reference.feed import build_reference
    from ..run.simulate import run_program

    if radius_mm <= 0 or feed_mm_min <= 0:
        raise CncIlcError("circle test: --radius and --feed must be positive")
    machine = Machine(cfg.kinematics)
    paths = []
    for cw in (True, False):
        text = circle_program(cfg, radius_mm, feed_mm_min, plane, center, cw)
        name = f"circle-{'cw' if cw else 'ccw'}.nc"
        if write_dir is not None:
            from pathlib import Path

            from ..io import write_atomic

            write_atomic(Path(write_dir) / name, text)
        prog = parse_text(text, name, cfg.kinematics.axes, "axis", home=cfg.home)
        if logs is None:
            run = run_program(prog, cfg, machine)
        else:
            from ..contour.logs import measure_log

            ref = build_reference(prog, cfg, machine)
            run = measure_log(prog, ref, ref, logs[0 if cw else 1], cfg, machine)
        paths.append(_measured_circle(run, plane, radius_mm, cw))
    f = analyse(paths, radius_mm, center)
    return CircleTestResult(radius_mm, feed_mm_min, plane, tuple(center), f["G_cw_um"], f["G_ccw_um"],
                            f["G_b_um"], f["H_um"], f["F_max_um"], f["F_min_um"], f["spikes_um"],
                            "simulated" if logs is None else f"logs {logs[0]}, {logs[1]}", paths,
                            f["lsc_center"], f"{cfg.name} ({cfg.source})")
