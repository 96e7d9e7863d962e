"""The machine: the kinematic chain that maps joints to the tool's pose in the workpiece frame
(:mod:`.kinematics`), and a program's travel checked against the axes' limits (:mod:`.limits`).

Second stage of the pipeline: program → **machine** → reference → simulation or controller →
contour errors → learning.
"""
