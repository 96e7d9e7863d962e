"""What a learning pass costs beside its run: ``make bench``'s ``learn_pass_over_run`` and
``model_pass_over_sims``, in one fresh process (``python benchmarks/learn_cost.py PROGRAM``).

In process, so that interpreter start-up (about 3 s a command here) is in no figure:

- a run: the original read and run as ``cncilc run -j 1`` runs it (read, references, simulation,
  measurement), best of two;
- ``compensate --iters 1`` (sILC): every simulated run of a contour is counted (iteration 0 runs
  twice with noise on, for the noise floor), and each learning pass is what the command took beyond
  those runs, each at the original's run time: ``learn_pass_over_run`` = (T − R·T_run) / P / T_run
  for R runs and P = 2 passes. Program 1's own references (its knots are denser than the
  original's) are in the pass, not in the runs;
- ``compensate --iters 0 --method model-silc``: its pass is what it took beyond its runs, and the
  simulations it must do are its inner model runs (three a contour), timed where they are called
  (simulation and the measurement of its errors): ``model_pass_over_sims`` = pass / their time.

The runs are timed where they happen: the ratios take off the runs' simulations as timed inside
the command (``*_sims_s``), and only the rest of a run (reading, the original's references:
``learn_run_other_s``) from the separate run; the run ``learn_pass_over_run`` divides by is
likewise one of the command's own, its simulations' time a run plus that rest
(``learn_run_in_command_s``). This machine's speed drifts by 10 to 20 % between minutes: a
whole run timed a minute apart moved the older estimate, kept as ``*_by_run_time``, by ±0.2 of
a run (0.43 to 0.66 on one program and one code, against 0.33 to 0.38 this way).
"""

from __future__ import annotations

import json
import sys
import tempfile
import time
from pathlib import Path


def _timed(mod, name: str, acc: dict, key: str):
    f = getattr(mod, name)

    def g(*a, **k):
        t = time.perf_counter()
        try:
            return f(*a, **k)
        finally:
            acc[key] = acc.get(key, 0.0) + time.perf_counter() - t
            acc[key + "_n"] = acc.get(key + "_n", 0) + 1
    setattr(mod, name, g)
    return f


def main(program: str) -> dict:
    import cnc_ilc.run.simulate as run_mod
    import cnc_ilc.run.stream as stream_mod
    from cnc_ilc.config import load_config
    from cnc_ilc.gcode import read_program
    from cnc_ilc.ilc.compensate import compensate
    from cnc_ilc.run.stream import stream_program

    cfg = load_config(None)
    root = Path(__file__).resolve().parents[1]
    small = root / "gcode_samples" / "saddle.nc"
    with tempfile.TemporaryDirectory() as d:          # warm every compiled kernel on one lap
        compensate(str(small), cfg, iters=1, out_dir=Path(d) / "w")
        compensate(str(small), cfg, iters=0, method="model-silc", out_dir=Path(d) / "wm")

    def a_run():
        acc: dict = {}
        orig = _timed(stream_mod, "simulate_contour", acc, "sims")
        try:
            t = time.perf_counter()
            prog = read_program(program, cfg.kinematics.axes, home=cfg.home)
            stream_program(prog, cfg)
            return time.perf_counter() - t, acc["sims"]
        finally:
            stream_mod.simulate_contour = orig
    t_run, sims_run = min(a_run(), a_run())
    other = t_run - sims_run                     # a run beyond its simulations: read, references
    n = len(read_program(program, cfg.kinematics.axes, home=cfg.home).contours)
    out = {"learn_run_s": round(t_run, 2), "learn_run_other_s": round(other, 2)}
    with tempfile.TemporaryDirectory() as d:
        acc: dict = {}
        orig = _timed(stream_mod, "simulate_contour", acc, "runs")
        try:
            t = time.perf_counter()
            compensate(program, cfg, iters=1, out_dir=Path(d) / "s")
            t_s = time.perf_counter() - t
            runs = acc["runs_n"] / n
        finally:
            stream_mod.simulate_contour = orig
        out["learn_compensate_iters1_s"] = round(t_s, 2)
        out["learn_runs"] = round(runs, 3)
        out["learn_sims_s"] = round(acc["runs"], 2)
        pass_s = (t_s - acc["runs"] - runs * other) / 2
        run_in = acc["runs"] / runs + other     # a run as the command's own runs went
        out["learn_run_in_command_s"] = round(run_in, 2)
        out["learn_pass_s"] = round(pass_s, 2)
        out["learn_pass_over_run"] = round(pass_s / run_in, 3)
        out["learn_pass_over_run_by_run_time"] = round((t_s - runs * t_run) / 2 / t_run, 3)
        acc = {}
        orig = _timed(stream_mod, "simulate_contour", acc, "runs")
        orig_inner = _timed(run_mod, "simulate_contour", acc, "inner")   # the law imports it when it runs
        try:
            t = time.perf_counter()
            compensate(program, cfg, iters=0, method="model-silc", out_dir=Path(d) / "m")
            t_m = time.perf_counter() - t
        finally:
            stream_mod.simulate_contour = orig
            run_mod.simulate_contour = orig_inner
        runs = acc["runs_n"] / n
        inner = acc["inner"]                    # the runs call stream's own binding, not this one
        pass_m = t_m - acc["runs"] - runs * other
        out["model_compensate_iters0_s"] = round(t_m, 2)
        out["model_sims_s"] = round(acc["runs"], 2)
        out["model_inner_sims_s"] = round(inner, 2)
        out["model_inner_sims_per_contour"] = round(acc["inner_n"] / n, 3)
        out["model_pass_s"] = round(pass_m, 2)
        out["model_pass_over_sims"] = round(pass_m / inner, 3)
        out["model_pass_over_sims_by_run_time"] = round((t_m - runs * t_run) / inner, 3)
    return out


if __name__ == "__main__":
    print(json.dumps(main(sys.argv[1])))
