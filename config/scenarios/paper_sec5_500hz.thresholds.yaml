# Detector thresholds from fault-free runs, written by `mrr calibrate`.
# thresholds: margin x the largest |residual| over all variants (the paper's
# test, method: threshold); envelopes: the envelope test's settings over the
# same runs (method: envelope, the default; mrr_sim_bridge/calibration.py).
overrides:
- control_rate=500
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
    clean: 0.006197163859167652
    noise_x3_seed1: 0.006219666896537204
    noise_x3_seed2: 0.00623727145883482
    payload_1kg: 0.006197163859167652
    payload_2kg: 0.006413229384306527
  m2:
    clean: 0.014397172547011006
    noise_x3_seed1: 0.014185013423351545
    noise_x3_seed2: 0.014409985998256422
    payload_1kg: 0.014397172547011006
    payload_2kg: 0.014397172547011006
  m3:
    clean: 0.02328989065960487
    noise_x3_seed1: 0.023235352283205356
    noise_x3_seed2: 0.023135495583645187
    payload_1kg: 0.02328989065960487
    payload_2kg: 0.02328989065960487
thresholds:
  m1: 0.0102612
  m2: 0.023056
  m3: 0.0372639
envelopes:
  m1:
    threshold: 0.00931057
    stick_threshold: 0.0113523
    threshold_ceiling: 0.0102612
    tracking_threshold: 0.000332085
    tracking_stick_threshold: 0.000264674
  m2:
    threshold: 0.0180347
    stick_threshold: 0.0296046
    threshold_ceiling: 0.023056
    tracking_threshold: 0.000345267
    tracking_stick_threshold: 0.000222413
  m3:
    threshold: 0.0347698
    stick_threshold: 0.0415511
    threshold_ceiling: 0.0372639
    tracking_threshold: 0.000341672
    tracking_stick_threshold: 0.000202166
