"""``make reproduce-zhao``: [Z]'s contour-controller comparisons (Tables 5–6, the circle, ch. 4) beside cncilc's.

Run as ``python -m cnc_ilc.experiments.reproduce_zhao [--out results]``. Every case runs the
sample programs of :mod:`cnc_ilc.experiments.samples` on ``configs/micromill.yaml``
(``controller.type`` and the case's overrides set as ``--set`` would); tables
print as markdown and go to ``results/zhao-*.md``, with one plot of contour
error against time per case. These are simulations of a model, not [Z]'s
hardware: the comparison is of shape and ordering.

Columns are [Z]'s (§3.4.1): |ε|max, ε std and |ε mean| in µm, with ε the
signed contour error (positive to the left of travel).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from ..config import load_config
from ..gcode import parse_text
from ..ilc.compensate import compensate
from ..io import write_atomic
from ..plot import _figure, _save
from ..run.simulate import run_program
from .samples import sample_program

ROOT = Path(__file__).resolve().parents[2]
MICROMILL = ROOT / "configs" / "micromill.yaml"

#: [Z] Tables 5–6 (zhao-spec §3): (|ε max|, ε std, |ε mean|) µm
TABLE5 = {(1200, "pid"): (7.64, 1.44, 1.95), (1200, "dsmcc"): (1.60, 0.25, 0.33),
          (1800, "pid"): (14.93, 2.70, 2.58), (1800, "dsmcc"): (3.44, 0.41, 0.44)}
TABLE6 = {(1200, "pid"): (7.35, 0.95, 1.10), (1200, "dsmcc"): (1.46, 0.26, 0.36),
          (1800, "pid"): (16.66, 2.00, 1.94), (1800, "dsmcc"): (2.35, 0.40, 0.33)}
#: the circle, from [Z]'s text only (no table): (max, std, mean), None where not printed
CIRCLE = {("A", "pid"): (7.95, 0.57, None), ("A", "dsmcc"): (1.11, None, None),
          ("B", "pid"): (8.7, None, 7.78), ("B", "dsmcc"): (None, None, None),
          ("C", "pid"): (None, 3.38, None), ("C", "dsmcc"): (None, None, None)}

#: Case B: +4 kg on Y. b = k_d k_m / m ([Z] eq 14); [Z] gives b_y = 341.7 but not m_y. cncilc takes
#: a 20 kg moving Y stage (it carries X; chosen), so b_y becomes 341.7 · 20 / 24 = 284.75 in the
#: plant, while the controllers keep their nominal model b_y = 341.7.
Y_MASS_KG = 20.0
PAYLOAD_KG = 4.0
#: Case C ([Z] §3.4.4, zhao-spec §3): 1.05 A on X's current loop from 0.083 to 0.75 s = 3.0 V at 0.35 A/V
STEP_X = "sim.disturbances=[{axis: X, start_s: 0.083, end_s: 0.75, force: 3.0}]"
#: DSMCC's eq 81–83 bound widened to cover case C's step (the config's default covers friction only)
WIDE_BOUND = ("controller.dsmcc.d_lower=[-3.5, -3.5]", "controller.dsmcc.d_upper=[3.5, 3.5]")

CH4 = (("Frenet frame, linear error, no inner loop", ("frenet", "linear", "none")),
       ("optimal frame, linear error, no inner loop", ("optimal", "linear", "none")),
       ("optimal frame, substitute error, ISMC", ("optimal", "substitute", "ismc")))


def case_b_sets() -> tuple[str, ...]:
    cfg = load_config(MICROMILL)
    b_y = 1.0 / cfg.axis("Y").inertia
    b_new = b_y * Y_MASS_KG / (Y_MASS_KG + PAYLOAD_KG)
    return (f"axes.Y.inertia={1.0 / b_new:.9g}",)


def run_case(sample: str, feed: float | None, sets: tuple[str, ...]):
    """Run a sample program on the micro mill with overrides; the RunResult."""
    cfg = load_config(MICROMILL, sets)
    text = sample_program(sample, cfg, feed)
    prog = parse_text(text, f"{sample}.nc", cfg.kinematics.axes)
    return run_program(prog, cfg)


def zhao_figures(res) -> tuple[float, float, float]:
    """(|ε max|, ε std, |ε mean|) µm of a run, [Z] §3.4.1."""
    m = res.metrics
    return m["eps_p_max_um"], m["eps_p_std_um"], abs(m["eps_p_mean_um"])


def _cell(z, ours) -> str:
    return f"{'–' if z is None else f'{z:.2f}'} / {ours:.2f}"


def _plot(runs: dict, path: Path, title: str) -> None:
    plt = _figure()
    fig, ax = plt.subplots(figsize=(8, 3.5))
    for label, res in runs.items():
        c = res.contours[0]
        ax.plot(c.t[:c.n_des], res.signed_eps_p()[:c.n_des] * 1e3, lw=0.7, label=label)
    ax.set_xlabel("time t [s]")
    ax.set_ylabel("contour error ε [µm]")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    _save(fig, path)
    plt.close(fig)


def _planar_table(name: str, sample: str, paper: dict, out: Path) -> str:
    head = ["| feed | controller | \\|ε max\\| µm [Z] / cncilc | ε std | \\|ε mean\\| | saturated |",
            "|---|---|---|---|---|---|"]
    for feed in (1200, 1800):
        runs = {}
        for ctl in ("pid", "dsmcc"):
            res = run_case(sample, feed, (f"controller.type={ctl}",))
            runs[ctl] = res
            f = zhao_figures(res)
            z = paper[(feed, ctl)]
            head.append(f"| F{feed} ({feed / 60:g} mm/s) | {ctl} | {_cell(z[0], f[0])} | {_cell(z[1], f[1])} | "
                        f"{_cell(z[2], f[2])} | {res.metrics['saturated_samples']} |")
        ratio = runs["dsmcc"].metrics["eps_p_max_um"] / runs["pid"].metrics["eps_p_max_um"]
        zr = paper[(feed, "dsmcc")][0] / paper[(feed, "pid")][0]
        head.append(f"| F{feed} | DSMCC / PID, max | {zr:.2f} / {ratio:.2f} | | | |")
        _plot(runs, out / f"zhao-{sample}-F{feed}.png", f"{name}, F{feed}: contour error against time")
    return "\n".join([f"### {name}", "", *head])


def table5(out: Path) -> str:
    return _planar_table("[Z] Table 5: guitar", "guitar", TABLE5, out)


def table6(out: Path) -> str:
    return _planar_table("[Z] Table 6: dog bone", "dogbone", TABLE6, out)


def circle(out: Path) -> str:
    cases = {"A": ("nominal", ()), "B": (f"+{PAYLOAD_KG:g} kg on Y (b_y × {Y_MASS_KG:g}/"
                                          f"{Y_MASS_KG + PAYLOAD_KG:g} in the plant)", case_b_sets()),
             "C": ("3.0 V step on X, 0.083–0.75 s", (STEP_X,))}
    rows = ["| case | controller | max µm [Z] / cncilc | std | mean (signed) | saturated |",
            "|---|---|---|---|---|---|"]
    for case, (what, sets) in cases.items():
        runs = {}
        ctls = [("pid", "pid", ()), ("dsmcc", "dsmcc", ())]
        if case == "C":
            ctls.append(("dsmcc", "dsmcc, bound ±3.5 V", WIDE_BOUND))
        for ctl, label, extra in ctls:
            res = run_case("circle", None, (*sets, f"controller.type={ctl}", *extra))
            runs[label] = res
            m = res.metrics
            z = CIRCLE[(case, ctl)]
            rows.append(f"| {case}: {what} | {label} | {_cell(z[0], m['eps_p_max_um'])} | "
                        f"{_cell(z[1], m['eps_p_std_um'])} | {_cell(z[2], m['eps_p_mean_um'])} | "
                        f"{m['saturated_samples']} |")
        _plot(runs, out / f"zhao-circle-{case}.png", f"circle, case {case}: {what}")
    return "\n".join(["### [Z] §3.4.4: circle of eq 85 (R 2 mm, 37.699 mm/s)", "",
                      "[Z] gives these in its text only; – where it prints no number.", "", *rows])


def ch4(out: Path) -> str:
    rows = ["| controller | max µm | std µm | saturated | frame cost max |", "|---|---|---|---|---|"]
    runs = {}
    for label, (frame, error, inner) in CH4:
        res = run_case("dogbone3d", 1200, ("controller.type=task_frame", f"controller.task_frame.frame={frame}",
                                           f"controller.task_frame.error={error}",
                                           f"controller.task_frame.inner={inner}"))
        runs[label] = res
        m = res.metrics
        rows.append(f"| {label} | {m['eps_p_max_um']:.3f} | {m['eps_p_std_um']:.3f} | "
                    f"{m['saturated_samples']} | {m['frame_cost_max']:.3g} |")
    _plot(runs, out / "zhao-ch4.png", "3-D dog bone, F1200: moving-frame controllers")
    return "\n".join(["### [Z] ch. 4: 3-D dog bone at F1200 (20 mm/s)", "",
                      "[Z] (text only): frame cost max 6.5 (Frenet) → < 4e-4 (optimal); the Frenet frame "
                      "saturated every axis; full controller max about 5 µm → under 1 µm.", "", *rows])


def silc_on_dsmcc(out: Path, iters: int = 6) -> str:
    """sILC over PID and over DSMCC on the guitar at F1800 (beyond both sources)."""
    cfg0 = load_config(MICROMILL)
    prog = out / "zhao-programs" / "guitar_f1800.nc"
    write_atomic(prog, sample_program("guitar", cfg0, 1800.0))
    rows = ["| controller | iteration 0 max µm | last max µm | iteration 0 RMS µm | last RMS µm | best iteration |",
            "|---|---|---|---|---|---|"]
    for ctl in ("pid", "dsmcc"):
        cfg = load_config(MICROMILL, (f"controller.type={ctl}",))
        res = compensate(str(prog), cfg, method="silc", iters=iters, out_dir=out / "zhao-programs" / ctl)
        first = res.iterations[0].metrics
        last = res.iterations[-1].metrics
        rows.append(f"| sILC over {ctl} | {first['eps_p_max_um']:.3f} | {last['eps_p_max_um']:.3f} | "
                    f"{first['eps_p_rms_um']:.3f} | {last['eps_p_rms_um']:.3f} | {res.best_iter} |")
    return "\n".join([f"### sILC on top of the controllers: guitar F1800, {iters} iterations, α = 0.5", "",
                      *rows])


TABLES = {"table5": table5, "table6": table6, "circle": circle, "ch4": ch4, "silc": silc_on_dsmcc}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m cnc_ilc.experiments.reproduce_zhao", description=__doc__)
    ap.add_argument("what", nargs="*", choices=[*TABLES, []], default=[])
    ap.add_argument("--out", default=str(ROOT / "results"))
    a = ap.parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    for name in a.what or list(TABLES):
        md = TABLES[name](out)
        write_atomic(out / f"zhao-{name}.md", md + "\n")
        print(md + "\n", flush=True)
    return 0


if __name__ == "__main__":
    np.seterr(all="ignore")
    sys.exit(main())
