"""The ``gcode`` section: which interpreter reads programs."""

from __future__ import annotations

from dataclasses import dataclass

#: the readers of G-code programs (``gcode.interpreter``): cncilc's own, or LinuxCNC's interpreter
INTERPRETERS = ("native", "linuxcnc")


@dataclass(frozen=True)
class GcodeCfg:
    """How programs are read: ``interpreter`` native (cncilc's reader of the RS274NGC subset) or
    linuxcnc (LinuxCNC 2.9's own interpreter, the whole language: O-words, parameters, cutter
    compensation, offsets, canned cycles; :mod:`cnc_ilc.linuxcnc.interp`)."""

    interpreter: str = "native"
