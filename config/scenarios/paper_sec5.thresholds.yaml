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
    clean: 0.0060955219601774285
    noise_x3_seed1: 0.006053875800221849
    noise_x3_seed2: 0.006068047562385046
    payload_1kg: 0.0060955219601774285
    payload_2kg: 0.0060955219601774285
  m2:
    clean: 0.013028727683472907
    noise_x3_seed1: 0.01308310531279018
    noise_x3_seed2: 0.012801647094647307
    payload_1kg: 0.013028727683472907
    payload_2kg: 0.013028727683472907
  m3:
    clean: 0.02226868950926606
    noise_x3_seed1: 0.022320342437299998
    noise_x3_seed2: 0.022327586546120284
    payload_1kg: 0.022307874899207394
    payload_2kg: 0.02229141088346609
thresholds:
  m1: 0.00914329
  m2: 0.0196247
  m3: 0.0334914
