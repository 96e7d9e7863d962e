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
decimals: 5                   # 10 nm: a sub-micrometre machine (0.02 um encoder)

feed:
  # [Z] states no control rate. Table 2 implies 2 ms for the identification
  # (zhao-spec §1.2), but the DSMCC reaching law with q_n = 400 needs
  # Ts < 2.5 ms (0 < 1 - q Ts < 1) and reads Q = diag(0.8, 0.6) at 1 ms
  # (zhao-spec §2.3), and the PID's derivative loop b kd Ts = 0.5 is well
  # damped at 1 ms but not at 2 ms (1.0): the controllers run at 1 kHz.
  servo_period_s: 0.001
  rapid_feed_mm_min: 3000

axes:
  X:
    travel_mm: [-50, 50]
    vmax_mm_s: 100
    amax_mm_s2: 2000          # b x 10 V = 2002 mm/s^2 on X; [Z]'s eq 85 circle needs 710 mm/s^2
    jmax_mm_s3: 500000        # and 13400 mm/s^3 at full speed (the planner keeps a margin)
    force_unit: V
    # For controller.type: cascade, [Z]'s PID baseline (kp 600, kd 2.5, ki 50)
    # as a cascade: kp = Kv * vel_kp, kd = vel_kp, ki = kp / vel_ti_s. The
    # other controllers take their gains from the controller section below.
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
    amax_mm_s2: 2000          # b x 10 V = 2002 mm/s^2 on X; [Z]'s eq 85 circle needs 710 mm/s^2
    jmax_mm_s3: 500000        # and 13400 mm/s^3 at full speed (the planner keeps a margin)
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
    force_max: 5.0            # V: [Z] ch. 4 limits Z to "5A" at kd = 1 A/V
    encoder_res_mm: 0.00009   # 0.09 um ([Z] ch. 2)
    lugre: {fc: 0.16, fs: 0.19, vs: 2.0, sigma0: 100.0, sigma1: 0.5, a3: 0.0066}

# The servo controller ([Z] ch. 3-4). `type` picks one; each sub-section holds
# that controller's settings (cncilc run --controller TYPE, or --set).
controller:
  type: pid
  pid:                        # [Z] §3.4 (zhao-spec §2.1), V/mm, V/(mm/s), V/(mm s)
    X: {kp: 600, kd: 2.5, ki: 50}
    Y: {kp: 400, kd: 1.6, ki: 40}
    Z: {kp: 600, kd: 2.5, ki: 50}   # not given in [Z]: the X gains, chosen
  dsmcc:                      # [Z] §3.4 gains, (tangent, normal)
    b: [200.2, 341.7]         # the controller's model b_x, b_y, mm/(V s^2)
    c1p: [0.8, 0.6]
    q_1_s: [200, 400]
    eta: [0, 3]
    switch_cutoff_hz: 100     # "first order low pass filter": cutoff not given, chosen
    # one-step-delayed disturbance estimate (Su, Drakunov, Ozguner 2000; not in [Z]), low-passed
    # at this cutoff (0: off, [Z]'s law). Measured, case C std / PID's at 0, 20, 50, 100 Hz:
    # 0.95, 0.19, 0.17, 0.16; case A max / PID's: 0.14, 0.15, 0.12, 0.10
    disturbance_cutoff_hz: 100
    # eq 81-83 bounds on the disturbance, V along t and n: not reported in
    # [Z]; chosen to cover the friction a0 + a1 = 0.35 V of Table 3, rounded
    # up (make reproduce-zhao also runs circle case C with a bound widened to
    # 3.5 V, to cover that case's 3.0 V step)
    d_lower: [-0.4, -0.4]
    d_upper: [0.4, 0.4]
    z: {kp: 600, kd: 2.5, ki: 50}   # Z runs the PID law (chosen, as for pid)
  task_frame:                 # [Z] ch. 4, Table 7 gains (tangent, normal, binormal)
    frame: optimal            # frenet | optimal
    error: substitute         # linear | substitute
    inner: ismc               # none | ismc
    kp_1_s2: [10000, 150000, 150000]
    kd_1_s: [100, 500, 500]
    b: [200.2, 341.7, 342.24] # b_z not given: the identified b of Table 2, chosen
    c_1_s: [1.0, 1.71, 1.71]  # not given: b times the viscous 0.005 V/(mm/s), chosen
    v_min_mm_s: 0.5
    ismc: {g_1_s: 200, gi_1_s: 200, gs_mm_s3: 1000}   # not given in [Z]: chosen (README)

sim:
  substep_s: 0.0001
  settle_tol_mm: 0.0001
  settle_max_s: 2.0

ilc:
  method: silc
  iters: 6
  alpha: 0.5
  q_filter_cutoff_mm: 0.5
  reduce_tol_um: 0.01         # knots kept to 10 nm of the learned path (errors here are sub-um)
