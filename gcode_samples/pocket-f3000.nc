( a 30 x 20 mm pocket, R3 and R5 arcs tangent to its sides, F3000; docs/gcode.md, Corners )
G21 G90 G94 G17
G0 X3 Y0 Z0
G1 X27 F3000
G3 X30 Y3 R3
G1 Y15
G3 X25 Y20 R5
G1 X5
G3 X0 Y15 R5
G1 Y3
G3 X3 Y0 R3
M2
