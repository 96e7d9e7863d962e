"""What every identification procedure shares: the axis log, the excitation, the result, the interface.

An *axis log* is one axis's servo-period record: time (s), encoder position
(mm), drive command (the axis's force unit) and, for closed-loop experiments,
the reference (mm). ``cncilc excite`` writes it as CSV; ``cncilc identify``
reads it, or any log whose columns the config's ``trace`` section maps.
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..config import Config
from ..errors import IdentError, TraceError

#: time steps may differ from their median by this fraction (a real controller's jitter)
TS_JITTER = 0.02


@dataclass(frozen=True)
class AxisLog:
    """One axis's log.

    Attributes
    ----------
    path : str
    t : ndarray (K,), s
    x : ndarray (K,), mm
        Encoder position.
    u : ndarray (K,)
        Drive command in the axis's force unit (V or N), held over the period that follows.
    ref : ndarray (K,), mm, or None
        Reference position of closed-loop experiments.
    meta : dict of str
        ``key=value`` items of a ``# cncilc excite`` header line, if any.
    sha256 : str
        Of the file's bytes.
    """

    path: str
    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    ref: np.ndarray | None
    meta: dict
    sha256: str

    @property
    def Ts(self) -> float:  # noqa: N802  (the servo period's usual symbol)
        """The servo period, s (median time step)."""
        return float(np.median(np.diff(self.t)))

    def need(self, n: int, what: str) -> None:
        """Refuse a log shorter than n samples for ``what``."""
        if len(self.t) < n:
            raise IdentError(f"{self.path}: too short for {what} ({len(self.t)} samples, needs at least {n})")


@dataclass
class Excitation:
    """A simulated experiment's log of one axis (see :class:`AxisLog`) with its header items."""

    procedure: str
    axis: str
    Ts: float
    x: np.ndarray
    u: np.ndarray
    ref: np.ndarray | None = None
    meta: dict = field(default_factory=dict)

    def to_csv(self) -> str:
        """CSV text: a ``# cncilc excite`` header line, then ``t_s, <AXIS>_act_mm, <AXIS>_cmd[, <AXIS>_ref_mm]``."""
        ax = self.axis
        items = " ".join(f"{k}={v}" for k, v in self.meta.items())
        cols = [f"t_s,{ax}_act_mm,{ax}_cmd" + (f",{ax}_ref_mm" if self.ref is not None else "")]
        t = np.arange(len(self.x)) * self.Ts
        lines = [f"# cncilc excite {self.procedure} axis={ax} {items}".rstrip(), *cols]
        if self.ref is None:
            lines += [f"{a:.6f},{b:.8f},{c:.7g}" for a, b, c in zip(t, self.x, self.u, strict=True)]
        else:
            lines += [f"{a:.6f},{b:.8f},{c:.7g},{d:.8f}"
                      for a, b, c, d in zip(t, self.x, self.u, self.ref, strict=True)]
        return "\n".join(lines) + "\n"


def read_axis_log(path: str | Path, cfg: Config, axis: str) -> AxisLog:
    """Read one axis's log (:func:`cnc_ilc.contour.logs.read_table`).

    A header row names the columns: ``trace.time`` (default ``t_s``), the axis's
    ``trace.columns`` entry (``<AXIS>_act_mm``), its ``trace.commands`` entry
    (``<AXIS>_cmd``) and, optionally, ``<AXIS>_ref_mm``. A headerless,
    whitespace-separated file (halsampler) is read by position: time or
    sample number (× ``trace.time_scale``), position, command[, reference].

    Raises
    ------
    TraceError
        Unreadable file, missing columns, NaN, uneven or non-increasing time.
    """
    from ..contour.logs import check_samples, read_table

    p = Path(path)
    tab = read_table(p)
    meta: dict = {}
    for s in tab.comments:
        if s.startswith("# cncilc excite"):
            words = s.split()
            meta = dict(w.split("=", 1) for w in words[3:] if "=" in w)
            meta["procedure"] = words[3] if len(words) > 3 else ""
    tc = cfg.trace
    act, cmd, ref = tc.column(axis), tc.command(axis), f"{axis}_ref_mm"
    if tab.names is None:
        if tab.data.shape[1] < 3:
            raise TraceError(f"{p}: expected 3 columns (time, position, command), found {tab.data.shape[1]}")
        names = [tc.time, act, cmd] + ([ref] if tab.data.shape[1] >= 4 else [])
    else:
        names = tab.names
        missing = [c for c in (tc.time, act, cmd) if c not in names]
        if missing:
            raise TraceError(f"{p}: missing column(s) {', '.join(missing)} (has {', '.join(names)}; "
                             f"map them with trace.time, trace.columns.{axis}, trace.commands.{axis})")
    cols = {h: tab.data[:, j] for j, h in enumerate(names)}
    t = cols[tc.time] * tc.time_scale
    x, u, r = cols[act], cols[cmd], cols.get(ref)
    if len(t) < 4:
        raise TraceError(f"{p}: too short ({len(t)} samples)")
    check_samples(p, t, np.column_stack([x, u] + ([r] if r is not None else [])))
    dt = np.diff(t)
    med = float(np.median(dt))
    if np.max(np.abs(dt - med)) > TS_JITTER * med:
        k = int(np.argmax(np.abs(dt - med)))
        raise TraceError(f"{p}: uneven sampling at sample {k + 2} ({dt[k]:g} s against a period of {med:g} s); "
                         f"identification needs one row per servo period")
    return AxisLog(str(p), t - t[0], x, u, r, meta, hashlib.sha256(p.read_bytes()).hexdigest())


@dataclass
class IdentResult:
    """The outcome of one identification.

    Attributes
    ----------
    procedure, axis : str
    params : dict
        Identified values under the config's key names, nested as under ``axes.<AXIS>``
        (for example ``{"inertia": …, "lugre": {"fc": …}}``), in the YAML's units.
    fit : dict
        ``rms_residual``, ``r2``, ``n_samples``, ``se`` (standard errors, same nesting as
        ``params``) and the procedure's own figures.
    logs : list of (path, sha256)
    config_sha256 : str
    curves : list of dict
        For ``--plot``: panels of ``{"title", "x", "xlabel", "ylabel", "measured", "fitted"}``.
    units : dict
        The unit of each parameter, by its flattened key (``"lugre.fc"``): :func:`param_units`.
    """

    procedure: str
    axis: str
    params: dict
    fit: dict
    logs: list
    config_sha256: str
    curves: list = field(default_factory=list)
    units: dict = field(default_factory=dict)

    def to_json(self) -> dict:
        return {"procedure": self.procedure, "axis": self.axis, "params": _clean(self.params),
                "units": dict(self.units), "fit": _clean(self.fit), "config_sha256": self.config_sha256,
                "warnings": self.se_warnings(), "repeats_needed": self.repeats_needed()}

    def _se_items(self):
        """(key, value, standard error, tolerance bound) of each value with a finite SE and a tolerance."""
        se = dict(flatten(self.fit.get("se", {})))
        for key, val in flatten(self.params):
            s, tol = se.get(key), TOLERANCES.get(key)
            if tol is not None and isinstance(s, (float, np.floating)) and math.isfinite(float(s)):
                yield key, float(val), float(s), tol * abs(float(val))

    def repeats_needed(self) -> dict[str, int]:
        """How many times this experiment's data each value needs for its standard error to be half
        its tolerance (two standard errors inside it), from the scatter these logs show: the SE
        falls as 1/√data. A count of logs, or for a procedure that fits one run
        (``fit["repeat_by"]`` names its length key) a factor on that length. Only the values that
        need more than was given."""
        n = 1 if self.fit.get("repeat_by") else len(self.logs)
        out = {}
        for key, _val, s, bound in self._se_items():
            need = math.ceil(n * (2.0 * s / bound) ** 2) if bound > 0 else n
            if need > n:
                out[key] = need
        return out

    def _more(self, need: int) -> str:
        """What to log for ``need`` (:meth:`repeats_needed`)."""
        key = self.fit.get("repeat_by")
        if key:
            return f"log it again with {key} × {need}"
        return f"log the experiment again and identify from {need} logs"

    def se_warnings(self) -> list[str]:
        """One line per identified value whose standard error exceeds its tolerance
        (:data:`TOLERANCES`): the logs' noise alone could then carry it beyond the tolerance."""
        out = []
        need = self.repeats_needed()
        for key, val, s, bound in self._se_items():
            if s > bound:
                out.append(f"{self.procedure}: {key} = {val:.4g} ± {s:.2g} (standard error), more than its "
                           f"tolerance ±{bound:.2g} ({100 * bound / abs(val):g} %): the logs are too noisy for "
                           f"this excitation; {self._more(need[key])}")
        return out

    def summary(self) -> str:
        """Human-readable lines: each parameter with its standard error, then the fit figures."""
        out = [f"{self.procedure} on axis {self.axis} ({len(self.logs)} log(s), "
               f"{self.fit.get('n_samples', 0)} samples)"]
        se = self.fit.get("se", {})
        for key, val in flatten(self.params):
            s = dict(flatten(se)).get(key)
            unit = self.units.get(key, "")
            out.append(f"  {key:<22} {_fmt(val)}" + (f"  ± {_fmt(s)}" if s is not None else "")
                       + (f"  {unit}" if unit else ""))
        for k, v in self.fit.items():
            if k != "se" and not isinstance(v, (dict, list)):
                out.append(f"  fit.{k:<18} {_fmt(v)}")
        return "\n".join(out)


def param_units(params: dict, rotary: bool, force_unit: str) -> dict[str, str]:
    """The unit of each identified parameter (flattened key -> unit), as the config's YAML takes it
    under ``axes.<AXIS>``: forces in the axis's force unit (N, V, or N·m on a rotary axis), lengths
    in mm or rad. Keys whose unit their name states (``pitch_mm``) are given it too."""
    f = "N·m" if rotary else force_unit
    x = "rad" if rotary else "mm"
    mass = "kg·m²" if rotary else ("kg" if force_unit == "N" else f"{f}·s²/{x}")
    table = {"inertia": mass, "viscous": f"{f}/({x}/s)", "lugre.fc": f, "lugre.fs": f, "lugre.a3": f,
             "lugre.vs": f"{x}/s", "lugre.sigma0": f"{f}/{x}", "lugre.sigma1": f"{f}/({x}/s)",
             "ripple.pitch_mm": "mm",
             "ripple.harmonics": f"[n, a_n (1: per unit of command), b_n ({f}), q_n (rad)]"}
    return {k: table[k] for k, _ in flatten(params) if k in table}


def flatten(d: dict, prefix: str = "") -> list[tuple[str, object]]:
    """``{"lugre": {"fc": 1}}`` → ``[("lugre.fc", 1)]``."""
    out = []
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out += flatten(v, key + ".")
        else:
            out.append((key, v))
    return out


def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:.6g}"
    if isinstance(v, list):
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    return str(v)


def _clean(obj):
    """JSON-safe: numpy scalars to Python, non-finite floats to None."""
    if isinstance(obj, dict):
        return {k: _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if isinstance(obj, (np.floating, float)):
        f = float(obj)
        return f if math.isfinite(f) else None
    if isinstance(obj, np.integer):
        return int(obj)
    return obj


def r_squared(y: np.ndarray, resid: np.ndarray) -> float:
    ss = float(np.sum((y - np.mean(y)) ** 2))
    return 1.0 - float(np.sum(resid**2)) / ss if ss > 0 else float("nan")


#: the tolerance each identified value is held to (issue 8; ``make identify-demo`` checks them
#: against the truth), relative to the value, by its key under ``axes.<AXIS>``
TOLERANCES = {"inertia": 0.01, "viscous": 0.05, "lugre.fc": 0.05, "lugre.fs": 0.05, "lugre.a3": 0.05,
              "lugre.vs": 0.10, "lugre.sigma0": 0.25, "lugre.sigma1": 0.30, "ripple.pitch_mm": 0.005}


@dataclass(frozen=True)
class Procedure:
    """One identification procedure.

    Attributes
    ----------
    name, summary : str
    excite : callable(cfg, axis) -> Excitation
        Runs the experiment on the simulated machine ``cfg``.
    identify : callable(logs, cfg, axis) -> IdentResult
    gcode : callable(cfg, axis) -> str, or None
        The experiment as a G-code program for a real machine, where it can be one.
    """

    name: str
    summary: str
    excite: Callable
    identify: Callable
    gcode: Callable | None = None
