"""Learning: the laws (:mod:`.laws`, one registry), what they learn and the compensated programs
they write (:mod:`.learned`), one pass's results (:mod:`.passes`), and the loop through G-code
behind ``cncilc compensate`` and ``cncilc learn`` (:mod:`.compensate`).

Last stage: program → machine → reference → simulation or controller → contour errors →
**learning**.
"""
