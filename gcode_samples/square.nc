( a 10 mm square, its corners blended: G64 P0.01 by default; docs/gcode.md, Corners )
G21 G90 G94
G0 X0 Y0 Z0
G1 X10 Y0 F1000
X10 Y10
X0 Y10
X0 Y0
M2
