"""The reference: a program's path through the machine, sampled in time at the servo period.

The quintic spline of [Z] §1.1.2 (:mod:`.spline`), paths of pieces (:mod:`.path`), where a
contour breaks or blends at a corner (:mod:`.corners`), and the jerk-limited feed that samples
it (:mod:`.feed`). Third stage: program → machine → **reference** → simulation or controller →
contour errors → learning.
"""
