# The HOAP-3 kick of Lengagne, Ramdani and Fraisse (IROS 2009) with the hip yaws free.
#
# As tasks/hoap3_kick.yaml (the seed's sagittal kick) but every joint keeps its URDF limits:
# the optimiser then turns the kicking hip to its 90 deg yaw limit and kicks partly with the
# roll joints. Its boxes reach a wider range of contact heights than the sagittal kick's,
# so the kick atlas is built on it.
#
# The robot stands on its right foot (the fixed reference body) and kicks with the left one.
# Positions and velocities are in the z-up right sole frame R_SOLE: x forward, y left,
# z up, origin at the sole centre. The left sole starts and ends 11 cm to the left of the
# right one, on the ground, and meets the ball half-way through the motion, 1 cm ahead and
# 3 cm high, moving forward at 0.6 m/s. `motionspec replan --set ball.x=...` moves the ball.
name: hoap3_kick_free_yaw
robot: ../robots/hoap3/hoap3.yaml
support: right
joints: [legs]                      # 12 leg joints; arms, head and waist stay at the rest posture
basis:                              # 5 B-spline coefficients per joint: 61 parameters with T
  degree: 5
  coefficients: 5
  start: [velocity, acceleration]
  end: [velocity, acceleration]
duration: {initial: 1.0 s, min: 0.3 s, max: 3.0 s}
targets:
  ball.x: 1 cm                      # contact point along x
  ball.height: 3 cm                 # contact height above the ground
cost:
  - {type: torque_squared, weight: 1.0}
equalities:
  # The kicking sole lifts off and touches down flat on the floor (height, roll, pitch 0; at
  # rest there by the basis).
  - {name: lift_off, type: foot_on_floor, foot: left, at: 0.0}
  - {name: kick_start, type: frame_position, frame: L_SOLE, at: 0.0,
     value: {x: 0.0, y: 11 cm}}
  - {name: ball_contact, type: frame_position, frame: L_SOLE, at: 0.5,
     value: {x: ball.x, z: ball.height}}
  - {name: kick_speed, type: frame_velocity, frame: L_SOLE, at: 0.5,
     value: {x: 0.6 m/s, y: 0.0, z: 0.0}}
  - {name: touch_down, type: foot_on_floor, foot: left, at: 1.0}
  - {name: kick_end, type: frame_position, frame: L_SOLE, at: 1.0,
     value: {x: 0.0, y: 11 cm}}
inequalities:
  - {type: joint_position}          # limits from the robot file / URDF
  - {type: joint_velocity}
  - {type: joint_torque}
  - {type: zmp}                     # inside the right sole rectangle
  # The floor and the contact wrench cone are added by default (`ground:`); the swing keeps
  # 1 cm of clearance through the middle of the motion (on the floor alone the optimum drags a
  # sole corner along the ground, which a physics engine turns into a fall).
  - {name: swing_clearance, type: frame_clearance, frame: L_SOLE, min: 1 cm, max: 10 cm,
     during: [0.2, 0.8], reserve: 0.03,
     points: [[-5.4 cm, -3.65 cm, 0], [-5.4 cm, 3.65 cm, 0], [5.4 cm, -3.65 cm, 0],
              [5.4 cm, 3.65 cm, 0]]}
backend: {name: taylor, points: 50, intervals: 100}   # grid solve, then certified over all t
solver: {max_iter: 500, tol: 1.0e-8}
inflate:                            # `motionspec inflate plan.json -o box.json`
  parameters:                       # the seed's six: third coefficient of the sagittal joints
    - joints: [R_LAA_R_LFE_joint, R_LFE_R_KN_joint, R_KN_R_AFE_joint,
               L_LAA_L_LFE_joint, L_LFE_L_KN_joint, L_KN_L_AFE_joint]
      index: 2
  weights: distance                 # distance to the first violation along each axis, per sign
  backend: taylor
  tolerance: 0.02                   # delta maximal to 2 %
