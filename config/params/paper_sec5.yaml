# ROS 2 parameters of the joint_module nodes for scenario 'paper_sec5'.
# Generated from config/scenarios/paper_sec5.yaml by `mrr params`; do not edit by hand
# (test/unit/test_scenario.py checks it is up to date).
/mrr/m1/joint_module:
  ros__parameters:
    control_rate: 1000.0
    detector: {threshold: 0.00934995, stick_threshold: 0.0108768, threshold_ceiling: 0.00980322,
      tracking_threshold: 0.000326093, tracking_stick_threshold: 0.000243571}
    trajectory:
      type: sines
      amplitudes: [1.0, -0.5]
      omegas: [1.0, 2.0]
      phases: [0.0, 0.0]
      offset: 0.0
/mrr/m2/joint_module:
  ros__parameters:
    control_rate: 1000.0
    nominal: {rotor_inertia: 0.2}
    detector: {threshold: 0.0181281, stick_threshold: 0.0232874, threshold_ceiling: 0.020933,
      tracking_threshold: 0.000340983, tracking_stick_threshold: 0.000234303}
    trajectory:
      type: sines
      amplitudes: [1.0, -0.5]
      omegas: [1.0, 2.0]
      phases: [0.0, 0.0]
      offset: 0.0
/mrr/m3/joint_module:
  ros__parameters:
    control_rate: 1000.0
    nominal: {rotor_inertia: 0.1}
    detector: {threshold: 0.0348605, stick_threshold: 0.0385936, threshold_ceiling: 0.0357248,
      tracking_threshold: 0.000340983, tracking_stick_threshold: 0.000186441}
    trajectory:
      type: sines
      amplitudes: [1.0, -0.5]
      omegas: [1.0, 2.0]
      phases: [0.0, 0.0]
      offset: 0.0
