"""Warnings as a named type: what kind of thing a warning is, and its one-line text.

A :class:`Notice` is a ``str`` (its text: what is printed and what ``--json`` lists), with a
``kind`` from :data:`KINDS`, so that a caller can select warnings without matching their words.
"""

from __future__ import annotations

#: the kinds of warning, and what each means
KINDS = {
    "travel": "a block or the sampled path leaves an axis's travel",
    "velocity": "the sampled reference exceeds an axis's velocity limit",
    "acceleration": "the sampled reference exceeds an axis's acceleration limit",
    "singularity": "the path passes near the tilt = 0 singularity",
    "feed": "the programmed feed was changed to honour the axis limits",
    "skipped": "a contour was not simulated (no tool-tip motion)",
    "runaway": "a contour runs away beyond the travel and was not sampled",
    "settle": "the axes did not settle after a contour",
    "deviation": "the reference leaves the programmed path by more than the tolerance in effect",
    "program": "the program as a whole: LinuxCNC would refuse or read it otherwise",
}


class Notice(str):
    """One warning: its text, and its ``kind`` (a key of :data:`KINDS`)."""

    kind: str

    def __new__(cls, kind: str, text: str) -> Notice:
        if kind not in KINDS:
            raise ValueError(f"unknown warning kind {kind!r}")
        obj = super().__new__(cls, text)
        obj.kind = kind
        return obj

    def __reduce__(self):
        return (Notice, (self.kind, str(self)))

    def prefixed(self, prefix: str) -> Notice:
        """The same warning with ``prefix`` before its text (the iteration and program of compensate)."""
        return Notice(self.kind, prefix + str(self))

    def __repr__(self) -> str:
        return f"Notice({self.kind!r}, {str(self)!r})"


def skipped(line: int) -> Notice:
    """A contour whose feed moves do not move the tool tip (not simulated)."""
    return Notice("skipped", f"contour at line {line}: its feed moves do not move the tool tip; skipped")


def runaway(line: int) -> Notice:
    """A contour ``inspect`` does not sample because it runs away beyond the travel."""
    return Notice("runaway", f"contour at line {line}: runs away beyond the travel; not sampled (its time "
                             f"is estimated at the programmed feeds)")


def not_settled(k: int, settle_max_s: float) -> Notice:
    """Contour k's axes did not settle after its last reference sample."""
    return Notice("settle", f"contour {k}: axes did not settle within {settle_max_s:g} s")
