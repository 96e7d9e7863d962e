"""``compensate --linuxcnc``: every iteration's program run on LinuxCNC instead of the simulator.

The simulator (:func:`cnc_ilc.ilc.compensate.learning_pass`) and LinuxCNC are two implementations of
one step, "run program K and give me its pass": here program K runs on the LinuxCNC machine, its
log is kept beside the programs (``<stem>.iter<K>.linuxcnc.csv``), is measured against the
original by position (:func:`cnc_ilc.contour.logs.measure_log`), and program K+1 is learned from it by the
same laws, clamps and checks.
"""

from __future__ import annotations

from pathlib import Path

from ..errors import LimitError


class LogRunner:
    """One iteration of ``compensate`` from a run measured as a log: the program run (by
    :meth:`measured`), measured against the original by position, and program K+1 learned from it
    by the same laws, clamps and checks as the simulator's :func:`~cnc_ilc.ilc.compensate.learning_pass`.
    The original's reference is the same at every iteration: it is built once."""

    def __init__(self):
        self._orig: tuple | None = None          # (original program, its reference)

    def original_reference(self, lp):
        from ..reference.feed import build_reference

        if self._orig is None or self._orig[0] is not lp.original:
            self._orig = (lp.original, build_reference(lp.original, lp.cfg, lp.machine))
        return self._orig[1]

    def measured(self, lp, cur_ref, orig_ref):
        """The :class:`~cnc_ilc.contour.measure.RunResult` of program ``lp.current``, against ``orig_ref``."""
        raise NotImplementedError

    def model_config(self, lp):
        """The config a model law simulates: ``--model-config`` / ``--model-set``, else the machine's."""
        return lp.model or lp.cfg

    def __call__(self, lp):
        """Program ``lp.current`` (iteration ``lp.k``) run, measured, learned from: a
        :class:`~cnc_ilc.ilc.passes.Pass` like the simulator's."""
        from ..contour.measure import contour_stats
        from ..gcode.jobs import job_of
        from ..ilc.laws import LearnContext, contour_text, learned_state_contour, update_contour
        from ..ilc.passes import Pass, TextSpool, for_run
        from ..machine.limits import check_contour_pairs, check_travel
        from ..reference.feed import build_reference
        from ..run.stream import StreamedRun

        cfg, machine, method = lp.cfg, lp.machine, lp.method
        if lp.current is lp.original:
            check_travel(lp.current, cfg, machine)
        check_contour_pairs(lp.current.path, len(lp.current.contours), lp.original.path, len(lp.original.contours))
        orig_ref = self.original_reference(lp)
        cur_ref = orig_ref if lp.current is lp.original else build_reference(lp.current, cfg, machine)
        run = self.measured(lp, cur_ref, orig_ref)
        what = f"iteration {lp.k} ({method})"
        text_cfg = for_run(cfg, run)      # these runs include each approach: ilc.start auto learns the starts
        acc = StreamedRun(lp.current, cfg)
        texts = TextSpool()
        error = None
        model = for_run(self.model_config(lp).noise_free(), run)
        for o, c, rc in zip(orig_ref.contours, cur_ref.contours, run.contours, strict=True):
            ctx = LearnContext(job_of(lp.original, o.index), o.index, o, machine, model, lp.k, lp.original, orig_ref)
            try:
                state = update_contour(method, learned_state_contour(method, o, c), rc, cfg, lp.alpha, ctx)
                texts.add(o.index, contour_text(method, lp.original, o, state, text_cfg, machine, what))
            except LimitError as exc:
                error = error or exc
            acc.add(contour_stats(rc, cfg), run.sim_steps if c is cur_ref.contours[0] else 0, [], float(c.t[-1]))
        res = acc.finish()
        res.warnings = list(run.warnings)
        res.from_log, res.planner, res.log_cycle_s = run.from_log, run.planner, run.log_cycle_s
        res.with_approach = run.with_approach
        return Pass(res, texts, error)


class LinuxcncRunner(LogRunner):
    """Runs each iteration on the LinuxCNC machine ``ini`` (written by ``cncilc linuxcnc config``)."""

    def __init__(self, ini: Path, timeout_s: float = 3600.0):
        super().__init__()
        self.ini, self.timeout_s = ini, timeout_s

    def model_config(self, lp):
        """A model law's model on LinuxCNC: the config's plant under LinuxCNC's planner restated
        (``feed.planner: linuxcnc``), the loop the programs run in, unless ``--model-config`` or
        ``--model-set`` name one (or the program is in tcp coordinates, which it does not predict).
        Measured, model-silc after 3 runs on LinuxCNC, ε_p RMS: the saddle 58.7 % with cncilc's own
        planner as the model, 81.2 % with LinuxCNC's; the butterfly 74.7 % and 88.3 %."""
        import dataclasses

        if lp.model is not None or lp.original.coords != "axis":
            return super().model_config(lp)
        return dataclasses.replace(lp.cfg, feed=dataclasses.replace(lp.cfg.feed, planner="linuxcnc"))

    def log_path(self, lp) -> Path:
        """Where iteration K's log goes: beside its program."""
        return lp.out_dir / f"{lp.src.stem}.iter{lp.k}.linuxcnc.csv"

    def measured(self, lp, cur_ref, orig_ref):
        from ..contour.logs import measure_log
        from .runner import run_program

        lp.out_dir.mkdir(parents=True, exist_ok=True)
        log = self.log_path(lp)
        run_program(lp.current.path, self.ini, log, self.timeout_s, protect=(lp.src,))
        return measure_log(lp.current, cur_ref, orig_ref, str(log), lp.cfg, lp.machine)


class PredictedRunner(LogRunner):
    """``feed.planner: linuxcnc`` in ``compensate``: each iteration run as LinuxCNC would run it,
    predicted (:func:`.planned.predicted_run`), in the simulator."""

    def measured(self, lp, cur_ref, orig_ref):
        from .planned import predicted_run

        return predicted_run(lp.current, lp.cfg, lp.machine, cur_ref, orig_ref)
