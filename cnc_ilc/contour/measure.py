"""A run measured: the axes' motion (simulated, predicted or logged) against the desired path,
as contour errors.

One contour's run is a :class:`ContourRun` (:func:`measure_contour`), its reductions a
:class:`ContourStats`; a program's run is a :class:`RunResult` with its arrays, its metrics ([L]
§IV.A: MAX and RMS of ε_p and ε_o over the whole path) and ``to_csv``. Simulating a program is
:mod:`cnc_ilc.run.simulate`; reading a controller's log, :mod:`cnc_ilc.contour.logs`.
"""

from __future__ import annotations

import io
import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields

import numpy as np

from ..config import Config
from ..gcode import Program
from ..io import write_atomic
from ..machine.kinematics import Machine
from ..notices import Notice
from ..reference.feed import ContourRef, Reference
from ..units import display_scale, display_unit
from .estimate import ContourErrors, estimate


@dataclass
class ContourRun:
    """One contour's run: the reference, what the axes did, and the errors.

    Rows are servo periods. The first ``n_des`` rows carry the desired
    samples; later rows are the run-out, where the desired point is held at
    the contour's end. All positions are in the workpiece frame.

    Attributes
    ----------
    t : ndarray (K2,), s
    s : ndarray (K2,), mm — desired arc length.
    Pd, Od : ndarray (K2, 3) — desired tool tip (mm) and axis.
    q_ref, q_act : ndarray (K2, 5), mm and rad — reference and actual joints.
    Pa, Oa : ndarray (K2, 3) — actual tool tip (mm) and axis.
    err : ContourErrors — for every row.
    n_des : int — number of desired samples (rows that count in the metrics).
    saturated : ndarray (K2,) of bool, optional — servo periods with a drive at its limit.
    frame_cost : ndarray (K2,), optional — the controller's moving-frame cost ([Z] eq 96).
    """

    ref: ContourRef
    t: np.ndarray
    s: np.ndarray
    Pd: np.ndarray
    Od: np.ndarray
    q_ref: np.ndarray
    q_act: np.ndarray
    Pa: np.ndarray
    Oa: np.ndarray
    err: ContourErrors
    n_des: int
    saturated: np.ndarray | None = None
    frame_cost: np.ndarray | None = None


#: points per contour kept for plots of a streamed run (ε_p maxima per bin are kept)
CURVE_POINTS = 4000


@dataclass
class ContourStats:
    """What a run's metrics and plots need of one contour, reduced: a few numbers and a short curve.

    Sums are over the desired samples; ``signed`` and ``unsigned`` hold (n, mean, M2) of ε_p in µm
    (M2 the sum of squared deviations, combined across contours by Chan's formula).
    """

    n: int
    ep_max_um: float
    ep_sq_um2: float
    eo_max_rad: float
    eo_sq_rad2: float
    signed: tuple[int, float, float]
    unsigned: tuple[int, float, float]
    z_min: float
    z_max: float
    track: tuple[float, ...]
    saturated: int
    frame_cost_max: float | None
    curve: tuple[np.ndarray, np.ndarray, np.ndarray]      # s mm, ε_p µm, ε_o rad (decimated)
    floor: object | None = None      # a FloorPart (:mod:`.floor`): this run against a second run of it


def _moments(x: np.ndarray) -> tuple[int, float, float]:
    m = float(np.mean(x)) if len(x) else 0.0
    return len(x), m, float(np.sum((x - m) ** 2))


def _combine(parts) -> tuple[int, float, float]:
    n, mean, M2 = 0, 0.0, 0.0
    for nb, mb, M2b in parts:
        if nb == 0:
            continue
        if n == 0:
            n, mean, M2 = nb, mb, M2b
            continue
        d = mb - mean
        tot = n + nb
        mean += d * nb / tot
        M2 += M2b + d * d * n * nb / tot
        n = tot
    return n, mean, M2


def _left_sign(c: ContourRun) -> np.ndarray:
    Pd = c.Pd[:c.n_des]
    t = np.gradient(Pd, axis=0) if len(Pd) > 1 else np.zeros_like(Pd)
    left = np.column_stack([-t[:, 1], t[:, 0]])
    d = (c.err.Pc[:c.n_des] - Pd)[:, :2]
    return np.where(np.sum(d * left, axis=1) < 0.0, -1.0, 1.0)


def _decimate(s, ep, eo, n: int = CURVE_POINTS):
    """At most about n points: the sample of largest ε_p in each bin of equal length."""
    if len(s) <= n:
        return s.copy(), ep.copy(), eo.copy()
    size = -(-len(s) // n)
    nb = -(-len(s) // size)
    pad = np.full(nb * size, -np.inf)
    pad[:len(ep)] = ep
    i = np.argmax(pad.reshape(nb, size), axis=1) + np.arange(nb) * size
    return s[i], ep[i], eo[i]


def contour_stats(c: ContourRun, cfg: Config) -> ContourStats:
    """Reduce one contour's run to its :class:`ContourStats`."""
    K = c.n_des
    ep = c.err.eps_p[:K] * 1e3
    eo = c.err.eps_o[:K]
    sc = display_scale(cfg.axis_names)
    track = tuple(float(x) for x in np.abs(c.q_ref - c.q_act).max(axis=0) * sc)
    z = c.Pd[:K, 2]
    return ContourStats(
        n=K, ep_max_um=float(ep.max()), ep_sq_um2=float(np.sum(ep**2)), eo_max_rad=float(eo.max()),
        eo_sq_rad2=float(np.sum(eo**2)), signed=_moments(ep * _left_sign(c)), unsigned=_moments(ep),
        z_min=float(z.min()), z_max=float(z.max()), track=track,
        saturated=int(np.count_nonzero(c.saturated)) if c.saturated is not None else 0,
        frame_cost_max=float(np.max(c.frame_cost)) if c.frame_cost is not None else None,
        curve=_decimate(c.s[:K], ep, eo))


@dataclass(frozen=True)
class Metrics(Mapping):
    """A run's program-wide figures ([L] §IV.A: MAX and RMS over the whole path).

    A named type with typed fields (``m.eps_p_max_um``); it is also a read-only mapping from the
    field names, which are the keys of ``--json`` (``m["eps_p_max_um"]``, ``{**m}``).
    ``frame_cost_max`` is present only for a moving-frame controller.
    """

    eps_p_max_um: float
    eps_p_rms_um: float
    eps_o_max_rad: float
    eps_o_rms_rad: float
    eps_p_mean_um: float
    eps_p_std_um: float
    saturated_samples: int
    tracking_max: dict           # per axis: mm, or deg on a rotary axis
    cycle_time_s: float
    samples: int
    controller: str
    frame_cost_max: float | None = None

    def _keys(self) -> list[str]:
        return [f.name for f in fields(self) if not (f.name == "frame_cost_max" and self.frame_cost_max is None)]

    def __getitem__(self, key: str):
        if key not in self._keys():
            raise KeyError(key)
        return getattr(self, key)

    def __iter__(self):
        return iter(self._keys())

    def __len__(self) -> int:
        return len(self._keys())


def stats_metrics(stats: list[ContourStats], cfg: Config, cycle_time_s: float) -> Metrics:
    """Program-wide :class:`Metrics` from per-contour stats."""
    n = sum(s.n for s in stats)
    planar = (max(s.z_max for s in stats) - min(s.z_min for s in stats)) < 1e-6
    _, mean, M2 = _combine([s.signed if planar else s.unsigned for s in stats])
    costs = [s.frame_cost_max for s in stats if s.frame_cost_max is not None]
    return Metrics(
        eps_p_max_um=max(s.ep_max_um for s in stats),
        eps_p_rms_um=math.sqrt(sum(s.ep_sq_um2 for s in stats) / n),
        eps_o_max_rad=max(s.eo_max_rad for s in stats),
        eps_o_rms_rad=math.sqrt(sum(s.eo_sq_rad2 for s in stats) / n),
        eps_p_mean_um=mean,
        eps_p_std_um=math.sqrt(M2 / n),
        saturated_samples=sum(s.saturated for s in stats),
        tracking_max={a.name: max(s.track[j] for s in stats) for j, a in enumerate(cfg.axes)},
        cycle_time_s=cycle_time_s,
        samples=n,
        controller=cfg.controller.type,
        frame_cost_max=max(costs) if costs else None,
    )


@dataclass
class RunResult:
    """A whole program's run: per-contour arrays and program-wide metrics.

    A run streamed by :func:`stream_program` keeps no contour arrays (``contours`` is empty):
    only its per-contour ``stats``, from which the metrics and plots come.
    """

    program: Program
    cfg: Config
    reference: Reference
    contours: list[ContourRun]
    sim_steps: int = 0
    warnings: list[Notice] = field(default_factory=list)
    stats: list[ContourStats] | None = None
    measured_against: str | None = None     # the program whose path ε is measured from (None: its own)
    floor: object | None = None              # a NoiseFloor (:mod:`.floor`), from a second log of the program
    from_log: bool = False                   # measured from a controller's log: no simulated controller
    log_cycle_s: float | None = None         # the log's time from the first contour's start to the last's end
    planner: str = "cncilc"                  # whose planner timed the run (feed.planner)
    with_approach: bool = False              # the runs include each contour's approach (a controller's log)

    def __post_init__(self):
        self.warnings = [*self.program.warnings, *self.warnings]     # the program's own, first

    # ---------------------------------------------------------------- metrics
    def contour_stats(self) -> list[ContourStats]:
        if self.stats is None:
            self.stats = [contour_stats(c, self.cfg) for c in self.contours]
        return self.stats

    def _cat(self, name: str) -> np.ndarray:
        return np.concatenate([getattr(c.err, name)[:c.n_des] for c in self.contours])

    @property
    def planar(self) -> bool:
        """True when every desired tool tip lies in one plane z = const (a contour in XY)."""
        st = self.contour_stats()
        return bool(max(s.z_max for s in st) - min(s.z_min for s in st) < 1e-6)

    def signed_eps_p(self) -> np.ndarray:
        """ε_p (N,) mm with a sign on planar paths: positive where the actual path lies to the
        left of travel, seen from +Z; unsigned elsewhere."""
        ep = self._cat("eps_p")
        if not self.planar:
            return ep
        return ep * np.concatenate([_left_sign(c) for c in self.contours])

    @property
    def metrics(self) -> Metrics:
        """The four metrics of [L] (ε_p in µm, ε_o in rad), axis tracking maxima, cycle time."""
        cycle = self.reference.cycle_time_s if self.log_cycle_s is None else self.log_cycle_s
        return stats_metrics(self.contour_stats(), self.cfg, cycle)

    def to_dict(self) -> dict:
        m = dict(self.metrics)
        if self.from_log:               # what the log holds: no simulated controller or drives
            for k in ("controller", "saturated_samples", "frame_cost_max"):
                m.pop(k, None)
            m["measured_from"] = "log"
        if self.planner != "cncilc":
            m["planner"] = self.planner
        d = {"program": self.program.path, "measured_against": self.measured_against or self.program.path,
             **m,
             "tracking_units": {a: display_unit(a)[0] for a in self.cfg.axis_names},
             "config": self.cfg.source, "config_sha256": self.cfg.sha256,
             "warnings": self.warnings}
        if self.floor is not None:
            m = self.metrics
            rp, ro = self.floor.repeatable(m.eps_p_rms_um, m.eps_o_rms_rad)
            d.update({"noise_floor": self.floor.to_dict(), "eps_p_repeatable_um": rp,
                      "eps_o_repeatable_rad": ro})
        return d

    def _cycle_whose(self) -> str:
        return "the log's" if self.from_log else f"{self.planner}'s planner"

    def to_text(self) -> str:
        m = self.metrics
        lines = [
            f"program    {self.program.path}  ({len(self.contour_stats())} contour(s), {m['samples']} samples)",
            f"config     {self.cfg.source}  sha256 {self.cfg.sha256}",
            f"measured against {self.measured_against or self.program.path}"
            + ("" if self.measured_against in (None, self.program.path) else " (the original part program)"),
            "",
            "               MAX          RMS",
            f"eps_p [um]  {m['eps_p_max_um']:9.3f}    {m['eps_p_rms_um']:9.3f}",
            f"eps_o [rad] {m['eps_o_max_rad']:9.3e}    {m['eps_o_rms_rad']:9.3e}",
            f"eps_p mean {m['eps_p_mean_um']:.3f} um, std {m['eps_p_std_um']:.3f} um"
            f"{' (signed: + left of travel)' if self.planar else ''}",
            *([] if self.from_log else [
                f"controller {m['controller']}; servo periods with a saturated drive: {m['saturated_samples']}"
                + (f"; frame cost max {m['frame_cost_max']:.3e}" if "frame_cost_max" in m else "")]),
            "",
            "max tracking error: " + "  ".join(
                f"{a} {v:.4f} {'deg' if a in 'ABC' else 'mm'}" for a, v in m["tracking_max"].items()),
            f"cycle time {m['cycle_time_s']:.3f} s"
            + (f" ({self._cycle_whose()}, from the first contour's start to the last one's end)"
               if self.log_cycle_s else ""),
        ]
        if self.floor is not None:
            rp, ro = self.floor.repeatable(m.eps_p_rms_um, m.eps_o_rms_rad)
            lines += [self.floor.text(),
                      f"repeatable RMS (what learning can remove): eps_p {rp:.4f} um, eps_o {ro:.3e} rad"]
        lines += [f"warning: {w}" for w in self.warnings]
        return "\n".join(lines)

    # ---------------------------------------------------------------- trace
    def trace_columns(self) -> list[str]:
        ax = self.cfg.kinematics.axes
        cols = ["contour", "t_s", "s_mm", "xd_mm", "yd_mm", "zd_mm", "oxd", "oyd", "ozd",
                "xa_mm", "ya_mm", "za_mm", "oxa", "oya", "oza"]
        for kind in ("ref", "act"):
            cols += [f"{a}_{kind}_{'deg' if a in 'ABC' else 'mm'}" for a in ax]
        return [*cols, "eps_p_um", "eps_o_rad"]

    def trace_array(self) -> np.ndarray:
        rows = []
        t0 = 0.0
        sc = display_scale(self.cfg.axis_names)
        for i, c in enumerate(self.contours):
            off = self.cfg.joint_offset(self.program.contour_tool(c.ref.index))   # the machine's joints
            rows.append(np.column_stack([
                np.full(len(c.t), i), c.t + t0, c.s, c.Pd, c.Od, c.Pa, c.Oa,
                (c.q_ref + off) * sc, (c.q_act + off) * sc, c.err.eps_p * 1e3, c.err.eps_o]))
            t0 += c.t[-1] + self.cfg.feed.servo_period
        return np.vstack(rows)

    def to_csv(self, path=None) -> str:
        """The trace as CSV text (one row per servo sample); written atomically to ``path`` if given."""
        if not self.contours and self.stats:
            raise ValueError("a streamed run keeps no arrays: its trace is written by stream_program(trace=...)")
        buf = io.StringIO()
        buf.write(",".join(self.trace_columns()) + "\n")
        arr = self.trace_array()
        fmt = ["%d"] + ["%.12g"] * (arr.shape[1] - 1)
        np.savetxt(buf, arr, fmt=fmt, delimiter=",")
        text = buf.getvalue()
        if path is not None:
            write_atomic(path, text, protect=(self.program.path,))
        return text


def sync_index(desired: ContourRef, ran: ContourRef) -> np.ndarray:
    """For each desired sample, the sample of the program that ran at the same arc-length fraction.

    The axes follow the program that ran, so its logged sample at that index
    is near the desired point even when a compensated program is re-timed.
    """
    frac = desired.s / max(desired.s[-1], 1e-300)
    return np.clip(np.searchsorted(ran.s / max(ran.s[-1], 1e-300), frac), 0, len(ran.s) - 1)


def measure_contour(ref: ContourRef, q_act: np.ndarray, q_ref: np.ndarray, machine: Machine,
                    window_mm: float, ran: ContourRef | None = None) -> ContourRun:
    """Contour errors of logged joints q_act (K2, 5) against a contour's desired samples.

    The desired samples are always those of ``ref`` — the original program's
    path when learning — with the last one held over any run-out rows.
    ``ran`` is the contour of the program that produced q_act, when that is
    not ``ref`` itself: its timing gives each desired sample its temporary
    search point.
    """
    K = len(ref.t)
    K2 = len(q_act)
    pad = max(K2 - K, 0)
    idx = np.minimum(np.arange(max(K, K2)), K - 1)
    Pd = ref.P[idx]
    Od = ref.O[idx]
    Ts = ref.t[1] - ref.t[0] if K > 1 else 0.0
    t = np.concatenate([ref.t, ref.t[-1] + Ts * np.arange(1, pad + 1)])
    s = ref.s[idx]
    Pa, Oa = machine.fk(q_act)
    if K2 < K:   # a log shorter than the reference: actual held at its end
        Pa = np.vstack([Pa, np.repeat(Pa[-1:], K - K2, axis=0)])
        Oa = np.vstack([Oa, np.repeat(Oa[-1:], K - K2, axis=0)])
        q_act = np.vstack([q_act, np.repeat(q_act[-1:], K - K2, axis=0)])
    if len(q_ref) < len(Pd):
        q_ref = np.vstack([q_ref, np.repeat(q_ref[-1:], len(Pd) - len(q_ref), axis=0)])
    # desired points held after the end have no time-synchronous partner:
    # they search the whole window_mm of actual path around their row
    fixed = np.where(np.arange(len(Pd)) >= K, len(Pa), 0)
    start = np.arange(len(Pd))
    if ran is not None and ran is not ref:
        start[:K] = sync_index(ref, ran)
        start[K:] = np.arange(K, len(Pd)) - K + len(ran.s)
    err = estimate(Pd, Od, Pa, Oa, start=start, window_mm=window_mm, fixed_window=fixed)
    return ContourRun(ref, t, s, Pd, Od, q_ref, q_act, Pa, Oa, err, K)
