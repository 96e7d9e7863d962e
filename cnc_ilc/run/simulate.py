"""One run of a program: reference → servo simulation (or LinuxCNC's planner restated, then the
servo simulation) → contour errors, measured by :mod:`cnc_ilc.contour.measure`.

The result is a :class:`~cnc_ilc.contour.measure.RunResult` with its arrays, its metrics ([L] §IV.A:
MAX and RMS of ε_p and ε_o over the whole path) and ``to_csv``.
"""

from __future__ import annotations

import numpy as np

from ..config import Config
from ..contour.estimate import WINDOW_MM
from ..contour.measure import ContourRun, RunResult, measure_contour
from ..gcode import Program
from ..machine.kinematics import Machine
from ..notices import not_settled
from ..reference.feed import ContourRef, Reference, build_reference
from ..servo.loop import frenet_frames, simulate


def contour_frames(c: ContourRef, cfg: Config) -> np.ndarray | None:
    """The Frenet frames (K, 9) of a contour's tool-tip spline at its samples, in workpiece frame
    (for the contouring controllers that use them; None otherwise)."""
    from ..servo.controllers import REGISTRY

    if cfg.kinematics.five_axis or not REGISTRY[cfg.controller.type].kinematics:
        return None
    from ..reference.spline import bern, ppoly

    sp = c.spline
    u = np.clip(ppoly(sp.u_of_s, np.clip(c.s, 0.0, sp.length)), 0.0, sp.u_knots[-1])

    return frenet_frames(bern(sp.pos.derivative(1), u), bern(sp.pos.derivative(2), u))


def run_program(program: Program, cfg: Config, machine: Machine | None = None,
                progress=None, original: Reference | None = None,
                ref: Reference | None = None) -> RunResult:
    """Simulate a program on the configured machine and measure its contour errors.

    Parameters
    ----------
    program : Program
        What the controller runs (the original or a compensated program).
    cfg : Config
    machine : Machine, optional
    progress : callable(int), optional
        Called with servo periods done; the total is about
        ``reference.cycle_time_s / servo_period``.
    original : Reference, optional
        The desired path to measure against (default: the program's own).
        Learning always measures against the original program's path.
    ref : Reference, optional
        The program's own reference, if already built.
    """
    machine = machine or Machine(cfg.kinematics)
    ref = ref or build_reference(program, cfg, machine)
    if cfg.feed.planner == "linuxcnc" and ref.contours:
        from ..linuxcnc.planned import predicted_run

        return predicted_run(program, cfg, machine, ref, original, progress)
    if not ref.contours:
        from ..errors import GcodeError

        raise GcodeError(program.path, 0, "no feed move (G01) moves the tool tip: nothing to "
                                          "simulate")
    desired = original or ref
    if len(desired.contours) != len(ref.contours):
        from ..errors import CncIlcError

        raise CncIlcError("the program and the original have different numbers of contours")
    runs = []
    steps = 0
    warnings = list(ref.warnings)
    for c, d in zip(ref.contours, desired.contours, strict=False):
        run, n_steps, settled = simulate_contour(c, d, cfg, machine, c.index, progress,
                                                 (program.iteration, 0))
        steps += n_steps
        if not settled:
            warnings.append(not_settled(c.index, cfg.sim.settle_max))
        runs.append(run)
    return RunResult(program, cfg, desired, runs, steps, warnings)


def simulate_contour(c: ContourRef, d: ContourRef, cfg: Config, machine: Machine, k: int,
                     progress=None, run: tuple[int, int] = (0, 0)) -> tuple[ContourRun, int, bool]:
    """Simulate contour ``c`` (noise stream ``k``, its index in the program, of the run ``run``: the
    program's iteration and which run of it, see :func:`~cnc_ilc.servo.loop.run_key`) and measure it
    against ``d``: (run, sub-steps, settled). One contour of every path: in-process, streamed, or on a
    worker."""
    from ..servo.loop import run_key

    key = run_key(*run) if cfg.sim.noise else None       # every program run its own noise
    arrive = c.approach_dir if cfg.sim.start == "approach" else None
    sim = simulate(c.q, cfg, progress=progress, rng_offset=k, frames=contour_frames(c, cfg), run_key=key,
                   arrive=arrive)
    run = measure_contour(d, sim.q_act, sim.q_ref, machine, WINDOW_MM, ran=c)
    run.saturated = sim.saturated
    run.frame_cost = sim.frame_cost
    return run, sim.steps, sim.settled

