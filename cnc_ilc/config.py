"""Machine and run configuration: YAML in, frozen dataclasses out, validated once.

Units inside the dataclasses are mm, s and rad (feeds mm/s), except where a
field's name says otherwise: the ``ilc`` clamps and tolerances keep the µm of
their keys (``step_clamp_um``, ``reduce_tol_um``). The YAML names its units in
the key (``travel_mm``, ``vmax_deg_s``); rotary quantities are given in degrees
in the YAML and converted here.

The default configuration ``bc5.yaml`` (the machine of [L] §IV.A) is embedded
in the package, so that ``load_config(None)`` works without any file.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
import re
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from .errors import ConfigError
from .units import DEG, ROTARY_AXES

LINEAR_AXES = ("X", "Y", "Z")


# --------------------------------------------------------------------------- YAML
class _Loader(yaml.SafeLoader):
    """PyYAML's safe loader with YAML 1.2's floats: ``1e5`` and ``2E-3`` are numbers (YAML 1.1,
    which PyYAML follows, wants ``1.0e+5`` and reads ``1e5`` as a string)."""


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
                   |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
                   |\.[0-9_]+(?:[eE][-+]?[0-9]+)?
                   |[-+]?\.(?:inf|Inf|INF)
                   |\.(?:nan|NaN|NAN))$""", re.X),
    list("-+0123456789."))


def yaml_load(text: str):
    """``yaml.safe_load`` with YAML 1.2 floats (see :class:`_Loader`)."""
    return yaml.load(text, Loader=_Loader)


# --------------------------------------------------------------------------- schema helpers
class _Section:
    """A dict being consumed key by key, so that leftovers can be reported as unknown."""

    def __init__(self, data: Any, path: str):
        if data is None:
            data = {}
        if not isinstance(data, dict):
            raise ConfigError(f"{path}: expected a mapping, got {type(data).__name__} {data!r}")
        self.data = dict(data)
        self.path = path
        self.allowed: list[str] = []

    def _key(self, key: str) -> str:
        return f"{self.path}.{key}" if self.path else key

    def num(self, key, default=None, lo=-math.inf, hi=math.inf, integer=False, lo_open=False):
        self.allowed.append(key)
        if key not in self.data:
            if default is None:
                raise ConfigError(f"{self._key(key)}: missing (required number in {_rng(lo, hi, lo_open)})")
            return default
        v = self.data.pop(key)
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise ConfigError(f"{self._key(key)}: expected a number in {_rng(lo, hi, lo_open)}, got {v!r}")
        if integer and int(v) != v:
            raise ConfigError(f"{self._key(key)}: expected an integer in {_rng(lo, hi, lo_open)}, got {v!r}")
        if not math.isfinite(v) or v < lo or v > hi or (lo_open and v == lo):
            raise ConfigError(f"{self._key(key)}: {v!r} is out of range; allowed {_rng(lo, hi, lo_open)}")
        return int(v) if integer else float(v)

    def choice(self, key, choices, default=None):
        self.allowed.append(key)
        if key not in self.data:
            if default is None:
                raise ConfigError(f"{self._key(key)}: missing (one of {', '.join(choices)})")
            return default
        v = self.data.pop(key)
        if v not in choices:
            raise ConfigError(f"{self._key(key)}: {v!r} is not allowed; one of {', '.join(map(str, choices))}")
        return v

    def text(self, key, default=None):
        self.allowed.append(key)
        if key not in self.data:
            if default is None:
                raise ConfigError(f"{self._key(key)}: missing (a string)")
            return default
        v = self.data.pop(key)
        if not isinstance(v, str):
            raise ConfigError(f"{self._key(key)}: expected a string, got {v!r}")
        return v

    def flag(self, key, default):
        self.allowed.append(key)
        if key not in self.data:
            return default
        v = self.data.pop(key)
        if not isinstance(v, bool):
            raise ConfigError(f"{self._key(key)}: expected true or false, got {v!r}")
        return v

    def vec(self, key, n, default=None, lo=-math.inf, hi=math.inf):
        self.allowed.append(key)
        if key not in self.data:
            if default is None:
                raise ConfigError(f"{self._key(key)}: missing (a list of {n} numbers)")
            return tuple(default)
        v = self.data.pop(key)
        if (not isinstance(v, (list, tuple)) or len(v) != n
                or any(isinstance(x, bool) or not isinstance(x, (int, float)) for x in v)):
            raise ConfigError(f"{self._key(key)}: expected a list of {n} numbers, got {v!r}")
        for x in v:
            if not math.isfinite(x) or x < lo or x > hi:
                raise ConfigError(f"{self._key(key)}: {x!r} is out of range; allowed {_rng(lo, hi)}")
        return tuple(float(x) for x in v)

    def sub(self, key) -> _Section:
        self.allowed.append(key)
        return _Section(self.data.pop(key, None), self._key(key))

    def raw(self, key, default=None):
        self.allowed.append(key)
        return self.data.pop(key, default)

    def done(self):
        if self.data:
            k = sorted(self.data)[0]
            raise ConfigError(
                f"{self._key(k)}: unknown key; allowed keys here: {', '.join(self.allowed) or '(none)'}"
            )


def _rng(lo, hi, lo_open=False):
    left = "(" if lo_open else "["
    return f"{left}{lo:g}, {hi:g}]"


# --------------------------------------------------------------------------- dataclasses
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


@dataclass(frozen=True)
class FeedCfg:
    """Feed planning. Feeds in mm/s inside."""

    servo_period: float       # s
    rapid_feed: float         # mm/s for G00 (positioning; not simulated as contour)
    path_tolerance: float = 0.01    # mm, feed.path_tolerance_mm: how far the reference may leave the program
    path_tolerance_o: float = 0.1 * 3.141592653589793 / 180.0   # rad, feed.path_tolerance_deg: the tool axis's
    #: feed.corners: "controller" (stops and blends at corners, as G61/G64 say) or "spline" (one spline
    #: through every programmed point, as [Z] §1.1.2 and the results before issue 21)
    corners: str = "controller"
    #: feed.planner: whose trajectory planner makes the reference (one of :data:`PLANNERS`)
    planner: str = "cncilc"

    @property
    def whole_program(self) -> bool:
        """The planner plans the program as one queue (:data:`WHOLE_PROGRAM_PLANNERS`): a contour's
        motion depends on the blocks around it, so the program is run, and a learning law's model
        run, as a whole, never contour by contour."""
        return self.planner in WHOLE_PROGRAM_PLANNERS


#: the trajectory planners ``feed.planner`` names: cncilc's own (a spline through the program, fed
#: under jerk limits) and LinuxCNC 2.9's, restated (:mod:`cnc_ilc.linuxcnc.tp`)
PLANNERS = ("cncilc", "linuxcnc")
#: the planners that plan a whole program as one queue (LinuxCNC's: its segments blend and look
#: ahead across contours, and its task paces them); cncilc's plans each contour on its own
WHOLE_PROGRAM_PLANNERS = frozenset({"linuxcnc"})


@dataclass(frozen=True)
class StepDisturbance:
    """A force step on one axis's drive, from ``start_s`` to ``end_s`` after the contour start.

    ``force`` is in the axis's force unit (N, N·m or V) and adds to the drive force.
    """

    axis: str
    start_s: float
    end_s: float
    force: float


@dataclass(frozen=True)
class SimCfg:
    """Servo-simulation options."""

    substep: float            # s, drive/plant integration step
    settle_tol: float         # mm; ×0.01 rad/mm on rotary axes, at least two encoder counts
    settle_max: float         # s, longest run-out after the last reference sample
    noise: bool               # sim.noise.enabled: every term below is off without it
    noise_std_mm: float       # encoder noise, mm rms (linear axes)
    noise_std_rad: float      # encoder noise, rad rms (rotary axes)
    seed: int
    disturbances: tuple[StepDisturbance, ...] = ()
    noise_force_std: float = 0.0    # non-repeating drive force, rms, linear axes' force unit (N)
    noise_torque_std: float = 0.0   # non-repeating drive torque, rms, rotary axes (N·m)
    noise_bandwidth_hz: float = 50.0  # first-order bandwidth of that disturbance, Hz
    start: str = "rest"       # how a contour's axes start: rest (unloaded) | approach (loaded by it)


@dataclass(frozen=True)
class ControllerCfg:
    """The servo controller: ``type`` (a name of :data:`cnc_ilc.servo.controllers.REGISTRY`) and the
    validated settings of that type's sub-section (frozen; None for ``cascade``)."""

    type: str
    settings: Any = None


@dataclass(frozen=True)
class IlcCfg:
    """Learning-law options ([L] §III.E)."""

    method: str
    iters: int
    alpha: float
    d_gain_mm: float          # λ of e = ε + λ∇ε, mm (0 = P-type; λ = v/L of [L] eq 13)
    q_cutoff_mm: float        # zero-phase spatial low-pass wavelength, mm (0 = off)
    q_cutoff_hz: float        # zero-phase low-pass in time of silc's and tracking's updates, Hz (0 = off)
    step_clamp_um: float
    total_clamp_um: float
    step_clamp_o_rad: float
    total_clamp_o_rad: float
    divergence: str           # stop | halve | continue
    reduce_tol_um: float
    reduce_tol_o_rad: float
    floor_stop: bool = True   # stop once a run is at the noise floor (:mod:`cnc_ilc.floor`)
    #: ilc.start: whether a learned program moves its contours' starts (the approach's end) by the
    #: correction learned there: "fixed" (never), "learned" (always), "auto" (when the runs include
    #: the approach, as LinuxCNC's do, real or predicted; cncilc's simulator starts contours settled)
    start: str = "auto"
    #: the knot tolerances of a program learned from a controller's runs (runs that include the
    #: approach), mm and rad: LinuxCNC re-times denser learned programs (the saddle's learned runs
    #: took 52-62 s at reduce_tol_um's 0.05 µm, 33-35 s at 0.5 µm)
    controller_reduce_tol_um: float = 0.5
    controller_reduce_tol_o_rad: float = 5e-6


@dataclass(frozen=True)
class RigidBodyCfg:
    """``identify.rigid_body``: open-loop command steps in one direction ([Z] §2.4)."""

    direction: int = -1           # −1 negative ([Z]), +1 positive
    accel_frac: float = 0.5       # drive steps accelerate at this fraction of amax
    v_min: float = 10.0           # mm/s: slower samples (Stribeck, pre-sliding) are left out of the fit
    strokes: int = 3              # strokes across the travel (returns are in the other direction)


@dataclass(frozen=True)
class RippleCfg:
    """``identify.ripple``: constant-speed jogs under the position loop at several loads ([Z] §2.3)."""

    speed: float = 4.0            # mm/s
    loads_frac: tuple[float, ...] = (0.0, 0.1, 0.2, 0.3, 0.4, 0.5)   # load per jog, × force_max


@dataclass(frozen=True)
class StaticCfg:
    """``identify.friction_static``: constant-speed runs at log-spaced speeds of both signs ([Z] §2.5)."""

    speeds: int = 20              # in all, half of each sign
    v_min: float = 0.2            # mm/s
    v_max: float = 25.0           # mm/s
    bias_rounds: int = 6          # noise-bias correction rounds (0: off; README "Noise bias")


@dataclass(frozen=True)
class DynamicCfg:
    """``identify.friction_dynamic``: a slow open-loop sinusoid about the break-away force ([Z] §2.5)."""

    amplitude_frac: float = 0.9   # of the break-away force a0 + a1 of the config
    freq_hz: float = 1.0
    cycles: int = 3


@dataclass(frozen=True)
class ValidateCfg:
    """``identify.validate``: the closed-loop check of [Z] §2.6."""

    step_mm: float = -4.0
    sine_mm: float = 5.0
    sine_hz: float = 0.4
    omega_1_s: float = 125.66     # closed-loop natural frequency of the PD loop, rad/s
    zeta: float = 0.7


@dataclass(frozen=True)
class IdentCfg:
    """``identify``: excitation and fit settings of ``cncilc excite`` / ``cncilc identify``."""

    seed: int = 0
    pso_swarm: int = 20           # [Z] §2.5
    pso_iters: int = 200          # [Z] §2.5
    rigid_body: RigidBodyCfg = field(default_factory=RigidBodyCfg)
    ripple: RippleCfg = field(default_factory=RippleCfg)
    friction_static: StaticCfg = field(default_factory=StaticCfg)
    friction_dynamic: DynamicCfg = field(default_factory=DynamicCfg)
    validate: ValidateCfg = field(default_factory=ValidateCfg)


@dataclass(frozen=True)
class TraceCfg:
    """Column mapping of a measured controller log (for ``cncilc learn``)."""

    time: str
    time_scale: float         # multiply the time column by this to get s
    columns: tuple[tuple[str, str], ...]  # (axis, column name)
    angle_unit: str           # deg | rad
    commands: tuple[tuple[str, str], ...] = ()  # (axis, drive-command column), for cncilc identify
    references: tuple[tuple[str, str], ...] = ()  # (axis, commanded-position column): the controller's
    #                                               interpolated command (cncilc's <AXIS>_ref_mm)
    program_line: str = "program_line"   # the column of the program line being run (1-based)
    path_match: float = 0.1   # mm: a log sample lies on the contour within this distance of its path

    def command(self, axis: str) -> str:
        return dict(self.commands).get(axis, f"{axis}_cmd")

    def column(self, axis: str) -> str:
        return dict(self.columns)[axis]


#: the readers of G-code programs (``gcode.interpreter``): cncilc's own, or LinuxCNC's interpreter
INTERPRETERS = ("native", "linuxcnc")


@dataclass(frozen=True)
class GcodeCfg:
    """How programs are read: ``interpreter`` native (cncilc's reader of the RS274NGC subset) or
    linuxcnc (LinuxCNC 2.9's own interpreter, the whole language: O-words, parameters, cutter
    compensation, offsets, canned cycles; :mod:`cnc_ilc.linuxcnc.interp`)."""

    interpreter: str = "native"


@dataclass(frozen=True)
class Config:
    """A complete, validated machine + run description."""

    name: str
    kinematics: Kinematics
    axes: tuple[Axis, ...]
    coords: str               # axis | tcp
    decimals: int
    feed: FeedCfg
    sim: SimCfg
    ilc: IlcCfg
    trace: TraceCfg
    source: str               # file path or "<embedded bc5.yaml>"
    sha256: str               # of the YAML text (after any --set overrides)
    controller: ControllerCfg = ControllerCfg("cascade")
    identify: IdentCfg = IdentCfg()
    overrides: tuple[str, ...] = ()   # the KEY.PATH=VALUE overrides applied to the file
    home: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0, 0.0)   # G28/G30 position, program coords, mm and rad
    tools: tuple[tuple[int, float], ...] = ()    # (tool number, length mm) of the ``tools`` table
    gcode: GcodeCfg = GcodeCfg()

    def tool_length(self, tool: int) -> float:
        """Length (mm) of tool ``tool`` (0: no length offset). Without a ``tools`` table every
        length is 0: the joints are then the tool tip's, as cncilc's chain models them.

        Raises
        ------
        ConfigError
            A tool the table does not list.
        """
        if tool == 0 or not self.tools:
            return 0.0
        for n, length in self.tools:
            if n == tool:
                return length
        raise ConfigError(f"tools: the program applies the length of tool {tool} (G43 H{tool}), which the "
                          f"config's tools table does not list (it lists {', '.join(str(n) for n, _ in self.tools)})")

    def joint_offset(self, tool: int) -> np.ndarray:
        """What the tool length adds to the joints (n,), mm: +length on Z, as LinuxCNC's joints are
        the spindle's gauge point (its trt kinematics take the length as ``tool_offset``)."""
        off = np.zeros(len(self.axes))
        off[2] = self.tool_length(tool)
        return off

    def noise_free(self) -> Config:
        """This config with ``sim.noise`` off: a learning model predicts the expected response."""
        if not self.sim.noise:
            return self
        return dataclasses.replace(self, sim=dataclasses.replace(self.sim, noise=False))

    def axis(self, name: str) -> Axis:
        for a in self.axes:
            if a.name == name:
                return a
        raise KeyError(name)

    @property
    def axis_names(self) -> tuple[str, ...]:
        return tuple(a.name for a in self.axes)

    def __repr__(self) -> str:  # reproducible: names the file, the overrides and the hash
        sets = "".join(f", set={o!r}" for o in self.overrides)
        return f"Config(source={self.source!r}{sets}, sha256={self.sha256[:12]}…)"


# --------------------------------------------------------------------------- parsing
def _axis(name: str, sec: _Section) -> Axis:
    rotary = name in ROTARY_AXES
    u = "deg" if rotary else "mm"
    sc = DEG if rotary else 1.0
    travel = sec.vec(f"travel_{u}", 2)
    if travel[0] >= travel[1]:
        raise ConfigError(f"{sec.path}.travel_{u}: {list(travel)} must be [min, max] with min < max")
    vmax = sec.num(f"vmax_{u}_s", lo=0, lo_open=True) * sc
    amax = sec.num(f"amax_{u}_s2", lo=0, lo_open=True) * sc
    jmax = sec.num(f"jmax_{u}_s3", lo=0, lo_open=True) * sc
    kv = sec.num("kv_1_s", lo=0, hi=2000, lo_open=True)
    kff = sec.num("kff", 0.0, lo=0, hi=1.5)
    vel_kp = sec.num("vel_kp", lo=0, lo_open=True)
    vel_ti = sec.num("vel_ti_s", lo=0, hi=10, lo_open=True)
    force_unit = "N" if rotary else sec.choice("force_unit", ("N", "V"), "N")
    inertia = sec.num("inertia", lo=0, lo_open=True)
    viscous = sec.num("viscous", 0.0, lo=0)
    force_max = sec.num("force_max", lo=0, lo_open=True)
    if rotary:
        res = 2 * math.pi / sec.num("encoder_counts_rev", lo=1, integer=True)
    else:
        res = sec.num("encoder_res_mm", lo=0)
    lg = sec.sub("lugre")
    lugre = LuGre(
        fc=lg.num("fc", 0.0, lo=0), fs=lg.num("fs", 0.0, lo=0),
        vs=lg.num("vs", 1.0, lo=0, lo_open=True),
        sigma0=lg.num("sigma0", 0.0, lo=0), sigma1=lg.num("sigma1", 0.0, lo=0),
        a3=lg.num("a3", 0.0, lo=-1e6, hi=1e6),
    )
    lg.done()
    rp = sec.sub("ripple")
    pitch = rp.num("pitch_mm", 1.0, lo=0, lo_open=True)
    harm = rp.raw("harmonics", []) or []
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
    ds = sec.sub("disturbance")
    terms = ds.raw("terms", []) or []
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


def _feed(fd: _Section) -> FeedCfg:
    """The ``feed`` section."""
    if "default_feed_mm_min" in fd.data:
        raise ConfigError("feed.default_feed_mm_min: no longer read (a feed move with no F in effect is an "
                          "error, as on a controller); remove the key")
    feed = FeedCfg(
        servo_period=fd.num("servo_period_s", 0.002, lo=1e-5, hi=0.1),
        rapid_feed=fd.num("rapid_feed_mm_min", 10000.0, lo=0, hi=1e6, lo_open=True) / 60.0,
        path_tolerance=fd.num("path_tolerance_mm", 0.01, lo=0, hi=10.0, lo_open=True),
        path_tolerance_o=math.radians(fd.num("path_tolerance_deg", 0.1, lo=0, hi=10.0, lo_open=True)),
        corners=fd.choice("corners", ("controller", "spline"), "controller"),
        planner=fd.choice("planner", PLANNERS, "cncilc"),
    )
    fd.done()
    return feed


def _sim(sm: _Section, kin, feed: FeedCfg) -> SimCfg:
    """The ``sim`` section, its ``noise`` and its ``disturbances``; the substep must divide the servo period."""
    nz = sm.sub("noise")
    sim = SimCfg(
        substep=sm.num("substep_s", 1e-4, lo=1e-7, hi=1e-3),
        settle_tol=sm.num("settle_tol_mm", 1e-4, lo=0, lo_open=True),
        settle_max=sm.num("settle_max_s", 2.0, lo=0, hi=60),
        noise=nz.flag("enabled", False),
        noise_std_mm=nz.num("std_mm", 0.0, lo=0, hi=1),
        noise_std_rad=nz.num("std_rad", 0.0, lo=0, hi=0.1),
        seed=nz.num("seed", 0, lo=0, hi=2**32 - 1, integer=True),
        noise_force_std=nz.num("force_std", 0.0, lo=0, hi=1e4),
        noise_torque_std=nz.num("torque_std", 0.0, lo=0, hi=1e4),
        noise_bandwidth_hz=nz.num("bandwidth_hz", 50.0, lo=0, hi=1e4, lo_open=True),
    )
    nz.done()
    sim = dataclasses.replace(sim, disturbances=_disturbances(sm.raw("disturbances", []), kin.axes),
                              start=sm.choice("start", ("rest", "approach"), "rest"))
    sm.done()
    if sim.substep > feed.servo_period:
        raise ConfigError(
            f"sim.substep_s: {sim.substep:g} is out of range; allowed (0, feed.servo_period_s = {feed.servo_period:g}]")
    ratio = feed.servo_period / sim.substep
    if abs(ratio - round(ratio)) > 1e-9:
        raise ConfigError(
            f"sim.substep_s: {sim.substep:g} must divide feed.servo_period_s = {feed.servo_period:g} exactly")
    return sim


def _ilc(il: _Section) -> IlcCfg:
    """The ``ilc`` section."""
    ilc = IlcCfg(
        method=il.choice("method", _law_names(), "silc"),
        iters=il.num("iters", 7, lo=0, hi=100, integer=True),
        alpha=il.num("alpha", 0.5, lo=0, hi=2, lo_open=True),
        d_gain_mm=il.num("d_gain_mm", 0.0, lo=0, hi=100),
        q_cutoff_mm=il.num("q_filter_cutoff_mm", 0.5, lo=0, hi=1e3),
        q_cutoff_hz=il.num("q_filter_cutoff_hz", 0.0, lo=0, hi=1e4),
        step_clamp_um=il.num("step_clamp_um", 100.0, lo=0, hi=1e4, lo_open=True),
        total_clamp_um=il.num("total_clamp_um", 500.0, lo=0, hi=1e5, lo_open=True),
        step_clamp_o_rad=il.num("step_clamp_o_rad", 0.01, lo=0, hi=0.5, lo_open=True),
        total_clamp_o_rad=il.num("total_clamp_o_rad", 0.05, lo=0, hi=0.5, lo_open=True),
        divergence=il.choice("divergence", ("stop", "halve", "continue"), "stop"),
        reduce_tol_um=il.num("reduce_tol_um", 0.05, lo=0, hi=100),
        reduce_tol_o_rad=il.num("reduce_tol_o_rad", 5e-7, lo=0, hi=0.01),
        floor_stop=il.flag("floor_stop", True),
        start=il.choice("start", ("auto", "fixed", "learned"), "auto"),
        controller_reduce_tol_um=il.num("controller_reduce_tol_um", 0.5, lo=0, hi=100),
        controller_reduce_tol_o_rad=il.num("controller_reduce_tol_o_rad", 5e-6, lo=0, hi=0.01),
    )
    il.done()
    return ilc


def _trace(tr: _Section, kin) -> TraceCfg:
    """The ``trace`` section: the log's time column and the axes' columns, actual and commanded."""
    cols = tr.sub("columns")
    mapping = []
    for ax in kin.axes:
        default = f"{ax}_act_deg" if ax in ROTARY_AXES else f"{ax}_act_mm"
        mapping.append((ax, cols.text(ax, default)))
    cols.done()
    cmds = tr.sub("commands")
    cmd_map = tuple((ax, cmds.text(ax, f"{ax}_cmd")) for ax in kin.axes)
    cmds.done()
    refs = tr.sub("references")
    ref_map = tuple((ax, refs.text(ax, f"{ax}_ref_deg" if ax in ROTARY_AXES else f"{ax}_ref_mm"))
                    for ax in kin.axes)
    refs.done()
    trace = TraceCfg(
        time=tr.text("time", "t_s"),
        time_scale=tr.num("time_scale", 1.0, lo=0, lo_open=True),
        columns=tuple(mapping),
        angle_unit=tr.choice("angle_unit", ("deg", "rad"), "deg"),
        commands=cmd_map,
        references=ref_map,
        program_line=tr.text("program_line", "program_line"),
        path_match=tr.num("path_match_mm", 0.1, lo=0, hi=10.0, lo_open=True),
    )
    tr.done()
    return trace


def parse_config(text: str, source: str) -> Config:
    """Validate YAML text into a :class:`Config`.

    Raises
    ------
    ConfigError
        Naming the key path, the value and what is allowed.
    """
    try:
        data = yaml_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" line {mark.line + 1}" if mark is not None else ""
        raise ConfigError(f"{source}:{where} is not valid YAML ({getattr(exc, 'problem', exc)})") from None
    root = _Section(data, "")
    name = root.text("name", "machine")
    km = root.sub("kinematics")
    kin = _kinematics(km)
    axs = root.sub("axes")
    axes = []
    for ax in kin.axes:
        axes.append(_axis(ax, axs.sub(ax)))
    axs.done()
    home = _home(root.sub("home"), axes)
    tools = _tools(root.raw("tools", {}))
    coords = root.choice("coords", ("axis", "tcp"), "axis")
    decimals = root.num("decimals", 4, lo=1, hi=8, integer=True)
    gc = root.sub("gcode")
    gcode = GcodeCfg(gc.choice("interpreter", INTERPRETERS, "native"))
    gc.done()
    feed = _feed(root.sub("feed"))
    sim = _sim(root.sub("sim"), kin, feed)
    ilc = _ilc(root.sub("ilc"))
    trace = _trace(root.sub("trace"), kin)
    controller_sec = root.sub("controller")
    ident = _identify(root.sub("identify"))
    root.done()
    cfg = Config(
        name=name, kinematics=kin, axes=tuple(axes), coords=coords, decimals=decimals, feed=feed,
        sim=sim, ilc=ilc, trace=trace, source=source, identify=ident, home=home, tools=tools,
        gcode=gcode, sha256=hashlib.sha256(text.encode("utf-8")).hexdigest(),
    )
    return dataclasses.replace(cfg, controller=_controller(controller_sec, cfg))


#: LinuxCNC's trt kinematics parameters (xyzbc-trt / xyzac-trt), mm
_LCNC_KEYS = ("x_rot_point", "y_rot_point", "z_rot_point", "x_offset", "y_offset", "z_offset")


def _kinematics(km: _Section) -> Kinematics:
    """``kinematics``: cncilc's ``pivot_mm`` and ``c_offset_mm``, or LinuxCNC's trt parameters.

    LinuxCNC's xyzbc-trt / xyzac-trt (``trtfuncs``) take the tilt axis's rotation point and the
    offset from the C axis to it: cncilc's chain is the same with pivot = rot_point + offset and
    c_offset = −offset (a test pins the two forward kinematics together). The offset is
    ``x_offset`` for BC and ``y_offset`` for AC; ``conventional_directions`` is LinuxCNC's.
    """
    typ = km.choice("type", ("bc_trt", "ac_trt", "xyz"))
    given = [k for k in _LCNC_KEYS if k in km.data]
    conventional = bool(km.num("conventional_directions", 0, lo=0, hi=1, integer=True))
    if given and ("pivot_mm" in km.data or "c_offset_mm" in km.data):
        raise ConfigError(f"{km.path}.{given[0]}: LinuxCNC parameters and pivot_mm/c_offset_mm are two "
                          f"descriptions of one chain; give one of them")
    if not given:
        kin = Kinematics(typ, km.vec("pivot_mm", 3, (0.0, 0.0, 0.0)), km.vec("c_offset_mm", 3, (0.0, 0.0, 0.0)),
                         conventional)
        km.done()
        return kin
    wrong = "y_offset" if typ == "bc_trt" else "x_offset"
    if wrong in km.data:
        raise ConfigError(f"{km.path}.{wrong}: not a parameter of {typ} (LinuxCNC's "
                          f"{'xyzbc' if typ == 'bc_trt' else 'xyzac'}-trt takes "
                          f"{'x_offset' if typ == 'bc_trt' else 'y_offset'} and z_offset)")
    r = [km.num(k, 0.0, lo=-1e5, hi=1e5) for k in ("x_rot_point", "y_rot_point", "z_rot_point")]
    off = [km.num("x_offset", 0.0, lo=-1e5, hi=1e5) if typ == "bc_trt" else 0.0,
           km.num("y_offset", 0.0, lo=-1e5, hi=1e5) if typ == "ac_trt" else 0.0,
           km.num("z_offset", 0.0, lo=-1e5, hi=1e5)]
    km.done()
    return Kinematics(typ, tuple(float(a + b) for a, b in zip(r, off, strict=True)),
                      tuple(float(-b) + 0.0 for b in off), conventional)


def _tools(raw) -> tuple[tuple[int, float], ...]:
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
        sec = _Section(val, f"tools.{key}")
        out.append((num, sec.num("length_mm", lo=0, hi=2000)))
        sec.done()
    return tuple(sorted(out))


def _law_names() -> tuple[str, ...]:
    """The learning laws' names, from their registry (imported here: the laws need this module)."""
    from .laws import REGISTRY

    return tuple(REGISTRY)


def _home(sec: _Section, axes: list[Axis]) -> tuple[float, ...]:
    """``home``: where G28/G30 go, per axis (``X_mm`` … ``C_deg``), in the program's coordinates with
    zero work offsets; all zeros by default, and inside each axis's travel."""
    out = []
    for ax in axes:
        u, sc = ("deg", DEG) if ax.rotary else ("mm", 1.0)
        lo, hi = ax.travel[0] / sc, ax.travel[1] / sc
        out.append(sec.num(f"{ax.name}_{u}", 0.0 if lo <= 0.0 <= hi else lo, lo=lo, hi=hi) * sc)
    sec.done()
    return tuple(out)


def _identify(sec: _Section) -> IdentCfg:
    """``identify: {seed, pso, rigid_body, ripple, friction_static, friction_dynamic, validate}``."""
    d = IdentCfg()
    pso = sec.sub("pso")
    rb, rp, fs, fd, va = (sec.sub(k) for k in ("rigid_body", "ripple", "friction_static",
                                               "friction_dynamic", "validate"))
    loads = rp.raw("loads_frac", list(d.ripple.loads_frac))
    if (not isinstance(loads, list) or not loads
            or any(isinstance(x, bool) or not isinstance(x, (int, float)) or not 0 <= x <= 0.9 for x in loads)):
        raise ConfigError(f"{rp.path}.loads_frac: expected a non-empty list of numbers in [0, 0.9], got {loads!r}")
    out = IdentCfg(
        seed=sec.num("seed", d.seed, lo=0, hi=2**32 - 1, integer=True),
        pso_swarm=pso.num("swarm", d.pso_swarm, lo=2, hi=10000, integer=True),
        pso_iters=pso.num("iters", d.pso_iters, lo=1, hi=100000, integer=True),
        rigid_body=RigidBodyCfg(
            direction=-1 if rb.choice("direction", ("negative", "positive"), "negative") == "negative" else 1,
            accel_frac=rb.num("accel_frac", 0.5, lo=0.01, hi=1.0),
            v_min=rb.num("v_min_mm_s", 10.0, lo=0, lo_open=True),
            strokes=rb.num("strokes", 3, lo=1, hi=100, integer=True)),
        ripple=RippleCfg(speed=rp.num("speed_mm_s", 4.0, lo=0, lo_open=True),
                         loads_frac=tuple(float(x) for x in loads)),
        friction_static=StaticCfg(
            speeds=fs.num("speeds", 20, lo=4, hi=200, integer=True),
            v_min=fs.num("v_min_mm_s", 0.2, lo=0, lo_open=True),
            v_max=fs.num("v_max_mm_s", 25.0, lo=0, lo_open=True),
            bias_rounds=fs.num("bias_rounds", 6, lo=0, hi=50, integer=True)),
        friction_dynamic=DynamicCfg(
            amplitude_frac=fd.num("amplitude_frac", 0.9, lo=0.1, hi=3.0),
            freq_hz=fd.num("freq_hz", 1.0, lo=0, hi=100, lo_open=True),
            cycles=fd.num("cycles", 3, lo=1, hi=1000, integer=True)),
        validate=ValidateCfg(
            step_mm=va.num("step_mm", -4.0, lo=-1e4, hi=1e4),
            sine_mm=va.num("sine_mm", 5.0, lo=0, hi=1e4),
            sine_hz=va.num("sine_hz", 0.4, lo=0, hi=100, lo_open=True),
            omega_1_s=va.num("omega_1_s", 125.66, lo=0, hi=1e5, lo_open=True),
            zeta=va.num("zeta", 0.7, lo=0, hi=5, lo_open=True)),
    )
    for s in (pso, rb, rp, fs, fd, va, sec):
        s.done()
    if out.friction_static.v_min >= out.friction_static.v_max:
        raise ConfigError(f"identify.friction_static.v_min_mm_s: {out.friction_static.v_min:g} must be below "
                          f"v_max_mm_s = {out.friction_static.v_max:g}")
    return out


def _disturbances(raw, axes) -> tuple[StepDisturbance, ...]:
    """``sim.disturbances: [{axis, start_s, end_s, force}]``."""
    if raw is None:
        return ()
    if not isinstance(raw, list):
        raise ConfigError("sim.disturbances: expected a list of {axis, start_s, end_s, force}")
    out = []
    for i, row in enumerate(raw):
        sec = _Section(row, f"sim.disturbances[{i}]")
        d = StepDisturbance(axis=sec.choice("axis", axes), start_s=sec.num("start_s", lo=0),
                            end_s=sec.num("end_s", lo=0), force=sec.num("force", lo=-1e9, hi=1e9))
        sec.done()
        if d.end_s <= d.start_s:
            raise ConfigError(f"sim.disturbances[{i}].end_s: {d.end_s:g} must be after start_s = {d.start_s:g}")
        out.append(d)
    return tuple(out)


def _controller(sec: _Section, cfg: Config) -> ControllerCfg:
    """``controller: {type, <type>: {...}}``: every sub-section present is validated by its
    controller; the chosen type's must be complete and fit the machine."""
    from .servo.controllers import REGISTRY

    kind = sec.choice("type", tuple(REGISTRY), "cascade")
    ctl = REGISTRY[kind]
    if ctl.kinematics and cfg.kinematics.type not in ctl.kinematics:
        raise ConfigError(f"controller.type: {kind} {ctl.needs}; this config's kinematics.type is "
                          f"{cfg.kinematics.type}")
    settings = {}
    for name, ctl in REGISTRY.items():
        if name in sec.data or name == kind:
            settings[name] = ctl.parse(sec.sub(name), cfg.kinematics.axes)
    sec.done()
    REGISTRY[kind].check(settings[kind], cfg)
    if cfg.sim.start == "approach" and REGISTRY[kind].drive != "velocity":
        raise ConfigError(f"sim.start: approach loads the velocity loops' integrators; controller.type "
                          f"{kind} drives current; allowed with it: rest")
    return ControllerCfg(kind, settings[kind])


# --------------------------------------------------------------------------- overrides
def apply_overrides(text: str, overrides: tuple[str, ...] | list[str], source: str) -> str:
    """The YAML text with ``KEY.PATH=VALUE`` overrides applied (values read as YAML).

    A key path that does not exist is created, so that validation reports it
    as the YAML would (unknown key, allowed range).
    """
    try:
        data = yaml_load(text)
    except yaml.YAMLError:
        return text                # parse_config reports it
    if data is None:
        data = {}
    for item in overrides:
        key, sep, value = item.partition("=")
        key = key.strip()
        if not sep or not key or any(not part for part in key.split(".")):
            raise ConfigError(f"--set {item!r}: expected KEY.PATH=VALUE")
        node = data
        parts = key.split(".")
        for depth, part in enumerate(parts[:-1]):
            nxt = node.get(part) if isinstance(node, dict) else None
            if nxt is None:
                nxt = {}
                node[part] = nxt
            if not isinstance(nxt, dict):
                raise ConfigError(f"--set {key}: {'.'.join(parts[:depth + 1])} is not a mapping")
            node = nxt
        node[parts[-1]] = _yaml_value(value)
    return yaml.safe_dump(data, sort_keys=False, allow_unicode=True)


def _yaml_value(value: str):
    """A --set value as YAML reads it, with numbers such as ``1e5`` read as numbers."""
    try:
        v = yaml_load(value)
    except yaml.YAMLError:
        return value
    if isinstance(v, str):
        try:
            return float(v)
        except ValueError:
            return v
    return v


def default_config_text() -> str:
    """The YAML text of the embedded default machine ``bc5.yaml``."""
    return resources.files("cnc_ilc").joinpath("data/bc5.yaml").read_text(encoding="utf-8")


def load_config(path: str | Path | None = None, overrides: tuple[str, ...] | list[str] = ()) -> Config:
    """Load and validate a config file; ``None`` gives the embedded ``bc5.yaml``.

    Parameters
    ----------
    path : str or Path, optional
    overrides : sequence of str
        ``KEY.PATH=VALUE`` items (the CLI's ``--set``), applied before validation;
        the config's sha256 is then that of the resulting YAML text.

    Raises
    ------
    ConfigError
        If the file cannot be read or does not validate.
    """
    if path is None:
        text, source = default_config_text(), "<embedded bc5.yaml>"
    else:
        p = Path(path)
        try:
            text = p.read_text(encoding="utf-8")
        except OSError as exc:
            raise ConfigError(f"{p}: cannot read config ({exc.strerror})") from None
        source = str(p)
    overrides = tuple(overrides)
    if overrides:
        text = apply_overrides(text, overrides, source)
    cfg = parse_config(text, source)
    return dataclasses.replace(cfg, overrides=overrides) if overrides else cfg
