"""Run a fixed set of cncilc commands and print the SHA-256 of everything they write.

A refactor that must leave outputs byte-identical is checked by running this before and after
and comparing the two listings (``diff``). Every command runs from the repository root into a
fresh directory; stdout is hashed as well (JSON and tables), with the run directory's path
replaced so that two runs into different directories compare equal, and JSON's wall-time
``seconds`` masked.

    python scripts/outputs_digest.py > before.txt
    ... refactor ...
    python scripts/outputs_digest.py > after.txt && diff before.txt after.txt
"""

from __future__ import annotations

import hashlib
import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
EXE = str(Path(sys.executable).with_name("cncilc"))

#: (name, arguments); "{o}" is the output directory
COMMANDS = [
    ("sample", ["sample", "saddle", "--feed", "1000", "-o", "{o}/saddle.nc"]),
    ("inspect", ["inspect", "gcode_samples/saddle.nc", "--json"]),
    ("inspect-tcp", ["inspect", "gcode_samples/butterfly.nc", "--json", "--coords", "tcp"]),
    ("run", ["run", "gcode_samples/saddle.nc", "--json", "--trace", "{o}/saddle.csv", "--quiet"]),
    ("run-table", ["run", "gcode_samples/butterfly.nc", "--quiet"]),
    ("compensate", ["compensate", "gcode_samples/saddle.nc", "--iters", "2", "--json",
                    "--out-dir", "{o}/c1", "--quiet"]),
    ("tracking", ["compensate", "gcode_samples/butterfly.nc", "--method", "tracking", "--iters", "1",
                  "--json", "--out-dir", "{o}/c2", "--quiet"]),
    ("model-silc", ["compensate", "gcode_samples/saddle.nc", "--method", "model-silc", "--iters", "1",
                    "--json", "--out-dir", "{o}/c3", "--quiet"]),
    ("planner-linuxcnc", ["compensate", "gcode_samples/saddle.nc", "--set", "feed.planner=linuxcnc",
                          "--iters", "1", "--json", "--out-dir", "{o}/c4", "--quiet"]),
    ("learn", ["learn", "gcode_samples/saddle.nc", "--current", "gcode_samples/saddle.nc",
               "--log", "{o}/saddle.csv", "-o", "{o}/learned.nc"]),
    ("circle-test", ["circle-test", "--radius", "20", "--feed", "1000", "--json"]),
    ("excite", ["excite", "ripple", "-c", "configs/micromill.yaml", "--axis", "X",
                "-o", "{o}/rip.csv"]),
    ("identify", ["identify", "ripple", "{o}/rip.csv", "-c", "configs/micromill.yaml", "--axis", "X",
                  "-o", "{o}/m1.yaml"]),
    ("linuxcnc-config", ["linuxcnc", "config", "configs/xyzbc-trt.yaml", "-o", "{o}/lcnc"]),
    ("from-ini", ["config", "from-ini", "{o}/lcnc/xyzbc-trt.ini", "-o", "{o}/from.yaml"]),
    ("bad-line", ["inspect", "{o}/bad.nc"]),
]


def _digest(path: Path, out: Path) -> str:
    """The file's SHA-256, with the run directory's path (an INI names its own files) replaced."""
    return hashlib.sha256(path.read_bytes().replace(str(out).encode(), b"OUT")).hexdigest()


def main() -> int:
    out = Path(tempfile.mkdtemp(prefix="cncilc-digest-"))
    (out / "bad.nc").write_text("%\nG21 G90\nG1 X1 Q\n%\n")
    env = dict(os.environ, COLUMNS="200")
    try:
        for name, args in COMMANDS:
            argv = [a.replace("{o}", str(out)) for a in args]
            p = subprocess.run([EXE, *argv], cwd=ROOT, capture_output=True, text=True, env=env)
            text = (p.stdout + "\n--stderr--\n" + p.stderr).replace(str(out), "OUT")
            text = re.sub(r'"seconds": [0-9.e+-]+', '"seconds": S', text)   # wall time is not an output
            print(f"{name:18s} rc={p.returncode} stdout {hashlib.sha256(text.encode()).hexdigest()[:16]}")
        for f in sorted(p for p in out.rglob("*") if p.is_file()):
            print(f"  {f.relative_to(out)!s:40s} {_digest(f, out)[:16]}")
    finally:
        shutil.rmtree(out, ignore_errors=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
