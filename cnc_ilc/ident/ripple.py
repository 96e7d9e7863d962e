"""``ripple``: the linear motor's force ripple from constant-speed jogs at several loads ([Z] §2.3).

Model ([Z] eq 16–17, with the 2π of zhao-spec §5 item 17):

    F(x, u) = Σ_n g_n sin(2π n x / p + q_n),    g_n = a_n u_nom + b_n

The harmonic orders n are the config's (``ripple.harmonics``), [Z]'s 1, 2 and 6
when it has none. Per constant-speed segment, the command is resampled at equal
distance and fitted by nonlinear least squares (scipy) for p, the mean and the
harmonics, from a start found in its spectrum; p is the mean over segments
([Z]). Each segment is then refitted at that p; q_n is the common phase of the
segments' harmonics and g_n their amplitude along it, signed (a jog in the
negative direction has a negative u_nom), and a_n, b_n the straight-line fit of
g_n against u_nom, the mean command over whole periods.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import least_squares, minimize_scalar

from ..config import Config
from ..errors import IdentError
from .base import AxisLog, Excitation, IdentResult, Procedure, r_squared
from .common import Jog, axis_of, constant_speed_segments, need_force_drive, run_jogs, stroke

ZHAO_ORDERS = (1, 2, 6)


def orders(cfg: Config, axis: str) -> tuple[int, ...]:
    h = cfg.axis(axis).ripple.harmonics
    return tuple(round(r[0]) for r in h) if h else ZHAO_ORDERS


def _jogs(cfg: Config, axis: str) -> tuple[float, list[Jog]]:
    a = cfg.axis(axis)
    lo, hi = stroke(a)
    jogs = []
    for f in cfg.identify.ripple.loads_frac:
        load = f * a.force_max
        jogs += [Jog(hi, cfg.identify.ripple.speed, load), Jog(lo, cfg.identify.ripple.speed, load)]
    return lo, jogs


def excite(cfg: Config, axis: str) -> Excitation:
    """Jogs across the stroke and back at ``identify.ripple.speed_mm_s`` under the position loop,
    one pair per load of ``loads_frac`` × force_max, the load opposing the motion."""
    axis_of(cfg, axis)
    need_force_drive(cfg, "ripple")
    x0, jogs = _jogs(cfg, axis)
    x, u, ref = run_jogs(cfg, axis, x0, jogs, rng_offset=21)
    loads = "/".join(f"{j.load:g}" for j in jogs[::2])
    return Excitation("ripple", axis, cfg.feed.servo_period, x, u, ref,
                      meta={"speed_mm_s": f"{cfg.identify.ripple.speed:g}", "loads": loads,
                            "config_sha256": cfg.sha256[:16]})


def gcode(cfg: Config, axis: str) -> str:
    """The jogs as a G-code program, with an M0 stop before each load change."""
    x0, jogs = _jogs(cfg, axis)
    f = cfg.identify.ripple.speed * 60.0
    out = [f"(cncilc excite ripple, axis {axis}: constant-speed jogs, [Z] 2.3)",
           "(log the position and the drive command every servo period, see docs/identification.md)",
           "G21 G90 G94 G61", f"G0 {axis}{x0:.4f}"]
    for i, j in enumerate(jogs):
        if i % 2 == 0:
            out.append(f"M0 (apply load {j.load:g} against the motion, then cycle start)")
        out += [f"G1 {axis}{j.target:.4f} F{f:.1f}", "G4 P0.3"]
    out.append("M2")
    return "\n".join(out) + "\n"


def _design(s: np.ndarray, p: float, ords) -> np.ndarray:
    cols = [np.ones_like(s)]
    for n in ords:
        w = 2 * math.pi * n * s / p
        cols += [np.sin(w), np.cos(w)]
    return np.column_stack(cols)


def _vp_cost(s, u, p, ords) -> float:
    M = _design(s, p, ords)
    th, *_ = np.linalg.lstsq(M, u, rcond=None)
    r = u - M @ th
    return float(r @ r)


def _resampled(log: AxisLog, seg) -> tuple[np.ndarray, np.ndarray]:
    x = log.x[seg.i0:seg.i1]
    u = log.u[seg.i0:seg.i1]
    order = np.argsort(x)
    xs, us = x[order], u[order]
    ds = abs(seg.v) * log.Ts
    grid = np.arange(xs[0], xs[-1], ds)
    return grid, np.interp(grid, xs, us)


def _start_pitch(s, u, ords) -> float:
    """The pitch from the strongest spectral line of the longest segment, checked against each order."""
    ds = s[1] - s[0]
    n = len(s)
    pad = 1 << math.ceil(math.log2(n * 16))
    spec = np.abs(np.fft.rfft((u - u.mean()) * np.hanning(n), pad))
    freq = np.fft.rfftfreq(pad, ds)
    lo = 1.0 / (s[-1] - s[0])                       # at least one period in the segment
    ok = freq >= lo
    if not ok.any():
        raise IdentError("ripple: no segment is long enough to resolve a ripple period")
    f_peak = freq[ok][np.argmax(spec[ok])]
    cands = [nn / f_peak for nn in ords if nn / f_peak <= (s[-1] - s[0])]
    if not cands:
        raise IdentError(f"ripple: the segments ({s[-1] - s[0]:.1f} mm) are shorter than the ripple period "
                         f"the spectrum suggests ({max(ords) / f_peak:.1f} mm)")
    return min(cands, key=lambda p: _vp_cost(s, u, p, ords))


def _fit_segment(s, u, p0, ords) -> float:
    """p by nonlinear least squares on (p, mean, harmonics), from p0 refined by variable projection."""
    r = minimize_scalar(lambda p: _vp_cost(s, u, p, ords), bounds=(0.9 * p0, 1.1 * p0), method="bounded",
                        options={"xatol": 1e-9 * p0})
    M = _design(s, r.x, ords)
    th0, *_ = np.linalg.lstsq(M, u, rcond=None)

    def resid(z):
        return _design(s, z[0], ords) @ z[1:] - u
    sol = least_squares(resid, np.concatenate([[r.x], th0]), method="lm", xtol=1e-12, ftol=1e-12)
    if not sol.success:
        raise IdentError(f"ripple: the nonlinear least squares did not converge ({sol.message})")
    return float(sol.x[0])


def identify(logs: list[AxisLog], cfg: Config, axis: str) -> IdentResult:
    a = axis_of(cfg, axis)
    ords = orders(cfg, axis)
    segs = []
    for lg in logs:
        lg.need(100, "ripple")
        found = constant_speed_segments(lg.x, lg.Ts, min_len_mm=1.0)
        if not found:
            raise IdentError(f"{lg.path}: no constant-speed segment (ripple needs constant-speed jogs)")
        segs += [(lg, sg) for sg in found]
    data = [_resampled(lg, sg) for lg, sg in segs]
    longest = max(range(len(data)), key=lambda i: data[i][0][-1] - data[i][0][0])
    p0 = _start_pitch(*data[longest], ords)
    usable = [i for i, (s, _) in enumerate(data) if s[-1] - s[0] >= 1.2 * p0]
    if not usable:
        raise IdentError(f"ripple: no constant-speed segment covers 1.2 ripple periods ({1.2 * p0:.2f} mm)")
    pitches = np.array([_fit_segment(*data[i], p0, ords) for i in usable])
    # the common p: [Z] takes the mean over experiments; the joint least-squares p over every
    # segment (each with its own mean and harmonics) weighs them by their length and is tighter
    pm = float(pitches.mean())
    joint = minimize_scalar(lambda q: sum(_vp_cost(*data[i], q, ords) for i in usable),
                            bounds=(pm * 0.995, pm * 1.005), method="bounded", options={"xatol": 1e-9 * pm})
    p = float(joint.x)
    p_se = float(pitches.std(ddof=1) / math.sqrt(len(pitches))) if len(pitches) > 1 else float("nan")
    # refit every segment at the common p: complex amplitudes c_n = g_n e^{i q_n} and u_nom
    C, unom, resid_all, u_all = [], [], [], []
    for i in usable:
        s, u = data[i]
        M = _design(s, p, ords)
        th, *_ = np.linalg.lstsq(M, u, rcond=None)
        # A sin w + B cos w = g sin(w + q): g e^{iq} = A + iB
        C.append(th[1::2] + 1j * th[2::2])
        nper = int((s[-1] - s[0]) // p)
        sel = s - s[0] <= nper * p
        unom.append(float(np.mean(u[sel])))
        u_all.append(u)
        resid_all.append(u - M @ th)
    C = np.array(C)
    unom = np.array(unom)
    if np.ptp(unom) < 1e-9 * max(1.0, abs(unom).max()):
        raise IdentError("ripple: every segment has the same command level; a_n needs jogs at several loads")
    harm, se_h, res_g = [], [], []
    for j, n in enumerate(ords):
        c = C[:, j]
        P = np.array([[np.sum(c.real**2), np.sum(c.real * c.imag)], [np.sum(c.real * c.imag), np.sum(c.imag**2)]])
        _w, V = np.linalg.eigh(P)
        q = math.atan2(V[1, 1], V[0, 1])
        g = (c * np.exp(-1j * q)).real
        (an, bn), cov = np.polyfit(unom, g, 1, cov="unscaled") if len(g) > 2 else (np.polyfit(unom, g, 1), None)
        if an * unom.max() + bn < 0:          # sign: g_n > 0 at the largest load, as in [Z] Table 1
            q, an, bn, g = q + math.pi, -an, -bn, -g
        q = (q + math.pi) % (2 * math.pi) - math.pi
        q = q if q >= 0 else q + 2 * math.pi
        rg = g - (an * unom + bn)
        dof = max(len(g) - 2, 1)
        s2 = float(rg @ rg) / dof
        se_ab = np.sqrt(np.diag(cov) * s2) if cov is not None else [float("nan")] * 2
        perp = (c * np.exp(-1j * q)).imag
        q_se = float(np.sqrt(np.sum(perp**2) / dof) / math.sqrt(np.sum(g**2))) if np.sum(g**2) > 0 else float("nan")
        harm.append([n, float(an), float(bn), float(q)])
        se_h.append([0.0, float(se_ab[0]), float(se_ab[1]), q_se])
        res_g.append(rg)
    u_cat = np.concatenate(u_all)
    r_cat = np.concatenate(resid_all)
    means = np.concatenate([np.full(len(u), np.mean(u)) for u in u_all])
    params = {"ripple": {"pitch_mm": p, "harmonics": harm}}
    fit = {
        "rms_residual": float(np.sqrt(np.mean(r_cat**2))), "residual_unit": a.force_unit,
        "r2": r_squared(u_cat - means, r_cat), "n_samples": len(u_cat), "segments": len(usable),
        "pitch_per_segment_mm": pitches.tolist(), "pitch_mean_mm": pm, "u_nominal": unom.tolist(),
        "se": {"ripple": {"pitch_mm": p_se, "harmonics": se_h}},
    }
    s, u = data[usable[int(np.argmax(unom))]]
    curves = [{"title": "ripple: command at the largest load against distance ([Z] Fig. 18)",
               "x": s, "xlabel": f"{axis} (mm)", "ylabel": f"command ({a.force_unit})", "measured": u,
               "fitted": _design(s, p, ords) @ np.linalg.lstsq(_design(s, p, ords), u, rcond=None)[0]}]
    return IdentResult("ripple", axis, params, fit, [(lg.path, lg.sha256) for lg in logs], cfg.sha256, curves)


PROCEDURE = Procedure(
    name="ripple",
    summary="force-ripple pitch, phases and load dependence from constant-speed jogs ([Z] §2.3, eq 16–17)",
    excite=excite, identify=identify, gcode=gcode)
