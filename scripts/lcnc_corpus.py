"""cncilc's readers against LinuxCNC's interpreter, over every program LinuxCNC's package ships.

For each program of ``dpkg -L linuxcnc-uspace`` under ``ncfiles`` / ``nc_files``:

1. LinuxCNC's own reading (``scripts/lcnc_reference.py``, written apart from cncilc's reader):
   accepted or refused, the axes its moves use, so the machine cncilc simulates it on (three-axis,
   xyzbc-trt, xyzac-trt; none for U V W or A with B);
2. ``--interpreter linuxcnc``: the program read and inspected; every move's end point and the feed
   path length against LinuxCNC's reading;
3. the native reader: the same figures where it reads the program.

``python scripts/lcnc_corpus.py [--json OUT.json] [--readme docs/gcode.md]`` prints the counts, and
with ``--readme`` rewrites the table between ``<!-- corpus:begin -->`` and ``<!-- corpus:end -->``.
The tests (``tests/test_lcnc_interp.py``) run :func:`survey` and assert what the G-code page claims.
"""

from __future__ import annotations

import argparse
import json
import math
import re
import subprocess
import sys
import tempfile
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
REFERENCE = Path(__file__).with_name("lcnc_reference.py")
EXTS = (".ngc", ".nc", ".gcode", ".tap")
#: the tool table of every corpus machine (LinuxCNC's sample programs call T1 … T20): lengths 0, so
#: that G43 moves nothing and both readers' X Y Z are the tip (the native reader does not move the
#: tip's coordinates by a length offset, LinuxCNC does)
TOOLS = tuple((n, 0.0) for n in range(1, 100))
#: the agreement the issue asks for: end points to 1e-9 mm (1e-9 deg for rotary axes), feed path
#: length to 1e-9 relative
END_TOL = 1e-9
LENGTH_TOL = 1e-9
ROTARY = "ABC"
ALL = "XYZABCUVW"


def corpus_files() -> list[Path]:
    """The G-code programs of LinuxCNC's Debian package (ncfiles and nc_files), sorted."""
    out = subprocess.run(["dpkg", "-L", "linuxcnc-uspace"], capture_output=True, text=True, check=True).stdout
    files = [Path(p) for p in out.split() if re.search(r"/(ncfiles|nc_files)/", p)]
    return sorted(p for p in files if p.suffix.lower() in EXTS and p.is_file())


def reference(path: Path, tools=()) -> dict:
    """LinuxCNC's reading of ``path`` (see ``lcnc_reference.py``)."""
    arg = ",".join(f"{n}:{z!r}" for n, z in tools)
    r = subprocess.run(["/usr/bin/python3", str(REFERENCE), str(path), arg], capture_output=True, text=True,
                       cwd=str(path.parent), timeout=300)
    if r.returncode != 0 or not r.stdout.strip():
        return {"result": -1, "line": 0, "error": f"crashed (exit {r.returncode})", "moves": [], "feed_mm": 0.0}
    return json.loads(r.stdout)


def machine_for(moves: list) -> str | None:
    """The machine cncilc reads a program on, from the axes its moves use (None: no move, or axes
    no cncilc machine has)."""
    if not moves:
        return None
    used = {ALL[i] for m in moves for i, v in enumerate(m[1:]) if abs(v) > 1e-12}
    for name, axes in (("xyz3", "XYZ"), ("xyzbc", "XYZBC"), ("xyzac", "XYZAC")):
        if used <= set(axes):
            return name
    return None


def configs(tmp: Path) -> dict:
    """name -> Config of the machines the corpus runs on."""
    import yaml

    from cnc_ilc.config import default_config_text, load_config, parse_config

    raw = yaml.safe_load(default_config_text())
    raw["name"] = "xyz3 (bc5's linear axes)"
    raw["kinematics"] = {"type": "xyz"}
    raw["axes"] = {a: raw["axes"][a] for a in "XYZ"}
    raw["trace"]["columns"] = {a: f"{a}_act_mm" for a in "XYZ"}
    p = tmp / "xyz3.yaml"
    raw["tools"] = {n: {"length_mm": z} for n, z in TOOLS}
    p.write_text(yaml.safe_dump(raw, sort_keys=False))
    tools = [f"tools.{n}.length_mm={z}" for n, z in TOOLS]
    return {"xyz3": parse_config(p.read_text(), str(p)),
            "xyzbc": load_config(str(ROOT / "configs/xyzbc-trt.yaml"), tools),
            "xyzac": load_config(str(ROOT / "configs/xyzac-trt.yaml"), tools)}


def program_moves(prog) -> np.ndarray:
    """Every move's end point (M, 9) of a cncilc program, X Y Z A B C U V W in mm and degrees: one
    per motion block (a G28/G30 also its intermediate point, as LinuxCNC moves there)."""
    rows = []
    for b in prog.blocks:
        if b.motion is None:
            continue
        pts = list(b.via) if (b.via and b.arc is None and b.motion == "rapid") else []
        for p in [*pts, b.target]:
            r = [0.0] * 9
            for a, v in zip(prog.axes, p, strict=True):
                r[ALL.index(a)] = math.degrees(v) if a in ROTARY else v
            rows.append(r)
    return np.array(rows, float).reshape(-1, 9)


@dataclass
class Reading:
    """One reader's figures on one program (None where it did not read it)."""

    error: str = ""
    inspects: bool = False
    moves: int = 0
    end_err: float | None = None          # mm (degrees for rotary axes), the largest
    length_rel: float | None = None

    @property
    def agrees(self) -> bool:
        return (not self.error and self.end_err is not None and self.end_err <= END_TOL
                and self.length_rel is not None and self.length_rel <= LENGTH_TOL)


@dataclass
class Row:
    file: str
    lcnc: str                              # accepted | LinuxCNC's error
    machine: str | None = None
    moves: int = 0                         # LinuxCNC's moves
    linuxcnc: Reading = field(default_factory=Reading)
    native: Reading = field(default_factory=Reading)


def _read(path: Path, cfg, interpreter: str, ref: dict, inspect: bool) -> Reading:
    import dataclasses

    from cnc_ilc.errors import CncIlcError
    from cnc_ilc.gcode.programs import read
    from cnc_ilc.run.report import inspect_program

    c = dataclasses.replace(cfg, gcode=dataclasses.replace(cfg.gcode, interpreter=interpreter))
    try:
        prog = read(path, c)
    except CncIlcError as exc:
        return Reading(error=str(exc))
    got = program_moves(prog)
    want = np.array([m[1:] for m in ref["moves"]], float).reshape(-1, 9)
    rd = Reading(moves=len(got))
    if got.shape == want.shape:
        rd.end_err = float(np.abs(got - want).max()) if len(got) else 0.0
    L, L0 = prog.feed_length_mm(), ref["feed_mm"]
    rd.length_rel = abs(L - L0) / max(abs(L0), 1e-300) if L0 else abs(L)
    if inspect:
        try:
            inspect_program(prog, c, jobs=1)
            rd.inspects = True
        except CncIlcError as exc:
            rd.error = f"inspect: {exc}"
    return rd


def survey(files=None, inspect: bool = True, native: bool = True) -> list[Row]:
    """The rows of every corpus program (``files``: a subset)."""
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        cfgs = configs(Path(tmp))
        for f in files if files is not None else corpus_files():
            ref = reference(f, cfgs["xyz3"].tools)
            if ref["error"]:
                rows.append(Row(str(f), f"refused: {ref['error']}"))
                continue
            row = Row(str(f), "accepted", machine_for(ref["moves"]), len(ref["moves"]))
            if row.machine is not None:
                cfg = cfgs[row.machine]
                row.linuxcnc = _read(f, cfg, "linuxcnc", ref, inspect)
                if native:
                    row.native = _read(f, cfg, "native", ref, False)
            rows.append(row)
    return rows


def counts(rows: list[Row]) -> dict:
    acc = [r for r in rows if r.lcnc == "accepted"]
    mach = [r for r in acc if r.machine]
    moving = [r for r in acc if r.moves]
    nat = [r for r in mach if not r.native.error]
    return {
        "programs": len(rows), "linuxcnc_accepts": len(acc), "moving": len(moving),
        "on_a_cncilc_machine": len(mach),
        "by_machine": {m: sum(r.machine == m for r in mach) for m in ("xyz3", "xyzbc", "xyzac")},
        "interpreter_linuxcnc_reads": sum(not r.linuxcnc.error or r.linuxcnc.error.startswith("inspect")
                                          for r in mach),
        "interpreter_linuxcnc_inspects": sum(r.linuxcnc.inspects for r in mach),
        "interpreter_linuxcnc_agrees": sum(r.linuxcnc.agrees for r in mach),
        "native_reads": len(nat), "native_agrees": sum(r.native.agrees for r in nat),
    }


def table(rows: list[Row]) -> str:
    c = counts(rows)
    bm = c["by_machine"]
    lines = [
        "| LinuxCNC 2.9's package programs | count |", "|---|---|",
        f"| programs (`ncfiles`, `nc_files`: {', '.join(EXTS)}) | {c['programs']} |",
        f"| LinuxCNC's interpreter accepts (as AXIS previews: no HAL pins, tools T1–T99) | "
        f"{c['linuxcnc_accepts']} |",
        f"| … and moves (the others only define subroutines, or set state) | {c['moving']} |",
        f"| … moving a machine cncilc has (three-axis {bm['xyz3']}, xyzbc {bm['xyzbc']}, xyzac {bm['xyzac']}) "
        f"| {c['on_a_cncilc_machine']} |",
        f"| `--interpreter linuxcnc`: read and inspected | {c['interpreter_linuxcnc_inspects']} |",
        f"| `--interpreter linuxcnc`: every end point to 1e-9 mm, feed length to 1e-9 relative | "
        f"{c['interpreter_linuxcnc_agrees']} |",
        f"| native reader: reads | {c['native_reads']} |",
        f"| native reader: agrees to the same figures | {c['native_agrees']} |",
    ]
    return "\n".join(lines)


def _rewrite_readme(readme: Path, text: str) -> None:
    src = readme.read_text()
    a, b = "<!-- corpus:begin -->", "<!-- corpus:end -->"
    if a not in src or b not in src:
        raise SystemExit(f"{readme}: no {a} … {b} markers")
    head, rest = src.split(a, 1)
    _, tail = rest.split(b, 1)
    tmp = readme.with_suffix(".tmp")
    tmp.write_text(f"{head}{a}\n{text}\n{b}{tail}")
    tmp.replace(readme)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--json", type=Path, help="write every row as JSON")
    ap.add_argument("--readme", type=Path, help="rewrite the corpus table of this page (docs/gcode.md)")
    ap.add_argument("--no-inspect", action="store_true", help="read only (faster)")
    args = ap.parse_args(argv)
    rows = survey(inspect=not args.no_inspect)
    text = table(rows)
    print(text)
    bad = [r for r in rows if r.machine and not (r.linuxcnc.agrees and r.linuxcnc.inspects)]
    for r in bad:
        print(f"linuxcnc reader: {r.file}: {asdict(r.linuxcnc)}", file=sys.stderr)
    for r in rows:
        if r.machine and not r.native.error and not r.native.agrees:
            print(f"native reader: {r.file}: {asdict(r.native)}", file=sys.stderr)
    if args.json:
        args.json.write_text(json.dumps({"counts": counts(rows), "rows": [asdict(r) for r in rows]}, indent=1))
    if args.readme:
        _rewrite_readme(args.readme, text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
