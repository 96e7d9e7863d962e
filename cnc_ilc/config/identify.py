"""The ``identify`` section: the excitations and fits of ``cncilc excite`` / ``identify`` ([Z] ch. 2)."""

from __future__ import annotations

from dataclasses import dataclass, field

from ..errors import ConfigError
from .schema import Section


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
    bias_rounds: int = 6          # noise-bias correction rounds (0: off; docs "Noise bias")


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


def parse_identify(sec: Section) -> IdentCfg:
    """``identify: {seed, pso, rigid_body, ripple, friction_static, friction_dynamic, validate}``."""
    d = IdentCfg()
    pso = sec.sub("pso", doc="the particle-swarm search of [Z] 2.5")
    rb, rp, fs, fd, va = (sec.sub(k, doc=d) for k, d in (
        ("rigid_body", "open-loop command steps in one direction ([Z] 2.4): inertia, viscous, Coulomb"),
        ("ripple", "constant-speed jogs under the position loop at several loads ([Z] 2.3): force ripple"),
        ("friction_static", "constant-speed runs at log-spaced speeds of both signs ([Z] 2.5): static friction map"),
        ("friction_dynamic", "a slow open-loop sinusoid about the break-away force ([Z] 2.5): sigma0, sigma1"),
        ("validate", "the closed-loop check of [Z] 2.6: a step and a sine under a PD loop")))
    loads = rp.raw("loads_frac", list(d.ripple.loads_frac), doc="the load of each jog, fraction of force_max")
    if (not isinstance(loads, list) or not loads
            or any(isinstance(x, bool) or not isinstance(x, (int, float)) or not 0 <= x <= 0.9 for x in loads)):
        raise ConfigError(f"{rp.path}.loads_frac: expected a non-empty list of numbers in [0, 0.9], got {loads!r}")
    out = IdentCfg(
        seed=sec.num("seed", d.seed, lo=0, hi=2**32 - 1, integer=True,
            doc="seed of the excitations' and the swarm's random numbers"),
        pso_swarm=pso.num("swarm", d.pso_swarm, lo=2, hi=10000, integer=True, doc="particles"),
        pso_iters=pso.num("iters", d.pso_iters, lo=1, hi=100000, integer=True, doc="iterations"),
        rigid_body=RigidBodyCfg(
            direction=-1 if rb.choice("direction", ("negative", "positive"), "negative",
                doc="the direction of the open-loop command steps") == "negative" else 1,
            accel_frac=rb.num("accel_frac", 0.5, lo=0.01, hi=1.0, doc="the steps accelerate at this fraction of amax"),
            v_min=rb.num("v_min_mm_s", 10.0, lo=0, lo_open=True,
                doc="slower samples (Stribeck, pre-sliding) are left out of the fit, mm/s"),
            strokes=rb.num("strokes", 3, lo=1, hi=100, integer=True, doc="strokes across the travel")),
        ripple=RippleCfg(speed=rp.num("speed_mm_s", 4.0, lo=0, lo_open=True, doc="the jogs' constant speed, mm/s"),
                         loads_frac=tuple(float(x) for x in loads)),
        friction_static=StaticCfg(
            speeds=fs.num("speeds", 20, lo=4, hi=200, integer=True,
                doc="constant-speed runs in all, half of each sign"),
            v_min=fs.num("v_min_mm_s", 0.2, lo=0, lo_open=True, doc="slowest run, mm/s"),
            v_max=fs.num("v_max_mm_s", 25.0, lo=0, lo_open=True, doc="fastest run, mm/s"),
            bias_rounds=fs.num("bias_rounds", 6, lo=0, hi=50, integer=True,
                doc="noise-bias correction rounds (0: off)")),
        friction_dynamic=DynamicCfg(
            amplitude_frac=fd.num("amplitude_frac", 0.9, lo=0.1, hi=3.0,
                doc="the sinusoid's amplitude, fraction of the break-away force a0 + a1"),
            freq_hz=fd.num("freq_hz", 1.0, lo=0, hi=100, lo_open=True, doc="its frequency, Hz"),
            cycles=fd.num("cycles", 3, lo=1, hi=1000, integer=True, doc="its cycles")),
        validate=ValidateCfg(
            step_mm=va.num("step_mm", -4.0, lo=-1e4, hi=1e4, doc="the closed-loop step, mm"),
            sine_mm=va.num("sine_mm", 5.0, lo=0, hi=1e4, doc="the closed-loop sine's amplitude, mm"),
            sine_hz=va.num("sine_hz", 0.4, lo=0, hi=100, lo_open=True, doc="its frequency, Hz"),
            omega_1_s=va.num("omega_1_s", 125.66, lo=0, hi=1e5, lo_open=True,
                doc="closed-loop natural frequency of the PD loop, rad/s"),
            zeta=va.num("zeta", 0.7, lo=0, hi=5, lo_open=True, doc="its damping ratio")),
    )
    for s in (pso, rb, rp, fs, fd, va, sec):
        s.done()
    if out.friction_static.v_min >= out.friction_static.v_max:
        raise ConfigError(f"identify.friction_static.v_min_mm_s: {out.friction_static.v_min:g} must be below "
                          f"v_max_mm_s = {out.friction_static.v_max:g}")
    return out
