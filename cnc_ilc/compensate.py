"""The learning loop through G-code: ``cncilc compensate`` and ``cncilc learn``.

Each iteration starts from a *program*, never from hidden state: the learned
reference of iteration K is read back from program K (the original for K = 0)
at the original desired samples, the run of program K is measured against
the original desired path, one learning step is taken, and program K+1 is
written. ``learn`` does the same step with a measured controller log in place
of the simulation, so both commands write the same program from the same run.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import __version__
from .config import Config
from .contour import WINDOW_MM, estimate
from .errors import CncIlcError, TraceError
from .feed import Reference, build_reference
from .gcode import Program, parse_text, read_program, render_program, write_atomic
from .ilc import ContourState, contour_texts, update
from .machine import Machine
from .run import RunResult, measure_contour, run_program, sync_index

METRICS = ("eps_p_max_um", "eps_p_rms_um", "eps_o_max_rad", "eps_o_rms_rad")


def learned_state(method: str, original: Reference, current: Reference) -> list[ContourState]:
    """The reference that program K carries, on the original desired samples.

    sILC: for every original desired point, the nearest point of program K's
    reference path (and its tool axis) — the path the controller was given,
    with any tangential re-timing removed. Tracking ILC: program K's joint
    reference at the original sample times (its G93 blocks keep that time base).
    """
    out = []
    for o, c in zip(original.contours, current.contours, strict=True):
        if method == "silc":
            err = estimate(o.P, o.O, c.P, c.O, start=sync_index(o, c))
            out.append(ContourState(err.Pc.copy(), err.Oc.copy(), o.q.copy()))
        else:
            K = len(o.t)
            q = c.q[:K] if len(c.q) >= K else np.vstack([c.q, np.repeat(c.q[-1:], K - len(c.q), 0)])
            out.append(ContourState(o.P.copy(), o.O.copy(), q.copy()))
    return out


def header_lines(source: str, cfg: Config, method: str, alpha: float, k: int,
                 metrics: dict) -> list[str]:
    return [
        f"cncilc {__version__}: compensated program, iteration {k}, method {method}, alpha {alpha:g}",
        f"source: {source}",
        f"config: {cfg.source} sha256 {cfg.sha256}",
        f"learned from the run of iteration {k}: eps_p MAX {metrics['eps_p_max_um']:.4f} um, "
        f"RMS {metrics['eps_p_rms_um']:.4f} um; eps_o MAX {metrics['eps_o_max_rad']:.4e} rad, "
        f"RMS {metrics['eps_o_rms_rad']:.4e} rad",
        f"knots: polyline within {cfg.ilc.reduce_tol_um:g} um and {cfg.ilc.reduce_tol_o_rad:g} rad "
        f"of the learned reference",
    ]


def next_program(method: str, original: Program, original_ref: Reference, current_ref: Reference,
                 run: RunResult, cfg: Config, machine: Machine, alpha: float, k: int) -> str:
    """Text of program K+1 learned from the run of program K (both commands use this)."""
    states = learned_state(method, original_ref, current_ref)
    states = update(method, states, run, cfg, alpha)
    what = f"iteration {k} ({method})"
    texts = contour_texts(method, original, original_ref, states, cfg, machine, what)
    head = header_lines(original.path, cfg, method, alpha, k, run.metrics)
    return render_program(original, texts, head, cfg.decimals)


@dataclass
class Iteration:
    """One row of the per-iteration table: the run of iteration ``iter`` and the
    learning rate of the update that followed it."""

    iter: int
    metrics: dict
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

    @property
    def best_program(self) -> str:
        """The program whose run was the best iteration (the original for iteration 0)."""
        b = self.best_iter
        return self.program if b == 0 else self.iterations[b - 1].output

    def to_dict(self) -> dict:
        return {"method": self.method, "alpha": self.alpha,
                "iterations": [{**it.row(), "reduction_pct": self.reductions(it)}
                               for it in self.iterations],
                "outputs": self.outputs, "best_iter": self.best_iter,
                "best_program": self.best_program, "stop": self.stop,
                "warnings": self.warnings, "config_sha256": self.config_sha256}

    def reductions(self, it: Iteration) -> dict:
        """% reduction of each metric from iteration 0."""
        m0 = self.iterations[0].metrics
        return {k: (100.0 * (1.0 - it.metrics[k] / m0[k]) if m0[k] else 0.0) for k in METRICS}

    def to_text(self) -> str:
        lines = [f"{self.program}: {self.method}, alpha {self.alpha:g}", "",
                 "iter   eps_p MAX um (-%)    eps_p RMS um (-%)    eps_o MAX rad (-%)     "
                 "eps_o RMS rad (-%)     time s"]
        for it in self.iterations:
            m = it.metrics
            r = self.reductions(it)
            lines.append(
                f"{it.iter:4d}  {m['eps_p_max_um']:9.4f} ({r['eps_p_max_um']:5.1f})  "
                f"{m['eps_p_rms_um']:9.4f} ({r['eps_p_rms_um']:5.1f})  "
                f"{m['eps_o_max_rad']:10.4e} ({r['eps_o_max_rad']:5.1f})  "
                f"{m['eps_o_rms_rad']:10.4e} ({r['eps_o_rms_rad']:5.1f})  {it.seconds:7.2f}")
        lines += ["", f"stopped: {self.stop}", f"best iteration: {self.best_iter} "
                  f"(program {self.best_program})"]
        lines += [f"wrote {o}" for o in self.outputs]
        lines += [f"warning: {w}" for w in self.warnings]
        return "\n".join(lines)


def compensate(program_path: str, cfg: Config, *, method: str | None = None,
               iters: int | None = None, alpha: float | None = None,
               out_dir: str | Path | None = None, target_um: float | None = None,
               coords: str | None = None, progress=None) -> CompensateResult:
    """Learn a compensated program from repeated simulated runs.

    Iteration K runs program K (K = 0: the original), measures it against
    the original desired path, and writes ``<out_dir>/<stem>.iter<K>.nc``.
    Stops after ``iters`` (iterations 0 … iters), when ε_p MAX ≤ ``target_um``,
    or when ε_p RMS rises by more than 10 % (then per ``ilc.divergence``).

    Raises
    ------
    LimitError
        A program would exceed an axis travel or the total correction clamp;
        that program is not written.
    """
    method = method or cfg.ilc.method
    iters = cfg.ilc.iters if iters is None else iters
    alpha = cfg.ilc.alpha if alpha is None else alpha
    src = Path(program_path)
    out_dir = Path(out_dir) if out_dir is not None else Path(f"{src.stem}.cncilc")
    t0 = time.perf_counter()
    machine = Machine(cfg.kinematics)
    original = read_program(src, cfg.kinematics.axes, coords or cfg.coords)
    orig_ref = build_reference(original, cfg, machine)
    res = CompensateResult(str(src), method, alpha, config_sha256=cfg.sha256)
    current, cur_ref = original, orig_ref
    best_rms = math.inf
    prev_rms = math.inf
    a = alpha
    k = 0
    halvings: list[str] = []
    while True:
        if cur_ref is None:
            cur_ref = build_reference(current, cfg, machine)
        run = run_program(current, cfg, machine, original=orig_ref, ref=cur_ref)
        m = run.metrics
        res.warnings += [f"iteration {k}, {current.path}: {w}" for w in run.warnings]
        res.curves.append((f"iter {k}", *_curve(run)))
        rec = Iteration(k, m, 0.0, a)
        res.iterations.append(rec)
        if m["eps_p_rms_um"] < best_rms:
            best_rms = m["eps_p_rms_um"]
            res.best_iter = k
        if k > 0 and m["eps_p_rms_um"] > 1.1 * prev_rms:
            if cfg.ilc.divergence == "stop":
                res.stop = (f"divergence: eps_p RMS rose from {prev_rms:.4f} to "
                            f"{m['eps_p_rms_um']:.4f} um at iteration {k}")
                rec.seconds = time.perf_counter() - t0
                break
            a *= 0.5
            rec.alpha = a
            halvings.append(f"{k} (to {a:g})")
            # go on from the best program so far
            best = res.best_program
            current = original if res.best_iter == 0 else read_program(
                best, cfg.kinematics.axes, original.coords)
            cur_ref = build_reference(current, cfg, machine)
            run = run_program(current, cfg, machine, original=orig_ref, ref=cur_ref)
            m = run.metrics
        prev_rms = m["eps_p_rms_um"]
        done_target = target_um is not None and m["eps_p_max_um"] <= target_um
        text = next_program(method, original, orig_ref, cur_ref, run, cfg, machine, a, k)
        out = out_dir / f"{src.stem}.iter{k}.nc"
        write_atomic(out, text, protect=(src,))
        rec.output = str(out)
        res.outputs.append(str(out))
        rec.seconds = time.perf_counter() - t0
        if progress is not None:
            progress(1)
        if done_target:
            res.stop = f"target met: eps_p MAX {m['eps_p_max_um']:.4f} <= {target_um:g} um"
            break
        if k >= iters:
            res.stop = "iterations done"
            break
        current = parse_text(text, str(out), cfg.kinematics.axes, original.coords)
        cur_ref = None
        k += 1
        t0 = time.perf_counter()
    if halvings:
        res.stop += "; divergence: alpha halved at iteration " + ", ".join(halvings)
    _remove_stale(out_dir, src.stem, len(res.outputs))
    return res


def _remove_stale(out_dir: Path, stem: str, n: int) -> None:
    """Delete cncilc's own ``<stem>.iter<K>.nc`` left by an earlier, longer run (K ≥ n)."""
    import re

    if not out_dir.is_dir():
        return
    for p in out_dir.glob(f"{stem}.iter*.nc"):
        m = re.fullmatch(re.escape(stem) + r"\.iter(\d+)\.nc", p.name)
        if m and int(m.group(1)) >= n:
            try:
                head = p.read_text(encoding="utf-8", errors="replace")[:200]
            except OSError:
                continue
            if "compensated program, iteration" in head and "cncilc" in head:
                p.unlink()


def _curve(run: RunResult):
    from .plot import run_curve

    _, s, ep, eo = run_curve(run)
    return s, ep, eo


# --------------------------------------------------------------------------- measured logs
@dataclass
class Log:
    """A controller log: time (s) and axis positions (mm and rad), optional reference columns."""

    t: np.ndarray
    q: np.ndarray
    q_ref: np.ndarray | None
    contour: np.ndarray | None


def read_log(path: str | Path, cfg: Config) -> Log:
    """Read a CSV (header row) or whitespace-separated halsampler log.

    Column names come from ``trace`` in the config. A headerless file is read
    by position: time (or sample number), then the axes in machine order;
    ``trace.time_scale`` turns its time column into seconds.

    Raises
    ------
    TraceError
        Missing columns, non-numeric or NaN values, non-monotonic time.
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise TraceError(f"{p}: cannot read log ({getattr(exc, 'strerror', None) or exc})") from None
    lines = [ln for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    if not lines:
        raise TraceError(f"{p}: empty log")
    sep = "," if "," in lines[0] else None
    first = lines[0].split(sep)
    try:
        [float(x) for x in first]
        header = None
        body = lines
    except ValueError:
        header = [h.strip() for h in first]
        body = lines[1:]
    tc = cfg.trace
    axes = cfg.kinematics.axes
    if header is None:
        names = [tc.time, *[c for _, c in tc.columns]]
        need = len(names)
    else:
        names = header
        need = len(header)
    rows = []
    for i, ln in enumerate(body, start=2 if header else 1):
        parts = ln.split(sep)
        if len(parts) < need:
            raise TraceError(f"{p}:{i}: expected {need} columns, found {len(parts)}")
        try:
            rows.append([float(x) for x in parts[:need]])
        except ValueError:
            raise TraceError(f"{p}:{i}: non-numeric value") from None
    if len(rows) < 4:
        raise TraceError(f"{p}: too few samples ({len(rows)})")
    arr = np.array(rows)
    col = {n: arr[:, j] for j, n in enumerate(names)}
    missing = [n for n in [tc.time, *[c for _, c in tc.columns]] if n not in col]
    if missing:
        raise TraceError(f"{p}: missing column(s) {', '.join(missing)} "
                         f"(set trace.columns / trace.time in the config)")
    ang = math.pi / 180.0 if tc.angle_unit == "deg" else 1.0
    q = np.column_stack([col[c] * (ang if a in "ABC" else 1.0) for a, c in tc.columns])
    t = col[tc.time] * tc.time_scale
    if not np.all(np.isfinite(q)) or not np.all(np.isfinite(t)):
        k = int(np.argmax(~np.isfinite(np.column_stack([t, q])).all(axis=1)))
        raise TraceError(f"{p}: NaN or infinite value in sample {k + 1}")
    if np.any(np.diff(t) <= 0):
        k = int(np.argmax(np.diff(t) <= 0))
        raise TraceError(f"{p}: time is not strictly increasing at sample {k + 2} "
                         f"({t[k]:g} then {t[k + 1]:g} s)")
    ref_names = [f"{a}_ref_{'deg' if a in 'ABC' else 'mm'}" for a in axes]
    q_ref = None
    if all(n in col for n in ref_names):
        q_ref = np.column_stack([col[n] * (math.pi / 180 if a in "ABC" else 1.0)
                                 for n, a in zip(ref_names, axes, strict=True)])
    contour = col["contour"].astype(int) if "contour" in col else None
    return Log(t, q, q_ref, contour)


def align_log(log_t, log_q, log_ref, ref_q: np.ndarray, Ts: float, path: str, k: int):
    """Resample a log to the servo period and align its start with the reference.

    The shift is found by least squares between the logged reference columns
    and cncilc's reference when the log has them (exact for cncilc's own
    traces), else between the logged actual positions and the reference
    (which leaves a bias of about the axes' lag time; the spatial estimator
    does not mind). Integer sample shifts are kept exact.
    """
    t = log_t - log_t[0]
    dt = np.diff(t)
    same_rate = abs(np.median(dt) - Ts) < 1e-9 * max(Ts, 1) and np.allclose(dt, Ts, rtol=1e-6)
    if same_rate:
        qg = log_q
        rg = log_ref
    else:
        tg = np.arange(0.0, t[-1] + 1e-12, Ts)
        qg = np.column_stack([np.interp(tg, t, log_q[:, j]) for j in range(log_q.shape[1])])
        rg = None if log_ref is None else np.column_stack(
            [np.interp(tg, t, log_ref[:, j]) for j in range(log_ref.shape[1])])
    probe = rg if rg is not None else qg
    K = len(ref_q)
    if len(probe) < K:
        raise TraceError(f"{path}: the log ({len(probe) * Ts:.3f} s) does not cover contour {k} "
                         f"of the program ({K * Ts:.3f} s)")
    floor = np.array([0.01 if j >= 3 else 1.0 for j in range(ref_q.shape[1])])  # rad, mm
    # (axes 3 and 4 are the rotary ones of a five-axis machine)
    scale = np.maximum(np.ptp(ref_q, axis=0), floor)
    best, best_e = 0, math.inf
    for sh in range(0, len(probe) - K + 1):
        e = float(np.mean(((probe[sh:sh + K] - ref_q) / scale) ** 2))
        if e < best_e - 1e-15:
            best, best_e = sh, e
        if sh > 0 and e > 4 * best_e + 1e-6 and sh > best + 50:
            break
    q = qg[best:]
    end_err = np.abs(q[-1] - ref_q[-1]) / scale
    if np.max(end_err) > 0.01:   # more than 1 % of the axis's travel in the program short
        raise TraceError(f"{path}: the log ends before the machine reached the end of contour {k}")
    return q


def learn(original_path: str, current_path: str, trace_path: str, cfg: Config, out_path: str,
          method: str | None = None, alpha: float | None = None, coords: str | None = None,
          iteration: int | None = None) -> tuple[str, RunResult]:
    """One learning step from a measured log of ``current`` run on a real machine.

    Returns the text written to ``out_path`` and the measured run.
    """
    method = method or cfg.ilc.method
    alpha = cfg.ilc.alpha if alpha is None else alpha
    machine = Machine(cfg.kinematics)
    co = coords or cfg.coords
    original = read_program(original_path, cfg.kinematics.axes, co)
    current = read_program(current_path, cfg.kinematics.axes, co)
    orig_ref = build_reference(original, cfg, machine)
    cur_ref = build_reference(current, cfg, machine)
    if len(cur_ref.contours) != len(orig_ref.contours):
        raise CncIlcError(f"{current_path}: has {len(cur_ref.contours)} contour(s), the original "
                          f"{len(orig_ref.contours)}")
    log = read_log(trace_path, cfg)
    n = len(cur_ref.contours)
    if n > 1 and log.contour is None:
        raise TraceError(f"{trace_path}: the program has {n} contours; the log needs a 'contour' "
                         f"column to tell them apart")
    runs = []
    Ts = cfg.feed.servo_period
    for k, (c, o) in enumerate(zip(cur_ref.contours, orig_ref.contours, strict=True)):
        sel = np.ones(len(log.t), bool) if log.contour is None else (log.contour == k)
        if sel.sum() < 4:
            raise TraceError(f"{trace_path}: no samples for contour {k}")
        q_act = align_log(log.t[sel], log.q[sel], None if log.q_ref is None else log.q_ref[sel],
                          c.q, Ts, trace_path, k)
        runs.append(measure_contour(o, q_act, c.q, machine, WINDOW_MM, ran=c))
    run = RunResult(current, cfg, orig_ref, runs)
    k = iteration if iteration is not None else _iteration_of(current_path)
    text = next_program(method, original, orig_ref, cur_ref, run, cfg, machine, alpha, k)
    write_atomic(out_path, text, protect=(original_path, current_path, trace_path))
    return text, run


def _iteration_of(path: str) -> int:
    """K from a name like ``saddle.iter3.nc`` (0 for the original)."""
    import re

    m = re.search(r"\.iter(\d+)\.nc$", str(path))
    return int(m.group(1)) + 1 if m else 0
