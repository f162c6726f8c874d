# Detector thresholds from fault-free runs, written by `mrr calibrate`.
# threshold = margin x the largest |residual| over all variants.
scenario: paper_sec5
margin: 1.5
variants:
- clean
- noise_x3_seed1
- noise_x3_seed2
- payload_1kg
- payload_2kg
max_fault_free_residual_rad_s:
  m1:
    clean: 0.006095521960179179
    noise_x3_seed1: 0.006097946525756957
    noise_x3_seed2: 0.006072669227272759
    payload_1kg: 0.006095521960179179
    payload_2kg: 0.006095521960179179
  m2:
    clean: 0.013028727683472907
    noise_x3_seed1: 0.01308310531279018
    noise_x3_seed2: 0.012801647094647314
    payload_1kg: 0.013028727683472907
    payload_2kg: 0.013028727683472907
  m3:
    clean: 0.02230546473032176
    noise_x3_seed1: 0.022280349467207833
    noise_x3_seed2: 0.022329474291856867
    payload_1kg: 0.0222953200975134
    payload_2kg: 0.022264493665177246
thresholds:
  m1: 0.00914692
  m2: 0.0196247
  m3: 0.0334942
