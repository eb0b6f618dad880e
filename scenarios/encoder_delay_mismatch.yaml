# scenarios/encoder_delay_compensated.yaml on a chair that is not the controller's model:
# the plant's true Table 1 (plant.params) has 20 % more mass, a 20 % hotter-winding stator
# resistance and 10 % less magnet flux; the controller keeps the paper's Table 1
# (controller.model: {}).
#   scripts/simulate.py --no-bag --scenario scenarios/encoder_delay_mismatch.yaml
sensors:
  encoder_lines: 2500
  delay_samples: 1
plant:
  params: {M: 252.0, R_s: 3.072, phi_f: 0.054}
controller:
  delay_compensation: 1
  accel_filter_tau: 0.002
