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


def parse_ilc(il: Section) -> IlcCfg:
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


def _law_names() -> tuple[str, ...]:
    """The learning laws' names, from their catalogue (the laws themselves are not imported: they
    import this module)."""
    from ..laws import CATALOGUE

    return tuple(CATALOGUE)
