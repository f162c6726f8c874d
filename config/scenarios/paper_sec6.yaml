# Section VI of the paper: one module (brushless motor, harmonic drive gamma = 101, integrated
# torque sensor) moving a link in a vertical plane; actuator fault K_tau 1 -> 0.4 at 4 s.
# The paper gives the motor and the controller; the link, payload, true friction and sensor
# are not printed, so the values here are chosen to be plausible for such a module (README).
# The torque sensor reports in its own unit, with nominal kappa = eta/gamma = 0.9 as printed.
name: paper_sec6
duration: 20.0
control_rate: 1000
physics_rate: 2000
gravity: true
seed: 0
payload_mass: 0.5
thresholds_file: paper_sec6.thresholds.yaml
modules:
  - name: m1
    link: {mass: 2.0, length: 0.4, com: 0.2, inertia: 0.03}
    actuator: {rotor_inertia: 0.00025, gear_ratio: 101, brake_torque: 20,
               friction: {viscous: 0.0025, coulomb: 0.22, static: 0.12, stribeck: 0.1}}
    torque_sensor: {gain: 92.0, offset: 0.05, noise_std: 0.0005}
    encoder: {counts_per_rev: 16384, velocity_filter_hz: 200.0}
    trajectory: {type: paper_sec6, amplitude: 0.2}
    nominal: {rotor_inertia: 0.00025, gear_ratio: 101, viscous: 0.002, coulomb: 0.2,
              static: 0.1, stribeck: 0.05, sensor_gain: 90.9, sensor_offset: 0.0}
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
    observer: {k1: 30.0, k2: 20.0, rho_f: 0.1, epsilon0: 0.1, sign_width: 0.1, substeps: 10}
    detector: {threshold: 0.05}
    health: {equation_noise: 0.05, prior_std: [1.0, 0.25, 0.002, 0.1, 0.1, 0.1]}
events:
  - {t: 4.0, module: m1, actuator_effectiveness: 0.4}
