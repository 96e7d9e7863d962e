"""Contour errors: estimated from a trajectory against the desired path ([L] §II, [Z] §1.3,
:mod:`.estimate`), for a simulated or predicted run (:mod:`.measure`) or a controller's log
(:mod:`.logs`), and the part of them that does not repeat from run to run (:mod:`.floor`).

Fifth stage: program → machine → reference → simulation or controller → **contour errors** →
learning.
"""
