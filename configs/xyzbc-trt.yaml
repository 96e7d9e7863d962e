# xyzbc-trt.yaml: a BC table-tilting machine like LinuxCNC's 5-axis
# "table-rotary-tilting" simulation (configs/sim/axis/vismach/5axis/), for
# programs such as boat-xyzbc.ngc written in TCP coordinates (M428).
# Servo values are those of bc5.yaml; kinematics and travel follow the demo.
# configs/xyzac-trt.yaml is its AC twin.
name: xyzbc-trt (LinuxCNC demo table-tilting BC)

kinematics:
  # LinuxCNC's xyzbc-trt parameters, with the values of its simulation
  # (configs/sim/axis/vismach/5axis/table-rotary-tilting: xyzbc-trt.ini):
  # the B rotation point, and the offset from the C axis to it. cncilc's
  # chain is the same with pivot = rot_point + offset, c_offset = -offset.
  type: bc_trt
  x_rot_point: 0
  y_rot_point: 0
  z_rot_point: 0
  x_offset: -20
  z_offset: -15
  conventional_directions: 0   # LinuxCNC's default (the demo's)

coords: tcp
decimals: 4

feed:
  servo_period_s: 0.002
  rapid_feed_mm_min: 10000

axes:
  X: {travel_mm: [-400, 400], vmax_mm_s: 500, amax_mm_s2: 5000, jmax_mm_s3: 100000,
      kv_1_s: 150, kff: 0.88, vel_kp: 300.0, vel_ti_s: 0.01, inertia: 500.0, viscous: 0.05,
      force_max: 15000, encoder_res_mm: 0.0001}
  Y: {travel_mm: [-400, 400], vmax_mm_s: 500, amax_mm_s2: 5000, jmax_mm_s3: 100000,
      kv_1_s: 199, kff: 0.88, vel_kp: 360.0, vel_ti_s: 0.01, inertia: 600.0, viscous: 0.05,
      force_max: 15000, encoder_res_mm: 0.0001}
  Z: {travel_mm: [-400, 400], vmax_mm_s: 400, amax_mm_s2: 5000, jmax_mm_s3: 100000,
      kv_1_s: 107, kff: 0.88, vel_kp: 250.0, vel_ti_s: 0.01, inertia: 400.0, viscous: 0.05,
      force_max: 15000, encoder_res_mm: 0.0001}
  B: {travel_deg: [-120, 120], vmax_deg_s: 120, amax_deg_s2: 2000, jmax_deg_s3: 40000,
      kv_1_s: 75, kff: 0.75, vel_kp: 1500.0, vel_ti_s: 0.01, inertia: 5.0, viscous: 2.0,
      force_max: 3000, encoder_counts_rev: 2949120}
  C: {travel_deg: [-36000, 36000], vmax_deg_s: 360, amax_deg_s2: 4000, jmax_deg_s3: 80000,
      kv_1_s: 50, kff: 0.92, vel_kp: 300.0, vel_ti_s: 0.01, inertia: 1.0, viscous: 1.0,
      force_max: 1000, encoder_counts_rev: 2949120}
