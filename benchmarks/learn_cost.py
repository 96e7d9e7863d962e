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

import contextlib
import json
import sys
import tempfile
import time
from pathlib import Path


@contextlib.contextmanager
def _timing(acc: dict, *targets):
    """Within it, each (module, name, key) of ``targets`` is timed into ``acc[key]`` (seconds) and
    counted into ``acc[key + "_n"]``; the modules get their functions back on leaving."""
    saved = [(mod, name, getattr(mod, name)) for mod, name, _ in targets]
    for (mod, name, f), (_, _, key) in zip(saved, targets, strict=True):
        def g(*a, _f=f, _key=key, **k):
            t = time.perf_counter()
            try:
                return _f(*a, **k)
            finally:
                acc[_key] = acc.get(_key, 0.0) + time.perf_counter() - t
                acc[_key + "_n"] = acc.get(_key + "_n", 0) + 1
        setattr(mod, name, g)
    try:
        yield acc
    finally:
        for mod, name, f in saved:
            setattr(mod, name, f)


def _timed_call(fn, acc: dict, *targets) -> float:
    """Wall time (s) of ``fn()``, with ``targets`` timed into ``acc`` (:func:`_timing`)."""
    with _timing(acc, *targets):
        t = time.perf_counter()
        fn()
        return time.perf_counter() - t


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
    runs_of = (stream_mod, "simulate_contour", "runs")   # the command's runs of a contour
    inner_of = (run_mod, "simulate_contour", "inner")    # the model law's, which imports it when it runs

    def a_run():
        acc: dict = {}
        t = _timed_call(lambda: stream_program(read_program(program, cfg.kinematics.axes, home=cfg.home), cfg),
                        acc, runs_of)
        return t, acc["runs"]
    t_run, sims_run = min(a_run(), a_run())
    other = t_run - sims_run                     # a run beyond its simulations: read, references
    n = len(read_program(program, cfg.kinematics.axes, home=cfg.home).contours)
    out = {"learn_run_s": round(t_run, 2), "learn_run_other_s": round(other, 2)}
    with tempfile.TemporaryDirectory() as d:
        acc: dict = {}
        t_s = _timed_call(lambda: compensate(program, cfg, iters=1, out_dir=Path(d) / "s"), acc, runs_of)
        runs = acc["runs_n"] / n
        pass_s = (t_s - acc["runs"] - runs * other) / 2
        run_in = acc["runs"] / runs + other     # a run as the command's own runs went
        out["learn_compensate_iters1_s"] = round(t_s, 2)
        out["learn_runs"] = round(runs, 3)
        out["learn_sims_s"] = round(acc["runs"], 2)
        out["learn_run_in_command_s"] = round(run_in, 2)
        out["learn_pass_s"] = round(pass_s, 2)
        out["learn_pass_over_run"] = round(pass_s / run_in, 3)
        out["learn_pass_over_run_by_run_time"] = round((t_s - runs * t_run) / 2 / t_run, 3)
        acc = {}
        t_m = _timed_call(lambda: compensate(program, cfg, iters=0, method="model-silc", out_dir=Path(d) / "m"),
                          acc, runs_of, inner_of)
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
