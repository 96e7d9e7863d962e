# micromill.yaml: the 3-axis linear-motor micro milling machine of [Z] ch. 2
# (UCF), with the values identified there (seed-notes §4).
#
# [Z] writes the plant as x'' = b (u - f_ripple - f) with u the drive input in
# volts and b = kd km / m the "equivalent motor constant" ([Z] eq 14-15). Here
# that is force_unit: V with inertia = 1/b (V s^2/mm), so that force terms are
# the normalised disturbances of [Z] eq 13, in V.
name: micromill (Zhao 2014, linear-motor micro mill)

kinematics:
  type: xyz

coords: axis
decimals: 4

feed:
  default_feed_mm_min: 1200
  servo_period_s: 0.001       # LabVIEW real-time loop; not given in [Z], 1 kHz assumed
  rapid_feed_mm_min: 3000

axes:
  X:
    travel_mm: [-50, 50]
    vmax_mm_s: 100
    amax_mm_s2: 2000
    jmax_mm_s3: 50000
    force_unit: V
    # The PID baseline of [Z] ch. 3 (kp 600, kd 2.5, ki 50) as a cascade:
    # kp = Kv * vel_kp, kd = vel_kp, ki = kp / vel_ti_s.
    kv_1_s: 240
    kff: 1.0
    vel_kp: 2.5               # V/(mm/s)
    vel_ti_s: 10.0            # s (600 / 50 = 12 s in [Z], capped at 10 s)
    inertia: 0.004995         # V s^2/mm = 1/b_x, b_x = 200.2 mm/(V s^2) ([Z] ch. 3)
    viscous: 0.005            # a2 of [Z] Table 3, V/(mm/s)
    force_max: 10.0           # V, the +-10 V command of the drives
    encoder_res_mm: 0.00002   # 0.02 um after the signal multiplier ([Z] ch. 2)
    lugre:                    # [Z] eq 29/38, static parameters of Table 3
      fc: 0.16                # a0, V
      fs: 0.19                # a1, V
      vs: 2.0                 # v0, mm/s: lost in extraction, chosen within the +-25 mm/s map
      sigma0: 100.0           # V/mm: lost in extraction; 3.5 um pre-sliding at a0 + a1
      sigma1: 0.5             # V/(mm/s): lost in extraction; about 0.5 critical
      a3: 0.0066              # asymmetric term of eq 38, V
    ripple:                   # [Z] eq 16-17, Table 1 means: g_n = a_n u + b_n
      pitch_mm: 31.95
      harmonics:              # [n, a_n, b_n, q_n (rad)]
        - [1, 0.0,    0.10,     2.93]
        - [2, 0.0105, 0.0067,   3.70]
        - [6, 0.0049, 0.000685, 4.33]
  Y:
    travel_mm: [-50, 50]
    vmax_mm_s: 100
    amax_mm_s2: 2000
    jmax_mm_s3: 50000
    force_unit: V
    kv_1_s: 250               # PID baseline of [Z] ch. 3: kp 400, kd 1.6, ki 40
    kff: 1.0
    vel_kp: 1.6
    vel_ti_s: 10.0
    inertia: 0.0029265        # 1/b_y, b_y = 341.7 mm/(V s^2)
    viscous: 0.005
    force_max: 10.0
    encoder_res_mm: 0.00002
    lugre: {fc: 0.16, fs: 0.19, vs: 2.0, sigma0: 100.0, sigma1: 0.5, a3: 0.0066}
    ripple:
      pitch_mm: 31.95
      harmonics:
        - [1, 0.0,    0.10,     2.93]
        - [2, 0.0105, 0.0067,   3.70]
        - [6, 0.0049, 0.000685, 4.33]
  Z:
    travel_mm: [-25, 25]
    vmax_mm_s: 50
    amax_mm_s2: 1000
    jmax_mm_s3: 20000
    force_unit: V
    kv_1_s: 200               # not identified in [Z]; the X/Y values, assumed
    kff: 1.0
    vel_kp: 2.0
    vel_ti_s: 10.0
    inertia: 0.0029219        # 1/342.24: the identified b of [Z] Table 2, assumed for Z
    viscous: 0.005
    force_max: 10.0
    encoder_res_mm: 0.00009   # 0.09 um ([Z] ch. 2)
    lugre: {fc: 0.16, fs: 0.19, vs: 2.0, sigma0: 100.0, sigma1: 0.5, a3: 0.0066}

sim:
  substep_s: 0.0001
  settle_tol_mm: 0.0001
  settle_max_s: 2.0

ilc:
  method: silc
  iters: 6
  alpha: 0.5
  q_filter_cutoff_mm: 0.5
