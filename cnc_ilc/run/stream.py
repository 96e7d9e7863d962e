"""A run in constant memory: contour by contour, the trace written as it is produced.

``run`` on an hour-long program holds one contour at a time (``jobs`` at a
time on workers): each contour's reference is built, simulated and measured,
its trace rows are appended to the output and it is reduced to its
:class:`~cnc_ilc.run.simulate.ContourStats`; nothing else is kept. Workers build their
contour's reference themselves from a :class:`ContourJob` (the contour's
knots, feeds and line numbers), so neither the program nor the references
travel between processes.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
from pathlib import Path

import numpy as np

from ..config import Config
from ..contour.measure import RunResult, contour_stats
from ..gcode import Program
from ..gcode.jobs import ContourJob, job_of
from ..io import atomic_output
from ..machine.kinematics import Machine
from ..notices import not_settled, skipped
from ..reference.feed import Reference, contour_reference
from ..units import display_scale
from .simulate import simulate_contour


def learn_job(task):
    """One contour of a learning pass (see :func:`cnc_ilc.ilc.compensate.learning_pass`), in any process."""
    from .parallel import machine_for

    oj, cj, cfg, method, alpha, what, model, iteration, floor, refs = task
    return learn_contour(oj, cj, cfg, machine_for(cfg.kinematics), method, alpha, what, model, iteration,
                         floor, refs)


def learn_contour(oj: ContourJob, cj: ContourJob, cfg: Config, machine: Machine, method: str, alpha: float,
                  what: str, model: Config | None = None, iteration: int = 0, floor: bool = False,
                  refs=None):
    """Run program K's contour (K = ``iteration``), measure it against the original's, learn program
    K+1's blocks. With ``floor`` (and noise on) the contour is run a second time, with the noise of
    another run of the same program (``repeat`` 1), and its stats carry the two runs' difference
    (:func:`~cnc_ilc.contour.floor.runs_part`).

    ``cj`` None: program K is the original (``oj``), whose reference is then built once.
    ``refs``: a :class:`~cnc_ilc.reference.store.ReferenceStore` of the original's references (built
    in the loop's first pass, read back in the others); None builds it here.

    Returns (k, stats, ContourText, steps, warnings, duration); stats and text are None for a
    contour whose feed moves do not move the tool tip; text is the LimitError when the learned
    blocks would break a travel or clamp limit.
    """
    from ..ilc.laws import contour_text, learned_state_contour, update_contour

    o = contour_reference(oj, oj.k, cfg, machine) if refs is None else refs.get(oj, cfg, machine)
    c = o if cj is None else contour_reference(cj, cj.k, cfg, machine)
    cj = oj if cj is None else cj
    if o is None or c is None:
        line = oj.lines[oj.block_idx[0]]
        return oj.k, None, None, 0, [skipped(line)], 0.0
    run, steps, warn = _run_contour(cj, c, o, cfg, machine)
    part = None
    if floor and cfg.sim.noise:
        from ..contour.floor import runs_part

        again, more, _ = _run_contour(dataclasses.replace(cj, repeat=1), c, o, cfg, machine)
        steps += more
        part = runs_part(run, again)
    from ..errors import LimitError

    try:
        from ..ilc.laws import LearnContext

        ctx = LearnContext(oj, oj.k, o, machine, (model or cfg).noise_free(), iteration)
        state = update_contour(method, learned_state_contour(method, o, c), run, cfg, alpha, ctx)
        text = contour_text(method, oj, o, state, cfg, machine, what)
    except LimitError as exc:
        # program K+1 would break a limit: reported after the pass, once the divergence guard has
        # seen program K's run (a diverging run is stopped by the guard, not by the limit)
        text = exc
    st = contour_stats(run, cfg)
    if part is not None:
        st.floor = part
    return oj.k, st, text, steps, warn, float(c.t[-1])


def _run_contour(job: ContourJob, c, desired, cfg: Config, machine: Machine, progress=None):
    """Check, simulate and measure one built contour: (ContourRun, sub-steps, warnings).
    ``progress``: called with the servo periods simulated, as the simulation goes."""
    from ..machine.limits import check_reference_travel

    check_reference_travel(job, c, cfg)
    run, steps, settled = simulate_contour(c, desired, cfg, machine, job.k, progress,
                                           run=(job.iteration, job.repeat))
    warn = list(c.plan.warnings)
    if not settled:
        warn.append(not_settled(job.k, cfg.sim.settle_max))
    return run, steps, warn


def run_job(job: ContourJob, cfg: Config, machine: Machine, trace: bool, desired: ContourJob | None = None,
            progress=None):
    """Build, simulate and measure one contour: (k, stats, trace rows or None, steps, warnings, duration).

    ``desired``: the same contour of the original part program, to measure against (a compensated
    program's run is measured against the part, not against its own path). ``progress``: called
    with the servo periods simulated, as the simulation goes (in this process only)."""
    c = contour_reference(job, job.k, cfg, machine)
    o = c if desired is None else contour_reference(desired, desired.k, cfg, machine)
    if c is None or o is None:
        line = job.lines[job.block_idx[0]]
        return job.k, None, None, 0, [skipped(line)], 0.0
    run, steps, warn = _run_contour(job, c, o, cfg, machine, progress)
    rows = _trace_rows(run, cfg, cfg.joint_offset(job.tool)) if trace else None
    return job.k, contour_stats(run, cfg), rows, steps, warn, float(c.t[-1])


def _whole_program(program, cfg, machine, progress, trace, original) -> RunResult:
    """A run that is not split by contour (``feed.planner: linuxcnc`` simulates the whole program
    as LinuxCNC runs it): in memory, its trace written at the end."""
    from ..reference.feed import build_reference
    from .simulate import run_program

    orig = None if original is None else build_reference(original, cfg, machine)
    res = run_program(program, cfg, machine, progress=progress, original=orig)
    res.measured_against = original.path if original is not None else program.path
    if trace is not None:
        Ts = cfg.feed.servo_period
        with atomic_output(trace, (program.path,), suffix=".csv") as tmp, \
                open(tmp, "w", encoding="utf-8", newline="\n") as fh:
            fh.write(",".join(res.trace_columns()) + "\n")
            t0 = 0.0
            for i, c in enumerate(res.contours):
                rows = _trace_rows(c, cfg, cfg.joint_offset(program.contour_tool(c.ref.index)))
                block = np.column_stack([np.full(len(rows), i), rows[:, :1] + t0, rows[:, 1:]])
                np.savetxt(fh, block, fmt=["%d"] + ["%.12g"] * (block.shape[1] - 1), delimiter=",")
                t0 += rows[-1, 0] + Ts
    return res


def _worker(task, progress=None):
    from .parallel import machine_for

    job, cfg, trace, desired = task
    return run_job(job, cfg, machine_for(cfg.kinematics), trace, desired, progress)


def _trace_rows(c, cfg: Config, off: np.ndarray) -> np.ndarray:
    """One contour's trace rows; the joint columns are the machine's (+ the tool length ``off``)."""
    sc = display_scale(cfg.axis_names)
    return np.column_stack([c.t, c.s, c.Pd, c.Od, c.Pa, c.Oa, (c.q_ref + off) * sc, (c.q_act + off) * sc,
                            c.err.eps_p * 1e3, c.err.eps_o])


def ordered_map(fn, tasks, jobs: int):
    """fn(task) for every task, results in order: here, or on ``jobs`` workers with at most
    2 × jobs tasks in flight (so memory stays bounded by the contours being worked on)."""
    tasks = iter(tasks)
    if jobs <= 1:
        for t in tasks:
            yield fn(t)
        return
    from collections import deque

    from .parallel import pool

    ex = pool(jobs)
    pending: deque = deque()
    for t in tasks:
        pending.append(ex.submit(fn, t))
        if len(pending) >= 2 * jobs:
            break
    while pending:
        out = pending.popleft().result()
        nxt = next(tasks, None)
        if nxt is not None:
            pending.append(ex.submit(fn, nxt))
        yield out


#: points of plot curves kept over a whole streamed run (3 float64 each): past it they are halved
CURVE_BUDGET = 250_000


class StreamedRun:
    """Gathers a streamed pass's contours into a :class:`RunResult` with stats and no arrays.

    The plot curves of all contours stay under ``CURVE_BUDGET`` points: past it every curve is halved
    (a running total, so the check costs nothing per contour).
    """

    def __init__(self, program: Program, cfg: Config):
        from ..reference.feed import rapid_time

        self.result = RunResult(program, cfg, Reference([], rapid_time(program, cfg), []), [], 0, [], stats=[])
        self.duration = 0.0
        self._points = 0

    def add(self, st, steps: int, warn: list[str], duration: float) -> bool:
        """Take one contour's outcome; False for a contour that was skipped (no stats)."""
        from ..contour.measure import _decimate

        r = self.result
        r.warnings += warn
        if st is None:
            return False
        r.stats.append(st)
        r.sim_steps += steps
        self.duration += duration
        self._points += len(st.curve[0])
        if self._points > CURVE_BUDGET:
            for s in r.stats:
                if len(s.curve[0]) > 16:
                    s.curve = _decimate(*s.curve, n=len(s.curve[0]) // 2)
            self._points = sum(len(s.curve[0]) for s in r.stats)
        return True

    def finish(self) -> RunResult:
        from ..errors import GcodeError

        r = self.result
        if not r.stats:
            raise GcodeError(r.program.path, 0, "no feed move (G01) moves the tool tip: nothing to simulate")
        r.reference = Reference([], r.reference.rapid_time_s, [], unsampled_time_s=self.duration)
        return r


def stream_program(program: Program, cfg: Config, machine: Machine | None = None, progress=None,
                   jobs: int = 1, trace: str | Path | None = None, original: Program | None = None) -> RunResult:
    """Simulate and measure a program contour by contour, in memory bounded by one contour per job.

    Parameters
    ----------
    trace : path, optional
        The trace CSV (the columns of :meth:`RunResult.trace_columns`), written as the contours
        finish, to a temporary file renamed at the end.

    Returns
    -------
    RunResult
        With ``stats`` and no contour arrays; the same metrics as :func:`~cnc_ilc.run.simulate.run_program`.

    ``original``: the part program to measure against (for a compensated program; its contours
    pair with the program's one to one).
    """
    from ..machine.limits import check_contour_pairs, check_travel

    machine = machine or Machine(cfg.kinematics)
    check_travel(program, cfg, machine)
    if original is not None:
        check_contour_pairs(program.path, len(program.contours), original.path, len(original.contours))
    if cfg.feed.whole_program:
        return _whole_program(program, cfg, machine, progress, trace, original)
    acc = StreamedRun(program, cfg)
    result = acc.result
    result.measured_against = original.path if original is not None else program.path
    tasks = ((job_of(program, k), cfg, trace is not None, job_of(original, k) if original is not None else None)
             for k in range(len(program.contours)))
    Ts = cfg.feed.servo_period
    with contextlib.ExitStack() as stack:
        fh = None
        if trace is not None:
            tmp = stack.enter_context(atomic_output(trace, (program.path,), suffix=".csv"))
            fh = stack.enter_context(open(tmp, "w", encoding="utf-8", newline="\n"))
            fh.write(",".join(result.trace_columns()) + "\n")
        t0 = 0.0
        jobs = jobs if len(program.contours) > 1 else 1
        # in this process, the bar moves with the servo samples; on workers, contour by contour
        by_sample = jobs == 1 and progress is not None
        worker = functools.partial(_worker, progress=progress) if by_sample else _worker
        for _k, st, rows, steps, warn, dur in ordered_map(worker, tasks, jobs):
            if not acc.add(st, steps, warn, dur):
                continue
            if fh is not None:
                i = len(result.stats) - 1
                block = np.column_stack([np.full(len(rows), i), rows[:, :1] + t0, rows[:, 1:]])
                np.savetxt(fh, block, fmt=["%d"] + ["%.12g"] * (block.shape[1] - 1), delimiter=",")
                t0 += rows[-1, 0] + Ts
            if progress is not None and not by_sample:
                progress(round(dur / Ts))
        acc.finish()
    return result
