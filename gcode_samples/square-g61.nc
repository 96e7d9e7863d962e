( a 10 mm square with exact stops at its corners, G61; docs/gcode.md, Corners )
G21 G90 G94 G61
G0 X0 Y0 Z0
G1 X10 Y0 F1000
X10 Y10
X0 Y10
X0 Y0
M2
