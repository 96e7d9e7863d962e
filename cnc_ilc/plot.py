"""Figures in the manner of [L] Fig. 9, 10 and 14 (matplotlib, Agg, PNG)."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def _figure():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path, protect=()):
    from .io import atomic_output  # the same atomic, input-protecting rule as every output

    with atomic_output(path, protect, suffix=".png") as tmp:
        fig.savefig(tmp, dpi=120, metadata={"Software": None})


def plot_curves(curves, path, title="", protect=()):
    """ε_p (µm) and ε_o (rad) against arc length (mm), one curve per (label, s, ep_um, eo_rad)."""
    plt = _figure()
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    for label, s, ep, eo in curves:
        a1.plot(s, ep, lw=0.8, label=label)
        a2.plot(s, eo, lw=0.8, label=label)
    a1.set_ylabel("tool-tip contour error ε_p [µm]")
    a2.set_ylabel("orientation contour error ε_o [rad]")
    a2.set_xlabel("arc length s [mm]")
    a1.grid(alpha=0.3)
    a2.grid(alpha=0.3)
    if len(curves) > 1:
        a1.legend(fontsize=7, ncol=min(len(curves), 8))
    if title:
        a1.set_title(title)
    fig.tight_layout()
    _save(fig, path, protect)
    plt.close(fig)


def run_curve(res, label="run"):
    """(label, s, ε_p µm, ε_o rad) of a RunResult, contours laid end to end."""
    s_all, ep, eo = [], [], []
    s0 = 0.0
    if not res.contours and res.stats:            # a streamed run: its decimated curves
        for st in res.stats:
            s, e, o = st.curve
            s_all.append(s + s0)
            ep.append(e)
            eo.append(o)
            s0 += s[-1]
        return label, np.concatenate(s_all), np.concatenate(ep), np.concatenate(eo)
    for c in res.contours:
        n = c.n_des
        s_all.append(c.s[:n] + s0)
        ep.append(c.err.eps_p[:n] * 1e3)
        eo.append(c.err.eps_o[:n])
        s0 += c.s[n - 1]
    return label, np.concatenate(s_all), np.concatenate(ep), np.concatenate(eo)


def plot_run(res, path, protect=()):
    """The contour errors of one run, [L] Fig. 9 style."""
    plot_curves([run_curve(res)], path, title=str(res.program.path), protect=protect)


def plot_fit(result, path, protect=()):
    """Measured against fitted, and the residual, per panel of an identification ([Z] Figs 18, 23, 25, 28)."""
    plt = _figure()
    panels = result.curves
    if not panels:
        return
    fig, axes = plt.subplots(2, len(panels), figsize=(8 * len(panels), 6), squeeze=False,
                             gridspec_kw={"height_ratios": [2, 1]})
    for j, c in enumerate(panels):
        top, bot = axes[0, j], axes[1, j]
        style = {"marker": "o", "ls": "none", "ms": 4} if c.get("markers") else {"lw": 0.8}
        top.plot(c["x"], c["measured"], label="measured", **style)
        top.plot(c["x"], c["fitted"], lw=0.8, label="fitted")
        bot.plot(c["x"], np.asarray(c["measured"]) - np.asarray(c["fitted"]), lw=0.8, color="tab:red",
                 **({"marker": "o", "ls": "none", "ms": 3} if c.get("markers") else {}))
        top.set_title(c["title"], fontsize=9)
        top.set_ylabel(c["ylabel"])
        bot.set_ylabel("residual")
        bot.set_xlabel(c["xlabel"])
        top.legend(fontsize=7)
        top.grid(alpha=0.3)
        bot.grid(alpha=0.3)
    fig.tight_layout()
    _save(fig, path, protect)
    plt.close(fig)


def plot_sweep(spec, rows, path, metrics=("eps_p_max_um", "eps_p_rms_um"), protect=()):
    """A sweep's metrics against its first grid key, one line per value of the second (if any)."""
    plt = _figure()
    keys = [k for k, _ in spec.grid]
    fig, axes = plt.subplots(1, len(metrics), figsize=(6 * len(metrics), 4.5), squeeze=False)
    for ax, metric in zip(axes[0], metrics, strict=True):
        good = [r for r in rows if not r.get("error") and r.get(metric) not in (None, "")]
        groups = {}
        for r in good:
            label = ", ".join(f"{k} = {r[k]}" for k in keys[1:]) or Path(r["program"]).name
            groups.setdefault((Path(r["program"]).name, label), []).append(r)
        for (prog, label), rs in groups.items():
            if keys:
                rs = sorted(rs, key=lambda r: float(r[keys[0]]))
            xs = [float(r[keys[0]]) for r in rs] if keys else list(range(len(rs)))
            ax.plot(xs, [float(r[metric]) for r in rs], "o-", lw=1,
                    label=label if len(spec.programs) == 1 else f"{prog}: {label}")
        ax.set_xlabel(keys[0] if keys else "cell")
        ax.set_ylabel(metric)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(f"{Path(spec.path).name}: {spec.command}", fontsize=9)
    fig.tight_layout()
    _save(fig, path, protect)
    plt.close(fig)


def plot_circle(res, path, protect=()):
    """The polar plot of a circular test (ISO 230-4): the radial deviation of both directions from
    the nominal radius about the LSC centre, magnified (µm on a ring), as a ballbar program draws it."""
    plt = _figure()
    fig = plt.figure(figsize=(6.4, 6.8))
    ax = fig.add_subplot(projection="polar")
    devs = []
    c = np.asarray(res.lsc_center, float)
    for p in res.paths:
        d = p.pts - c
        th = np.arctan2(d[:, 1], d[:, 0])
        dev = (np.hypot(d[:, 0], d[:, 1]) - res.radius_mm) * 1e3
        o = np.argsort(th)
        ax.plot(th[o], dev[o], lw=0.9, label="CW" if p.cw else "CCW")
        devs.append(dev)
    lo = float(min(d.min() for d in devs))
    hi = float(max(d.max() for d in devs))
    span = max(hi - lo, 1e-3)
    ax.set_rlim(lo - 0.1 * span, hi + 0.1 * span)
    ax.set_rorigin(lo - 1.5 * span)             # a ring: zero deviation is a circle, not the centre
    ax.set_title(f"circular test, R {res.radius_mm:g} mm, F{res.feed_mm_min:g}, {res.plane}\n"
                 f"G cw {res.G_cw_um:.2f}  ccw {res.G_ccw_um:.2f}  G(b) {res.G_b_um:.2f}  H {res.H_um:.2f}  "
                 f"F {res.F_min_um:+.2f}…{res.F_max_um:+.2f} µm\n(radial scale: µm from the nominal radius)",
                 fontsize=9)
    ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    _save(fig, path, protect)
    plt.close(fig)


def plot_rms(iterations_by_law: dict, path, title="", protect=()):
    """ε_p RMS (µm) against iteration for each law, log scale: ``{law: [Iteration, …]}``."""
    plt = _figure()
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for law, its in iterations_by_law.items():
        ax.semilogy([it.iter for it in its], [it.metrics["eps_p_rms_um"] for it in its], "o-", ms=3, label=law)
    ax.set_xlabel("iteration")
    ax.set_ylabel("tool-tip contour error ε_p RMS [µm]")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    if title:
        ax.set_title(title, fontsize=9)
    fig.tight_layout()
    _save(fig, path, protect)
    plt.close(fig)
