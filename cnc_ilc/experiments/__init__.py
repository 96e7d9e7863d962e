"""Experiments beside the pipeline: the sample paths of seed-notes §7 (:mod:`.samples`), [L]'s and
[Z]'s figures reproduced (:mod:`.reproduce`, :mod:`.reproduce_zhao`), the circular test of
ISO 230-4 (:mod:`.circle`) and grids of runs (:mod:`.sweep`).
"""
