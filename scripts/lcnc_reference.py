"""LinuxCNC's own reading of a program, for cncilc's differential tests: the canonical moves of
``gcode.parse`` (LinuxCNC 2.9's interpreter, as AXIS previews) with every offset applied by
LinuxCNC's ``rs274.interpret.Translated``, and the feed path length. Written apart from cncilc's
reader (:mod:`cnc_ilc.linuxcnc.interp`) so that the tests compare two readings.

Run by Debian's python3: ``/usr/bin/python3 scripts/lcnc_reference.py PROGRAM`` prints one JSON
object: ``result`` (LinuxCNC's end code), ``error`` (its message or ""), ``line``, ``moves``
(kind, then X Y Z A B C U V W in mm and degrees) and ``feed_mm`` (straight feeds: their XYZ length;
arcs: the helix, start radius times the sweep LinuxCNC's ``arc_to_segments`` takes, with the axis
normal to the plane).
"""

import ctypes
import json
import math
import os
import sys
import tempfile

MM = 25.4


def main():
    program = sys.argv[1]
    tools = [tuple(float(v) for v in t.split(":")) for t in sys.argv[2].split(",")] if len(sys.argv) > 2 \
        and sys.argv[2] else []
    work = tempfile.mkdtemp(prefix="lcnc-ref-")
    os.environ["HOME"] = work
    with open(os.path.join(work, "ref.ini"), "w") as fh:
        fh.write(f"[RS274NGC]\nPARAMETER_FILE = {work}/ref.var\n"
                 f"SUBROUTINE_PATH = {os.path.dirname(os.path.abspath(program))}\n")
    os.environ["INI_FILE_NAME"] = os.path.join(work, "ref.ini")
    open(os.path.join(work, "ref.var"), "w").close()
    with open(os.path.join(work, "ref.tbl"), "w") as fh:
        fh.write("".join(f"T{int(n)} P{int(n)} Z{z}\n" for n, z in tools) or "T0 P0\n")
    out = os.fdopen(os.dup(1), "w")          # the JSON's own descriptor: the interpreter prints to stdout
    os.dup2(2, 1)
    import gcode
    from rs274.interpret import Translated

    lib = ctypes.CDLL("libtooldata.so.0")
    lib._Z17tool_mmap_creatorPK13EMC_TOOL_STATi(None, 0)
    lib._Z13tooldata_initb(False)
    lib._Z13tooldata_loadPKcPPc(ctypes.c_char_p(os.path.join(work, "ref.tbl").encode()), None)
    table = {i + 1: t for i, t in enumerate(tools)}

    def mm(p):
        return [v * MM if i in (0, 1, 2, 6, 7, 8) else v for i, v in enumerate(p)]

    class Ref(Translated):
        parameter_file = os.path.join(work, "ref.var")
        plane = 1
        line = 0

        def __init__(self):
            self.moves, self.feed_mm, self.pos = [], 0.0, [0.0] * 9

        def next_line(self, st):
            self.line = st.sequence_number

        def _to(self, kind, p):
            p = mm(p)
            if kind != "rapid":
                self.feed_mm += math.dist(self.pos[:3], p[:3])
            self.moves.append([kind, *p])
            self.pos = p

        def straight_traverse_translated(self, *p):
            self._to("rapid", p)

        def straight_feed_translated(self, *p):
            self._to("feed", p)

        def straight_probe(self, *p):
            self._to("feed", self.rotate_and_translate(*p))

        def set_plane(self, plane):
            self.plane = plane

        def arc_feed(self, x1, y1, cx, cy, rot, z1, a, b, c, u, v, w):
            X, Y, Z = {1: (0, 1, 2), 3: (2, 0, 1), 2: (1, 2, 0)}[self.plane]
            n = [0.0] * 9
            n[X], n[Y], n[Z] = x1, y1, z1
            n[3:] = a, b, c, u, v, w
            ctr = list(n)
            ctr[X], ctr[Y] = cx, cy
            n, ctr = mm(self.rotate_and_translate(*n)), mm(self.rotate_and_translate(*ctr))
            o = self.pos
            # arc_to_segments' angles (gcodemodule.cc), in mm
            t1 = math.atan2(o[Y] - ctr[Y], o[X] - ctr[X])
            t2 = math.atan2(n[Y] - ctr[Y], n[X] - ctr[X])
            chord = math.hypot(o[X] - n[X], o[Y] - n[Y])
            if rot < 0:
                if t1 < t2:
                    t2 -= 2 * math.pi
                if chord < 1e-9:
                    t2 -= 2 * math.pi
            else:
                if t1 > t2:
                    t2 += 2 * math.pi
                if chord < 1e-9:
                    t2 += 2 * math.pi
            if rot < -1:
                t2 += 2 * math.pi * (rot + 1)
            if rot > 1:
                t2 += 2 * math.pi * (rot - 1)
            r = math.hypot(o[X] - ctr[X], o[Y] - ctr[Y])
            self.feed_mm += math.hypot(r * abs(t2 - t1), n[Z] - o[Z])
            self.moves.append(["arc", *n])
            self.pos = n

        def get_tool(self, pocket):
            t = table.get(pocket)
            return (-1,) + (0.0,) * 12 + (0,) if t is None else (int(t[0]), 0.0, 0.0, t[1]) + (0.0,) * 9 + (0,)

        def get_external_angular_units(self):
            return 1.0

        def get_external_length_units(self):
            return 1.0

        def get_axis_mask(self):
            return 0x1FF

        def get_block_delete(self):
            return False

        def check_abort(self):
            return False

        def __getattr__(self, name):
            if name.startswith("__"):
                raise AttributeError(name)
            return lambda *args: None

    ref = Ref()
    try:
        result, seq = gcode.parse(program, ref, ["G21", "G64"])
        err = gcode.strerror(result) if result > gcode.MIN_ERROR else ""
    except Exception as exc:
        result, seq, err = -1, ref.line, str(exc).split("\n")[0] or "exception"
    json.dump({"result": result, "line": seq, "error": err, "moves": ref.moves, "feed_mm": ref.feed_mm}, out)
    out.close()


if __name__ == "__main__":
    main()
