# Detector thresholds from fault-free runs, written by `mrr calibrate`.
# thresholds: margin x the largest |residual| over all variants (the paper's
# test, method: threshold); envelopes: the envelope test's settings over the
# same runs (method: envelope, the default; mrr_sim_bridge/calibration.py).
overrides:
- control_rate=100
- modules.*.controller.lam=50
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
    clean: 0.010413374729085503
    noise_x3_seed1: 0.010472382453825153
    noise_x3_seed2: 0.010419322020347094
    payload_1kg: 0.010884522102929735
    payload_2kg: 0.010867794696781771
  m2:
    clean: 0.021152434110377098
    noise_x3_seed1: 0.02132038071215834
    noise_x3_seed2: 0.021051653302730632
    payload_1kg: 0.020875839069299712
    payload_2kg: 0.02191895764279514
  m3:
    clean: 0.02960307237213046
    noise_x3_seed1: 0.030426458659669746
    noise_x3_seed2: 0.0375304118780015
    payload_1kg: 0.02960307237213046
    payload_2kg: 0.02960307237213046
thresholds:
  m1: 0.0174153
  m2: 0.0350704
  m3: 0.0600487
envelopes:
  m1:
    threshold: 0.00971936
    stick_threshold: 0.0885747
    threshold_ceiling: 0.0174153
    tracking_threshold: 0.000739356
    tracking_stick_threshold: 0.00220284
  m2:
    threshold: 0.0183059
    stick_threshold: 0.0802002
    threshold_ceiling: 0.0350704
    tracking_threshold: 0.000723776
    tracking_stick_threshold: 0.00189388
  m3:
    threshold: 0.03523
    stick_threshold: 0.0859925
    threshold_ceiling: 0.0600487
    tracking_threshold: 0.000685427
    tracking_stick_threshold: 0.000527109
