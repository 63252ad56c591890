# A valid task for the spec loader tests; tests/test_spec_malformed.py breaks copies of it.
name: mini_kick
robot: ../robot/mini.yaml
support: right
joints: [legs, WAIST_CHEST_joint]
basis: {degree: 5, coefficients: 5, start: [velocity, acceleration], end: [velocity, acceleration]}
duration: {initial: 1.0, min: 300 ms, max: 3 s}
targets:
  ball.x: 1 cm
  ball.height: 0.03
cost:
  - {type: torque_squared, weight: 1.0}
equalities:
  - {type: frame_position, frame: L_SOLE, at: 0.0, value: {x: 0.0, y: 0.11, z: 0.0}}
  - {type: frame_position, frame: L_SOLE, at: 0.5, value: {x: ball.x, z: ball.height}, name: ball_contact}
  - {type: frame_velocity, frame: L_SOLE, at: 0.5, value: {x: 0.6 m/s, y: 0, z: 0}}
inequalities:
  - {type: joint_position}
  - {type: joint_velocity, limits: {R_KNEE_joint: 180 deg/s}}
  - {type: joint_torque, limits: {R_HIP_joint: 2.5 N m}}
  - {type: zmp}
backend: {name: taylor, points: 50, intervals: 100, options: {order: 3}}
solver: {max_iter: 1000, tol: 1e-8, print_level: 0, compile: auto, options: {mu_strategy: adaptive}}
inflate: {parameters: [{joints: [legs], index: 2}], weights: distance}
