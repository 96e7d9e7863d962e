# bc5.yaml: the BC five-axis machine of [L] §IV.A (seed-notes §3), as a
# table-tilting realisation: a B cradle about Y carrying a C table about Z,
# workpiece on C (LinuxCNC xyzbc-trt). Units are named in every key.
#
# Kv values are those of [L]. The drive/plant values are physically
# plausible choices for a ball-screw (lead 5 mm) machining centre with
# worm-driven rotary axes; they are documented next to each key. The
# feedforward fractions were chosen so that the uncompensated sample
# programs land near the initial rows of [L] Tables I–II (see README).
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
  servo_period_s: 0.002     # 500 Hz position loop, [L] §IV.A
  rapid_feed_mm_min: 10000

axes:
  # Linear axes: ball screw, 5 mm lead [L] §IV.A, servo motor with a PI
  # velocity loop of about 100 Hz. Forces in N, masses in kg.
  X:
    travel_mm: [-300, 300]
    vmax_mm_s: 500
    amax_mm_s2: 2000
    jmax_mm_s3: 40000
    kv_1_s: 150               # [L] §IV.A
    kff: 0.88                 # velocity feedforward, 88 %: lag (1 - kff)/Kv = 0.80 ms
    vel_kp: 300.0             # N/(mm/s): 1000·kp/m = 600 rad/s velocity bandwidth
    vel_ti_s: 0.01            # s, velocity-loop integral time
    inertia: 500.0            # kg, table + screw + rotor reflected through the lead
    viscous: 0.05             # N/(mm/s)
    force_max: 15000          # N, drive current limit
    encoder_res_mm: 0.0001    # 0.1 µm linear scale
    lugre:                    # [Z] eq 29/38, guide + screw friction
      fc: 150.0               # N, Coulomb level (a0)
      fs: 90.0                # N, Stribeck excess (a1)
      vs: 0.5                 # mm/s, Stribeck velocity (v0)
      sigma0: 1.0e+5          # N/mm: 1.5 µm pre-sliding displacement at 150 N
      sigma1: 300.0           # N/(mm/s), bristle damping, about 0.7 critical
    disturbance:              # θ(x), [L] Assumption 1: screw-lead periodic load
      terms: [[20.0, 5.0, 0.0]]   # [N, wavelength mm, phase rad]
  Y:
    travel_mm: [-250, 250]
    vmax_mm_s: 500
    amax_mm_s2: 2000
    jmax_mm_s3: 40000
    kv_1_s: 199               # [L] §IV.A
    kff: 0.88                 # lag 0.60 ms
    vel_kp: 360.0
    vel_ti_s: 0.01
    inertia: 600.0            # kg (carries X)
    viscous: 0.05
    force_max: 15000
    encoder_res_mm: 0.0001
    lugre: {fc: 150.0, fs: 90.0, vs: 0.5, sigma0: 1.0e+5, sigma1: 300.0}
    disturbance: {terms: [[20.0, 5.0, 1.0]]}
  Z:
    travel_mm: [-300, 200]
    vmax_mm_s: 400
    amax_mm_s2: 1500
    jmax_mm_s3: 30000
    kv_1_s: 107               # [L] §IV.A
    kff: 0.88                 # lag 1.12 ms
    vel_kp: 250.0
    vel_ti_s: 0.01
    inertia: 400.0            # kg, spindle head
    viscous: 0.05
    force_max: 15000
    encoder_res_mm: 0.0001
    lugre: {fc: 150.0, fs: 90.0, vs: 0.5, sigma0: 1.0e+5, sigma1: 300.0}
    disturbance: {terms: [[20.0, 5.0, 2.0]]}
  # Rotary axes: worm-driven cradle and table. Torques in N·m, inertia kg·m².
  B:
    travel_deg: [-110, 110]
    vmax_deg_s: 90
    amax_deg_s2: 1500
    jmax_deg_s3: 60000
    kv_1_s: 75                # [L] §IV.A
    kff: 0.75                 # the heavy cradle runs with less feedforward: lag 3.3 ms
    vel_kp: 1500.0            # N·m/(rad/s): kp/J = 300 rad/s
    vel_ti_s: 0.01
    inertia: 5.0              # kg·m², cradle + table + part
    viscous: 2.0              # N·m/(rad/s)
    force_max: 3000           # N·m
    encoder_counts_rev: 2949120   # 32768 p/r [L] through a 1:90 worm: 2.1 µrad
    lugre:                    # bearing + worm friction
      fc: 30.0                # N·m
      fs: 18.0                # N·m
      vs: 0.005               # rad/s
      sigma0: 3.0e+6          # N·m/rad: 10 µrad pre-sliding at 30 N·m
      sigma1: 1000.0          # N·m/(rad/s)
    disturbance:              # worm-gear tooth-periodic torque, 90 teeth
      terms: [[3.0, 4.0, 0.0]]    # [N·m, wavelength deg, phase rad]
  C:
    travel_deg: [-36000, 36000]
    vmax_deg_s: 180
    amax_deg_s2: 3000
    jmax_deg_s3: 100000
    kv_1_s: 50                # [L] §IV.A
    kff: 0.92                 # lag 1.6 ms
    vel_kp: 300.0             # kp/J = 300 rad/s
    vel_ti_s: 0.01
    inertia: 1.0              # kg·m², table + part
    viscous: 1.0
    force_max: 1000
    encoder_counts_rev: 2949120
    lugre: {fc: 5.0, fs: 2.0, vs: 0.005, sigma0: 3.0e+6, sigma1: 1000.0}   # a low-friction table bearing
    disturbance: {terms: [[3.0, 4.0, 0.5]]}

sim:
  substep_s: 0.0001           # 10 kHz drive/plant step
  settle_tol_mm: 0.0001
  settle_max_s: 2.0
  start: rest                 # contours start unloaded (approach: loaded by the approach move, README)
  # What a real machine does not repeat from run to run (README "Noise"). Every learning
  # figure depends on it; --set sim.noise.enabled=false turns all of it off and gives the
  # figures of a noise-free simulation exactly.
  noise:
    enabled: true
    std_mm: 2.0e-5            # encoder noise, 0.02 µm rms: a fifth of the 0.1 µm scale's count
                              # (the level the identification demo uses)
    std_rad: 5.0e-7           # rotary encoder noise, 0.5 µrad rms: a quarter of the 2.1 µrad count
    force_std: 2.0            # N rms, linear axes: non-repeating drive force (current-loop noise,
                              # cutting-force variation), a tenth of the 20 N repeating θ(x)
    torque_std: 0.3           # N·m rms, rotary axes: a tenth of their 3 N·m repeating θ(x)
    bandwidth_hz: 50.0        # first-order bandwidth of that force, Hz
    seed: 0                   # each program run draws its own realisation from this seed

ilc:
  method: silc
  iters: 7
  alpha: 0.5                  # [L] §IV: every experiment
  d_gain_mm: 0.0             # λ of e = ε + λ dε/ds (0: the P-type law of [L])
  q_filter_cutoff_mm: 0.5     # zero-phase low-pass of the update, wavelength mm (0: off)
  q_filter_cutoff_hz: 0       # and in time, Hz (0: off, [L]'s laws); 15.9 = 2 min(Kv)/2π bounds long noisy runs
  step_clamp_um: 100          # per-iteration step saturation
  total_clamp_um: 500         # safety: a program needing more is not written
  step_clamp_o_rad: 0.01
  total_clamp_o_rad: 0.05
  divergence: stop
  reduce_tol_um: 0.05         # knots dropped while the polyline stays within this
  reduce_tol_o_rad: 5.0e-7

trace:
  time: t_s
  time_scale: 1.0
  angle_unit: deg
  columns: {X: X_act_mm, Y: Y_act_mm, Z: Z_act_mm, B: B_act_deg, C: C_act_deg}
