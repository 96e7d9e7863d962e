"""``make bench``: throughput and wall-time figures, printed as one JSON object.

Benchmarks are not tests: nothing here asserts, and ``make test`` never runs it.
Wall times of whole commands include start-up (imports, the numba cache).
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
CNCILC = str(Path(sys.executable).with_name("cncilc"))


def _best(fn, repeat=3):
    best = np.inf
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return best


def _wall(args, repeat=3):
    def go():
        subprocess.run([CNCILC, *args], check=True, stdout=subprocess.DEVNULL, cwd=ROOT)
    go()  # warm the numba cache and the OS file cache
    return _best(go, repeat)


def bench_sim():
    from cnc_ilc.config import load_config
    from cnc_ilc.feed import build_reference
    from cnc_ilc.gcode import read_program
    from cnc_ilc.machine import Machine
    from cnc_ilc.servo import simulate

    cfg = load_config(None)
    prog = read_program(ROOT / "gcode_samples" / "saddle.nc", cfg.kinematics.axes)
    q = build_reference(prog, cfg, Machine(cfg.kinematics)).contours[0].q
    q = np.vstack([q] * 4)     # a long run of the full nonlinear model
    simulate(q[:100], cfg)     # compile
    res = {}

    def go():
        res["r"] = simulate(q, cfg)
    t = _best(go)
    return res["r"].steps / t


def bench_contour():
    from cnc_ilc.contour import estimate

    n = 1_000_000
    turns = 125                 # the saddle curve at F1000 sampled at 2 ms: 33 µm steps
    s = np.linspace(0, 1, n)
    ang = 2 * np.pi * turns * s
    Pd = np.column_stack([40 * np.cos(ang), 40 * np.sin(ang), 10 * np.cos(2 * ang)])
    lag = 3.0 / n
    a2 = 2 * np.pi * turns * np.clip(s - lag, 0, 1)
    Pa = np.column_stack([40 * np.cos(a2) + 0.005 * np.sin(7 * a2), 40 * np.sin(a2),
                          10 * np.cos(2 * a2)])
    O = np.column_stack([-Pd[:, 0] / 80, Pd[:, 1] / 80, np.ones(n)])
    O /= np.linalg.norm(O, axis=1)[:, None]
    estimate(Pd[:1000], O[:1000], Pa[:1000], O[:1000])   # compile
    t = _best(lambda: estimate(Pd, O, Pa, O))
    return n / t


def repeated_saddle(k: int, path: Path) -> None:
    """The saddle program with its closed loop repeated k times in one contour.

    Each repeat turns C one more revolution, so the loops join without a jump.
    """
    import re

    lines = (ROOT / "gcode_samples" / "saddle.nc").read_text().splitlines()
    i0 = next(i for i, ln in enumerate(lines) if ln.startswith("G1 "))
    i1 = next(i for i, ln in enumerate(lines) if ln.startswith("M5"))
    loop = [ln.replace("G1 ", "").replace(" F1000", "") for ln in lines[i0:i1]]
    out = lines[:i1]
    for j in range(1, k):
        turn = 360.0 * j
        out += [re.sub(r"C(-?[\d.]+)", lambda m, t=turn: f"C{float(m.group(1)) + t:.4f}", ln)
                for ln in loop]
    path.write_text("\n".join(out + lines[i1:]) + "\n")


def main():
    from cnc_ilc import __version__

    out = {"cncilc": __version__, "python": platform.python_version(),
           "machine": f"{platform.machine()}, {os.cpu_count()} cores"}
    out["sim_axis_steps_per_s"] = round(bench_sim(), 0)
    out["contour_points_per_s"] = round(bench_contour(), 0)
    out["run_saddle_s"] = round(_wall(["run", "gcode_samples/saddle.nc", "--quiet"]), 3)
    with tempfile.TemporaryDirectory() as d:
        scaling = {}
        for k in (1, 4, 16):
            p = Path(d) / f"saddle_x{k}.nc"
            repeated_saddle(k, p)
            scaling[str(k)] = round(_wall(["run", str(p), "--quiet"], repeat=3), 3)
        out["run_scaling"] = scaling
        # the same runs in-process (read, reference, simulate, estimate), without the
        # ~1 s of interpreter start-up whose jitter blurs the wall times above
        from cnc_ilc.config import load_config
        from cnc_ilc.gcode import read_program
        from cnc_ilc.run import run_program

        cfg = load_config(None)
        inproc = {}
        for k in (1, 4, 16):
            p = Path(d) / f"saddle_x{k}.nc"
            inproc[str(k)] = round(_best(lambda p=p: run_program(
                read_program(p, cfg.kinematics.axes), cfg)), 3)
        out["run_scaling_inprocess_s"] = inproc
        out["run_scaling_inprocess_s_per_loop"] = {k: round(v / int(k), 4) for k, v in inproc.items()}
    comp = ROOT / "gcode_samples" / "saddle.nc"
    with tempfile.TemporaryDirectory() as d:
        try:
            out["compensate_saddle_7_s"] = round(_wall(
                ["compensate", str(comp), "--iters", "7", "--out-dir", d, "--quiet"], repeat=2), 3)
        except subprocess.CalledProcessError:
            out["compensate_saddle_7_s"] = None
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
