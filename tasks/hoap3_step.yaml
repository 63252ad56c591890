# A single-support HOAP-3 step on the same pipeline as the kick: only this file differs.
#
# The robot stands on its right foot. The left sole starts 4 cm behind (on the ground,
# 11 cm to the left), clears the ground by `step.clearance` half-way, and lands
# `landing.x` ahead, flat (`landing.pitch`), at height `landing.z`, with zero velocity
# (built into the basis). Positions in the z-up right sole frame R_SOLE.
name: hoap3_step
robot: ../robots/hoap3/hoap3.yaml
support: right
joints: [legs]
basis: {degree: 5, coefficients: 5, start: [velocity, acceleration], end: [velocity, acceleration]}
duration: {initial: 1.0 s, min: 0.3 s, max: 3.0 s}
targets:
  landing.x: 6 cm
  landing.z: 0 cm
  landing.pitch: 0 deg
  step.clearance: 2 cm
cost:
  - {type: torque_squared}
equalities:
  - {name: lift_off, type: frame_position, frame: L_SOLE, at: 0.0,
     value: {x: -4 cm, y: 11 cm, z: 0.0}}
  - {name: lift_off_flat, type: frame_orientation, frame: L_SOLE, at: 0.0,
     value: {roll: 0, pitch: 0, yaw: 0}}
  - {name: clearance, type: frame_position, frame: L_SOLE, at: 0.5,
     value: {y: 11 cm, z: step.clearance}}
  - {name: landing, type: frame_position, frame: L_SOLE, at: 1.0,
     value: {x: landing.x, y: 11 cm, z: landing.z}}
  - {name: landing_flat, type: frame_orientation, frame: L_SOLE, at: 1.0,
     value: {roll: 0, pitch: landing.pitch, yaw: 0}}
inequalities:
  - {type: joint_position,
     limits: {WAIST_L_LR_joint: [-10 deg, 10 deg], WAIST_R_LR_joint: [-10 deg, 10 deg]}}
  - {type: joint_velocity}
  - {type: joint_torque}
  - {type: zmp}
backend: {name: taylor, points: 50, intervals: 100}
solver: {max_iter: 500, tol: 1.0e-8}
inflate:
  parameters:
    - joints: [R_LAA_R_LFE_joint, R_LFE_R_KN_joint, R_KN_R_AFE_joint,
               L_LAA_L_LFE_joint, L_LFE_L_KN_joint, L_KN_L_AFE_joint]
      index: 2                      # the middle coefficient: the swing
  weights: distance
  backend: taylor
  tolerance: 0.1
