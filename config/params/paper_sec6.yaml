# ROS 2 parameters of the joint_module nodes for scenario 'paper_sec6'.
# Generated from config/scenarios/paper_sec6.yaml by `mrr params`; do not edit by hand
# (test/unit/test_scenario.py checks it is up to date).
/mrr/m1/joint_module:
  ros__parameters:
    control_rate: 1000.0
    nominal: {rotor_inertia: 0.00025, gear_ratio: 101.0, viscous: 0.002, coulomb: 0.2,
      static: 0.1, stribeck: 0.05, sensor_gain: 90.9}
    controller:
      lam: 40.0
      k_d: 0.05
      rho: 0.4
      epsilon: 0.4
      stribeck: 0.1
      adaptation_rates: [0.02, 0.1, 5.0, 5.0, 0.2, 1.0]
      theta_min: [0.005, 0.0, 0.0, 0.0, 0.1, -1.0]
      theta_max: [0.2, 0.05, 2.0, 2.0, 5.0, 1.0]
      torque_limit: 5.0
    observer: {k1: 30.0, k2: 20.0, rho_f: 0.1, epsilon0: 0.1}
    detector: {threshold: 0.0148862, stick_threshold: 0.192549, threshold_ceiling: 0.105498,
      tracking_threshold: 0.00060828, tracking_stick_threshold: -0.000405519}
    health:
      prior_std: [1.0, 0.25, 0.002, 0.1, 0.1, 0.1]
      equation_noise: 0.05
    trajectory: {type: paper_sec6, amplitude: 0.2}
