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
from ..errors import IdentError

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


def _numbers(p: Path, lines: list[tuple[int, str]], sep, need: int) -> np.ndarray:
    rows = []
    for no, ln in lines:
        parts = ln.split(sep)
        if len(parts) < need:
            raise IdentError(f"{p}:{no}: expected {need} columns, found {len(parts)}")
        try:
            rows.append([float(v) for v in parts[:need]])
        except ValueError:
            raise IdentError(f"{p}:{no}: non-numeric value") from None
    return np.array(rows, float).reshape(-1, need)


def read_axis_log(path: str | Path, cfg: Config, axis: str) -> AxisLog:
    """Read one axis's log.

    A header row names the columns: ``trace.time`` (default ``t_s``), the axis's
    ``trace.columns`` entry (``<AXIS>_act_mm``), its ``trace.commands`` entry
    (``<AXIS>_cmd``) and, optionally, ``<AXIS>_ref_mm``. A headerless,
    whitespace-separated file (halsampler) is read by position: time or
    sample number (× ``trace.time_scale``), position, command[, reference].

    Raises
    ------
    IdentError
        Unreadable file, missing columns, NaN, uneven or non-increasing time.
    """
    p = Path(path)
    try:
        raw = p.read_bytes()
        text = raw.decode("utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise IdentError(f"{p}: cannot read log ({getattr(exc, 'strerror', None) or exc})") from None
    meta: dict = {}
    lines = []
    for no, ln in enumerate(text.splitlines(), start=1):
        s = ln.strip()
        if s.startswith("# cncilc excite"):
            meta = dict(w.split("=", 1) for w in s.split()[3:] if "=" in w)
            meta["procedure"] = s.split()[3] if len(s.split()) > 3 else ""
        elif s and not s.startswith("#"):
            lines.append((no, s))
    if not lines:
        raise IdentError(f"{p}: empty log")
    sep = "," if "," in lines[0][1] else None
    first = [h.strip() for h in lines[0][1].split(sep)]
    try:
        [float(v) for v in first]
        header = None
    except ValueError:
        header = first
    tc = cfg.trace
    act, cmd, ref = tc.column(axis), tc.command(axis), f"{axis}_ref_mm"
    if header is None:
        arr = _numbers(p, lines, sep, 3)
        ncol = len(lines[0][1].split(sep))
        if ncol >= 4:
            arr = _numbers(p, lines, sep, 4)
        cols = {tc.time: arr[:, 0], act: arr[:, 1], cmd: arr[:, 2]}
        if ncol >= 4:
            cols[ref] = arr[:, 3]
    else:
        missing = [c for c in (tc.time, act, cmd) if c not in header]
        if missing:
            raise IdentError(f"{p}: missing column(s) {', '.join(missing)} (has {', '.join(header)}; "
                             f"map them with trace.time, trace.columns.{axis}, trace.commands.{axis})")
        arr = _numbers(p, lines[1:], sep, len(header))
        cols = {h: arr[:, j] for j, h in enumerate(header)}
    t = cols[tc.time] * tc.time_scale
    x, u = cols[act], cols[cmd]
    r = cols.get(ref)
    data = np.column_stack([t, x, u] + ([r] if r is not None else []))
    if len(t) and not np.all(np.isfinite(data)):
        k = int(np.argmax(~np.isfinite(data).all(axis=1)))
        raise IdentError(f"{p}: NaN or infinite value in sample {k + 1}")
    if len(t) < 4:
        raise IdentError(f"{p}: too short ({len(t)} samples)")
    dt = np.diff(t)
    if np.any(dt <= 0):
        k = int(np.argmax(dt <= 0))
        raise IdentError(f"{p}: time is not strictly increasing at sample {k + 2}")
    med = float(np.median(dt))
    if np.max(np.abs(dt - med)) > TS_JITTER * med:
        k = int(np.argmax(np.abs(dt - med)))
        raise IdentError(f"{p}: uneven sampling at sample {k + 2} ({dt[k]:g} s against a period of {med:g} s); "
                         f"identification needs one row per servo period")
    return AxisLog(str(p), t - t[0], x, u, r, meta, hashlib.sha256(raw).hexdigest())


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
    """

    procedure: str
    axis: str
    params: dict
    fit: dict
    logs: list
    config_sha256: str
    curves: list = field(default_factory=list)

    def to_json(self) -> dict:
        return {"procedure": self.procedure, "axis": self.axis, "params": _clean(self.params),
                "fit": _clean(self.fit), "config_sha256": self.config_sha256}

    def summary(self) -> str:
        """Human-readable lines: each parameter with its standard error, then the fit figures."""
        out = [f"{self.procedure} on axis {self.axis} ({len(self.logs)} log(s), "
               f"{self.fit.get('n_samples', 0)} samples)"]
        se = self.fit.get("se", {})
        for key, val in flatten(self.params):
            s = dict(flatten(se)).get(key)
            out.append(f"  {key:<22} {_fmt(val)}" + (f"  ± {_fmt(s)}" if s is not None else ""))
        for k, v in self.fit.items():
            if k != "se" and not isinstance(v, (dict, list)):
                out.append(f"  fit.{k:<18} {_fmt(v)}")
        return "\n".join(out)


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
