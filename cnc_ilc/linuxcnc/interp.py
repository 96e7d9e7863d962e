"""Programs read through LinuxCNC 2.9's own RS274NGC interpreter (``gcode.interpreter: linuxcnc``).

LinuxCNC's ``gcode`` module, the interpreter AXIS previews programs with, is built for Debian's
``/usr/bin/python3``, not for cncilc's venv (another Python, another ABI), so it runs in a child
process (:mod:`.interp_child`) that sends the canonical moves back as fixed-size binary records.
Each becomes a :class:`~cnc_ilc.gcode.model.Block` with the source line it came from:

- ``STRAIGHT_TRAVERSE`` a rapid, ``STRAIGHT_FEED`` a feed move, ``ARC_FEED`` an arc (sampled as
  the native reader samples G02/G03: :func:`~cnc_ilc.gcode.curves.helix_rows`), ``DWELL`` a dwell;
  a probe move (G38) a feed move to its target, as AXIS draws it (the probe never trips);
- every offset is applied (G54–G59.3, G92, G10 L2 R rotation, by LinuxCNC's own
  ``rs274.interpret.Translated``), cutter compensation (G41/G42) and canned cycles are the
  interpreter's, O-words and ``#`` parameters are evaluated;
- a tool length offset (G43, G43.1, G43.2) is the tool of the config's ``tools`` table with that
  length (LinuxCNC gets that table); X Y Z stay the tool tip, as in the native reader.

A spindle-synchronised move (G33) is read as a feed move at the F in effect, as AXIS previews it
(the module passes neither its K nor the spindle's synchronisation), and its line is kept in
``Program.synced_lines``: inspect reads it, with a warning; nothing runs it.

Refused in one line, ``FILE:LINE: LinuxCNC: message``: every error of LinuxCNC's interpreter;
rigid tapping and threading cycles (G33.1, G76: the preview module crashes on them, and cncilc has
no spindle); feed per revolution (G95); motion on an axis the machine does not have; M428
(TCP kinematics, as the 5-axis sample configs switch them) on a program read in axis
coordinates, M429 on one read in tcp coordinates.

Where this departs from LinuxCNC: the preview module does not pass G64's P to its canon, so the
tolerance of a G64 is read from the program's text (the P of the G64 word between two moves of the
main file); a G64 P given by an expression, or in a subroutine file, is taken as G64 without P.
"""

from __future__ import annotations

import bisect
import json
import math
import re
import subprocess
import tempfile
from pathlib import Path

import numpy as np

from ..errors import GcodeError, SpindleSyncError
from ..gcode import curves
from ..gcode.model import PATH_STOP, Block, CompactBlocks, Program
from ..gcode.reader import HEADER_LINES, INCH, header_iteration, split_contours
from ..notices import Notice
from ..units import DEG, is_rotary

PYTHON = "/usr/bin/python3"
CHILD = Path(__file__).with_name("interp_child.py")
ALL_AXES = "XYZABCUVW"
TRAVERSE, FEED, ARC, DWELL, TOOL, KINS, PROBE = 1, 2, 3, 4, 5, 6, 7
#: interp_child.RECORD as a numpy dtype
RECORD = np.dtype([("kind", "<i4"), ("line", "<i4"), ("feed_mode", "<i4"), ("units", "<i4"), ("plane", "<i4"),
                   ("rotation", "<i4"), ("path_mode", "<i4"), ("cutter", "<i4"), ("pos", "<f8", 9),
                   ("rate", "<f8"), ("c1", "<f8"), ("c2", "<f8"), ("motion", "<f8"),
                   ("motion_after", "<f8")])
_PLANE = {1: "G17", 3: "G18", 2: "G19"}
_PATH_CODE = {610: "G61", 611: "G61.1", 640: "G64"}
#: the modal codes the preview module reports a line late: group and LinuxCNC's number of each
_MODE_WORD = re.compile(r"G0*(9[345]|2[01]|61\.1|61|64)(?![.\d])")
_MODE_GROUP = {"93": "feed", "94": "feed", "95": "feed", "20": "units", "21": "units", "61": "path",
               "61.1": "path", "64": "path"}
_MODE_VALUE = {"93": 930, "94": 940, "95": 950, "20": 200, "21": 210, "61": 610, "61.1": 611, "64": 640}
_SYNCED = re.compile(r"G0*(33\.1|76)(?![.\d])")
_G64 = re.compile(r"G0*64(?![.\d])")
#: G5, G5.1 and G5.3 (the end of a G5.2 block): the lines whose moves LinuxCNC's interpreter sends
#: as a NURBS (NURBS_FEED), which the preview module cuts into chords
_NURBS = re.compile(r"G0*5(\.[13])?(?![.\d])")
_P = re.compile(r"P([-+]?(?:\d+\.?\d*|\.\d+))")
_KINS_TCP = {1: True, 2: True, 0: False}       # M428 xyzbc/xyzac, M430 its variant, M429 identity
#: the M428–M430 remaps of LinuxCNC's 5-axis sample configs, reduced to what cncilc reads of them
_REMAPS = {"428": 1, "429": 0, "430": 2}


def interpreter_missing() -> str | None:
    """Why LinuxCNC's interpreter cannot be run here (a one-line reason), or None."""
    if not Path(PYTHON).exists():
        return f"{PYTHON} (the python LinuxCNC's modules are built for) is missing"
    if not list(Path("/usr/lib/python3/dist-packages").glob("gcode*.so")):
        return "LinuxCNC is not installed (its gcode module is missing; apt-get install linuxcnc-uspace)"
    return None


def _strip(line: str) -> str:
    """A line without comments, spaces, upper case (for the text scans below)."""
    return "".join(re.sub(r"\([^)]*\)|;.*", "", line).split()).upper()


def _refuse_synced(path: str, lines: list[str]) -> None:
    for no, raw in enumerate(lines, start=1):
        m = _SYNCED.search(_strip(raw))
        if m:
            raise SpindleSyncError(path, no, f"LinuxCNC: G{m.group(1)} is spindle-synchronised motion, which "
                                             "cncilc cannot run (it has no spindle) and LinuxCNC's preview "
                                             "module crashes on", f"G{m.group(1)}")


def _workdir(d: Path, program: Path, tools, home) -> None:
    """INI, tool table, parameter file and M428–M430 remaps of the child's interpreter."""
    remaps = d / "remap"
    remaps.mkdir()
    for m, kins in _REMAPS.items():
        (remaps / f"{m}remap.ngc").write_text(f"o<{m}remap>sub\n(cncilc-kins {kins})\no<{m}remap>endsub\nM2\n")
    ini = ["[RS274NGC]", f"PARAMETER_FILE = {d / 'cncilc.var'}",
           f"SUBROUTINE_PATH = {program.parent.resolve()}:{remaps}"]
    ini += [f"REMAP = M{m} modalgroup=10 ngc={m}remap" for m in _REMAPS]
    (d / "cncilc.ini").write_text("\n".join(ini) + "\n")
    (d / "cncilc.tbl").write_text("".join(f"T{n} P{n} Z{length!r}\n" for n, length in tools) or "T0 P0\n")
    # G28 and G30 go to the config's home, as in the native reader (parameters 5161-5169, 5181-5189;
    # mm and degrees)
    hv = {a: (math.degrees(v) if is_rotary(a) else v) for a, v in home.items()}
    rows = [f"{base + ALL_AXES.index(a)}\t{v!r}" for base in (5161, 5181) for a, v in hv.items()]
    (d / "cncilc.var").write_text("\n".join(rows) + "\n")


def run_interpreter(path: str | Path, axes: tuple[str, ...], tools=(), home=None) -> tuple[np.ndarray, list[str]]:
    """LinuxCNC's canonical moves of a program: the records (R,) of :data:`RECORD` and the
    program's lines.

    Raises
    ------
    GcodeError
        ``FILE:LINE: LinuxCNC: message`` for an error of LinuxCNC's interpreter, a crash of it, or a
        program cncilc refuses before it (G33.1, G76).
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8", errors="strict")
    except UnicodeDecodeError:
        raise GcodeError(str(p), 0, "file is not UTF-8/ASCII text") from None
    except OSError as exc:
        raise GcodeError(str(p), 0, f"cannot read ({exc.strerror})") from None
    why = interpreter_missing()
    if why:
        raise GcodeError(str(p), 0, f"cannot read it through LinuxCNC: {why}")
    lines = text.splitlines()
    _refuse_synced(str(p), lines)
    r = _run_child(p, None, axes, tools, home)
    end = _end(r.stderr)
    data = np.frombuffer(r.stdout[:len(r.stdout) // RECORD.itemsize * RECORD.itemsize], dtype=RECORD)
    if end is None:
        at = int(data["line"][-1]) if len(data) else 0
        how = f"signal {-r.returncode}" if r.returncode < 0 else f"exit {r.returncode}"
        raise GcodeError(str(p), at, f"LinuxCNC: its interpreter crashed ({how}) after this line")
    if end["error"]:
        line = _error_line(p, lines, end, axes, tools, home)
        raise GcodeError(str(p), line, f"LinuxCNC: {end['message'] or 'error'}")
    return data, lines


def _error_line(p: Path, lines: list[str], end: dict, axes, tools, home) -> int:
    """The line of LinuxCNC's error. The preview module names the line after the one that failed
    to be read (an execution error it names right): when the program cut before the line it named
    fails with the same message, the error is on the line before."""
    n = int(end["line"])
    if not 2 <= n <= len(lines) + 1 or end["result"] < 0:
        return n
    first = next((ln.strip() for ln in lines if ln.strip()), "")
    cut = [*lines[:n - 1], "%" if first == "%" else "M2"]
    again = _end(_run_child(p, "\n".join(cut) + "\n", axes, tools, home).stderr)
    return n - 1 if again and again["error"] and again["message"] == end["message"] else n


def _run_child(p: Path, text: str | None, axes, tools, home) -> subprocess.CompletedProcess:
    """The child on program ``p`` (or on ``text`` in its place: subroutines still found beside
    ``p``), in a work directory of its own."""
    mask = sum(1 << ALL_AXES.index(a) for a in axes)
    with tempfile.TemporaryDirectory(prefix="cncilc-interp-") as tmp:
        _workdir(Path(tmp), p, tools, dict(zip(axes, home or (0.0,) * len(axes), strict=True)))
        target = p.resolve()
        if text is not None:
            target = Path(tmp) / p.name
            target.write_text(text)
        return subprocess.run([PYTHON, str(CHILD), str(target), tmp, str(mask)], capture_output=True,
                              cwd=str(p.resolve().parent), check=False)


def _end(stderr: bytes) -> dict | None:
    for ln in reversed(stderr.decode("utf-8", "replace").splitlines()):
        if ln.startswith("cncilc-end:"):
            return json.loads(ln[len("cncilc-end:"):])
    return None


class _Builder:
    """Canonical records -> blocks, in the machine's axes, mm and rad (the conversions done on
    whole arrays first; a block per record after)."""

    def __init__(self, path: str, axes, coords: str, tools, lines: list[str], compact: bool, data: np.ndarray):
        self.path, self.axes, self.coords, self.lines = path, tuple(axes), coords, lines
        self.tools = tuple(tools)
        self.blocks = CompactBlocks(len(axes)) if compact else []
        self.pos = (0.0,) * len(axes)
        self.last9 = np.zeros(9)                   # the last move's end, all nine axes
        self.tool = 0
        self.kins_tcp = None
        self.path_modes: list[tuple[int, float]] = []
        self.mode = 640
        self.fm = 940
        self.last_line = 0
        # each line without comments and spaces, once (only lines with a G word matter here)
        self.text = [_strip(raw) if ("G" in raw or "g" in raw) else "" for raw in lines]
        self.g64 = [no for no, t in enumerate(self.text, start=1) if "64" in t and _G64.search(t)]
        self.kind, self.line = data["kind"].tolist(), data["line"].tolist()
        self.P = self.mm(data["pos"])
        self.C = self.mm(np.column_stack([data["c1"], data["c2"], np.zeros((len(data), 7))]))[:, :2]
        self.cols = cols = [ALL_AXES.index(a) for a in axes]
        self.T = [tuple(r) for r in self.P[:, cols].tolist()]
        self.nurbs_lines = {no for no, t in enumerate(self.text, start=1) if "5" in t and _NURBS.search(t)}
        self._check_axes(data, [i for i in range(9) if i not in cols])
        self.feed_mode, self.units = data["feed_mode"].tolist(), data["units"].tolist()
        self.plane, self.rot = data["plane"].tolist(), data["rotation"].tolist()
        self.path_mode, self.rate = data["path_mode"].tolist(), data["rate"].tolist()
        self.synced = (data["motion_after"] == 330) & (data["kind"] == FEED)     # G33
        self.synced_lines: list[int] = []
        self._own_modes()

    def _own_modes(self) -> None:
        """The modes a record moves in. The preview module's state is the one after the block
        executed before the record's line, so a feed mode, units or path mode set on the moving line
        itself is taken from that line's text (the main file's: a line of a subroutine file with
        the same number and such a code would be misread; none of LinuxCNC's programs has one)."""
        own = {}
        for no, t in enumerate(self.text, start=1):
            codes = _MODE_WORD.findall(t) if t else ()
            if codes:
                own[no] = {_MODE_GROUP[c]: _MODE_VALUE[c] for c in codes}
        if not own:
            return
        arrays = {"feed": self.feed_mode, "units": self.units, "path": self.path_mode}
        for i, ln in enumerate(self.line):
            for group, value in own.get(ln, {}).items():
                arrays[group][i] = value

    @staticmethod
    def mm(v: np.ndarray) -> np.ndarray:
        """Callback values (R, 9) (inch, degrees) in mm and rad; linear ones snapped to 1e-12 mm,
        which undoes the module's division by 25.4 (1 mm would read 0.9999999999999999)."""
        scale = np.array([DEG if is_rotary(a) else INCH for a in ALL_AXES])
        linear = np.array([not is_rotary(a) for a in ALL_AXES])
        q = np.asarray(v, float).reshape(-1, 9) * scale
        q[:, linear] = np.round(q[:, linear] * 1e12) / 1e12
        return q

    def _check_axes(self, data, others) -> None:
        moving = np.isin(data["kind"], (TRAVERSE, FEED, ARC, PROBE))
        bad = moving[:, None] & (np.abs(self.P[:, others]) > 1e-12)
        if bad.any():
            i, j = np.argwhere(bad)[0]
            raise self.err(int(data["line"][i]), f"axis {ALL_AXES[others[j]]} moves, but the machine has axes "
                                                  f"{''.join(self.axes)}")

    def err(self, line: int, msg: str) -> GcodeError:
        return GcodeError(self.path, int(line), f"LinuxCNC: {msg}")

    def feed(self, i: int, arc_mm: float | None = None) -> tuple[float, bool]:
        """The feed of a feed move: mm/s (G94), or 1/s (G93). Under G93 LinuxCNC's interpreter
        sends the rate length × F (``inverse_time_rate_straight`` / ``_arc``: the XYZ length, else
        the rotary one in degrees; an arc's helix ``arc_mm``), which gives F back."""
        if self.feed_mode[i] == 950:
            raise SpindleSyncError(self.path, int(self.line[i]),
                                   "LinuxCNC: feed per revolution (G95): cncilc has no spindle", "G95")
        if self.feed_mode[i] != 930:
            return self.rate[i] * INCH / 60.0, False
        q0, q1 = self.last9, self.P[i]
        tiny = 1e-7 * (INCH if self.units[i] == 200 else 1.0)       # find_straight_length's, program units
        if arc_mm is not None:
            length, rate = arc_mm, self.rate[i] * INCH
        elif np.any(np.abs(q1[:3] - q0[:3]) > tiny):
            length, rate = float(np.linalg.norm(q1[:3] - q0[:3])), self.rate[i] * INCH
        else:                                       # degrees; the module divides this rate by 25.4 too
            d = (q1[3:6] - q0[3:6]) / DEG
            length, rate = float(np.linalg.norm(d)), self.rate[i] * (INCH if self.units[i] == 210 else 1.0)
        if length <= 0:
            raise self.err(self.line[i], "an inverse-time (G93) move of no length")
        return rate / length / 60.0, True

    def add(self, i: int) -> None:
        kind, line = self.kind[i], self.line[i]
        if kind == TOOL:
            self.tool = self._tool(i)
            return
        if kind == KINS:
            self.kins_tcp = _KINS_TCP[round(self.P[i, 0] / INCH)]
            return
        if kind == DWELL:
            self.blocks.append(Block(line, "", None, self.pos, dwell_s=float(self.P[i, 0] / INCH), tool=self.tool))
            return
        codes = self._path_mode(i) + self._feed_mode(i)
        self._check_kins(line)
        if kind == FEED and line in self.nurbs_lines:
            self._nurbs_chord(i)
        end = self.T[i]
        if kind == TRAVERSE:
            b = Block(line, "", "rapid", end, tool=self.tool, codes=codes)
        elif kind == ARC:
            b = self._arc(i, end, codes)
        else:
            f, inv = self.feed(i)
            if self.synced[i]:
                codes += ("G33",)
                self.synced_lines.append(line)
            b = Block(line, "", "feed", end, f, inv, codes, tool=self.tool)
        self.blocks.append(b)
        self.pos, self.last9 = end, self.P[i]
        self.last_line = line

    def _check_kins(self, line: int) -> None:
        if self.kins_tcp is None or self.kins_tcp == (self.coords == "tcp"):
            return
        if self.kins_tcp:
            raise self.err(line, "M428/M430 switched LinuxCNC to TCP kinematics: read the program with "
                                 "--coords tcp")
        raise self.err(line, "M429 switched LinuxCNC to identity kinematics: read the program with --coords axis")

    def _tool(self, i: int) -> int:
        off = self.P[i]
        if np.all(off == 0):
            return 0
        if np.any(off[[0, 1, 3, 4, 5, 6, 7, 8]] != 0):
            raise self.err(self.line[i], "a tool offset in X, Y or a rotary axis: cncilc applies tool lengths only")
        for n, length in self.tools:
            if abs(length - off[2]) <= 1e-9 * max(1.0, abs(length)):
                return n
        listed = ", ".join(f"T{n} {length:g} mm" for n, length in self.tools) or "none"
        raise self.err(self.line[i], f"a tool length offset of {off[2]:.6g} mm, which no tool of the config's "
                                     f"tools table has (it lists {listed})")

    def _nurbs_chord(self, i: int) -> None:
        """A chord of a NURBS (G5, G5.1, G5.2 … G5.3): the preview module sends it at the out-of-plane
        coordinates of the last straight move, stale after an arc (a preview bug); they are the
        current position's, as the curve moves in XY only. X Y are the module's points on the curve."""
        self.P[i, 2:] = self.last9[2:]
        self.T[i] = tuple(self.P[i, self.cols].tolist())

    def _feed_mode(self, i: int) -> tuple[str, ...]:
        """("G93",) / ("G94",) where the feed mode changes (what LinuxCNC's task sees of it)."""
        mode = self.feed_mode[i]
        changed, self.fm = mode != self.fm, mode
        return (f"G{mode // 10}",) if changed else ()

    def _arc(self, i: int, end, codes=()) -> Block:
        plane = _PLANE[self.plane[i]]
        a0, a1, _n = curves.PLANES[plane]
        if a0 not in self.axes or a1 not in self.axes:
            raise self.err(self.line[i], f"an arc in {plane} needs axes {a0} and {a1}")
        i0, i1 = self.axes.index(a0), self.axes.index(a1)
        s = self.pos
        e2 = (end[i0], end[i1])
        if math.hypot(e2[0] - s[i0], e2[1] - s[i1]) < 1e-9:
            e2 = (s[i0], s[i1])                         # a full circle, as LinuxCNC takes start = end
        rot = self.rot[i]
        spec = curves.ArcSpec((s[i0], s[i1]), e2, (float(self.C[i, 0]), float(self.C[i, 1])), None, rot < 0,
                              abs(rot), math.inf)     # LinuxCNC has checked the radii
        try:
            c2, rows = curves.helix_rows(s, end, i0, i1, spec)
            _c, _t0, sweep, r0, _r1 = curves.arc_angles(spec)
        except curves.ArcError as exc:
            raise self.err(self.line[i], str(exc)) from None
        an = curves.PLANES[plane][2]
        dn = end[self.axes.index(an)] - s[self.axes.index(an)] if an in self.axes else 0.0
        f, inv = self.feed(i, math.hypot(r0 * sweep, dn))
        return Block(self.line[i], "", "feed", end, f, inv, codes, via=tuple(map(tuple, rows[:-1].tolist())),
                     tool=self.tool, arc=(plane, c2, rot))

    def _path_mode(self, i: int) -> tuple[str, ...]:
        """Record G61 / G61.1 / G64 (P from the text) where the mode changes or a G64 is written;
        the block's code of it (as the native reader records it), else ()."""
        mode, line = self.path_mode[i], self.line[i]
        tol = None
        if mode in (610, 611):
            tol = PATH_STOP if mode != self.mode else None
        else:
            p = self._g64_p(self.last_line, line)
            if p is not None or mode != self.mode:
                tol = p or 0.0
        changed = mode != self.mode
        self.mode = mode
        if tol is not None and not (self.path_modes and self.path_modes[-1][1] == tol):
            self.path_modes.append((len(self.blocks), tol))
            return (_PATH_CODE[mode],)
        return (_PATH_CODE[mode],) if changed else ()

    def _g64_p(self, after: int, upto: int) -> float | None:
        """G64's P (mm) on the main file's lines (after, upto], the last one written; None: no G64."""
        if not self.g64 or not 0 <= after < upto <= len(self.lines):
            return None
        k = bisect.bisect_right(self.g64, upto) - 1
        if k < 0 or self.g64[k] <= after:
            return None
        no = self.g64[k]
        s = self.text[no - 1]
        m = _G64.search(s)
        pm = _P.search(s[m.end():]) or _P.search(s)
        if pm is None:
            return 0.0
        mm = "G20" not in s and not self._inch_at(no)
        return float(pm.group(1)) * (1.0 if mm else INCH)

    def _inch_at(self, no: int) -> bool:
        for k in range(no, 0, -1):
            s = self.text[k - 1]
            if re.search(r"G0*20(?![.\d])", s):
                return True
            if re.search(r"G0*21(?![.\d])", s):
                return False
        return False


def read_program_linuxcnc(path: str | Path, axes: tuple[str, ...], coords: str = "axis", compact: bool = False,
                          tools=(), home=None) -> Program:
    """Read a program through LinuxCNC's interpreter into a :class:`~cnc_ilc.gcode.model.Program`
    of one block per canonical move.

    Parameters
    ----------
    path : str or Path
    axes : tuple of str
        The machine's axis letters.
    coords : {"axis", "tcp"}
    compact : bool
        Keep the blocks as :class:`~cnc_ilc.gcode.model.CompactBlocks`.
    tools : tuple of (int, float)
        The config's ``tools`` table (tool number, length mm), given to LinuxCNC as its tool table;
        empty: tools 1 to 999, of length 0, as cncilc takes every length without a table.
    home : tuple of float, mm and rad, optional
        Where G28/G30 go (the config's ``home``, given to LinuxCNC as its parameters); zeros by default.

    Raises
    ------
    GcodeError
        ``FILE:LINE: LinuxCNC: message``.
    """
    # without a tools table every length is 0 (Config.tool_length): LinuxCNC gets T1-T999 so
    tools = tuple(tools) or tuple((n, 0.0) for n in range(1, 1000))
    data, lines = run_interpreter(path, axes, tools, home)
    b = _Builder(str(path), axes, coords, tools, lines, compact, data)
    for i in range(len(data)):
        b.add(i)
    iteration = 0
    for raw in lines[:HEADER_LINES]:
        k = header_iteration(raw)
        iteration = iteration if k is None else k
    blocks = b.blocks if compact else tuple(b.blocks)
    contours = split_contours(blocks, len(axes), compact)
    state = {"interpreter": "linuxcnc", "tool": b.tool or None, "length_offset": b.tool or None}
    synced = tuple(dict.fromkeys(b.synced_lines))
    warn = () if not synced else (Notice("program", f"{path}:{synced[0]}: G33 (spindle-synchronised, on "
                                           f"{len(synced)} line(s)) is read at the F in effect, as AXIS "
                                           "previews it: its feed is the spindle's (S × K), which cncilc does "
                                           "not have, so run, compensate and learn refuse it"),)
    return Program(str(path), tuple(axes), coords, blocks, contours, state, iteration, tuple(b.path_modes),
                   interpreter="linuxcnc", warnings=warn, synced_lines=synced)
