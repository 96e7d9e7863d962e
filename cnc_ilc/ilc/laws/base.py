"""The interface every learning law implements: three functions on one contour."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass


@dataclass(frozen=True)
class LearningLaw:
    """A learning law, as ``compensate`` and ``learn`` use it (one contour at a time).

    Attributes
    ----------
    name : str
        The ``--method`` / ``ilc.method`` value.
    summary : str
        One line for ``--help`` and the docs.
    state : callable(o, c) -> ContourState
        The reference program K carries, on the original's desired samples (``o``: the original's
        :class:`~cnc_ilc.reference.feed.ContourRef`, ``c``: program K's).
    update : callable(state, run_c, cfg, alpha, ctx) -> ContourState
        One learning step from the run of program K (``run_c``: its
        :class:`~cnc_ilc.contour.measure.ContourRun`, measured against the original; ``ctx``: a
        :class:`LearnContext`, for a law that uses a model of the machine).
    text : callable(program, ref, state, cfg, machine, what) -> ContourText
        The blocks of program K+1 for the contour (``ref``: the original's reference), after the
        clamp and travel checks (raising :class:`~cnc_ilc.errors.LimitError`).
    uses_model : bool
        Whether ``update`` simulates a model of the machine (``LearnContext.model``); only such a
        law takes ``--model-config`` / ``--model-set``.
    keeps_knots : bool
        Whether ``text`` puts program K+1's knots where program K's were under ``ilc.knots: kept``
        (the state's ``knots``); a law whose knots are its sample times (tracking) does not.
    """

    name: str
    summary: str
    state: Callable
    update: Callable
    text: Callable
    uses_model: bool = False
    keeps_knots: bool = False


@dataclass(frozen=True)
class LearnContext:
    """What a model-based law needs beyond the run: the original contour and a model to simulate.

    ``job``: the original's contour as a :class:`~cnc_ilc.gcode.jobs.ContourJob`, ``k`` its index,
    ``original`` its :class:`~cnc_ilc.reference.feed.ContourRef`, ``machine`` the kinematics, ``model`` the
    config whose servo loop the law simulates (the machine's own by default, noise off;
    ``--model-config`` / ``--model-set`` make it differ from the plant), ``iteration`` the
    iteration K whose run the update learns from (0: the original's). ``program`` and
    ``program_ref``: the original program and its reference, for a model that runs whole programs
    (``feed.planner: linuxcnc``, where a contour's run depends on the blocks around it); None otherwise.
    """

    job: object
    k: int
    original: object
    machine: object
    model: object
    iteration: int = 0
    program: object = None
    program_ref: object = None

    def job_with(self, text):
        """The contour as program K+1 with ``text``'s blocks would carry it (a ContourJob, for
        :func:`~cnc_ilc.reference.feed.contour_reference` and :func:`~cnc_ilc.reference.feed.g93_peak_ratio`)."""
        from ...gcode.jobs import text_job

        return text_job(self.job, text)
