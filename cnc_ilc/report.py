"""Summaries of programs and runs: named result objects with text and JSON forms."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .config import Config
from .feed import Reference
from .gcode import Program

#: a contour whose tilt comes closer than this to 0 (rad) is reported as
#: crossing the tilt = 0 singularity, where C is free and may swing fast
SINGULAR_WARN_RAD = 0.5 * math.pi / 180.0


def _unit(axis: str) -> tuple[str, float]:
    return ("deg", 180.0 / math.pi) if axis in "ABC" else ("mm", 1.0)


@dataclass
class InspectReport:
    """What ``cncilc inspect`` prints.

    Axis extrema are in mm (linear) or deg (rotary), over the program's
    targets and the sampled reference; velocities and accelerations are the
    peaks of the sampled joint reference, in mm/s, mm/s² or deg/s, deg/s².
    """

    program: str
    coords: str
    config_source: str
    config_sha256: str
    motion_blocks: int
    rapid_blocks: int
    contours: int
    tip_path_length_mm: float
    cycle_time_s: float
    axis_min: dict
    axis_max: dict
    peak_velocity: dict
    peak_acceleration: dict
    warnings: list = field(default_factory=list)

    def to_dict(self) -> dict:
        return {
            "program": self.program, "coords": self.coords,
            "config": self.config_source, "config_sha256": self.config_sha256,
            "motion_blocks": self.motion_blocks, "rapid_blocks": self.rapid_blocks,
            "contours": self.contours, "tip_path_length_mm": self.tip_path_length_mm,
            "cycle_time_s": self.cycle_time_s, "axis_min": self.axis_min,
            "axis_max": self.axis_max, "peak_velocity": self.peak_velocity,
            "peak_acceleration": self.peak_acceleration, "warnings": self.warnings,
        }

    def to_text(self) -> str:
        lines = [
            f"program      {self.program}  ({self.coords} coordinates)",
            f"config       {self.config_source}  sha256 {self.config_sha256[:16]}",
            f"blocks       {self.motion_blocks} feed, {self.rapid_blocks} rapid, "
            f"{self.contours} contour(s)",
            f"tip path     {self.tip_path_length_mm:.4f} mm",
            f"cycle time   {self.cycle_time_s:.3f} s",
            "",
            "axis        min          max     peak vel     peak acc",
        ]
        for a in self.axis_min:
            u, _ = _unit(a)
            lines.append(f"{a} [{u}] {self.axis_min[a]:11.4f}  {self.axis_max[a]:11.4f}  "
                         f"{self.peak_velocity[a]:9.3f}/s  {self.peak_acceleration[a]:9.2f}/s²")
        lines.append("")
        if self.warnings:
            lines += [f"warning: {w}" for w in self.warnings]
        else:
            lines.append("no warnings")
        return "\n".join(lines)


def limit_warnings(program: Program, ref: Reference, cfg: Config) -> list[str]:
    """Warnings about travel, velocity and acceleration limits and singularity crossings."""
    out = list(ref.warnings)
    Ts = cfg.feed.servo_period
    for c in ref.contours:
        line = program.blocks[program.contours[c.index].blocks[0]].line_no
        qmin, qmax = c.q.min(axis=0), c.q.max(axis=0)
        vpk = np.abs(np.diff(c.q, axis=0)).max(axis=0) / Ts if len(c.q) > 1 else np.zeros(len(cfg.axes))
        apk = np.abs(np.diff(c.q, 2, axis=0)).max(axis=0) / Ts**2 if len(c.q) > 2 else np.zeros(len(cfg.axes))
        for j, ax in enumerate(cfg.axes):
            u, sc = _unit(ax.name)
            lo, hi = ax.travel
            if qmin[j] < lo - 1e-9 or qmax[j] > hi + 1e-9:
                k = int(np.argmax((c.q[:, j] < lo) | (c.q[:, j] > hi)))
                out.append(f"contour at line {line}: axis {ax.name} leaves its travel "
                           f"[{lo * sc:g}, {hi * sc:g}] {u} (reaches {c.q[k, j] * sc:.4f} {u})")
            if len(c.q) > 1 and vpk[j] > ax.vmax * (1 + 1e-6):
                out.append(f"contour at line {line}: axis {ax.name} velocity "
                           f"{vpk[j] * sc:.3f} {u}/s exceeds {ax.vmax * sc:g}")
            if len(c.q) > 2 and apk[j] > ax.amax * (1 + 1e-6):
                out.append(f"contour at line {line}: axis {ax.name} acceleration "
                           f"{apk[j] * sc:.2f} {u}/s² exceeds {ax.amax * sc:g}")
        if not cfg.kinematics.five_axis:
            continue
        tilt = np.abs(c.q[:, 3])
        if tilt.min() < SINGULAR_WARN_RAD:
            k = int(np.argmin(tilt))
            blk = c.spline.block_of(np.array([c.s[k]]))[0]
            bl = program.blocks[c.knot_block[min(blk + 1, len(c.knot_block) - 1)]].line_no
            out.append(f"contour at line {line}: passes within {math.degrees(tilt[k]):.3f} deg "
                       f"of the {cfg.kinematics.tilt_axis} = 0 singularity near line {bl}")
    return out


def inspect_program(program: Program, cfg: Config) -> InspectReport:
    """Inspect a program: the travel pre-flight as warnings, then the reference of its contours,
    except runaway ones (beyond the travel and over ten times its diagonal long), which are not
    sampled, so that the work stays bounded whatever the program."""
    from .feed import build_reference
    from .limits import block_joints, runaway_contours, travel_violations
    from .machine import Machine

    machine = Machine(cfg.kinematics)
    joints = block_joints(program, machine)          # one IK of the blocks for both checks
    pre = [v.message(program.path) for v in travel_violations(program, cfg, machine, joints)]
    ref = build_reference(program, cfg, machine, skip=runaway_contours(program, cfg, machine, joints),
                          check=False)
    rep = inspect_report(program, ref, cfg)
    rep.warnings = pre + rep.warnings
    return rep


def inspect_report(program: Program, ref: Reference, cfg: Config) -> InspectReport:
    """Build the :class:`InspectReport` of a program and its reference."""
    names = cfg.axis_names
    targets = np.array([b.target for b in program.blocks if b.motion is not None]
                       or [np.zeros(len(names))])
    if program.coords == "tcp":
        targets = targets.copy()
        from .feed import program_to_pose
        from .machine import Machine

        targets = program_to_pose(program, Machine(cfg.kinematics), targets)[2]
    qmin = np.min([targets.min(axis=0)] + [c.q.min(axis=0) for c in ref.contours], axis=0)
    qmax = np.max([targets.max(axis=0)] + [c.q.max(axis=0) for c in ref.contours], axis=0)
    Ts = cfg.feed.servo_period
    vmax = dict.fromkeys(names, 0.0)
    amax = dict.fromkeys(names, 0.0)
    for c in ref.contours:
        if len(c.q) > 2:
            v = np.abs(np.diff(c.q, axis=0)).max(axis=0) / Ts
            a = np.abs(np.diff(c.q, 2, axis=0)).max(axis=0) / Ts**2
            for j, n in enumerate(names):
                vmax[n] = max(vmax[n], float(v[j]))
                amax[n] = max(amax[n], float(a[j]))
    sc = {n: _unit(n)[1] for n in names}
    return InspectReport(
        program=program.path, coords=program.coords, config_source=cfg.source,
        config_sha256=cfg.sha256, motion_blocks=program.motion_blocks,
        rapid_blocks=program.rapid_blocks, contours=len(program.contours),
        tip_path_length_mm=ref.tip_path_length_mm, cycle_time_s=ref.cycle_time_s,
        axis_min={n: float(qmin[j] * sc[n]) for j, n in enumerate(names)},
        axis_max={n: float(qmax[j] * sc[n]) for j, n in enumerate(names)},
        peak_velocity={n: vmax[n] * sc[n] for n in names},
        peak_acceleration={n: amax[n] * sc[n] for n in names},
        warnings=limit_warnings(program, ref, cfg),
    )
