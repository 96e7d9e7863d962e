"""A LinuxCNC machine for a cncilc config: INI, HAL, the sampler, the drives, a headless display.

``write_machine(cfg, out_dir)`` writes a directory LinuxCNC 2.9 runs headless (facts in
``docs/linuxcnc.md`` of the shared notes): the config's kinematics (``trivkins`` for three axes;
``xyzbc-trt-kins`` / ``xyzac-trt-kins`` with the config's geometry, identity first and switched
to TCP by M428 and back by M429 as LinuxCNC's sample configs do), its joint and axis limits and
servo period, a drive per joint (``cncilc_drive``: cncilc's cascade position loop and axis plant,
compiled with ``halcompile``), and a ``sampler`` of the program line and every joint's
``motor-pos-cmd`` and ``motor-pos-fb``, last in the servo thread.
"""

from __future__ import annotations

import math
import re
import shutil
import subprocess
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from ..config import Config
from ..errors import CncIlcError
from ..io import write_atomic

#: where LinuxCNC's Debian package keeps its real-time modules and its sample remap subroutines
RTLIB = Path("/usr/lib/linuxcnc/modules")
TRT_SAMPLES = Path("/usr/share/doc/linuxcnc/examples/sample-configs/sim/axis/vismach/5axis/"
                   "table-rotary-tilting")
#: rows the sampler's FIFO holds (halsampler empties it continuously; 16 s at 1 kHz of slack)
SAMPLER_DEPTH = 16384
#: following-error limits written for every joint, mm or deg (cncilc's drives lag by µm)
FERROR = 1.0


class LinuxcncError(CncIlcError):
    """LinuxCNC is missing, refused a machine or a program, or did not finish."""


@dataclass(frozen=True)
class WrittenMachine:
    """The files of a written LinuxCNC machine: its INI (what ``linuxcnc`` runs), HAL, and the
    sampler's HAL file alone (for a user's own machine)."""

    ini: Path
    hal: Path
    sampler_hal: Path
    columns: tuple[str, ...]


def slug(name: str) -> str:
    """A file name from a machine's name: ``bc5 (Li et al. 2022 BC machine)`` -> ``bc5``."""
    s = re.sub(r"[^A-Za-z0-9_-]+", "-", name.split("(")[0].strip()).strip("-").lower()
    return s or "machine"


def _joint_unit(rotary: bool) -> float:
    """Joint units (mm or deg) per internal unit (mm or rad)."""
    return math.degrees(1.0) if rotary else 1.0


def kins_line(cfg: Config) -> tuple[str, list[str]]:
    """The INI's ``[KINS] KINEMATICS`` value and the HAL lines that set its geometry.

    cncilc's chain is LinuxCNC's with pivot = rot_point + offset and c_offset = −offset
    (:func:`cnc_ilc.config._kinematics`): offset = −c_offset and rot_point = pivot + c_offset.
    """
    k = cfg.kinematics
    coords = "".join(cfg.axis_names)
    if not k.five_axis:
        return f"trivkins coordinates={coords}", []
    name = "xyzbc-trt-kins" if k.type == "bc_trt" else "xyzac-trt-kins"
    off = [-c for c in k.c_offset]
    along = 0 if k.type == "bc_trt" else 1        # the offset LinuxCNC's chain has: x (BC) or y (AC)
    if abs(off[1 - along]) > 1e-12:
        lost = "y" if k.type == "bc_trt" else "x"
        raise LinuxcncError(f"kinematics.c_offset_mm: LinuxCNC's {name} has no {lost} offset between the "
                            f"C axis and the tilt axis; this machine's is {-off[1 - along]:g} mm")
    rot = [p + c for p, c in zip(k.pivot, k.c_offset, strict=True)]
    lines = [f"setp {name}.{a}-rot-point {v:.12g}" for a, v in zip("xyz", rot, strict=True)]
    lines += [f"setp {name}.{'xy'[along]}-offset {off[along]:.12g}", f"setp {name}.z-offset {off[2]:.12g}"]
    if k.conventional:
        lines.append(f"setp {name}.conventional-directions 1")
    return f"{name} sparm=identityfirst", lines


def ini_text(cfg: Config, hal_name: str, display: Path, stem: str) -> str:
    """The INI of the machine: limits in joint units (mm, deg), the servo period in ns."""
    kins, _ = kins_line(cfg)
    names = cfg.axis_names
    lin = [a for a in cfg.axes if not a.rotary]
    servo_ns = round(cfg.feed.servo_period * 1e9)
    out = [
        "# written by cncilc linuxcnc config: a LinuxCNC machine for cncilc's config",
        f"# {cfg.name} ({cfg.source}, sha256 {cfg.sha256})",
        "[EMC]", "VERSION = 1.1", f"MACHINE = cncilc {cfg.name}",
        "[DISPLAY]", f"DISPLAY = {display}",
        "[TASK]", "TASK = milltask", "CYCLE_TIME = 0.001",
        "[RS274NGC]", f"PARAMETER_FILE = {stem}.var",
    ]
    if cfg.kinematics.five_axis:
        out += ["SUBROUTINE_PATH = remap_subs", "HAL_PIN_VARS = 1",
                "REMAP = M428 modalgroup=10 ngc=428remap", "REMAP = M429 modalgroup=10 ngc=429remap"]
    out += [
        "[EMCIO]", "EMCIO = io", "CYCLE_TIME = 0.100", f"TOOL_TABLE = {stem}.tbl",
        "[EMCMOT]", "EMCMOT = motmod", f"SERVO_PERIOD = {servo_ns}", "COMM_TIMEOUT = 1.0",
        "[HAL]", f"HALFILE = {hal_name}",
        "[TRAJ]", f"COORDINATES = {''.join(names)}", "LINEAR_UNITS = mm", "ANGULAR_UNITS = degree",
        f"MAX_LINEAR_VELOCITY = {max(a.vmax for a in lin):.12g}",
        f"MAX_LINEAR_ACCELERATION = {max(a.amax for a in lin):.12g}",
        "[KINS]", f"JOINTS = {len(names)}", f"KINEMATICS = {kins}",
    ]
    for j, a in enumerate(cfg.axes):
        sc = _joint_unit(a.rotary)
        lo, hi = a.travel[0] * sc, a.travel[1] * sc
        if not lo <= 0.0 <= hi:
            raise LinuxcncError(f"axes.{a.name}.travel: LinuxCNC's machine homes where it starts, at 0; "
                                f"the travel [{lo:g}, {hi:g}] must contain it")
        limits = [f"MIN_LIMIT = {lo:.12g}", f"MAX_LIMIT = {hi:.12g}",
                  f"MAX_VELOCITY = {a.vmax * sc:.12g}", f"MAX_ACCELERATION = {a.amax * sc:.12g}"]
        out += [f"[AXIS_{a.name}]", *limits]
        out += [f"[JOINT_{j}]", f"TYPE = {'ANGULAR' if a.rotary else 'LINEAR'}", "HOME = 0", *limits,
                "HOME_SEARCH_VEL = 0", "HOME_SEQUENCE = 0", f"FERROR = {FERROR:g}", f"MIN_FERROR = {FERROR:g}"]
    return "\n".join(out) + "\n"


def _drive_lines(cfg: Config) -> list[str]:
    """``cncilc_drive`` per joint, set from the config's axes (velocity drive, cascade gains)."""
    n_sub = round(cfg.feed.servo_period / cfg.sim.substep)
    names = ",".join(f"drive.{j}" for j in range(len(cfg.axes)))
    out = [f"loadrt cncilc_drive names={names}"]
    for j, a in enumerate(cfg.axes):
        d = f"drive.{j}"
        par = {"scale": 1.0 / _joint_unit(a.rotary), "kv": a.kv, "kff": a.kff, "kp": a.vel_kp,
               "ti": a.vel_ti, "minv": a.unit_scale / a.inertia, "visc": a.viscous, "umax": a.force_max,
               "res": a.encoder_res, "fc": a.lugre.fc, "fs": a.lugre.fs, "vs": a.lugre.vs,
               "s0": a.lugre.sigma0, "s1": a.lugre.sigma1, "a3": a.lugre.a3}
        out += [f"addf {d} servo-thread", f"setp {d}.nsub {n_sub}"]
        out += [f"setp {d}.{k} {v:.17g}" for k, v in par.items()]
        for i, (amp, wave, phase) in enumerate(a.disturbance.terms[:4]):
            out += [f"setp {d}.d-amp-{i} {amp:.17g}", f"setp {d}.d-len-{i} {wave:.17g}",
                    f"setp {d}.d-phase-{i} {phase:.17g}"]
        out += [f"net j{j}-cmd joint.{j}.motor-pos-cmd => {d}.pos-cmd",
                f"net j{j}-fb {d}.pos-fb => joint.{j}.motor-pos-fb"]
    return out


def sampler_lines(n_joints: int) -> tuple[list[str], tuple[str, ...]]:
    """The sampler: the program line, then each joint's command and feedback, by their signals
    (``j<N>-cmd``, ``j<N>-fb``: a linked pin cannot be linked again); last in the servo thread."""
    cfg = "s" + "f" * (2 * n_joints)
    out = [f"loadrt sampler depth={SAMPLER_DEPTH} cfg={cfg}", "net cncilc-line motion.program-line => sampler.0.pin.0"]
    cols = ["motion.program-line"]
    for j in range(n_joints):
        out.append(f"net j{j}-cmd => sampler.0.pin.{1 + j}")
        cols.append(f"joint.{j}.motor-pos-cmd")
    for j in range(n_joints):
        out.append(f"net j{j}-fb => sampler.0.pin.{1 + n_joints + j}")
        cols.append(f"joint.{j}.motor-pos-fb")
    out.append("addf sampler.0 servo-thread")
    return out, tuple(cols)


def hal_text(cfg: Config) -> tuple[str, str, tuple[str, ...]]:
    """The machine's HAL file, its sampler part alone, and the sampler's columns."""
    kins, kins_setp = kins_line(cfg)
    n = len(cfg.axes)
    smp, cols = sampler_lines(n)
    head = ["# written by cncilc linuxcnc config", "loadrt [KINS]KINEMATICS",
            "loadrt [EMCMOT]EMCMOT servo_period_nsec=[EMCMOT]SERVO_PERIOD num_joints=[KINS]JOINTS",
            "addf motion-command-handler servo-thread", "addf motion-controller servo-thread", *kins_setp]
    if cfg.kinematics.five_axis:
        kname = kins.split()[0]
        head += ["net :kinstype-select <= motion.analog-out-03 => motion.switchkins-type",
                 f"net :tool-offset motion.tooloffset.z => {kname}.tool-offset"]
    io = ["net estop-loop iocontrol.0.user-enable-out iocontrol.0.emc-enable-in",
          "net tool-prep-loop iocontrol.0.tool-prepare iocontrol.0.tool-prepared",
          "net tool-change-loop iocontrol.0.tool-change iocontrol.0.tool-changed"]
    full = [*head, *_drive_lines(cfg), *io, "# the log: cncilc's sampler, last in the servo thread", *smp]
    sampler = ["# cncilc's sampler: add to a machine's HAL (after its drives are netted to the signals",
               "# j<N>-cmd and j<N>-fb), e.g. HALFILE = cncilc-sampler.hal after the machine's own", *smp]
    return "\n".join(full) + "\n", "\n".join(sampler) + "\n", cols


def tool_table(cfg: Config) -> str:
    """LinuxCNC's tool table from the config's ``tools:`` (a table must exist for T and G43)."""
    rows = [f"T{t} P{t} Z{length:.12g} D0 ;" for t, length in cfg.tools] or ["T1 P1 Z0 D0 ;"]
    return "\n".join(rows) + "\n"


def write_machine(cfg: Config, out_dir: str | Path, hal_only: bool = False) -> WrittenMachine:
    """Write the LinuxCNC machine of ``cfg`` into ``out_dir`` (created; files replaced atomically).

    Raises
    ------
    LinuxcncError
        A machine LinuxCNC cannot be given (a geometry its kinematics lacks, a controller other
        than the cascade, a travel without 0).
    """
    if cfg.controller.type != "cascade":
        raise LinuxcncError(f"controller.type: LinuxCNC's machine runs cncilc's cascade position loop in its "
                            f"drives; this config's controller is {cfg.controller.type}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    stem = slug(cfg.name)
    full, sampler, cols = hal_text(cfg)
    smp = out / "cncilc-sampler.hal"
    write_atomic(smp, sampler)
    if hal_only:
        return WrittenMachine(out / f"{stem}.ini", out / f"{stem}.hal", smp, cols)
    display = out / "cncilc-display.py"
    write_atomic(display, resources.files("cnc_ilc.linuxcnc").joinpath("display.py").read_text(encoding="utf-8"))
    display.chmod(0o755)
    hal = out / f"{stem}.hal"
    write_atomic(hal, full)
    ini = out / f"{stem}.ini"
    write_atomic(ini, ini_text(cfg, hal.name, display.resolve(), stem))
    write_atomic(out / f"{stem}.tbl", tool_table(cfg))
    if not (out / f"{stem}.var").exists():
        write_atomic(out / f"{stem}.var", "")
    if cfg.kinematics.five_axis:
        subs = out / "remap_subs"
        subs.mkdir(exist_ok=True)
        for m in ("428remap.ngc", "429remap.ngc"):
            src = TRT_SAMPLES / "remap_subs" / m
            if not src.exists():
                raise LinuxcncError(f"{src}: LinuxCNC's remap subroutine for M428/M429 is missing "
                                    f"(install linuxcnc-uspace)")
            shutil.copyfile(src, subs / m)
    return WrittenMachine(ini, hal, smp, cols)


def drive_module() -> Path:
    """The compiled ``cncilc_drive`` module, built and installed with ``halcompile`` if it is missing
    or older than its source here (it goes into LinuxCNC's module directory: root)."""
    src = resources.files("cnc_ilc.linuxcnc").joinpath("cncilc_drive.comp")
    so = RTLIB / "cncilc_drive.so"
    text = src.read_text(encoding="utf-8")
    stamp = RTLIB / "cncilc_drive.comp"
    if so.exists() and stamp.exists() and stamp.read_text(encoding="utf-8") == text:
        return so
    if shutil.which("halcompile") is None:
        raise LinuxcncError("halcompile is not installed (Debian package linuxcnc-uspace-dev): it builds the "
                            "cncilc_drive component the machine's drives are")
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        comp = Path(d) / "cncilc_drive.comp"
        comp.write_text(text, encoding="utf-8")
        r = subprocess.run(["halcompile", "--install", str(comp)], cwd=d, capture_output=True, text=True)
        if r.returncode != 0 or not so.exists():
            last = (r.stderr or r.stdout).strip().splitlines()[-1:] or ["no output"]
            raise LinuxcncError(f"halcompile could not build cncilc_drive: {last[0]}")
    stamp.write_text(text, encoding="utf-8")
    return so
