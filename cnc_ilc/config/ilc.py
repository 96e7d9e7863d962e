"""The ``ilc`` section: the learning law, its gain, filters, clamps and knot tolerances ([L] §III.E)."""

from __future__ import annotations

from dataclasses import dataclass

from .schema import Section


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
    floor_stop: bool = True   # stop once a run is at the noise floor (:mod:`cnc_ilc.contour.floor`)
    #: ilc.start: whether a learned program moves its contours' starts (the approach's end) by the
    #: correction learned there: "fixed" (never), "learned" (always), "auto" (when the runs include
    #: the approach, as LinuxCNC's do, real or predicted; cncilc's simulator starts contours settled)
    start: str = "auto"
    #: the knot tolerances of a program learned from a controller's runs (runs that include the
    #: approach), mm and rad: LinuxCNC re-times denser learned programs (the saddle's learned runs
    #: took 52-62 s at reduce_tol_um's 0.05 µm, 33-35 s at 0.5 µm)
    controller_reduce_tol_um: float = 0.5
    controller_reduce_tol_o_rad: float = 5e-6
    #: ilc.knots: where program K+1 puts its knots: "placed" (anew from its learned path, every
    #: iteration), "kept" (at program K's knots, each moved by its correction; program 1's are
    #: placed), "auto" (kept when the runs include the approach, as a controller's do). A
    #: controller times each block by its length and its corners (LinuxCNC: tcClampVelocityByLength,
    #: the parabolic blend's sqrt(a L)), so knots placed anew re-time every learned run
    knots: str = "auto"


def parse_ilc(il: Section) -> IlcCfg:
    """The ``ilc`` section."""
    ilc = IlcCfg(
        method=il.choice("method", _law_names(), "silc", doc="the learning law (compensate --method)"),
        iters=il.num("iters", 7, lo=0, hi=100, integer=True, doc="learning iterations after the first run"),
        alpha=il.num("alpha", 0.5, lo=0, hi=2, lo_open=True, doc="learning rate (0.5 halves the error per iteration)"),
        d_gain_mm=il.num("d_gain_mm", 0.0, lo=0, hi=100,
            doc="lambda of e = eps + lambda grad eps, mm (0: P-type; [L] eq 13)"),
        q_cutoff_mm=il.num("q_filter_cutoff_mm", 0.5, lo=0, hi=1e3,
            doc="zero-phase spatial low-pass of the update, shortest wavelength kept, mm (0: off)"),
        q_cutoff_hz=il.num("q_filter_cutoff_hz", 0.0, lo=0, hi=1e4,
            doc="zero-phase low-pass in time of silc's and tracking's updates, Hz (0: off)"),
        step_clamp_um=il.num("step_clamp_um", 100.0, lo=0, hi=1e4, lo_open=True,
            doc="largest correction of the tool tip in one iteration, um"),
        total_clamp_um=il.num("total_clamp_um", 500.0, lo=0, hi=1e5, lo_open=True,
            doc="largest correction from the original, um; a program needing more is refused"),
        step_clamp_o_rad=il.num("step_clamp_o_rad", 0.01, lo=0, hi=0.5, lo_open=True,
            doc="largest tool-axis correction in one iteration, rad"),
        total_clamp_o_rad=il.num("total_clamp_o_rad", 0.05, lo=0, hi=0.5, lo_open=True,
            doc="largest tool-axis correction from the original, rad"),
        divergence=il.choice("divergence", ("stop", "halve", "continue"), "stop",
            doc="when eps_p RMS rises over 10 % above the best: stop, halve alpha from the best program, or "
                "continue"),
        reduce_tol_um=il.num("reduce_tol_um", 0.05, lo=0, hi=100,
            doc="the learned path's knots: a polyline within this of it, um"),
        reduce_tol_o_rad=il.num("reduce_tol_o_rad", 5e-7, lo=0, hi=0.01, doc="the same for the tool axis, rad"),
        floor_stop=il.flag("floor_stop", True, doc="stop once a run is at the noise floor"),
        start=il.choice("start", ("auto", "fixed", "learned"), "auto",
            doc="whether a learned program moves its contours' starts by the correction learned there: auto (when "
                "the runs include the approach), fixed, learned"),
        controller_reduce_tol_um=il.num("controller_reduce_tol_um", 0.5, lo=0, hi=100,
            doc="reduce_tol_um for programs learned from a controller's runs, um"),
        controller_reduce_tol_o_rad=il.num("controller_reduce_tol_o_rad", 5e-6, lo=0, hi=0.01,
            doc="reduce_tol_o_rad for programs learned from a controller's runs, rad"),
        knots=il.choice("knots", ("auto", "placed", "kept"), "auto",
            doc="where a learned program puts its knots: placed anew every iteration, kept at the last program's "
                "knots (each moved by its correction), or auto (kept when the runs include the approach)"),
    )
    il.done()
    return ilc


def _law_names() -> tuple[str, ...]:
    """The learning laws' names, from their catalogue (the laws themselves are not imported: they
    import this module)."""
    from ..ilc.laws import CATALOGUE

    return tuple(CATALOGUE)
