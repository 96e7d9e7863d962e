"""``compensate --linuxcnc``: every iteration's program run on LinuxCNC instead of the simulator.

The simulator (:func:`cnc_ilc.compensate.learning_pass`) and LinuxCNC are two implementations of
one step, "run program K and give me its pass": here program K runs on the LinuxCNC machine, its
log is kept beside the programs (``<stem>.iter<K>.linuxcnc.csv``), is measured against the
original by position (:func:`cnc_ilc.logs.measure_log`), and program K+1 is learned from it by the
same laws, clamps and checks.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from ..errors import LimitError


@dataclass(frozen=True)
class LinuxcncRunner:
    """Runs each iteration on the LinuxCNC machine ``ini`` (written by ``cncilc linuxcnc config``)."""

    ini: Path
    timeout_s: float = 3600.0

    def log_path(self, lp) -> Path:
        """Where iteration K's log goes: beside its program."""
        return lp.out_dir / f"{lp.src.stem}.iter{lp.k}.linuxcnc.csv"

    def __call__(self, lp):
        """Program ``lp.current`` (iteration ``lp.k``) run on LinuxCNC, measured, learned from: a
        :class:`~cnc_ilc.compensate.Pass` like the simulator's."""
        from ..compensate import Pass, TextSpool, learned_state_contour
        from ..feed import build_reference
        from ..ilc import contour_text, update_contour
        from ..laws import LearnContext
        from ..limits import check_contour_pairs, check_travel
        from ..logs import measure_log
        from ..run import contour_stats
        from ..stream import StreamedRun, job_of
        from .runner import run_program

        cfg, machine, method = lp.cfg, lp.machine, lp.method
        if lp.current is lp.original:
            check_travel(lp.current, cfg, machine)
        check_contour_pairs(lp.current.path, len(lp.current.contours), lp.original.path, len(lp.original.contours))
        lp.out_dir.mkdir(parents=True, exist_ok=True)
        log = self.log_path(lp)
        run_program(lp.current.path, self.ini, log, self.timeout_s, protect=(lp.src,))
        orig_ref = build_reference(lp.original, cfg, machine)
        cur_ref = build_reference(lp.current, cfg, machine)
        run = measure_log(lp.current, cur_ref, orig_ref, str(log), cfg, machine)
        what = f"iteration {lp.k} ({method})"
        acc = StreamedRun(lp.current, cfg)
        texts = TextSpool()
        error = None
        for o, c, rc in zip(orig_ref.contours, cur_ref.contours, run.contours, strict=True):
            ctx = LearnContext(job_of(lp.original, o.index), o.index, o, machine, (lp.model or cfg).noise_free(), lp.k)
            try:
                state = update_contour(method, learned_state_contour(method, o, c), rc, cfg, lp.alpha, ctx)
                texts.add(o.index, contour_text(method, lp.original, o, state, cfg, machine, what))
            except LimitError as exc:
                error = error or exc
            acc.add(contour_stats(rc, cfg), 0, [], float(c.t[-1]))
        res = acc.finish()
        res.warnings = list(run.warnings)
        res.from_log = True
        return Pass(res, texts, error)
