# scenarios/encoder_delay.yaml with what the controller needs to keep tracking there: the
# currents predicted over the one-sample delay (controller.delay_compensation) and a 2 ms
# low-pass on the differentiated speed error (controller.accel_filter_tau).
#   scripts/simulate.py --scenario scenarios/encoder_delay_compensated.yaml --no-bag
sensors:
  encoder_lines: 2500
  delay_samples: 1
controller:
  delay_compensation: 1
  accel_filter_tau: 0.002
