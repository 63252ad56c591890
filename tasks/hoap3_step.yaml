# A single-support HOAP-3 step on the same pipeline as the kick: only this file differs.
#
# The robot stands on its right foot. The left sole starts 4 cm behind (on the ground,
# 11 cm to the left, flat), keeps at least 1 cm of clearance through the middle of the swing
# (`frame_clearance` with a time window), and lands `landing.x` ahead at height `landing.z`
# with sole pitch `landing.pitch` (0: flat ground; a slope is a pitch and a height), with
# zero velocity (built into the basis). Positions in the z-up right sole frame R_SOLE.
#
#   motionspec plan tasks/hoap3_step.yaml -o step.json
#   motionspec inflate step.json -o step_box.json          # about 2 minutes
#   motionspec replan step_box.json --set landing.x=5.6cm  # a shorter step
#   motionspec replan step_box.json --set landing.x=6.2cm --set landing.z=1mm \
#       --set landing.pitch=1deg                           # onto a 1 deg slope
name: hoap3_step
robot: ../robots/hoap3/hoap3.yaml
support: right
joints: [legs]
basis: {degree: 5, coefficients: 5, start: [velocity, acceleration], end: [velocity, acceleration]}
duration: {initial: 1.2 s, min: 1.0 s, max: 3.0 s}   # a slow step: less inertia, larger box
targets:
  landing.x: 6 cm
  landing.z: 0 cm
  landing.pitch: 0 deg
cost:
  - {type: torque_squared}
equalities:
  # Flat on the floor at lift-off; on the landing surface (height landing.z, pitch
  # landing.pitch) at touch-down: `foot_on_floor`. Where, and the yaw: the rows below.
  - {name: lift_off_floor, type: foot_on_floor, foot: left, at: 0.0}
  - {name: lift_off, type: frame_position, frame: L_SOLE, at: 0.0, value: {x: -4 cm, y: 11 cm}}
  - {name: lift_off_flat, type: frame_orientation, frame: L_SOLE, at: 0.0, value: {yaw: 0}}
  - {name: landing_floor, type: foot_on_floor, foot: left, at: 1.0,
     z: landing.z, pitch: landing.pitch}
  - {name: landing, type: frame_position, frame: L_SOLE, at: 1.0, value: {x: landing.x, y: 11 cm}}
  - {name: landing_flat, type: frame_orientation, frame: L_SOLE, at: 1.0, value: {yaw: 0}}
inequalities:
  # `reserve` plans that fraction of each range inside the limits (certificates use the real
  # ones), so the box inflated around the plan has room on every side for a replan.
  # The swing knee stays bent (>= 20 deg): a straight landing leg is a singular posture in
  # which the landing height barely moves with the joints, and the box could not re-plan it.
  - {type: joint_position, reserve: 0.03,
     limits: {WAIST_L_LR_joint: [-10 deg, 10 deg], WAIST_R_LR_joint: [-10 deg, 10 deg],
              L_LFE_L_KN_joint: [20 deg, 130 deg]}}
  - {type: joint_velocity, reserve: 0.03}
  - {type: joint_torque, reserve: 0.03}
  - {type: zmp, reserve: 0.1}
  # The contact wrench cone is added by default (`ground:`), and so would the floor over the
  # whole motion; this floor replaces it. The left sole's corners stay on or above the
  # support plane through lift-off and the swing, s <= 0.8; at s = 1 the landing rows put
  # the sole on the target surface (landing.z, landing.pitch: on a slope it is not the
  # support plane), and a box of landing postures could not keep a flat landing's corners
  # within the floor's 0.1 mm (its re-plans would not reach 5.6 cm or the slope).
  - {name: floor_left, type: floor, foot: left, during: [0, 0.8]}
  # The swing keeps its four corners 1 cm to 10 cm up through the middle of the motion.
  - {name: swing_clearance, type: frame_clearance, frame: L_SOLE, min: 1 cm, max: 10 cm,
     during: [0.3, 0.7], reserve: 0.03,
     points: [[-5.4 cm, -3.65 cm, 0], [-5.4 cm, 3.65 cm, 0], [5.4 cm, -3.65 cm, 0],
              [5.4 cm, 3.65 cm, 0]]}
backend: {name: taylor, points: 50, intervals: 100}
solver: {max_iter: 500, tol: 1.0e-8}
inflate:
  parameters:
    - joints: [left_leg]
      index: 4                      # the last coefficient: the swing leg's landing posture
  weights: distance
  backend: taylor
  tolerance: 0.1
  max_pieces: 20000                 # a six-dimensional box needs more branch-and-bound pieces
