# Detector thresholds from fault-free runs, written by `mrr calibrate`.
# thresholds: margin x the largest |residual| over all variants (the paper's
# test, method: threshold); envelopes: the envelope test's settings over the
# same runs (method: envelope, the default; mrr_sim_bridge/calibration.py).
overrides: []
scenario: paper_sec6
margin: 1.6
variants:
- clean
- noise_x3_seed1
- noise_x3_seed2
- payload_1kg
- payload_2kg
max_fault_free_residual_rad_s:
  m1:
    clean: 0.06268451856970704
    noise_x3_seed1: 0.06593569532669862
    noise_x3_seed2: 0.063051436366685
    payload_1kg: 0.06268451856970704
    payload_2kg: 0.06509979886560095
thresholds:
  m1: 0.105498
envelopes:
  m1:
    threshold: 0.0148862
    stick_threshold: 0.192549
    threshold_ceiling: 0.105498
    tracking_threshold: 0.00060828
    tracking_stick_threshold: -0.000405519
