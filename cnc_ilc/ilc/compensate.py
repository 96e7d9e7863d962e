"""The learning loop through G-code: ``cncilc compensate`` and ``cncilc learn``.

Each iteration starts from a *program*, never from hidden state: the learned
reference of iteration K is read back from program K (the original for K = 0)
at the original desired samples, the run of program K is measured against
the original desired path, one learning step is taken, and program K+1 is
written. ``learn`` does the same step with a measured controller log in place
of the simulation, so both commands write the same program from the same run.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

from .. import __version__
from ..config import Config
from ..contour.floor import AT_FLOOR_SE, NO_FLOOR, NoiseFloor
from ..contour.logs import measure_log
from ..contour.measure import Metrics, RunResult
from ..errors import CncIlcError, LimitError
from ..gcode import Program, read_program, render_lines, render_program
from ..gcode.programs import read
from ..gcode.reader import HEADER_LINES, header_iteration
from ..io import write_atomic, write_lines_atomic
from ..machine.kinematics import Machine
from ..reference.feed import Reference, build_reference
from ..reference.store import ReferenceStore
from ..run.parallel import trim_heap
from .laws import REGISTRY, check_model, contour_texts, learned_state, update
from .learned import KEPT_SLACK, check_written_corrections
from .passes import Pass, TextSpool, for_run

METRICS = ("eps_p_max_um", "eps_p_rms_um", "eps_o_max_rad", "eps_o_rms_rad")

#: with ``ilc.divergence: halve``, how often α is halved for a program that would break a limit
#: before the refusal stands (α / 1024)
LIMIT_HALVINGS = 10


def learning_pass(method: str, original: Program, current: Program, cfg: Config, machine: Machine,
                  alpha: float, k: int, jobs: int = 1, model: Config | None = None,
                  travel_checked: bool = False, floor: bool = False, refs=None) -> Pass:
    """Run program K contour by contour, measuring against the original and learning as it goes.

    Memory is bounded by the contours in flight: each contour's references, run and learned
    state are reduced to its stats and its replacement blocks before the next one.
    ``travel_checked``: program K's blocks were checked against the travel when it was written
    (:func:`~cnc_ilc.machine.limits.check_written_travel`), so the check is not made again. ``floor``: run
    every contour a second time with another noise realisation, for the noise floor
    (:mod:`~cnc_ilc.contour.floor`; the stats carry it). ``refs``: the loop's
    :class:`~cnc_ilc.reference.store.ReferenceStore` of the original's references (None: built here).
    """
    from ..gcode.jobs import job_of
    from ..machine.limits import check_contour_pairs, check_travel
    from ..run.stream import StreamedRun, learn_job, ordered_map

    if not travel_checked:
        check_travel(current, cfg, machine)
    check_contour_pairs(current.path, len(current.contours), original.path, len(original.contours))
    what = f"iteration {k} ({method})"
    same = current is original        # iteration 0 runs the original: its reference is built once
    tasks = ((job_of(original, i), None if same else job_of(current, i), cfg, method, alpha, what, model, k, floor,
              refs) for i in range(len(original.contours)))
    acc = StreamedRun(current, cfg)
    texts = TextSpool()
    error = None
    try:
        for i, st, text, steps, warn, dur in ordered_map(learn_job, tasks,
                                                         jobs if len(original.contours) > 1 else 1):
            if acc.add(st, steps, warn, dur):
                if isinstance(text, CncIlcError):
                    error = error or text
                else:
                    texts.add(i, text)
        return Pass(acc.finish(), texts, error)
    except BaseException:
        texts.close()
        raise


def file_sha256(path: str | Path) -> str:
    """sha256 (hex) of a file's bytes."""
    import hashlib

    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def header_lines(source: str, cfg: Config, method: str, alpha: float, k: int,
                 metrics: Metrics, source_sha256: str = "") -> list[str]:
    """The header of the program learned from the run of iteration ``k``: the program of
    iteration k+1 (k+1 learning updates), named ``<stem>.iter<k+1>.nc``."""
    return [
        f"cncilc {__version__}: compensated program, iteration {k + 1} after {k + 1} learning "
        f"update{'s' if k else ''}, method {method}, alpha {alpha:g}",
        f"source: {source}",
        *([f"source sha256: {source_sha256}"] if source_sha256 else []),
        f"config: {cfg.source} sha256 {cfg.sha256}",
        *([f"config overrides: {' '.join(cfg.overrides)}"] if cfg.overrides else []),
        f"controller: {cfg.controller.type}",
        f"not run when written: its run is iteration {k + 1}; learned from the run of iteration {k}: "
        f"eps_p MAX {metrics.eps_p_max_um:.4f} um, "
        f"RMS {metrics.eps_p_rms_um:.4f} um; eps_o MAX {metrics.eps_o_max_rad:.4e} rad, "
        f"RMS {metrics.eps_o_rms_rad:.4e} rad",
        _knots_line(cfg, method, k),
        *(["read by LinuxCNC's interpreter (gcode.interpreter: linuxcnc); written flattened: its moves only, "
           "mm, every offset applied"] if cfg.gcode.interpreter == "linuxcnc" else []),
    ]


def _knots_line(cfg: Config, method: str, k: int) -> str:
    """The header's line on the program's knots: placed within the tolerance, or program K's kept."""
    il = cfg.ilc
    if k > 0 and il.knots == "kept" and REGISTRY[method].keeps_knots:
        return (f"knots: program {k}'s kept, each moved by its correction, ilc.knots kept; a span split where "
                f"the learned reference leaves it by over {KEPT_SLACK * il.reduce_tol_um:g} um or "
                f"{KEPT_SLACK * il.reduce_tol_o_rad:g} rad")
    return f"knots: polyline within {il.reduce_tol_um:g} um and {il.reduce_tol_o_rad:g} rad of the learned reference"


def _header(path: str | Path) -> list[str]:
    """The leading lines of a program where cncilc writes its header ([] if it cannot be read)."""
    try:
        with open(path, encoding="utf-8", errors="replace") as fh:
            return [fh.readline() for _ in range(HEADER_LINES)]
    except OSError:
        return []


def compensated_source(path: str | Path) -> tuple[str, str] | None:
    """The source path and its sha256 named in a compensated program's header (None if the
    program is not one cncilc wrote, or predates the sha256 line)."""
    import re

    src = sha = None
    head = _header(path)
    if not any("cncilc" in ln and "compensated program" in ln for ln in head):
        return None
    for ln in head:
        m = re.fullmatch(r"\(\s*source:\s*(.*?)\s*\)\s*", ln)
        if m:
            src = m.group(1)
        m = re.fullmatch(r"\(\s*source sha256:\s*([0-9a-f]{64})\s*\)\s*", ln)
        if m:
            sha = m.group(1)
    return (src, sha) if src and sha else None


def original_of(program_path: str | Path, given: str | Path | None = None) -> Path | None:
    """The original part program a run of ``program_path`` is measured against.

    A compensated program (its header names its source and the source's sha256) is measured
    against that source: found as written, or beside the compensated program. ``given``
    (``--original``) names it explicitly. A plain program with no ``given`` is its own original
    (None).

    Raises
    ------
    CncIlcError
        The source cannot be found, or its sha256 is not the one in the header.
    """
    prov = compensated_source(program_path)
    if given is not None:
        if prov is not None and file_sha256(given) != prov[1]:
            raise CncIlcError(f"{given}: its sha256 is not that of {program_path}'s source ({prov[0]}, "
                              f"sha256 {prov[1][:16]}…): not the original of this program")
        return Path(given)
    if prov is None:
        return None
    src, sha = prov
    here = Path(program_path).parent
    for cand in (Path(src), here / src, here / Path(src).name, here.parent / Path(src).name):
        if cand.is_file():
            if file_sha256(cand) != sha:
                raise CncIlcError(f"{program_path}: its source {cand} has changed since it was compensated "
                                  f"(sha256 {file_sha256(cand)[:16]}…, header {sha[:16]}…); give the "
                                  f"original with --original FILE")
            return cand
    raise CncIlcError(f"{program_path}: was compensated from {src}, which cannot be found; give it with "
                      f"--original FILE")


def next_program(method: str, original: Program, original_ref: Reference, current_ref: Reference,
                 run: RunResult, cfg: Config, machine: Machine, alpha: float, k: int,
                 model: Config | None = None) -> NextProgram:
    """Program K+1 learned from the run of program K: its text and the blocks it was rendered from."""
    from ..gcode.jobs import job_of
    from .laws import LearnContext

    states = learned_state(method, original_ref, current_ref)
    ctxs = [LearnContext(job_of(original, o.index), o.index, o, machine, (model or cfg).noise_free(), k)
            for o in original_ref.contours]
    states = update(method, states, run, cfg, alpha, ctxs)
    what = f"iteration {k} ({method})"
    texts = contour_texts(method, original, original_ref, states, cfg, machine, what)
    head = header_lines(original.path, cfg, method, alpha, k, run.metrics, file_sha256(original.path))
    return NextProgram(render_program(original, texts, head, cfg.decimals), texts)


@dataclass(frozen=True)
class NextProgram:
    """A learned program: ``text``, and ``texts`` {contour index: ContourText} it renders."""

    text: str
    texts: dict


@dataclass
class Iteration:
    """One row of the per-iteration table: the run of iteration ``iter`` and the
    learning rate of the update that followed it."""

    iter: int
    metrics: Metrics
    seconds: float
    alpha: float
    output: str | None = None

    def row(self) -> dict:
        return {"iter": self.iter, **{k: self.metrics[k] for k in METRICS},
                "alpha": self.alpha, "seconds": round(self.seconds, 3), "output": self.output}


@dataclass
class CompensateResult:
    """The outcome of ``compensate``: the table, the files written, and why it stopped."""

    program: str
    method: str
    alpha: float
    iterations: list[Iteration] = field(default_factory=list)
    outputs: list[str] = field(default_factory=list)
    best_iter: int = 0
    stop: str = "iterations done"
    curves: list = field(default_factory=list)
    warnings: list = field(default_factory=list)
    config_sha256: str = ""
    error: str = ""                 # the refusal that ended the run, if one did
    floor: NoiseFloor | None = None  # the non-repeating floor (noise on: a second run of iteration 0)

    def floor_row(self, it: Iteration) -> dict:
        """An iteration's floor figures: the floor, and the repeatable part of its RMS (µm, rad)."""
        f = self.floor or NO_FLOOR
        rp, ro = f.repeatable(it.metrics.eps_p_rms_um, it.metrics.eps_o_rms_rad)
        return {"eps_p_floor_um": f.eps_p_um, "eps_p_repeatable_um": rp,
                "eps_o_floor_rad": f.eps_o_rad, "eps_o_repeatable_rad": ro}

    @property
    def best_program(self) -> str:
        """The program whose run was the best iteration (the original for iteration 0)."""
        b = self.best_iter
        return self.program if b == 0 else self.iterations[b - 1].output

    def to_dict(self) -> dict:
        return {"method": self.method, "alpha": self.alpha,
                "iterations": [{**it.row(), **self.floor_row(it), "reduction_pct": self.reductions(it)}
                               for it in self.iterations],
                "noise_floor": self.floor.to_dict() if self.floor is not None else None,
                "outputs": self.outputs, "best_iter": self.best_iter,
                "best_program": self.best_program, "stop": self.stop,
                "warnings": self.warnings, "config_sha256": self.config_sha256,
                **({"error": self.error} if self.error else {})}

    def reductions(self, it: Iteration) -> dict:
        """% reduction of each metric from iteration 0."""
        m0 = self.iterations[0].metrics
        return {k: (100.0 * (1.0 - it.metrics[k] / m0[k]) if m0[k] else 0.0) for k in METRICS}

    def to_text(self) -> str:
        lines = [f"{self.program}: {self.method}, alpha {self.alpha:g}", "",
                 "iter   eps_p MAX um (-%)    eps_p RMS um (-%)    eps_o MAX rad (-%)     "
                 "eps_o RMS rad (-%)     time s   repeatable: eps_p um  eps_o rad"]
        for it in self.iterations:
            m = it.metrics
            r = self.reductions(it)
            fr = self.floor_row(it)
            lines.append(
                f"{it.iter:4d}  {m.eps_p_max_um:9.4f} ({r['eps_p_max_um']:5.1f})  "
                f"{m.eps_p_rms_um:9.4f} ({r['eps_p_rms_um']:5.1f})  "
                f"{m.eps_o_max_rad:10.4e} ({r['eps_o_max_rad']:5.1f})  "
                f"{m.eps_o_rms_rad:10.4e} ({r['eps_o_rms_rad']:5.1f})  {it.seconds:7.2f}"
                f"   {fr['eps_p_repeatable_um']:19.4f}  {fr['eps_o_repeatable_rad']:9.3e}")
        if self.floor is not None:
            lines += ["", self.floor.text()]
        lines += ["", f"stopped: {self.stop}", f"best iteration: {self.best_iter} "
                  f"(program {self.best_program})"]
        lines += [f"wrote {o}" for o in self.outputs]
        lines += [f"warning: {w}" for w in self.warnings]
        return "\n".join(lines)


@dataclass
class _Loop:
    """The state ``compensate`` carries from one iteration to the next, and its handlers.

    Per-run state, apart from the model (``cfg``, ``machine``) and the original program: the
    program iteration ``k`` runs (``current``), the learning rate ``alpha`` (halved by the guard),
    the best ε_p RMS so far, which the divergence guard compares against, and the result.
    """

    original: Program
    cfg: Config
    machine: Machine
    method: str
    jobs: int
    model: Config | None
    out_dir: Path
    src: Path
    src_sha: str
    res: CompensateResult
    alpha: float
    current: Program | None = None
    best_rms: float = math.inf
    k: int = 0
    halvings: list[str] = field(default_factory=list)
    #: what runs program k: None, the simulator (:func:`learning_pass`); else a callable of this
    #: loop that gives the same Pass (LinuxCNC: :class:`cnc_ilc.linuxcnc.loop.LinuxcncRunner`)
    runner: object | None = None
    #: the original's contour references, built in the first pass and read back in the others
    refs: ReferenceStore = field(default_factory=ReferenceStore)

    def step(self, iters: int, target_um: float | None, progress=None) -> bool:
        """One iteration: run program k, learn from it, write program k+1 (or refuse it, raising
        the :class:`LimitError`). True when the loop stops here (``res.stop`` says why); else
        program k+1 is the next to run."""
        t0 = time.perf_counter()
        ps = self.run()
        rec = self.record(ps)
        m = ps.run.metrics
        if self.diverged(m):
            if self.cfg.ilc.divergence == "stop":
                self.stop_diverged(ps, m)
                rec.seconds = time.perf_counter() - t0
                return True
            ps = self.halve(ps, rec)
        self.current = ps.run.program = None    # program k has run: freed before program k+1 is read back
        trim_heap()
        try:                                    # program k+1, or its refusal: nothing beyond a limit is written
            ps, out, nxt = self.settle(ps, rec)
        except LimitError as err:
            rec.seconds = time.perf_counter() - t0
            _refusal(self, err)
            raise
        m = ps.run.metrics
        del ps
        trim_heap()                   # the freed heap back to the system before the next peak
        rec.output = str(out)
        self.res.outputs.append(str(out))
        rec.seconds = time.perf_counter() - t0
        if progress is not None:
            progress(1)
        stop = self.stop_reason(m, iters, target_um)
        if stop:
            self.res.stop = stop
            return True
        self.current = nxt                      # as read back from its file before it was renamed
        self.k += 1
        return False

    def stop_reason(self, m: Metrics, iters: int, target_um: float | None) -> str:
        """Why the loop stops after run k ('' to go on): the target met, the noise floor reached, or
        the iterations done."""
        if target_um is not None and m.eps_p_max_um <= target_um:
            return f"target met: eps_p MAX {m.eps_p_max_um:.4f} <= {target_um:g} um"
        if self.at_floor(m):
            f = self.res.floor
            return (f"at the noise floor: eps_p RMS {m.eps_p_rms_um:.4f} um against its floor "
                    f"{f.eps_p_um:.4f} um, eps_o RMS {m.eps_o_rms_rad:.4e} against {f.eps_o_rad:.4e} rad, "
                    f"each within {AT_FLOOR_SE:g} standard errors of the floor")
        if self.k >= iters:
            return "iterations done"
        return ""

    def run(self) -> Pass:
        """Run program k and learn program k+1 from it."""
        if self.runner is not None:
            return self.runner(self)
        # every program but the original was read back and checked as it was written (write_next)
        first = self.k == 0 and self.current is self.original and self.res.floor is None
        return learning_pass(self.method, self.original, self.current, self.cfg, self.machine,
                             self.alpha, self.k, self.jobs, self.model,
                             travel_checked=self.current is not self.original,
                             floor=first and self.cfg.sim.noise, refs=self.refs)

    def record(self, ps: Pass) -> Iteration:
        """Iteration k's row, warnings and curve; the best iteration so far."""
        m = ps.run.metrics
        self.res.warnings += [w.prefixed(f"iteration {self.k}, {self.current.path}: ")
                              for w in ps.run.warnings]
        self.res.curves.append((f"iter {self.k}", *_curve(ps.run)))
        rec = Iteration(self.k, m, 0.0, self.alpha)
        self.res.iterations.append(rec)
        parts = [st.floor for st in ps.run.stats or [] if st.floor is not None]
        if parts and self.res.floor is None:
            self.res.floor = NoiseFloor.from_parts(parts, "a second run of iteration 0, another noise realisation")
        if m.eps_p_rms_um < self.best_rms:
            self.best_rms = m.eps_p_rms_um
            self.res.best_iter = self.k
        return rec

    def diverged(self, m: Metrics) -> bool:
        """ε_p RMS is more than 10 % above the best so far, and the guard is on.

        Against the best, not the previous iteration: a law that creeps up by a few per cent a run
        is caught as well (sILC on the butterfly with noise: 0.494, 0.508, 0.551, 0.597, 0.651 µm at
        iterations 9–13, each step +3 to +9 %).
        """
        return (self.k > 0 and self.cfg.ilc.divergence != "continue"
                and m.eps_p_rms_um > 1.1 * self.best_rms)

    def stop_diverged(self, ps: Pass, m: Metrics) -> None:
        ps.texts.close()
        self.res.stop = (f"divergence: eps_p RMS rose to {m.eps_p_rms_um:.4f} um at iteration {self.k}, "
                         f"more than 10 % above the best, {self.best_rms:.4f} um at iteration "
                         f"{self.res.best_iter}")

    def halve(self, ps: Pass, rec: Iteration, why: str = "") -> Pass:
        """Halve α and learn again from the best program so far (``ilc.divergence: halve``)."""
        self.alpha *= 0.5
        rec.alpha = self.alpha
        self.halvings.append(f"{self.k} (to {self.alpha:g}{why})")
        best = self.res.best_program
        self.current = self.original if self.res.best_iter == 0 else self.read(best)
        ps.texts.close()
        return self.run()

    def settle(self, ps: Pass, rec: Iteration) -> tuple[Pass, Path, Program]:
        """Write program k+1, or refuse it: (the pass written, its path, the program as written).

        Program k+1 may break a limit, either as learned (``ps.error``: a clamp or a travel, checked
        before rounding) or as written (its words, rounded, leave a travel: :meth:`write_next`).
        With ``halve``, α is halved (from the best program) while that brings it closer to the
        limit, at most :data:`LIMIT_HALVINGS` times; otherwise, or when halving does not help, the
        refusal stands. Nothing beyond a limit is ever written.

        A smaller step from the best program is closer to that program, which was within every
        limit when it was written. It does not help where the best program, as the law reads it
        back, is itself beyond the limit; then each halving asks for about as much, and the
        refusal stands at once.
        """
        allowed = LIMIT_HALVINGS if self.cfg.ilc.divergence == "halve" else 0
        tried, excess = 0, math.inf
        while True:
            if ps.error is None:
                try:
                    return (ps, *self.write_next(ps))
                except LimitError as err:
                    ps.error = err
            if tried >= allowed or ps.error.excess >= excess:
                break
            excess = ps.error.excess
            tried += 1
            ps = self.halve(ps, rec, ", the step broke a limit")
        ps.texts.close()
        if not tried:
            raise ps.error
        why = ("brings it no closer" if ps.error.excess >= excess
               else f"is still beyond it after {tried} halvings")
        raise LimitError(f"{ps.error}; alpha halved to {self.alpha:g} from the best program "
                         f"(iteration {self.res.best_iter}) {why}", ps.error.excess)

    def at_floor(self, m: Metrics) -> bool:
        """Run k is at the noise floor (``ilc.floor_stop``; iteration 0 never is)."""
        f = self.res.floor
        return (self.cfg.ilc.floor_stop and self.k > 0 and f is not None
                and f.at_floor(m.eps_p_rms_um, m.eps_o_rms_rad))

    def halving_note(self) -> str:
        """The stop reason's tail naming every halving of α ('' if there was none)."""
        return "; alpha halved at iteration " + ", ".join(self.halvings) if self.halvings else ""

    def write_next(self, ps: Pass) -> tuple[Path, Program]:
        """Write program k+1 (line by line; a long program's text is never held whole) and return
        it as read back from the file, which the next iteration runs.

        Raises
        ------
        LimitError
            The program as written (its words rounded to ``decimals``) leaves an axis's travel, or
            a knot's correction from the original exceeds ``ilc.total_clamp_*``; nothing is
            written (:func:`~cnc_ilc.machine.limits.check_written_travel`,
            :func:`~cnc_ilc.ilc.learned.check_written_corrections`).
        """
        from ..machine.limits import check_written_travel

        head = header_lines(self.original.path, for_run(self.cfg, ps.run), self.method, self.alpha, self.k,
                            ps.run.metrics, self.src_sha)
        out = self.out_dir / f"{self.src.stem}.iter{self.k + 1}.nc"     # the program iteration k+1 runs
        written = []

        def verify(tmp):
            prog = self.read(tmp, name=out)
            check_written_travel(prog, self.cfg, self.machine)
            check_written_corrections(prog, ps.texts, self.cfg, self.machine)
            written.append(prog)

        try:
            write_lines_atomic(out, render_lines(self.original, ps.texts, head, self.cfg.decimals),
                               protect=(self.src,), check=verify)
        finally:
            ps.texts.close()
        return out, written[0]

    def read(self, path: str | Path, name: str | Path | None = None) -> Program:
        """A written program, read back as arrays, with the original's coordinate mode (``name``:
        what messages call it, if not ``path``)."""
        prog = read_program(path, self.cfg.kinematics.axes, self.original.coords, compact=True,
                            home=self.cfg.home)
        return prog if name is None else dataclasses.replace(prog, path=str(name))


def out_dir_for(program_path: str | Path, out_dir: str | Path | None = None) -> Path:
    """Where ``compensate`` writes a program's iterations: ``out_dir``, else ``./<stem>.cncilc``."""
    return Path(out_dir) if out_dir is not None else Path(f"{Path(program_path).stem}.cncilc")


def compensate(program_path: str, cfg: Config, *, method: str | None = None,
               iters: int | None = None, alpha: float | None = None,
               out_dir: str | Path | None = None, target_um: float | None = None,
               coords: str | None = None, progress=None, jobs: int = 1,
               model: Config | None = None, runner=None) -> CompensateResult:
    """Learn a compensated program from repeated simulated runs.

    Iteration K runs program K (K = 0: the original; K > 0: ``<out_dir>/<stem>.iter<K>.nc``, K
    learning updates), measures it against the original desired path, and writes the program of
    iteration K+1, ``<stem>.iter<K+1>.nc`` (the last one written has not been run).
    Stops after ``iters`` (iterations 0 … iters), when ε_p MAX ≤ ``target_um``,
    or when ε_p RMS is more than 10 % above the best so far (then per ``ilc.divergence``: stop,
    halve α and go on from the best program, or continue: no guard, to measure a law's long-run
    behaviour).

    Raises
    ------
    LimitError
        A program would exceed an axis travel or the total correction clamp;
        that program is not written. With ``halve``, α is halved from the best program first, up
        to :data:`LIMIT_HALVINGS` times, and the refusal stands only if no smaller step fits.

    ``runner``: what runs each program instead of the simulator (see :attr:`_Loop.runner`).
    """
    method = method or cfg.ilc.method
    check_model(method, model)
    iters = cfg.ilc.iters if iters is None else iters
    alpha = cfg.ilc.alpha if alpha is None else alpha
    src = Path(program_path)
    if runner is None and cfg.feed.whole_program:         # its programs run whole, as LinuxCNC runs them
        from ..linuxcnc.loop import PredictedRunner

        runner = PredictedRunner()
    original = read(src, cfg, coords)
    lp = _Loop(original, cfg, Machine(cfg.kinematics), method, jobs, model,
               out_dir_for(src, out_dir), src,
               file_sha256(src), CompensateResult(str(src), method, alpha, config_sha256=cfg.sha256),
               alpha, current=original, runner=runner)
    try:
        while not lp.step(iters, target_um, progress):
            pass
    finally:
        lp.refs.close()
    lp.res.stop += lp.halving_note()
    _remove_stale(lp.out_dir, src.stem, len(lp.res.outputs))
    return lp.res


def _refusal(lp: _Loop, err: LimitError) -> None:
    """Close a run that ends in a refusal: the result so far rides on the error (``err.partial``:
    the CLI prints its table before the one-line error), and stale programs of a longer earlier run
    are removed, as at a normal end."""
    res = lp.res
    res.stop = f"refused at iteration {lp.k}: program {lp.k + 1} not written"
    res.error = str(err)
    res.stop += lp.halving_note()
    err.partial = res
    _remove_stale(lp.out_dir, lp.src.stem, len(res.outputs))


def _remove_stale(out_dir: Path, stem: str, n: int) -> None:
    """Delete cncilc's own ``<stem>.iter<K>.nc`` left by an earlier, longer run (K > n, the last
    written now), and an ``iter0`` of the earlier naming (it held the program of iteration 1)."""
    import re

    if not out_dir.is_dir():
        return
    for p in out_dir.glob(f"{stem}.iter*.nc"):
        m = re.fullmatch(re.escape(stem) + r"\.iter(\d+)\.nc", p.name)
        if m and (int(m.group(1)) > n or int(m.group(1)) == 0):
            try:
                head = p.read_text(encoding="utf-8", errors="replace")[:200]
            except OSError:
                continue
            if "compensated program, iteration" in head and "cncilc" in head:
                p.unlink()


def _curve(run: RunResult):
    from ..plot import run_curve

    _, s, ep, eo = run_curve(run)
    return s, ep, eo


def learn(original_path: str, current_path: str, trace_path: str, cfg: Config, out_path: str,
          method: str | None = None, alpha: float | None = None, coords: str | None = None,
          iteration: int | None = None, model: Config | None = None,
          second_log: str | None = None) -> tuple[str, RunResult]:
    """One learning step from a measured log of ``current`` run on a real machine.

    ``second_log``: a log of another run of the same program; the step still learns from
    ``trace_path``, and the run carries the noise floor the two logs measure (``run.floor``).

    Returns the text written to ``out_path`` and the measured run.
    """
    from ..gcode.reader import parse_text
    from ..machine.limits import check_contour_pairs, check_written_travel

    method = method or cfg.ilc.method
    check_model(method, model)
    alpha = cfg.ilc.alpha if alpha is None else alpha
    machine = Machine(cfg.kinematics)
    co = coords or cfg.coords
    original = read(original_path, cfg, co)
    current = read(current_path, cfg, co)
    orig_ref = build_reference(original, cfg, machine)
    cur_ref = build_reference(current, cfg, machine)
    check_contour_pairs(current_path, len(cur_ref.contours), original_path, len(orig_ref.contours))
    run = measure_log(current, cur_ref, orig_ref, trace_path, cfg, machine)
    if second_log is not None:
        run.floor = logs_floor(run, measure_log(current, cur_ref, orig_ref, second_log, cfg, machine),
                               trace_path, second_log)
    k = iteration if iteration is not None else _iteration_of(current_path)
    nxt = next_program(method, original, orig_ref, cur_ref, run, for_run(cfg, run), machine, alpha, k, model)
    text = nxt.text
    written = parse_text(text, str(out_path), cfg.kinematics.axes, co, compact_blocks=True, home=cfg.home)
    check_written_travel(written, cfg, machine)       # its words as rounded
    check_written_corrections(written, nxt.texts, cfg, machine)
    logs = (trace_path, *([second_log] if second_log else []))
    write_atomic(out_path, text, protect=(original_path, current_path, *logs))
    return text, run


def logs_floor(a: RunResult, b: RunResult, path_a: str, path_b: str) -> NoiseFloor:
    """The noise floor two logs of one program measure (:func:`~cnc_ilc.contour.floor.floor_of_runs`)."""
    from ..contour.floor import floor_of_runs

    return floor_of_runs(a.contours, b.contours, f"logs {path_a} and {path_b}")


def _iteration_of(path: str) -> int:
    """K of the program of iteration K: from cncilc's header ("compensated program, iteration K"),
    else from a name like ``saddle.iter3.nc``, else 0 (the original)."""
    import re

    for ln in _header(path):
        k = header_iteration(ln)
        if k is not None:
            return k
    m = re.search(r"\.iter(\d+)\.nc$", str(path))
    return int(m.group(1)) if m else 0
