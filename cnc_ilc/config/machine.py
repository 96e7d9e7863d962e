"""The machine: its kinematic chain (``kinematics``), its axes (``axes``: limits and servo
model, friction, ripple, repetitive disturbance), ``home`` and the ``tools`` table."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from ..errors import ConfigError
from ..units import DEG, ROTARY_AXES
from .schema import Section

LINEAR_AXES = ("X", "Y", "Z")


@dataclass(frozen=True)
class LuGre:
    """LuGre friction, [Z] eq 29 with the static map of eq 31/37.

    F = σ0 z + σ1 ż, ż = v − σ0 |v| z / g(v), g(v) = fc + fs exp(−(v/vs)²).
    Viscous friction is kept in :attr:`Axis.viscous`. Forces in N (linear axis)
    or N·m (rotary axis); velocities in mm/s or rad/s.
    """

    fc: float = 0.0      # Coulomb level a0 of [Z] Table 3
    fs: float = 0.0      # Stribeck excess a1 of [Z] Table 3
    vs: float = 1.0      # Stribeck velocity v0
    sigma0: float = 0.0  # bristle stiffness, force per mm (or per rad)
    sigma1: float = 0.0  # bristle damping, force per mm/s (or per rad/s)
    a3: float = 0.0      # asymmetric term of [Z] eq 37–38: raises |F| by a3 for v < 0 only


@dataclass(frozen=True)
class Ripple:
    """Linear-motor force ripple, [Z] eq 16–17: F = Σ (a_n u + b_n) sin(2π n x / p + q_n), p in mm."""

    pitch_mm: float = 1.0
    harmonics: tuple[tuple[float, float, float, float], ...] = ()  # (n, a_n, b_n, q_n)


@dataclass(frozen=True)
class Disturbance:
    """Position-dependent repetitive disturbance θ(x) of [L] Assumption 1.

    θ(x) = Σ A_k sin(2π x / λ_k + φ_k), in N (or N·m), x the axis position.
    """

    terms: tuple[tuple[float, float, float], ...] = ()  # (amplitude, wavelength, phase_rad)


@dataclass(frozen=True)
class Axis:
    """One machine axis: limits and servo model, in mm/rad and s.

    Forces are N for linear axes and N·m for rotary ones; ``unit_scale`` turns
    force/inertia into axis acceleration (1000 for mm with kg and N, 1 for rad).
    """

    name: str
    rotary: bool
    travel: tuple[float, float]   # mm or rad
    vmax: float                   # mm/s or rad/s
    amax: float                   # mm/s² or rad/s²
    jmax: float                   # mm/s³ or rad/s³
    kv: float                     # position-loop gain, 1/s
    kff: float                    # velocity feedforward fraction
    vel_kp: float                 # velocity-loop P gain, force per (mm/s or rad/s)
    vel_ti: float                 # velocity-loop integral time, s
    inertia: float                # kg or kg·m²
    viscous: float                # force per (mm/s or rad/s)
    force_max: float              # N or N·m (current limit)
    encoder_res: float            # mm or rad per count
    lugre: LuGre = field(default_factory=LuGre)
    ripple: Ripple = field(default_factory=Ripple)
    disturbance: Disturbance = field(default_factory=Disturbance)
    force_unit: str = "N"         # "N" (kg, N, mm) or "V" (normalised drive volts, [Z] eq 14)

    @property
    def unit_scale(self) -> float:
        """Axis acceleration per force/inertia: 1000 for N/kg → mm/s², else 1."""
        return 1000.0 if (not self.rotary and self.force_unit == "N") else 1.0


@dataclass(frozen=True)
class Kinematics:
    """Table-tilting five-axis chain (LinuxCNC ``xyzbc-trt`` style).

    ``type`` is ``bc_trt`` (B cradle about Y carrying C about Z), ``ac_trt``
    (A cradle about X carrying C) or ``xyz`` (three linear axes, tool along +Z).
    ``pivot`` is a point on the tilt axis and ``c_offset`` the vector from it to a point on the C axis, both in the
    machine frame at all joints zero, in mm. The workpiece frame coincides with
    the machine frame at all joints zero.
    """

    type: str
    pivot: tuple[float, float, float]
    c_offset: tuple[float, float, float]
    conventional: bool = False      # LinuxCNC conventional_directions 1: rotary senses reversed

    @property
    def five_axis(self) -> bool:
        return self.type != "xyz"

    @property
    def tilt_axis(self) -> str:
        return {"bc_trt": "B", "ac_trt": "A"}.get(self.type, "")

    @property
    def axes(self) -> tuple[str, ...]:
        return ("X", "Y", "Z", self.tilt_axis, "C") if self.five_axis else ("X", "Y", "Z")


def parse_axis(name: str, sec: Section) -> Axis:
    rotary = name in ROTARY_AXES
    u = "deg" if rotary else "mm"
    sc = DEG if rotary else 1.0
    travel = sec.vec(f"travel_{u}", 2,
        doc="[min, max] travel, mm (deg on a rotary axis); programs beyond it are refused")
    if travel[0] >= travel[1]:
        raise ConfigError(f"{sec.path}.travel_{u}: {list(travel)} must be [min, max] with min < max")
    vmax = sec.num(f"vmax_{u}_s", lo=0, lo_open=True, doc="velocity limit, mm/s (deg/s)") * sc
    amax = sec.num(f"amax_{u}_s2", lo=0, lo_open=True, doc="acceleration limit, mm/s^2 (deg/s^2)") * sc
    jmax = sec.num(f"jmax_{u}_s3", lo=0, lo_open=True, doc="jerk limit of cncilc's planner, mm/s^3 (deg/s^3)") * sc
    kv = sec.num("kv_1_s", lo=0, hi=2000, lo_open=True, doc="position-loop gain Kv, 1/s")
    kff = sec.num("kff", 0.0, lo=0, hi=1.5, doc="velocity feedforward, fraction of the reference velocity")
    vel_kp = sec.num("vel_kp", lo=0, lo_open=True,
        doc="velocity-loop P gain, force unit per mm/s (N*m per rad/s on a rotary axis)")
    vel_ti = sec.num("vel_ti_s", lo=0, hi=10, lo_open=True, doc="velocity-loop integral time, s")
    force_unit = "N" if rotary else sec.choice("force_unit", ("N", "V"), "N",
        doc="the drive's force unit: N (mass in kg) or V (normalised drive volts, [Z] eq 14)")
    inertia = sec.num("inertia", lo=0, lo_open=True, doc="moving mass: kg (kg*m^2 rotary; V*s^2/mm with force_unit V)")
    viscous = sec.num("viscous", 0.0, lo=0, doc="viscous friction, force unit per mm/s (per rad/s)")
    force_max = sec.num("force_max", lo=0, lo_open=True, doc="drive force limit (current limit), force unit")
    if rotary:
        res = 2 * math.pi / sec.num("encoder_counts_rev", lo=1, integer=True,
            doc="encoder counts per revolution (rotary axes)")
    else:
        res = sec.num("encoder_res_mm", lo=0, doc="encoder resolution, mm per count (linear axes; 0: ideal)")
    lg = sec.sub("lugre", doc="LuGre friction, [Z] eq 29 with the static map of eq 31/37")
    lugre = LuGre(
        fc=lg.num("fc", 0.0, lo=0, doc="Coulomb level a0, force unit"),
        fs=lg.num("fs", 0.0, lo=0, doc="Stribeck excess a1, force unit"),
        vs=lg.num("vs", 1.0, lo=0, lo_open=True, doc="Stribeck velocity v0, mm/s (rad/s)"),
        sigma0=lg.num("sigma0", 0.0, lo=0, doc="bristle stiffness, force unit per mm (per rad)"),
        sigma1=lg.num("sigma1", 0.0, lo=0, doc="bristle damping, force unit per mm/s (per rad/s)"),
        a3=lg.num("a3", 0.0, lo=-1e6, hi=1e6,
            doc="asymmetry of [Z] eq 37-38: |F| raised by a3 for v < 0 only, force unit"),
    )
    lg.done()
    rp = sec.sub("ripple", doc="linear-motor force ripple, [Z] eq 16-17")
    pitch = rp.num("pitch_mm", 1.0, lo=0, lo_open=True, doc="ripple pitch p, mm")
    harm = rp.raw("harmonics", [],
        doc="[[n, a_n, b_n, q_n], ...]: F = sum (a_n u + b_n) sin(2 pi n x / p + q_n); a_n per unit of "
            "command, b_n force unit, q_n rad") or []
    h: list[tuple[float, float, float, float]] = []
    if not isinstance(harm, list):
        raise ConfigError(f"{rp.path}.harmonics: expected a list of [n, a_n, b_n, q_n]")
    for i, row in enumerate(harm):
        if (not isinstance(row, list) or len(row) != 4
                or any(isinstance(x, bool) or not isinstance(x, (int, float)) for x in row)):
            raise ConfigError(f"{rp.path}.harmonics[{i}]: expected [n, a_n, b_n, q_n], got {row!r}")
        h.append(tuple(float(x) for x in row))
    rp.done()
    if h and rotary:
        raise ConfigError(f"{rp.path}: force ripple applies to linear-motor axes only")
    ds = sec.sub("disturbance", doc="position-dependent repetitive disturbance, [L] Assumption 1")
    terms = ds.raw("terms", [],
        doc="[[amplitude, wavelength, phase_rad], ...]: sum A sin(2 pi x / wavelength + phase); amplitude "
            "force unit, wavelength mm (deg)") or []
    t: list[tuple[float, float, float]] = []
    if not isinstance(terms, list):
        raise ConfigError(f"{ds.path}.terms: expected a list of [amplitude, wavelength, phase_rad]")
    for i, row in enumerate(terms):
        if (not isinstance(row, list) or len(row) != 3
                or any(isinstance(x, bool) or not isinstance(x, (int, float)) for x in row)
                or row[1] <= 0):
            raise ConfigError(
                f"{ds.path}.terms[{i}]: expected [amplitude, wavelength > 0, phase_rad], got {row!r}")
        wl = float(row[1]) * (DEG if rotary else 1.0)
        t.append((float(row[0]), wl, float(row[2])))
    ds.done()
    sec.done()
    return Axis(
        name=name, rotary=rotary, travel=(travel[0] * sc, travel[1] * sc), vmax=vmax, amax=amax,
        jmax=jmax, kv=kv, kff=kff, vel_kp=vel_kp, vel_ti=vel_ti, inertia=inertia, viscous=viscous,
        force_max=force_max, encoder_res=res, lugre=lugre, ripple=Ripple(pitch, tuple(h)),
        disturbance=Disturbance(tuple(t)), force_unit=force_unit,
    )


#: LinuxCNC's trt kinematics parameters (xyzbc-trt / xyzac-trt), mm
_LCNC_KEYS = ("x_rot_point", "y_rot_point", "z_rot_point", "x_offset", "y_offset", "z_offset")


def parse_kinematics(km: Section) -> Kinematics:
    """``kinematics``: cncilc's ``pivot_mm`` and ``c_offset_mm``, or LinuxCNC's trt parameters.

    LinuxCNC's xyzbc-trt / xyzac-trt (``trtfuncs``) take the tilt axis's rotation point and the
    offset from the C axis to it: cncilc's chain is the same with pivot = rot_point + offset and
    c_offset = −offset (a test pins the two forward kinematics together). The offset is
    ``x_offset`` for BC and ``y_offset`` for AC; ``conventional_directions`` is LinuxCNC's.
    """
    typ = km.choice("type", ("bc_trt", "ac_trt", "xyz"),
        doc="bc_trt (B cradle about Y carrying C about Z), ac_trt (A cradle about X carrying C) or xyz (three linear"
            " axes, tool along +Z)")
    given = [k for k in _LCNC_KEYS if k in km.data]
    conventional = bool(km.num("conventional_directions", 0, lo=0, hi=1, integer=True,
        doc="LinuxCNC's conventional_directions: 1 reverses the rotary senses"))
    if given and ("pivot_mm" in km.data or "c_offset_mm" in km.data):
        raise ConfigError(f"{km.path}.{given[0]}: LinuxCNC parameters and pivot_mm/c_offset_mm are two "
                          f"descriptions of one chain; give one of them")
    if not given:
        pivot = km.vec("pivot_mm", 3, (0.0, 0.0, 0.0),
                       doc="a point on the tilt axis, machine frame at all joints zero, mm")
        c_off = km.vec("c_offset_mm", 3, (0.0, 0.0, 0.0), doc="from the pivot to a point on the C axis, mm")
        kin = Kinematics(typ, pivot, c_off, conventional)
        km.done()
        return kin
    wrong = "y_offset" if typ == "bc_trt" else "x_offset"
    if wrong in km.data:
        raise ConfigError(f"{km.path}.{wrong}: not a parameter of {typ} (LinuxCNC's "
                          f"{'xyzbc' if typ == 'bc_trt' else 'xyzac'}-trt takes "
                          f"{'x_offset' if typ == 'bc_trt' else 'y_offset'} and z_offset)")
    r = [km.num(k, 0.0, lo=-1e5, hi=1e5,
                doc=f"LinuxCNC's trt {k}: the tilt axis's rotation point, {k[0]}, mm (instead of pivot_mm)")
         for k in ("x_rot_point", "y_rot_point", "z_rot_point")]
    off = [km.num("x_offset", 0.0, lo=-1e5, hi=1e5,
        doc="LinuxCNC's xyzbc-trt x_offset, mm") if typ == "bc_trt" else 0.0,
           km.num("y_offset", 0.0, lo=-1e5, hi=1e5,
               doc="LinuxCNC's xyzac-trt y_offset, mm") if typ == "ac_trt" else 0.0,
           km.num("z_offset", 0.0, lo=-1e5, hi=1e5, doc="LinuxCNC's trt z_offset, mm")]
    km.done()
    return Kinematics(typ, tuple(float(a + b) for a, b in zip(r, off, strict=True)),
                      tuple(float(-b) + 0.0 for b in off), conventional)


def parse_tools(raw) -> tuple[tuple[int, float], ...]:
    """``tools``: tool number -> ``{length_mm: L}`` (the lengths G43 H applies)."""
    if raw is None:
        return ()
    if not isinstance(raw, dict):
        raise ConfigError(f"tools: expected a mapping of tool number to {{length_mm: L}}, got {raw!r}")
    out = []
    for key, val in raw.items():
        num = int(key) if isinstance(key, str) and key.isdigit() else key   # --set tools.1.length_mm=…
        if isinstance(num, bool) or not isinstance(num, int) or num < 1:
            raise ConfigError(f"tools.{key}: a tool number is a whole number >= 1")
        sec = Section(val, f"tools.{key}")
        out.append((num, sec.num("length_mm", lo=0, hi=2000, doc="the tool's length, mm")))
        sec.done()
    return tuple(sorted(out))


def parse_home(sec: Section, axes: list[Axis]) -> tuple[float, ...]:
    """``home``: where G28/G30 go, per axis (``X_mm`` … ``C_deg``), in the program's coordinates with
    zero work offsets; all zeros by default, and inside each axis's travel."""
    out = []
    for ax in axes:
        u, sc = ("deg", DEG) if ax.rotary else ("mm", 1.0)
        lo, hi = ax.travel[0] / sc, ax.travel[1] / sc
        out.append(sec.num(f"{ax.name}_{u}", 0.0 if lo <= 0.0 <= hi else lo, lo=lo, hi=hi,
            doc="where G28/G30 send this axis, mm (deg), program coordinates with zero work offsets") * sc)
    sec.done()
    return tuple(out)
