"""The ``trace`` section: the columns of a controller's log."""

from __future__ import annotations

from dataclasses import dataclass

from ..units import ROTARY_AXES
from .schema import Section


@dataclass(frozen=True)
class TraceCfg:
    """Column mapping of a measured controller log (for ``cncilc learn``)."""

    time: str
    time_scale: float         # multiply the time column by this to get s
    columns: tuple[tuple[str, str], ...]  # (axis, column name)
    angle_unit: str           # deg | rad
    commands: tuple[tuple[str, str], ...] = ()  # (axis, drive-command column), for cncilc identify
    references: tuple[tuple[str, str], ...] = ()  # (axis, commanded-position column): the controller's
    #                                               interpolated command (cncilc's <AXIS>_ref_mm)
    program_line: str = "program_line"   # the column of the program line being run (1-based)
    path_match: float = 0.1   # mm: a log sample lies on the contour within this distance of its path

    def command(self, axis: str) -> str:
        return dict(self.commands).get(axis, f"{axis}_cmd")

    def column(self, axis: str) -> str:
        return dict(self.columns)[axis]


def parse_trace(tr: Section, kin) -> TraceCfg:
    """The ``trace`` section: the log's time column and the axes' columns, actual and commanded."""
    cols = tr.sub("columns", doc="the measured position column of each axis")
    mapping = []
    for ax in kin.axes:
        default = f"{ax}_act_deg" if ax in ROTARY_AXES else f"{ax}_act_mm"
        mapping.append((ax, cols.text(ax, default, doc="the axis's measured position column (mm, or angle_unit)")))
    cols.done()
    cmds = tr.sub("commands", doc="the drive-command column of each axis (identify)")
    cmd_map = tuple((ax, cmds.text(ax, f"{ax}_cmd", doc="the axis's drive-command column")) for ax in kin.axes)
    cmds.done()
    refs = tr.sub("references",
        doc="the commanded-position column of each axis (the controller's interpolated command)")
    ref_map = tuple((ax, refs.text(ax, f"{ax}_ref_deg" if ax in ROTARY_AXES else f"{ax}_ref_mm",
        doc="the axis's commanded-position column"))
                    for ax in kin.axes)
    refs.done()
    trace = TraceCfg(
        time=tr.text("time", "t_s", doc="the time column"),
        time_scale=tr.num("time_scale", 1.0, lo=0, lo_open=True, doc="multiply the time column by this to get s"),
        columns=tuple(mapping),
        angle_unit=tr.choice("angle_unit", ("deg", "rad"), "deg", doc="the unit of the rotary axes' columns"),
        commands=cmd_map,
        references=ref_map,
        program_line=tr.text("program_line", "program_line",
            doc="the column of the program line being run (1-based), where the log has one"),
        path_match=tr.num("path_match_mm", 0.1, lo=0, hi=10.0, lo_open=True,
            doc="a log sample lies on the contour within this of its path, mm"),
    )
    tr.done()
    return trace
