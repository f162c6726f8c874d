# Section V of the paper: 3-DOF arm in a horizontal plane, faults on joint 1 (7 s) and 3 (15 s).
# Hardware = Table I and eq. (44); module blocks = the paper's controller and observer values
# (eq. 44, text after Table I) plus the numerical choices documented in the README.
# Thresholds: written by `mrr calibrate config/scenarios/paper_sec5.yaml` (the default margin
# 1.6 over fault-free variants); see README "Thresholds".
name: paper_sec5
duration: 60.0
control_rate: 1000
physics_rate: 2000
gravity: false
seed: 0
thresholds_file: paper_sec5.thresholds.yaml
modules:
  - name: m1
    link: {mass: 8.0, length: 1.0, com: 0.5, inertia: 1.0}
    actuator: {rotor_inertia: 0.4, gear_ratio: 10, brake_torque: 400,
               friction: {viscous: 1.5, coulomb: 1.0, static: 3.5, stribeck: 100.0}}
    torque_sensor: {gain: 1.0, offset: 0.0, noise_std: 0.02}
    encoder: {counts_per_rev: 1048576, velocity_filter_hz: 200.0}
    trajectory: {type: sines, terms: [[1.0, 1.0], [-0.5, 2.0]]}
    nominal: {rotor_inertia: 0.4, gear_ratio: 10, viscous: 1.2, coulomb: 1.0, static: 0.8,
              stribeck: 80.0}
    detector: {threshold: 0.01}
  - name: m2
    link: {mass: 5.0, length: 1.0, com: 0.5, inertia: 0.8}
    actuator: {rotor_inertia: 0.2, gear_ratio: 10, brake_torque: 140,
               friction: {viscous: 1.5, coulomb: 1.0, static: 3.5, stribeck: 100.0}}
    torque_sensor: {gain: 1.0, offset: 0.0, noise_std: 0.02}
    encoder: {counts_per_rev: 1048576, velocity_filter_hz: 200.0}
    trajectory: {type: sines, terms: [[1.0, 1.0], [-0.5, 2.0]]}
    nominal: {rotor_inertia: 0.2, gear_ratio: 10, viscous: 1.2, coulomb: 1.0, static: 0.8,
              stribeck: 80.0}
    detector: {threshold: 0.02}
  - name: m3
    link: {mass: 4.0, length: 1.0, com: 0.5, inertia: 0.6}
    actuator: {rotor_inertia: 0.1, gear_ratio: 10, brake_torque: 40,
               friction: {viscous: 1.5, coulomb: 1.0, static: 3.5, stribeck: 100.0}}
    torque_sensor: {gain: 1.0, offset: 0.0, noise_std: 0.02}
    encoder: {counts_per_rev: 1048576, velocity_filter_hz: 200.0}
    trajectory: {type: sines, terms: [[1.0, 1.0], [-0.5, 2.0]]}
    nominal: {rotor_inertia: 0.1, gear_ratio: 10, viscous: 1.2, coulomb: 1.0, static: 0.8,
              stribeck: 80.0}
    detector: {threshold: 0.02}
events:
  - {t: 7.0, module: m1, actuator_effectiveness: 0.5}
  - {t: 15.0, module: m3, actuator_effectiveness: 0.3}
