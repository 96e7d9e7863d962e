"""The ``feed`` section: servo period, rapid feed, path tolerances, corners and planner."""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..errors import ConfigError
from .schema import Section


@dataclass(frozen=True)
class FeedCfg:
    """Feed planning. Feeds in mm/s inside."""

    servo_period: float       # s
    rapid_feed: float         # mm/s for G00 (positioning; not simulated as contour)
    path_tolerance: float = 0.01    # mm, feed.path_tolerance_mm: how far the reference may leave the program
    path_tolerance_o: float = 0.1 * 3.141592653589793 / 180.0   # rad, feed.path_tolerance_deg: the tool axis's
    #: feed.corners: "controller" (stops and blends at corners, as G61/G64 say) or "spline" (one spline
    #: through every programmed point, as [Z] §1.1.2 and the results before issue 21)
    corners: str = "controller"
    #: feed.planner: whose trajectory planner makes the reference (one of :data:`PLANNERS`)
    planner: str = "cncilc"

    @property
    def whole_program(self) -> bool:
        """The planner plans the program as one queue (:data:`WHOLE_PROGRAM_PLANNERS`): a contour's
        motion depends on the blocks around it, so the program is run, and a learning law's model
        run, as a whole, never contour by contour."""
        return self.planner in WHOLE_PROGRAM_PLANNERS


#: the trajectory planners ``feed.planner`` names: cncilc's own (a spline through the program, fed

#: under jerk limits) and LinuxCNC 2.9's, restated (:mod:`cnc_ilc.linuxcnc.tp`)
PLANNERS = ("cncilc", "linuxcnc")


#: the planners that plan a whole program as one queue (LinuxCNC's: its segments blend and look

#: ahead across contours, and its task paces them); cncilc's plans each contour on its own
WHOLE_PROGRAM_PLANNERS = frozenset({"linuxcnc"})


def parse_feed(fd: Section) -> FeedCfg:
    """The ``feed`` section."""
    if "default_feed_mm_min" in fd.data:
        raise ConfigError("feed.default_feed_mm_min: no longer read (a feed move with no F in effect is an "
                          "error, as on a controller); remove the key")
    feed = FeedCfg(
        servo_period=fd.num("servo_period_s", 0.002, lo=1e-5, hi=0.1, doc="servo (interpolation) period, s"),
        rapid_feed=fd.num("rapid_feed_mm_min", 10000.0, lo=0, hi=1e6, lo_open=True,
            doc="G00 feed, mm/min (positioning; not a contour)") / 60.0,
        path_tolerance=fd.num("path_tolerance_mm", 0.01, lo=0, hi=10.0, lo_open=True,
            doc="blending tolerance of a program that sets no G61/G64, and how far the reference may leave the "
                "programmed path before inspect warns, mm"),
        path_tolerance_o=math.radians(fd.num("path_tolerance_deg", 0.1, lo=0, hi=10.0, lo_open=True,
            doc="the same for the tool axis, deg")),
        corners=fd.choice("corners", ("controller", "spline"), "controller",
            doc="controller: stop and blend at corners as G61/G64 say; spline: one spline through every programmed "
                "point ([Z] 1.1.2)"),
        planner=fd.choice("planner", PLANNERS, "cncilc",
            doc="whose trajectory planner makes the reference: cncilc's, or LinuxCNC 2.9's restated"),
    )
    fd.done()
    return feed
