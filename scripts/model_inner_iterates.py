"""Where model-silc stops on LinuxCNC's planner: the ε_p RMS of each of its inner iterates at the
first learned run, and how much of the best one lies at wavelengths shorter than the Q-filter's.

On the predicted loop (``feed.planner: linuxcnc``, noise off) the law's model is the loop itself,
so each iterate's error is what the run of that program would measure (docs/linuxcnc.md, "Where
model-silc stops on the saddle")::

    python scripts/model_inner_iterates.py [--inner 6] [--gain 0.8] [--lead-s 0.006] [--set KEY=VALUE ...]

Takes a minute or two a call. It patches the law's module constants for the one process it runs.
"""

from __future__ import annotations

import argparse
import tempfile

import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("program", nargs="?", default="gcode_samples/saddle.nc")
    ap.add_argument("--inner", type=int, default=6, help="inner iterations (the law's INNER_ITERS is 3)")
    ap.add_argument("--gain", type=float, default=None, help="inner gain (INNER_GAIN)")
    ap.add_argument("--lead-s", type=float, default=None, help="phase lead, s (LEAD_S)")
    ap.add_argument("--set", action="append", default=[], help="a config override, KEY=VALUE")
    a = ap.parse_args()

    import cnc_ilc.ilc.laws.model as law
    from cnc_ilc.config import load_config
    from cnc_ilc.ilc.compensate import compensate

    law.INNER_ITERS = a.inner
    if a.gain is not None:
        law.INNER_GAIN = a.gain
    if a.lead_s is not None:
        law.LEAD_S = a.lead_s
    seen = []
    model_errors = law._model_errors

    def spy(st, ctx):
        mp, mo = model_errors(st, ctx)
        seen.append((mp.copy(), np.asarray(ctx.original.s[:len(mp)])))
        return mp, mo
    law._model_errors = spy
    cfg = load_config(None, ("feed.planner=linuxcnc", "sim.noise.enabled=false", *a.set))
    with tempfile.TemporaryDirectory() as d:
        compensate(a.program, cfg, method="model-silc", iters=0, out_dir=d)
    rms = [float(np.sqrt(np.mean(np.sum(mp * mp, axis=1)))) * 1e3 for mp, _ in seen]
    print("inner iterates, eps_p RMS um:", " ".join(f"{r:.3f}" for r in rms))
    best = int(np.argmin(rms))
    mp, s = seen[best]
    from scipy.ndimage import gaussian_filter1d

    ds = float(np.median(np.diff(s)))
    cut = cfg.ilc.q_cutoff_mm
    low = gaussian_filter1d(mp, cut / ds / 2.355, axis=0)      # a Gaussian of FWHM the cutoff
    short = float(np.sqrt(np.mean(np.sum((mp - low) ** 2, axis=1)))) * 1e3
    print(f"best iterate {best}: {rms[best]:.3f} um RMS, of which {short:.3f} um RMS at wavelengths "
          f"under the Q-filter's {cut:g} mm")
    m = s > 5.0                                                 # past the start's transient
    si = np.arange(s[m][0], s[m][-1], 0.01)
    x = np.column_stack([np.interp(si, s[m], mp[m, k]) for k in range(3)])
    power = (np.abs(np.fft.rfft(x - x.mean(0), axis=0)) ** 2).sum(1)
    f = np.fft.rfftfreq(len(si), 0.01)                          # cycles/mm
    share = power[f > 2.0].sum() / power[1:].sum()
    line = power[(f > 1.95) & (f < 2.05)].sum() / power[1:].sum()
    print(f"past 5 mm: {100 * share:.1f} % of its power above 2 cycles/mm, {100 * line:.1f} % at 2.0 "
          f"(the original's 0.5 mm chords)")


if __name__ == "__main__":
    main()
