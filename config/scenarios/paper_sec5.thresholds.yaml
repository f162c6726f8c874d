# Detector thresholds from fault-free runs, written by `mrr calibrate`.
# thresholds: margin x the largest |residual| over all variants (the paper's
# test, method: threshold); envelopes: the envelope test's settings over the
# same runs (method: envelope, the default; mrr_sim_bridge/calibration.py).
overrides: []
scenario: paper_sec5
margin: 1.6
variants:
- clean
- noise_x3_seed1
- noise_x3_seed2
- payload_1kg
- payload_2kg
max_fault_free_residual_rad_s:
  m1:
    clean: 0.006047521167117788
    noise_x3_seed1: 0.006072811209617934
    noise_x3_seed2: 0.006127007408798103
    payload_1kg: 0.0061097501547231455
    payload_2kg: 0.00610095903933785
  m2:
    clean: 0.013028727683473157
    noise_x3_seed1: 0.01308310531279041
    noise_x3_seed2: 0.012801647094627475
    payload_1kg: 0.013028727683473157
    payload_2kg: 0.013028727683473157
  m3:
    clean: 0.022309680350536664
    noise_x3_seed1: 0.022327940779958293
    noise_x3_seed2: 0.02225992593375533
    payload_1kg: 0.022309680350536664
    payload_2kg: 0.022309680350536664
thresholds:
  m1: 0.00980322
  m2: 0.020933
  m3: 0.0357248
envelopes:
  m1:
    threshold: 0.00934995
    stick_threshold: 0.0108768
    threshold_ceiling: 0.00980322
    tracking_threshold: 0.000326093
    tracking_stick_threshold: 0.000243571
  m2:
    threshold: 0.0181281
    stick_threshold: 0.0232874
    threshold_ceiling: 0.020933
    tracking_threshold: 0.000340983
    tracking_stick_threshold: 0.000234303
  m3:
    threshold: 0.0348605
    stick_threshold: 0.0385936
    threshold_ceiling: 0.0357248
    tracking_threshold: 0.000340983
    tracking_stick_threshold: 0.000186441
