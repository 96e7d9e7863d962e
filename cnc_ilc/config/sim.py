"""The ``sim`` section: the servo simulation's step, settling, noise and force disturbances."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from ..errors import ConfigError
from .feed import FeedCfg
from .schema import Section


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


def parse_sim(sm: Section, kin, feed: FeedCfg) -> SimCfg:
    """The ``sim`` section, its ``noise`` and its ``disturbances``; the substep must divide the servo period."""
    nz = sm.sub("noise", doc="non-repeating terms: encoder noise and a drive force disturbance")
    sim = SimCfg(
        substep=sm.num("substep_s", 1e-4, lo=1e-7, hi=1e-3,
            doc="drive and plant integration step, s; divides the servo period"),
        settle_tol=sm.num("settle_tol_mm", 1e-4, lo=0, lo_open=True,
            doc="the axes have settled within this, mm (rotary: 1/100 of it in rad)"),
        settle_max=sm.num("settle_max_s", 2.0, lo=0, hi=60,
            doc="the longest run-out after the last reference sample, s"),
        noise=nz.flag("enabled", False, doc="the noise terms on; every term below is off without it"),
        noise_std_mm=nz.num("std_mm", 0.0, lo=0, hi=1, doc="encoder noise of linear axes, mm RMS"),
        noise_std_rad=nz.num("std_rad", 0.0, lo=0, hi=0.1, doc="encoder noise of rotary axes, rad RMS"),
        seed=nz.num("seed", 0, lo=0, hi=2**32 - 1, integer=True,
            doc="seed of every random term: a run is reproducible from it"),
        noise_force_std=nz.num("force_std", 0.0, lo=0, hi=1e4,
            doc="drive force disturbance of linear axes, N RMS (force unit)"),
        noise_torque_std=nz.num("torque_std", 0.0, lo=0, hi=1e4,
            doc="drive torque disturbance of rotary axes, N*m RMS"),
        noise_bandwidth_hz=nz.num("bandwidth_hz", 50.0, lo=0, hi=1e4, lo_open=True,
            doc="first-order bandwidth of that disturbance, Hz"),
    )
    nz.done()
    sim = dataclasses.replace(sim, disturbances=_disturbances(sm.raw("disturbances", [],
        doc="[{axis, start_s, end_s, force}]: force steps on a drive, force unit, times from the contour"
            " start, s"), kin.axes),
                              start=sm.choice("start", ("rest", "approach"), "rest",
                                  doc="how a contour's axes start: at rest, unloaded, or loaded by the approach "
                                      "move"))
    sm.done()
    if sim.substep > feed.servo_period:
        raise ConfigError(
            f"sim.substep_s: {sim.substep:g} is out of range; allowed (0, feed.servo_period_s = {feed.servo_period:g}]")
    ratio = feed.servo_period / sim.substep
    if abs(ratio - round(ratio)) > 1e-9:
        raise ConfigError(
            f"sim.substep_s: {sim.substep:g} must divide feed.servo_period_s = {feed.servo_period:g} exactly")
    return sim


def _disturbances(raw, axes) -> tuple[StepDisturbance, ...]:
    """``sim.disturbances: [{axis, start_s, end_s, force}]``."""
    if raw is None:
        return ()
    if not isinstance(raw, list):
        raise ConfigError("sim.disturbances: expected a list of {axis, start_s, end_s, force}")
    out = []
    for i, row in enumerate(raw):
        sec = Section(row, f"sim.disturbances[{i}]")
        d = StepDisturbance(axis=sec.choice("axis", axes, doc="the axis whose drive the step acts on"),
                            start_s=sec.num("start_s", lo=0, doc="the step's start after the contour's, s"),
                            end_s=sec.num("end_s", lo=0, doc="its end, s"),
                            force=sec.num("force", lo=-1e9, hi=1e9, doc="its force, the axis's force unit"))
        sec.done()
        if d.end_s <= d.start_s:
            raise ConfigError(f"sim.disturbances[{i}].end_s: {d.end_s:g} must be after start_s = {d.start_s:g}")
        out.append(d)
    return tuple(out)
