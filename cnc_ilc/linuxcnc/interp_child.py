"""LinuxCNC's RS274NGC interpreter on one program, as AXIS previews it: ``gcode.parse`` with a canon
object, in Debian's ``/usr/bin/python3`` (LinuxCNC's ``gcode`` module is built for it, not for
cncilc's venv). Standard library only: this file is run as a script, never imported by cncilc.

Usage: ``/usr/bin/python3 interp_child.py PROGRAM WORKDIR AXIS_MASK``

WORKDIR holds ``cncilc.ini`` (subroutine path, M428–M430 remaps), ``cncilc.tbl`` (the tool table)
and gets the parameter file; it is this process's HOME, so LinuxCNC's tool table memory map
(``$HOME/.tool.mmap``) is its own and never a running LinuxCNC's.

Out: fixed-size records on stdout (``RECORD``, little-endian), then one JSON line of the
interpreter's end on stderr prefixed by ``cncilc-end:``. Linear values are LinuxCNC's callback
values (inch), rotary ones degrees; offsets (G5x, G92, XY rotation) are applied here with
LinuxCNC's own :class:`rs274.interpret.Translated`.
"""

import ctypes
import json
import os
import struct
import sys

#: kind, line, feed mode (930/940/950), units (200/210), plane (1 XY, 2 YZ, 3 XZ), rotation (arcs),
#: path mode (610/611/640), cutter side (400/410/420); then 9 end coordinates XYZABCUVW, the feed
#: rate, the arc centre (first, second in-plane), the motion mode the state reports (a block late:
#: G5.2 52) and the motion mode after the record's block (G33 330)
RECORD = struct.Struct("<8i14d")
TRAVERSE, FEED, ARC, DWELL, TOOL, KINS, PROBE = 1, 2, 3, 4, 5, 6, 7
#: the comment each M428/M429/M430 remap emits (cncilc's own remap subroutines)
KINS_COMMENT = "cncilc-kins "


def _tool_memory(workdir):
    """Give LinuxCNC's tool data its memory map (2.9's interpreter crashes on T or G43 without
    one), loaded from the tool table in WORKDIR."""
    lib = ctypes.CDLL("libtooldata.so.0")          # the instance the gcode module is linked to
    lib._Z17tool_mmap_creatorPK13EMC_TOOL_STATi(None, 0)          # tool_mmap_creator(NULL, 0)
    lib._Z13tooldata_initb(False)                                  # tooldata_init(nonrandom)
    table = os.path.join(workdir, "cncilc.tbl").encode()
    if lib._Z13tooldata_loadPKcPPc(ctypes.c_char_p(table), None):  # tooldata_load(file, NULL)
        raise SystemExit("cncilc-child: LinuxCNC could not load the tool table")


def _tools(workdir):
    """Tool table rows by pocket index (as tooldata_load places them: 1, 2, ... in file order)."""
    rows = {}
    with open(os.path.join(workdir, "cncilc.tbl")) as fh:
        for idx, line in enumerate(ln for ln in fh if ln.strip()):
            words = {w[0]: float(w[1:]) for w in line.split(";")[0].split()}
            rows[idx + 1] = (int(words["T"]), words.get("Z", 0.0), words.get("D", 0.0))   # mm: the
    return rows                              # interpreter takes a mm machine's table in mm


def main():
    program, workdir, axis_mask = sys.argv[1], sys.argv[2], int(sys.argv[3])
    os.environ["HOME"] = workdir
    os.environ["INI_FILE_NAME"] = os.path.join(workdir, "cncilc.ini")
    import gcode
    from rs274.interpret import Translated

    _tool_memory(workdir)
    tools = _tools(workdir)
    # the records get their own descriptor: what the interpreter prints ((print,…), (debug,…))
    # goes to stdout's descriptor, now stderr's
    out = os.fdopen(os.dup(1), "wb", buffering=1 << 16)
    os.dup2(2, 1)
    pack = RECORD.pack
    none = (-1,) + (0.0,) * 12 + (0,)

    class Canon(Translated):
        parameter_file = os.path.join(workdir, "cncilc.var")
        line = 0
        feed_mode = 940
        units = 210
        path_mode = 640
        cutter = 400
        plane = 1
        motion = 0
        rate = 0.0
        refused = ""

        def _refuse(self, msg):
            self.refused = msg                  # the module replaces a callback's exception with its own
            raise RuntimeError(msg)

        def next_line(self, st):
            self.flush(st.motion_mode)
            self.line = st.sequence_number
            self.feed_mode, self.units, self.path_mode = st.feed_mode, st.units, st.path_mode
            self.cutter, self.motion = st.cutter_side, st.motion_mode

        def flush(self, after):
            """Write the block's records, each with the motion mode after the block (the mode it
            moved in: G33 is told apart from G1 only so; the state passed is a block late)."""
            for rec in pending:
                out.write(pack(*rec, float(after)))
            pending.clear()

        def _put(self, kind, pos, rot=0, c1=0.0, c2=0.0):
            pending.append((kind, self.line, self.feed_mode, self.units, self.plane, rot, self.path_mode,
                            self.cutter, *pos, self.rate, c1, c2, float(self.motion)))

        def straight_traverse_translated(self, *pos):
            self._put(TRAVERSE, pos)

        def straight_feed_translated(self, *pos):
            self._put(FEED, pos)

        def straight_probe(self, *pos):
            self._put(PROBE, self.rotate_and_translate(*pos))

        def rigid_tap(self, x, y, z):
            self._refuse("rigid tapping (G33.1) is spindle-synchronised motion, which cncilc cannot run")

        def arc_feed(self, first_end, second_end, first_axis, second_axis, rotation, axis_end, a, b, c, u,
                     v, w):
            if self.rotation_xy and self.plane != 1:
                self._refuse("an arc outside the XY plane under an XY rotation (G10 L2 R) is not supported")
            xyz = {1: (0, 1, 2), 3: (2, 0, 1), 2: (1, 2, 0)}.get(self.plane)
            if xyz is None:
                self._refuse("an arc in a UVW plane (G17.1, G18.1, G19.1) is not supported")
            end = [0.0] * 9
            end[xyz[0]], end[xyz[1]], end[xyz[2]] = first_end, second_end, axis_end
            end[3:] = a, b, c, u, v, w
            ctr = list(end)
            ctr[xyz[0]], ctr[xyz[1]] = first_axis, second_axis
            end, ctr = self.rotate_and_translate(*end), self.rotate_and_translate(*ctr)
            self._put(ARC, end, rotation, ctr[xyz[0]], ctr[xyz[1]])

        def dwell(self, seconds):
            self._put(DWELL, (seconds,) + (0.0,) * 8)

        def set_plane(self, plane):
            self.plane = plane

        def set_feed_rate(self, rate):
            self.rate = rate

        def tool_offset(self, *offset):
            self._put(TOOL, offset)

        def comment(self, text):
            if text.startswith(KINS_COMMENT):
                self._put(KINS, (float(text[len(KINS_COMMENT):]),) + (0.0,) * 8)

        def get_tool(self, pocket):
            t = tools.get(pocket)
            return none if t is None else (t[0], 0.0, 0.0, t[1]) + (0.0,) * 6 + (t[2], 0.0, 0.0, 0)

        def get_external_angular_units(self):
            return 1.0

        def get_external_length_units(self):
            return 1.0                       # a mm machine, as AXIS passes LinuxCNC's linear_units

        def get_axis_mask(self):
            return axis_mask

        def get_block_delete(self):
            return False

        def check_abort(self):
            return False

        def __getattr__(self, name):         # every other canon call (spindle, coolant, messages)
            if name.startswith("__"):
                raise AttributeError(name)
            return lambda *args: None

    pending = []
    canon = Canon()
    end = {}
    try:
        # G64: the controller starts in continuous mode (the preview module would start in G61.1)
        result, seq = gcode.parse(program, canon, ["G21", "G64"])
        end = {"result": result, "line": seq, "error": result > gcode.MIN_ERROR,
               "message": gcode.strerror(result) if result > gcode.MIN_ERROR else ""}
    except Exception as exc:                 # a canon call refused the program
        msg = canon.refused or str(exc).split("\n")[0]
        end = {"result": -1, "line": canon.line, "error": True, "message": msg}
    canon.flush(canon.motion)                # the last block's: no state after it is passed
    out.flush()
    sys.stderr.write("cncilc-end:" + json.dumps(end) + "\n")


if __name__ == "__main__":
    main()
