# bc5.yaml: the BC five-axis machine of [L] §IV.A (seed-notes §3), as a
# table-tilting realisation: a B cradle about Y carrying a C table about Z,
# workpiece on C (LinuxCNC xyzbc-trt). Units are named in every key.
#
# Kv values are those of [L]. The drive/plant values are physically
# plausible choices for a ball-screw (lead 5 mm) machining centre with
# direct-drive-class rotary tables; they are documented next to each key.
name: bc5 (Li et al. 2022 BC machine)

kinematics:
  type: bc_trt
  # A point on the B axis, in the machine frame with all joints at zero (mm).
  # The B axis lies 60 mm below the table top (z = 0 of the workpiece frame).
  pivot_mm: [0.0, 0.0, -60.0]
  # From that point to a point on the C axis (mm): C is 2 mm off B in X,
  # a typical assembly offset; it makes the pivot offsets matter.
  c_offset_mm: [2.0, 0.0, 0.0]

coords: axis          # X Y Z words are joint positions (no TCP function)
decimals: 4           # digits after the point in written G-code

feed:
  default_feed_mm_min: 1000
  servo_period_s: 0.002     # 500 Hz position loop, [L] §IV.A
  rapid_feed_mm_min: 10000

axes:
  X:
    travel_mm: [-300, 300]
    vmax_mm_s: 500
    amax_mm_s2: 2000
    jmax_mm_s3: 40000
    kv_1_s: 150               # [L] §IV.A
    kff: 0.0                  # velocity feedforward fraction (placeholder, calibrated in the sim issue)
    vel_kp: 300.0             # N/(mm/s): ~100 Hz velocity loop on 500 kg
    vel_ti_s: 0.01
    inertia: 500.0            # kg, table + screw + rotor reflected through the 5 mm lead
    viscous: 0.05             # N/(mm/s)
    force_max: 15000          # N, drive current limit
    encoder_res_mm: 0.0001    # 0.1 µm
  Y:
    travel_mm: [-250, 250]
    vmax_mm_s: 500
    amax_mm_s2: 2000
    jmax_mm_s3: 40000
    kv_1_s: 199               # [L] §IV.A
    kff: 0.0
    vel_kp: 360.0
    vel_ti_s: 0.01
    inertia: 600.0
    viscous: 0.05
    force_max: 15000
    encoder_res_mm: 0.0001
  Z:
    travel_mm: [-300, 200]
    vmax_mm_s: 400
    amax_mm_s2: 1500
    jmax_mm_s3: 30000
    kv_1_s: 107               # [L] §IV.A
    kff: 0.0
    vel_kp: 250.0
    vel_ti_s: 0.01
    inertia: 400.0
    viscous: 0.05
    force_max: 15000
    encoder_res_mm: 0.0001
  B:
    travel_deg: [-110, 110]
    vmax_deg_s: 60
    amax_deg_s2: 600
    jmax_deg_s3: 12000
    kv_1_s: 75                # [L] §IV.A
    kff: 0.0
    vel_kp: 1500.0            # N·m/(rad/s)
    vel_ti_s: 0.01
    inertia: 5.0              # kg·m², cradle + table + part
    viscous: 2.0              # N·m/(rad/s)
    force_max: 3000           # N·m
    encoder_counts_rev: 2949120   # 32768 p/r [L] through a 1:90 worm
  C:
    travel_deg: [-36000, 36000]
    vmax_deg_s: 120
    amax_deg_s2: 1200
    jmax_deg_s3: 24000
    kv_1_s: 50                # [L] §IV.A
    kff: 0.0
    vel_kp: 300.0
    vel_ti_s: 0.01
    inertia: 1.0              # kg·m²
    viscous: 1.0
    force_max: 1000
    encoder_counts_rev: 2949120

sim:
  substep_s: 0.0001           # 10 kHz drive/plant step
  settle_tol_mm: 0.0001
  settle_max_s: 2.0
  noise: {enabled: false, std_mm: 0.0, std_rad: 0.0, seed: 0}

ilc:
  method: silc
  iters: 7
  alpha: 0.5                  # [L] §IV: every experiment
  L_1_mm: 0.0
  q_filter_cutoff_mm: 0.0
  step_clamp_um: 100
  total_clamp_um: 500
  step_clamp_o_rad: 0.01
  total_clamp_o_rad: 0.05
  divergence: stop
  reduce_tol_um: 0.05
  reduce_tol_o_rad: 1.0e-7

trace:
  time: t_s
  time_scale: 1.0
  angle_unit: deg
  columns: {X: X_act_mm, Y: Y_act_mm, Z: Z_act_mm, B: B_act_deg, C: C_act_deg}
