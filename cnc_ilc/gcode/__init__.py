"""Reading and writing the RS274/NGC subset that five-axis post-processors emit.

What each accepted code does in cncilc
--------------------------------------
G00        rapid positioning; ends a contour, never counted in contour error.
G01        feed move; consecutive feed moves form a contour.
G02 / G03  arcs, in the plane in effect, centre by I J K (G91.1 incremental, the default,
           or G90.1 absolute) or by R; full circles, helices, P turns (see ``curves``).
G04 P      dwell, P in seconds: ends the contour; its time is added to the cycle.
G05        cubic spline in XY (I J P Q, LinuxCNC's G5).
G17–G19    plane XY / ZX / YZ for arcs.
G20 / G21  inch / mm: linear words and F are scaled to mm inside.
G40        cutter compensation off; recorded (compensation on, G41/G42, is refused).
G43 Hn     tool length offset on; recorded. X Y Z are taken as the tool tip: the
           controller applies the length, as a TCP or a G43 controller does.
G49        tool length offset off; recorded.
G28 / G30  rapid to the intermediate point the axis words give, then to the config's
           ``home`` for the named axes (every axis with no axis words).
G53        (on a rapid only) machine coordinates for this block. cncilc assumes
           zero work offsets, so the target is read in the program's frame.
G54–G59    work offset selection; recorded, offsets assumed zero.
G61 / G61.1 / G64 P Q   path control: an exact stop (G61, G61.1) or a blend within P (G64;
           P in program units; Q recorded) at the corners where the reference breaks
           (:mod:`cnc_ilc.reference.corners`); each change is kept in ``Program.path_modes``.
G80        canned cycle cancel; recorded (canned cycles are refused).
G90 / G91  absolute / incremental distances; G90.1 / G91.1 for arc centres.
G93 / G94  inverse-time feed (F = 1/min per block) / feed per minute.
F N S T    feed, line number, spindle speed, tool; M words are recorded, M2 and
           M30 end the program (lines after them are kept but not read).

Everything that would change the geometry in a way the reader does not model
is refused with one line naming file, line, construct: G05.1/G05.2 splines,
canned cycles, O-word subroutines, ``#`` parameters, G41/G42, G92, G10, a word
no code on its line uses, and any axis word the machine does not have. LinuxCNC's own
interpreter reads all of these (``gcode.interpreter: linuxcnc``, :mod:`cnc_ilc.linuxcnc.interp`);
the native reader's error says so where LinuxCNC is installed and reads the program.

Where LinuxCNC 2.9 and an older reading differed, the reader follows LinuxCNC: a G00 or G01 with
no axis words moves to where the axes are; a file with neither ``%`` nor M2/M30 (which LinuxCNC
refuses) reads with a warning (``Program.warnings``).

The package: ``model`` (blocks, contours, programs), ``reader`` (lexing, the
modal state and one handler per code family), ``curves`` (arc and G05 geometry),
``writer`` (compensated programs).
"""

from .model import MOTIONS, Block, CompactBlocks, Contour, Program
from .reader import CODES, DEG, INCH, REFUSED, ModalState, parse_text, read_program, strip_comments
from .writer import ContourText, format_move, render_lines, render_program

__all__ = ["CODES", "DEG", "INCH", "MOTIONS", "REFUSED", "Block", "CompactBlocks", "Contour", "ContourText",
           "ModalState", "Program", "format_move", "parse_text", "read_program", "render_lines",
           "render_program", "strip_comments"]
