"""``make identify-demo``: the whole identification round trip, on two plants, with a table.

For each plant: ``excite`` every procedure on the true machine (encoder
quantisation and noise on), ``identify`` them in [Z]'s order starting from a
*nominal* config whose axis model is 20–50 % off the truth (so nothing of the
true model can leak into a fit), each on the config the previous one wrote;
then ``validate``, and ``run`` the guitar at F1800 with the true and with the
identified config. Prints true, identified and error per parameter against
the tolerances of the issue that asked for it.

    python -m cnc_ilc.ident.demo [--out DIR] [--json]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

from ..config import apply_overrides, load_config, parse_config
from ..io import write_atomic
from . import REGISTRY, excite, identify
from .base import TOLERANCES as BASE_TOLERANCES
from .configout import identified_config_text

MICROMILL = Path(__file__).resolve().parents[2] / "configs" / "micromill.yaml"
NOISE = ("sim.noise.enabled=true", "sim.noise.std_mm=0.00002", "sim.noise.seed=7")
AXIS = "X"

#: every model value of the micro mill's X changed by 20–50 % (the second plant)
PLANT_B = (
    "axes.X.inertia=0.0064935", "axes.X.viscous=0.0035", "axes.X.lugre.fc=0.2", "axes.X.lugre.fs=0.1425",
    "axes.X.lugre.vs=2.8", "axes.X.lugre.sigma0=150", "axes.X.lugre.sigma1=0.35", "axes.X.lugre.a3=0.00891",
    "axes.X.ripple.pitch_mm=23.9625",
    "axes.X.ripple.harmonics=[[1, 0.0, 0.13, 2.344], [2, 0.01365, 0.00536, 4.81], [6, 0.00637, 0.000959, 3.464]]",
)
#: the micro mill's X with every model value 20–50 % off: the starting point for plant A
NOMINAL_A = (
    "axes.X.inertia=0.006", "axes.X.viscous=0.0065", "axes.X.lugre.fc=0.2", "axes.X.lugre.fs=0.25",
    "axes.X.lugre.vs=1.4", "axes.X.lugre.sigma0=60", "axes.X.lugre.sigma1=0.7", "axes.X.lugre.a3=0.009",
    "axes.X.ripple.pitch_mm=40", "axes.X.ripple.harmonics=[[1, 0.0, 0.07, 2.0], [2, 0.015, 0.009, 3.0], "
                                 "[6, 0.007, 0.0005, 3.5]]",
)

#: (parameter, procedure, tolerance kind, tolerance): rel = |err| ≤ tol × |true|; abs_floor = of
#: max(|true|, 0.005); ang = |err| ≤ tol rad. The relative tolerances of the config's own values are
#: those ``identify`` warns against (:data:`~cnc_ilc.ident.base.TOLERANCES`), one source for both
_T = BASE_TOLERANCES
TOLERANCES = {
    "inertia": ("rigid-body", "rel", _T["inertia"]), "viscous": ("rigid-body", "rel", _T["viscous"]),
    "coulomb_level": ("rigid-body", "rel", _T["lugre.fc"]), "pitch_mm": ("ripple", "rel", _T["ripple.pitch_mm"]),
    "q": ("ripple", "ang", 0.05), "a": ("ripple", "floor", 0.10), "b": ("ripple", "floor", 0.10),
    "a0": ("friction-static", "rel", _T["lugre.fc"]), "a1": ("friction-static", "rel", _T["lugre.fs"]),
    "a2": ("friction-static", "rel", _T["viscous"]), "a3": ("friction-static", "rel", _T["lugre.a3"]),
    "v0": ("friction-static", "rel", _T["lugre.vs"]), "sigma0": ("friction-dynamic", "rel", _T["lugre.sigma0"]),
    "sigma1": ("friction-dynamic", "rel", _T["lugre.sigma1"]), "eps_p_max_um": ("run guitar F1800", "rel", 0.05),
}

@dataclass
class Row:
    plant: str
    name: str
    procedure: str
    true: float
    identified: float
    kind: str
    tol: float

    @property
    def error(self) -> float:
        return self.identified - self.true

    @property
    def bound(self) -> float:
        if self.kind == "ang":
            return self.tol
        if self.kind == "floor":
            return self.tol * max(abs(self.true), 0.005)
        return self.tol * abs(self.true)

    @property
    def ok(self) -> bool:
        err = self.error
        if self.kind == "ang":
            err = (err + math.pi) % (2 * math.pi) - math.pi
        return abs(err) <= self.bound

    def line(self) -> str:
        rel = f"{100 * self.error / self.true:+8.3f} %" if self.true and self.kind == "rel" else (
            f"{self.error:+.3g}".rjust(10))
        return (f"{self.plant:<3} {self.name:<16} {self.procedure:<17} {self.true:>12.6g} {self.identified:>12.6g} "
                f"{rel}  ≤ {self.bound:.3g}  {'ok' if self.ok else 'FAIL'}")


@dataclass
class RoundTrip:
    plant: str
    rows: list[Row] = field(default_factory=list)
    fits: dict = field(default_factory=dict)
    config_text: str = ""


def _row(plant, name, true, ident, tol_key=None):
    proc, kind, tol = TOLERANCES[tol_key or name]
    return Row(plant, name, proc, float(true), float(ident), kind, tol)


def round_trip(plant: str, true_sets: tuple[str, ...], nominal_sets: tuple[str, ...], work: Path,
               guitar: bool = True, noise_mm: float | None = None) -> RoundTrip:
    """Excite the true machine, identify from the nominal config in [Z]'s order; rows per parameter.

    ``noise_mm``: the encoder noise, mm rms (default: :data:`NOISE`'s 0.02 µm)."""
    noise = NOISE if noise_mm is None else (*NOISE, f"sim.noise.std_mm={noise_mm:g}")
    true_cfg = load_config(MICROMILL, noise + true_sets)
    text = apply_overrides(MICROMILL.read_text(encoding="utf-8"), nominal_sets, str(MICROMILL))
    out = RoundTrip(plant)
    logs = {}
    for name in REGISTRY:
        if name == "validate":
            continue
        path = work / f"{plant}-{name}.csv"
        write_atomic(path, excite(name, true_cfg, AXIS).to_csv())
        logs[name] = path
    for i, name in enumerate(("ripple", "rigid-body", "friction-static", "friction-dynamic")):
        cfg = parse_config(text, f"<{plant} step {i}>")
        res = identify(name, [logs[name]], cfg, AXIS)
        out.fits[name] = res
        text = identified_config_text(text, (), res)
        (work / f"{plant}-{i + 1}-{name}.yaml").write_text(text, encoding="utf-8")
    ident_cfg = parse_config(text, f"<{plant} identified>")
    vpath = work / f"{plant}-validate.csv"
    write_atomic(vpath, excite("validate", true_cfg, AXIS, ident_cfg).to_csv())
    out.fits["validate"] = identify("validate", [vpath], ident_cfg, AXIS)
    out.config_text = text
    t, a = true_cfg.axis(AXIS), ident_cfg.axis(AXIS)
    rb = out.fits["rigid-body"]
    level_true = t.lugre.fc + (t.lugre.a3 if true_cfg.identify.rigid_body.direction < 0 else 0.0)
    out.rows += [_row(plant, "inertia", t.inertia, rb.params["inertia"]),
                 _row(plant, "viscous", t.viscous, rb.params["viscous"]),
                 _row(plant, "coulomb_level", level_true, rb.fit["coulomb_level"])]
    out.rows.append(_row(plant, "pitch_mm", t.ripple.pitch_mm, a.ripple.pitch_mm))
    for ht, hi in zip(t.ripple.harmonics, a.ripple.harmonics, strict=True):
        n = int(ht[0])
        out.rows += [_row(plant, f"q{n}", ht[3], hi[3], "q"), _row(plant, f"a{n}", ht[1], hi[1], "a"),
                     _row(plant, f"b{n}", ht[2], hi[2], "b")]
    out.rows += [_row(plant, "a0", t.lugre.fc, a.lugre.fc), _row(plant, "a1", t.lugre.fs, a.lugre.fs),
                 _row(plant, "a2", t.viscous, a.viscous), _row(plant, "a3", t.lugre.a3, a.lugre.a3),
                 _row(plant, "v0", t.lugre.vs, a.lugre.vs),
                 _row(plant, "sigma0", t.lugre.sigma0, a.lugre.sigma0),
                 _row(plant, "sigma1", t.lugre.sigma1, a.lugre.sigma1)]
    if guitar:
        nominal_cfg = parse_config(apply_overrides(MICROMILL.read_text(encoding="utf-8"), nominal_sets,
                                                   str(MICROMILL)), f"<{plant} nominal>")
        g = _guitar((true_cfg, ident_cfg, nominal_cfg), work)
        out.fits["guitar"] = {"true": g[0], "identified": g[1], "nominal": g[2]}
        out.rows += [_row(plant, "eps_p_max_um", g[0][0], g[1][0]),
                     _row(plant, "eps_p_rms_um", g[0][1], g[1][1], "eps_p_max_um")]
    return out


def _guitar(cfgs, work: Path) -> list[tuple[float, float]]:
    """(ε_p max, ε_p rms) in µm of the guitar at F1800 run on each machine (noise off)."""
    import dataclasses

    from ..experiments.samples import sample_program
    from ..gcode import read_program
    from ..run.simulate import run_program

    prog_path = work / "guitar.nc"
    write_atomic(prog_path, sample_program("guitar", cfgs[0], 1800.0))
    vals = []
    for cfg in cfgs:
        quiet = dataclasses.replace(cfg, sim=dataclasses.replace(cfg.sim, noise=False))
        prog = read_program(prog_path, quiet.kinematics.axes, quiet.coords)
        m = run_program(prog, quiet).metrics
        vals.append((m["eps_p_max_um"], m["eps_p_rms_um"]))
    return vals


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m cnc_ilc.ident.demo", description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=None, help="keep the logs and configs here (default: a temporary directory)")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--noise-um", type=float, default=None, help="encoder noise, um rms (default 0.02)")
    args = ap.parse_args(argv)
    nz = None if args.noise_um is None else args.noise_um * 1e-3
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(args.out or tmp)
        work.mkdir(parents=True, exist_ok=True)
        trips = [round_trip("A", (), NOMINAL_A, work, noise_mm=nz), round_trip("B", PLANT_B, (), work, noise_mm=nz)]
    rows = [r for t in trips for r in t.rows]
    if args.json:
        print(json.dumps([{**r.__dict__, "error": r.error, "bound": r.bound, "ok": r.ok} for r in rows], indent=1))
    else:
        print("A: micromill X (configs/micromill.yaml); B: every model value of X changed by 20-50 %")
        nu = 0.02 if args.noise_um is None else args.noise_um
        print(f"identified from a nominal config 20-50 % off, encoder 0.02 um, noise {nu:g} um rms\n")
        print(f"{'':3} {'parameter':<16} {'procedure':<17} {'true':>12} {'identified':>12} {'error':>10}  bound")
        for r in rows:
            print(r.line())
        for t in trips:
            g = t.fits["guitar"]
            print(f"\n{t.plant}: guitar F1800 eps_p max / rms (um): true {g['true'][0]:.3f} / {g['true'][1]:.3f}, "
                  f"identified {g['identified'][0]:.3f} / {g['identified'][1]:.3f}, "
                  f"nominal (the start) {g['nominal'][0]:.3f} / {g['nominal'][1]:.3f}")
            v = t.fits["validate"].fit
            print(f"\n{t.plant}: validate rms difference {v['rms_residual'] * 1e3:.3f} um "
                  f"({100 * v['rms_diff_relative']:.2f} % of the rms tracking error "
                  f"{v['rms_tracking_error_mm'] * 1e3:.2f} um)")
        bad = [r for r in rows if not r.ok]
        print(f"\n{len(rows) - len(bad)}/{len(rows)} within tolerance")
    return 0 if all(r.ok for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
