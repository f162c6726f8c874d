# Detector thresholds from fault-free runs, written by `mrr calibrate`.
# threshold = margin x the largest |residual| over all variants.
scenario: paper_sec6
margin: 1.6
variants:
- clean
- noise_x3_seed1
- noise_x3_seed2
- payload_0.5kg
- payload_1kg
max_fault_free_residual_rad_s:
  m1:
    clean: 0.06268451856970704
    noise_x3_seed1: 0.06593569532669862
    noise_x3_seed2: 0.063051436366685
    payload_0.5kg: 0.06268451856970704
    payload_1kg: 0.06268451856970704
thresholds:
  m1: 0.105498
