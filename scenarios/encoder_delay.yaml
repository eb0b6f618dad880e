# The paper scenario on a drive as built: a 2,500-line incremental encoder (quadrature x4,
# 10,000 counts per motor revolution) on each motor shaft, speed from counts per sample, and
# one sample of computation delay (the command from sample k acts over [t_k+1, t_k+2]).
# The controller is the paper scenario's (no delay compensation, no e'' filter): unstable.
#   scripts/simulate.py --scenario scenarios/encoder_delay.yaml --no-bag [--controller smc]
sensors:
  encoder_lines: 2500
  delay_samples: 1
