"""A run of a program: its reference, the servo simulation (:mod:`cnc_ilc.servo`) and its contour
errors in one call (:mod:`.simulate`), contour by contour in constant memory (:mod:`.stream`), on
all cores (:mod:`.parallel`), and summarised for the commands (:mod:`.report`).

The stages of the pipeline it strings together: program → machine → reference → **simulation**
(or LinuxCNC, :mod:`cnc_ilc.linuxcnc`) → contour errors.
"""
