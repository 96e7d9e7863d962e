# cncilc sweep docs/sweep-saddle.yaml -o docs/sweep-saddle.csv --plot docs/sweep-saddle.png
programs: [../gcode_samples/saddle.nc]
command: compensate
options: {iters: 3}
grid:
  ilc.alpha: [0.3, 0.5, 0.7]
  ilc.q_filter_cutoff_mm: [0.25, 0.5, 1.0]
