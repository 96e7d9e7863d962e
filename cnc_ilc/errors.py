"""The exception hierarchy of cncilc.

Every error a user can cause derives from :class:`CncIlcError`. The CLI maps
each of them to exit code 2 and a one-line message; anything else is a bug.
"""

from __future__ import annotations


class CncIlcError(Exception):
    """Root of all user-facing errors of cncilc."""


class ConfigError(CncIlcError):
    """The machine/run configuration is malformed: unknown key, wrong type, out of range."""


class GcodeError(CncIlcError):
    """A G-code program cannot be read: malformed or unsupported construct.

    Parameters
    ----------
    path : str
        The file the line comes from.
    line_no : int
        1-based line number in that file; 0 when the error is about the whole file.
    message : str
        What is wrong, in a few words.
    """

    def __init__(self, path: str, line_no: int, message: str):
        self.path = path
        self.line_no = line_no
        self.message = message
        super().__init__(f"{path}:{line_no}: {message}" if line_no else f"{path}: {message}")

    def __reduce__(self):
        # picklable with its own arguments: a worker process of a parallel pass raises it intact
        return (type(self), (self.path, self.line_no, self.message))


class SpindleSyncError(GcodeError):
    """Spindle-synchronised motion, which cncilc cannot run: it has no spindle.

    Parameters
    ----------
    path, line_no, message
        As :class:`GcodeError`.
    code : str
        The G code: ``"G33"``, ``"G33.1"``, ``"G76"`` or ``"G95"``.
    """

    def __init__(self, path: str, line_no: int, message: str, code: str = ""):
        super().__init__(path, line_no, message)
        self.code = code

    def __reduce__(self):
        return (type(self), (self.path, self.line_no, self.message, self.code))


class KinematicsError(CncIlcError):
    """A pose cannot be reached by the machine's kinematic chain."""


class LimitError(CncIlcError):
    """A motion or a correction would exceed a configured machine limit or clamp.

    Parameters
    ----------
    message : str
        The one-line refusal.
    excess : float, optional
        How far beyond the limit, in the limit's unit (mm, µm or rad); 0 where not measured.
        The learning loop's ``halve`` mode reads it to see whether a smaller step helps.

    Attributes
    ----------
    partial : CompensateResult or None
        Set by ``compensate`` when the refusal ends a learning run: the iterations that ran,
        which the CLI prints before the one-line error.
    """

    def __init__(self, message: str, excess: float = 0.0):
        self.excess = float(excess)
        self.partial = None
        super().__init__(message)

    def __reduce__(self):
        return (type(self), (str(self), self.excess))


class TraceError(CncIlcError):
    """A measured trace (controller log) cannot be used."""


class InputError(CncIlcError):
    """An input file named on the command line cannot be read: it does not exist, or is a directory."""


class OutputError(CncIlcError):
    """An output cannot be written where asked (for example, it would overwrite an input)."""


class IdentError(CncIlcError):
    """An identification cannot be done: unusable log, unsuitable machine, or a fit that did not converge."""
