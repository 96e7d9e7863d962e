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
    from cnc_ilc.gcode import read_program
    from cnc_ilc.machine.kinematics import Machine
    from cnc_ilc.reference.feed import build_reference
    from cnc_ilc.servo.loop import simulate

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


def _contour_case(step_mm: float, n: int = 1_000_000):
    """The saddle curve sampled every step_mm (10⁶ points), an actual path 3 samples behind with a
    5 µm wobble: 33 µm is F1000 at 2 ms, 2 µm a slow feed at 1 ms."""
    lap = 260.6                  # mm, the saddle's length
    ang = 2 * np.pi * np.arange(n) * step_mm / lap
    Pd = np.column_stack([40 * np.cos(ang), 40 * np.sin(ang), 10 * np.cos(2 * ang)])
    a2 = np.maximum(ang - 2 * np.pi * 3 * step_mm / lap, 0.0)
    Pa = np.column_stack([40 * np.cos(a2) + 0.005 * np.sin(7 * a2), 40 * np.sin(a2), 10 * np.cos(2 * a2)])
    O = np.column_stack([-Pd[:, 0] / 80, Pd[:, 1] / 80, np.ones(n)])
    O /= np.linalg.norm(O, axis=1)[:, None]
    return Pd, O, Pa


def _kdtree_nearest(Pd, Pa):
    """scipy's cKDTree: the nearest actual sample, then the foot on its two segments (vectorised)."""
    from scipy.spatial import cKDTree

    _, j = cKDTree(Pa).query(Pd)
    best = np.sum((Pd - Pa[j]) ** 2, axis=1)
    for lo, hi in ((np.maximum(j - 1, 0), j), (j, np.minimum(j + 1, len(Pa) - 1))):
        u = Pa[hi] - Pa[lo]
        L2 = np.maximum(np.sum(u * u, axis=1), 1e-300)
        t = np.clip(np.sum((Pd - Pa[lo]) * u, axis=1) / L2, 0.0, 1.0)
        best = np.minimum(best, np.sum((Pd - Pa[lo] - t[:, None] * u) ** 2, axis=1))
    return np.sqrt(best)


def bench_contour(step_mm: float) -> tuple[float, float]:
    """Points/s of cncilc's estimator and of the KD-tree search, on the same data."""
    from cnc_ilc.contour.estimate import estimate

    Pd, O, Pa = _contour_case(step_mm)
    n = len(Pd)
    estimate(Pd[:1000], O[:1000], Pa[:1000], O[:1000])   # compile
    t = _best(lambda: estimate(Pd, O, Pa, O))
    tk = _best(lambda: _kdtree_nearest(Pd, Pa))
    return n / t, n / tk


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


def long_program(hours: float, path: Path) -> int:
    """The saddle (F1000, 5 mm chords, about 100 blocks a minute like a CAM finishing pass) repeated
    as separate contours, each reached by a rapid, for at least ``hours`` of cycle time; the repeats."""
    from cnc_ilc.config import load_config
    from cnc_ilc.experiments.samples import sample_program

    lines = sample_program("saddle", load_config(None), 1000.0, 5.0).splitlines()
    i0 = next(i for i, ln in enumerate(lines) if ln.startswith("G0 "))
    i1 = next(i for i, ln in enumerate(lines) if ln.startswith("M5"))
    n = int(np.ceil(hours * 3600.0 / 16.63))          # 16.63 s a lap
    with open(path, "w") as fh:
        fh.write("\n".join(lines[:i0]) + "\n")
        for _ in range(n):
            fh.write("\n".join(lines[i0:i1]) + "\n")
        fh.write("\n".join(lines[i1:]) + "\n")
    return n


def _time_rss(args) -> tuple[float, float]:
    """Wall time (s) and peak RSS (MB) of one cncilc command, in a wrapper that reads its child's rusage."""
    code = ("import resource, subprocess, sys, time; t = time.perf_counter(); "
            "subprocess.run(sys.argv[1:], check=True, stdout=subprocess.DEVNULL); "
            "print(time.perf_counter() - t, resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)")
    out = subprocess.run([sys.executable, "-c", code, CNCILC, *args], check=True, capture_output=True,
                         text=True, cwd=ROOT).stdout.split()
    return round(float(out[0]), 2), round(float(out[1]) / 1024.0, 1)


#: a child process's reference build rate: ``python -c REFERENCE_RATE PROGRAM JOBS`` prints servo
#: samples a second of building every contour's reference (chunks of 4 contours per worker task)
REFERENCE_RATE = """
import sys, time
from cnc_ilc.config import load_config
from cnc_ilc.reference.feed import contour_reference
from cnc_ilc.gcode import read_program
from cnc_ilc.run.parallel import default_jobs, machine_for
from cnc_ilc.gcode.jobs import job_of
from cnc_ilc.run.stream import ordered_map

def build(task):
    cfg, items = task
    m = machine_for(cfg.kinematics)
    return sum(len(contour_reference(j, j.k, cfg, m).t) for j in items)

cfg = load_config(None)
p = read_program(sys.argv[1], cfg.kinematics.axes)
jobs = int(sys.argv[2]) or default_jobs()
ks = range(len(p.contours))
def tasks():
    return ((cfg, [job_of(p, k) for k in ks[i:i + 4]]) for i in range(0, len(ks), 4))
sum(ordered_map(build, list(tasks())[:4 * jobs], jobs))   # warm: start every worker, load its compiled code
t = time.perf_counter()
n = sum(ordered_map(build, tasks(), jobs))
print(n / (time.perf_counter() - t))
"""


def bench_long(out: dict) -> None:
    """Hour-long programs: time and memory of run (and compensate), run over the servo kernel, inspect."""
    import cnc_ilc.servo.loop as loop
    from cnc_ilc.config import load_config
    from cnc_ilc.gcode import read_program
    from cnc_ilc.run.stream import stream_program

    with tempfile.TemporaryDirectory() as d:
        one, ten = Path(d) / "saddle_1h.nc", Path(d) / "saddle_10h.nc"
        long_program(1.0, one)
        out["run_long_laps"] = long_program(10.0, ten)
        out["run_1h_s"], out["run_1h_rss_mb"] = _time_rss(["run", str(one), "--quiet", "-j", "1"])
        out["run_1h_s_all_cores"], _ = _time_rss(["run", str(one), "--quiet"])
        out["compensate_1h_iters1_s"], out["compensate_1h_rss_mb"] = _time_rss(
            ["compensate", str(one), "--quiet", "-j", "1", "--iters", "1", "--out-dir", str(Path(d) / "c")])
        # the model law: one learning pass (iteration 0's run and program 1), 3 model runs a contour
        out["compensate_1h_model_silc_iters0_s"], out["compensate_1h_model_silc_rss_mb"] = _time_rss(
            ["compensate", str(one), "--quiet", "-j", "1", "--iters", "0", "--method", "model-silc",
             "--out-dir", str(Path(d) / "m")])
        # a learning pass beside its run, in a fresh process with start-up left out (learn_cost.py)
        got = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "learn_cost.py"), str(one)], check=True,
                             capture_output=True, text=True, cwd=ROOT).stdout
        out.update(json.loads(got))
        out["run_long_s"], out["run_long_rss_mb"] = _time_rss(["run", str(ten), "--quiet", "-j", "1"])
        out["run_long_over_1h_rss"] = round(out["run_long_rss_mb"] / out["run_1h_rss_mb"], 3)
        out["compensate_over_run_rss_1h"] = round(out["compensate_1h_rss_mb"] / out["run_1h_rss_mb"], 3)
        # in process: run against the servo kernel alone, and inspect's throughput
        cfg = load_config(None)
        prog = read_program(one, cfg.kinematics.axes)
        stream_program(read_program(ROOT / "gcode_samples" / "saddle.nc", cfg.kinematics.axes), cfg)  # warm
        kernel = loop.run_periods
        acc = [0.0]

        def timed(*a):
            t = time.perf_counter()
            kernel(*a)
            acc[0] += time.perf_counter() - t
        loop.run_periods = timed
        try:
            t = time.perf_counter()
            res = stream_program(prog, cfg)
            total = time.perf_counter() - t
        finally:
            loop.run_periods = kernel
        out["run_over_kernel"] = round(total / acc[0], 3)
        del res
        # inspect in a fresh process, as the command runs (its interpreter start-up left out), so that
        # the figure does not depend on what this process did before
        for key, jobs in (("inspect_samples_per_s", 0), ("inspect_samples_per_s_j1", 1)):
            code = ("import sys, time; from cnc_ilc.config import load_config; "
                    "from cnc_ilc.gcode import read_program; from cnc_ilc.run.report import inspect_program; "
                    "from cnc_ilc.run.parallel import default_jobs; cfg = load_config(None); "
                    "p = read_program(sys.argv[1], cfg.kinematics.axes); j = int(sys.argv[2]) or default_jobs(); "
                    "inspect_program(p, cfg, jobs=j); t = time.perf_counter(); r = inspect_program(p, cfg, jobs=j); "
                    "print(r.cycle_time_s / cfg.feed.servo_period / (time.perf_counter() - t))")
            got = subprocess.run([sys.executable, "-c", code, str(one), str(jobs)], check=True, capture_output=True,
                                 text=True, cwd=ROOT).stdout
            out[key] = round(float(got), 0)
        # the reference build alone (spline, corners, feed plan, sampling, IK) on the 1-hour program,
        # in a fresh process, in servo samples a second: here (j1) and on every core
        for key, jobs in (("reference_samples_per_s", 0), ("reference_samples_per_s_j1", 1)):
            got = subprocess.run([sys.executable, "-c", REFERENCE_RATE, str(one), str(jobs)], check=True,
                                 capture_output=True, text=True, cwd=ROOT).stdout
            out[key] = round(float(got), 0)
        # a runaway program (G91 left on after a block) is refused, whatever its path length
        lines = (ROOT / "gcode_samples" / "saddle.nc").read_text().splitlines()
        k = [i for i, ln in enumerate(lines) if ln.startswith(("G1", "X"))][100]
        bad = Path(d) / "runaway.nc"
        bad.write_text("\n".join([*lines[:k + 1], "G91", *lines[k + 1:]]) + "\n")
        t = time.perf_counter()
        subprocess.run([CNCILC, "run", str(bad), "--quiet"], capture_output=True, cwd=ROOT)
        out["runaway_refusal_s"] = round(time.perf_counter() - t, 3)
        t = time.perf_counter()
        subprocess.run([CNCILC, "inspect", str(bad)], capture_output=True, cwd=ROOT, check=True)
        out["runaway_inspect_s"] = round(time.perf_counter() - t, 3)


def bench_linuxcnc_planner(out: dict) -> None:
    """feed.planner: linuxcnc: the restated LinuxCNC planner's periods a second (in process, the
    saddle on bc5), and run of the 1-hour program with it (the whole program in memory)."""
    from cnc_ilc.config import load_config
    from cnc_ilc.gcode import read_program
    from cnc_ilc.linuxcnc.canon import predict

    cfg = load_config(None)
    prog = read_program(ROOT / "gcode_samples" / "saddle.nc", cfg.kinematics.axes)
    t = time.perf_counter()
    n = len(predict(prog, cfg).t)
    out["linuxcnc_planner_periods_per_s"] = round(n / (time.perf_counter() - t), 0)
    with tempfile.TemporaryDirectory() as d:
        one = Path(d) / "saddle_1h.nc"
        long_program(1.0, one)
        out["run_1h_linuxcnc_planner_s"], out["run_1h_linuxcnc_planner_rss_mb"] = _time_rss(
            ["run", str(one), "--quiet", "--set", "feed.planner=linuxcnc"])


def bench_read(out: dict) -> None:
    """Reading the 1-hour program: the native reader and LinuxCNC's interpreter (a child process,
    gcode.interpreter: linuxcnc), best of 3 each, in process; issue 23 asks ≤ 2×."""
    from cnc_ilc.config import load_config
    from cnc_ilc.gcode.programs import read
    from cnc_ilc.linuxcnc.interp import interpreter_missing

    with tempfile.TemporaryDirectory() as d:
        one = Path(d) / "saddle_1h.nc"
        long_program(1.0, one)
        native = load_config(None)
        out["read_1h_native_s"] = round(_best(lambda: read(one, native)), 3)
        if interpreter_missing() is None:
            lc = load_config(None, ("gcode.interpreter=linuxcnc",))
            out["read_1h_linuxcnc_s"] = round(_best(lambda: read(one, lc)), 3)
            out["read_1h_linuxcnc_over_native"] = round(out["read_1h_linuxcnc_s"] / out["read_1h_native_s"], 2)


def main():
    from cnc_ilc import __version__

    out = {"cncilc": __version__, "python": platform.python_version(),
           "machine": f"{platform.machine()}, {os.cpu_count()} cores"}
    out["sim_axis_steps_per_s"] = round(bench_sim(), 0)
    for um, step in (("2um", 0.002), ("33um", 0.033)):
        ours, kd = bench_contour(step)
        out[f"contour_points_per_s_{um}"] = round(ours, 0)
        out[f"kdtree_points_per_s_{um}"] = round(kd, 0)
        out[f"contour_vs_kdtree_{um}"] = round(ours / kd, 2)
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
        from cnc_ilc.run.simulate import run_program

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
                ["compensate", str(comp), "--iters", "7", "--out-dir", d, "--quiet", "--overwrite"], repeat=2), 3)
        except subprocess.CalledProcessError:
            out["compensate_saddle_7_s"] = None
    bench_long(out)
    bench_linuxcnc_planner(out)
    bench_read(out)
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
