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
    clean: 0.006197163859167007
    noise_x3_seed1: 0.006219666896543165
    noise_x3_seed2: 0.006237271458834289
    payload_1kg: 0.006197163859167007
    payload_2kg: 0.006361639093184806
  m2:
    clean: 0.014397172547010617
    noise_x3_seed1: 0.014185013423351128
    noise_x3_seed2: 0.01440998599825602
    payload_1kg: 0.014397172547010617
    payload_2kg: 0.014397172547010617
  m3:
    clean: 0.02328989065963402
    noise_x3_seed1: 0.02323535228322795
    noise_x3_seed2: 0.023135495583667974
    payload_1kg: 0.02328989065963402
    payload_2kg: 0.02328989065963402
thresholds:
  m1: 0.00954246
  m2: 0.021615
  m3: 0.0349349
