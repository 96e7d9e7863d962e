"""Reading a part program with the interpreter the config names (``gcode.interpreter``).

One registry, :data:`READERS`: ``native`` is cncilc's own reader (:mod:`cnc_ilc.gcode`),
``linuxcnc`` LinuxCNC 2.9's interpreter in a child process (:mod:`cnc_ilc.linuxcnc.interp`).
Both give a :class:`~cnc_ilc.gcode.model.Program`; what follows (reference, simulation, learning)
does not know which read it. Programs cncilc writes are in its own dialect, which both read.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from ..config import INTERPRETERS, Config
from ..errors import GcodeError
from . import Program, read_program


def _native(path, cfg: Config, coords: str, compact: bool) -> Program:
    try:
        return read_program(path, cfg.kinematics.axes, coords, compact=compact, home=cfg.home)
    except GcodeError as exc:
        raise _with_hint(exc, path, cfg, coords) from None


def _linuxcnc(path, cfg: Config, coords: str, compact: bool) -> Program:
    from ..linuxcnc.interp import read_program_linuxcnc

    return read_program_linuxcnc(path, cfg.kinematics.axes, coords, compact=compact, tools=cfg.tools,
                                 home=cfg.home)


#: interpreter name -> reader(path, cfg, coords, compact)
READERS: dict[str, Callable[..., Program]] = {"native": _native, "linuxcnc": _linuxcnc}
assert tuple(READERS) == INTERPRETERS


def read(path: str | Path, cfg: Config, coords: str | None = None, compact: bool = False) -> Program:
    """Read the program at ``path`` with ``cfg.gcode.interpreter``.

    Parameters
    ----------
    path : str or Path
    cfg : Config
        Gives the machine's axes, ``home`` (G28/G30), ``tools`` and the interpreter.
    coords : {"axis", "tcp"}, optional
        Reading of X Y Z (default: ``cfg.coords``).
    compact : bool
        Keep the blocks as arrays (a program simulated, never rendered).

    Raises
    ------
    GcodeError
        File, line and what is wrong, in one line.
    """
    return READERS[cfg.gcode.interpreter](path, cfg, coords or cfg.coords, compact)


def _with_hint(exc: GcodeError, path, cfg: Config, coords: str) -> GcodeError:
    """The native reader's error, with "; `--interpreter linuxcnc` reads it" where LinuxCNC is
    installed and its interpreter reads the program."""
    if exc.line_no == 0:
        return exc
    from ..linuxcnc.interp import interpreter_missing, read_program_linuxcnc

    if interpreter_missing() is not None:
        return exc
    try:
        read_program_linuxcnc(path, cfg.kinematics.axes, coords, compact=True, tools=cfg.tools, home=cfg.home)
    except GcodeError:
        return exc
    return GcodeError(exc.path, exc.line_no, f"{exc.message}; `--interpreter linuxcnc` reads it")
