"""``make reproduce-*``: cncilc's figures beside the published ones of [L] Tables I–III.

Run as ``python -m cnc_ilc.experiments.reproduce table1|table2|table3|paper [--out results]``.
Each table prints as markdown; the figures go to ``results/`` as PNG.
Simulation differs from the hardware of [L]: the comparison shows shape and
ordering, not equal numbers.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..config import load_config
from ..ilc.compensate import METRICS, compensate
from ..io import write_atomic
from ..plot import plot_curves, plot_rms
from .samples import sample_program

ROOT = Path(__file__).resolve().parents[2]

#: the laws of Tables I and II: [L]'s two, and cncilc's model-based one
LAWS = ("tracking", "silc", "model-silc")

#: [L] Tables I–III (seed-notes §6): ε_p MAX µm, ε_p RMS µm, ε_o MAX rad, ε_o RMS rad
PAPER = {
    "table1": {"initial": (8.656, 5.380, 3.29e-4, 2.993e-4),
               "tracking ILC": (2.628, 0.830, 3.0e-5, 7.043e-6),
               "sILC": (2.399, 0.755, 2.512e-5, 6.845e-6)},
    "table2": {"initial": (49.633, 26.664, 7.45e-4, 3.139e-4),
               "tracking ILC": (36.992, 2.591, 4.45e-4, 3.782e-5),
               "sILC": (15.376, 0.896, 2.59e-4, 1.285e-5)},
    "table3": {"F1500, uncompensated": (49.633, 26.664, 7.45e-4, 3.139e-4),
               "F3000, after 6 sILC iterations": (36.244, 3.149, 6.104e-4, 4.727e-5)},
}


def _fmt(v: float, k: int) -> str:
    return f"{v:.3f}" if k < 2 else f"{v:.3e}"


def _table(title: str, rows: list[tuple[str, tuple, tuple]], base: tuple, base_ours: tuple) -> str:
    head = ("| | " + " | ".join(f"{m} [L]" + " | " + f"{m} cncilc" for m in
                                ("ε_p MAX µm", "ε_p RMS µm", "ε_o MAX rad", "ε_o RMS rad")) + " |")
    sep = "|---" * 9 + "|"
    out = [f"### {title}", "", head, sep]
    for name, paper, ours in rows:
        cells = []
        for k in range(4):
            cells.append("–" if paper is None else _fmt(paper[k], k))      # a law [L] does not have
            cells.append(_fmt(ours[k], k))
        out.append(f"| {name} | " + " | ".join(cells) + " |")
    out += ["", "% reduction from the first row ([L] / cncilc):", "",
            "| | ε_p MAX | ε_p RMS | ε_o MAX | ε_o RMS |", "|---|---|---|---|---|"]
    for name, paper, ours in rows[1:]:
        cells = [("–" if paper is None else f"{100 * (1 - paper[k] / base[k]):.1f}")
                 + f" / {100 * (1 - ours[k] / base_ours[k]):.1f}" for k in range(4)]
        out.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(out)


def _final_iter(res) -> int:
    """The iteration a table row shows: the last, or the best if the divergence guard stopped the run."""
    return res.best_iter if res.stop.startswith("divergence") else len(res.iterations) - 1


def _final(res) -> tuple:
    """The metrics of :func:`_final_iter`'s iteration."""
    m = res.iterations[_final_iter(res)].metrics
    return tuple(m[k] for k in METRICS)


def _stops(res_by_method: dict) -> str:
    notes = []
    for method, res in res_by_method.items():
        if res.stop.startswith("divergence"):
            notes.append(f"{method}: {res.stop}; the row shows its best iteration, "
                         f"{res.best_iter}.")
        notes += [f"{method}: {w}" for w in res.warnings]
    return ("\n\n" + "\n".join(f"- {n}" for n in notes)) if notes else ""


def _first(res) -> tuple:
    m = res.iterations[0].metrics
    return tuple(m[k] for k in METRICS)


def _two_methods(name: str, program: Path, iters: int, out: Path, title: str, cfg) -> str:
    work = out / f"{name}-programs"
    res = {}
    for method in LAWS:
        res[method] = compensate(str(program), cfg, method=method, iters=iters, alpha=0.5,
                                 out_dir=work / method)
        plot_curves(res[method].curves, out / f"{name}-{method}.png",
                    title=f"{program.name}: {method}, alpha 0.5 ([L] Fig. "
                          f"{'9/10' if name == 'table1' else '13/14'} style)")
    init = _first(res["silc"])
    paper = PAPER[name]
    rows = [("initial", paper["initial"], init),
            ("tracking ILC", paper["tracking ILC"], _final(res["tracking"])),
            ("sILC", paper["sILC"], _final(res["silc"])),
            ("model-based sILC (cncilc; not in [L])", None, _final(res["model-silc"]))]
    for method in LAWS:
        write_atomic(out / f"{name}-{method}.txt", res[method].to_text() + "\n")
    plot_rms({m: r.iterations for m, r in res.items()}, out / f"{name}-rms.png",
             title=f"{program.name}: ε_p RMS against iteration, every law")
    return _table(title, rows, paper["initial"], init) + _stops(res)


def table1(out: Path) -> str:
    cfg = load_config(None)
    return _two_methods("table1", ROOT / "gcode_samples" / "saddle.nc", 7, out,
                        "Table I: saddle, F1000, α = 0.5, 7 iterations", cfg)


def table2(out: Path) -> str:
    cfg = load_config(None)
    return _two_methods("table2", ROOT / "gcode_samples" / "butterfly.nc", 6, out,
                        "Table II: butterfly, F1500, α = 0.5, 6 iterations", cfg)


def table3(out: Path) -> str:
    cfg = load_config(None)
    f3000 = out / "table3-programs" / "butterfly_f3000.nc"
    write_atomic(f3000, sample_program("butterfly", cfg, 3000.0, 0.5))
    base = compensate(str(ROOT / "gcode_samples" / "butterfly.nc"), cfg, iters=0,
                      out_dir=out / "table3-programs" / "f1500")
    fast = compensate(str(f3000), cfg, method="silc", iters=6, alpha=0.5,
                      out_dir=out / "table3-programs" / "f3000")
    model = compensate(str(f3000), cfg, method="model-silc", iters=6, alpha=0.5,
                       out_dir=out / "table3-programs" / "f3000-model-silc")
    plot_curves([("F1500 uncompensated", *base.curves[0][1:]),
                 ("F3000 uncompensated", *fast.curves[0][1:]),
                 ("F3000 after 6 sILC iterations", *fast.curves[_final_iter(fast)][1:]),
                 (f"F3000, model-silc iteration {_final_iter(model)}", *model.curves[_final_iter(model)][1:])],
                out / "table3.png", title="butterfly: F3000 with sILC against F1500 without")
    write_atomic(out / "table3-silc.txt", fast.to_text() + "\n")
    write_atomic(out / "table3-model-silc.txt", model.to_text() + "\n")
    plot_rms({"silc": fast.iterations, "model-silc": model.iterations}, out / "table3-rms.png",
             title=f"{f3000.name}: ε_p RMS against iteration")
    paper = PAPER["table3"]
    rows = [("F1500, uncompensated", paper["F1500, uncompensated"], _first(base)),
            ("F3000, after 6 sILC iterations", paper["F3000, after 6 sILC iterations"],
             _final(fast)),
            (f"F3000, model-based sILC, iteration {_final_iter(model)} of 6 (cncilc; not in [L])", None,
             _final(model))]
    extra = (f"\n\ncncilc, F3000 uncompensated: ε_p MAX {_first(fast)[0]:.3f} µm, "
             f"RMS {_first(fast)[1]:.3f} µm" + _stops({"silc": fast, "model-silc": model}))
    return _table("Table III: butterfly, F3000 after 6 sILC iterations vs F1500 uncompensated",
                  rows, paper["F1500, uncompensated"], _first(base)) + extra


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m cnc_ilc.experiments.reproduce", description=__doc__)
    ap.add_argument("what", choices=["table1", "table2", "table3", "paper"])
    ap.add_argument("--out", default=str(ROOT / "results"))
    a = ap.parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    todo = ["table1", "table2", "table3"] if a.what == "paper" else [a.what]
    fns = {"table1": table1, "table2": table2, "table3": table3}
    for t in todo:
        md = fns[t](out)
        (out / f"{t}.md").write_text(md + "\n")
        print(md + "\n", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())

