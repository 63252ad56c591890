# The HOAP-3 kick of Lengagne, Ramdani and Fraisse (IROS 2009): the seed's sagittal kick.
#
# Both hip yaws are limited to +-10 deg so that the kick is done in the sagittal plane by
# the hip pitch, knee and ankle pitch joints, as in the seed, and the seed's six box
# parameters (the third coefficient of those joints) move the foot. Left free
# (tasks/hoap3_kick_free_yaw.yaml), the optimiser turns the kicking hip to its 90 deg yaw
# limit and kicks with the roll joints. The seed's re-plan keeps only the contact equality:
#   motionspec replan box.json --set ball.x=1.5cm --equalities ball_contact
#
# The robot stands on its right foot (the fixed reference body) and kicks with the left one.
# Positions and velocities are in the z-up right sole frame R_SOLE: x forward, y left,
# z up, origin at the sole centre. The left sole starts and ends 11 cm to the left of the
# right one, flat on the floor, and meets the ball half-way through the motion, 1 cm ahead and
# 3 cm high, moving forward at 0.6 m/s. `motionspec replan --set ball.x=...` moves the ball.
name: hoap3_kick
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
  - {name: kick_start, type: frame_position, frame: L_SOLE, at: 0.0,
     value: {x: 0.0, y: 11 cm}}
  - {name: ball_contact, type: frame_position, frame: L_SOLE, at: 0.5,
     value: {x: ball.x, z: ball.height}}
  - {name: kick_speed, type: frame_velocity, frame: L_SOLE, at: 0.5,
     value: {x: 0.6 m/s, y: 0.0, z: 0.0}}
  - {name: kick_end, type: frame_position, frame: L_SOLE, at: 1.0,
     value: {x: 0.0, y: 11 cm}}
  # The kicking sole lifts off and touches down flat on the floor (height, roll and pitch 0;
  # at rest there by the basis). Fixing only its centre's height, the optimum pitched it by
  # 19-22 deg, a sole corner 21-23 mm below the floor.
  - {name: lift_off, type: foot_on_floor, foot: left, at: 0.0}
  - {name: touch_down, type: foot_on_floor, foot: left, at: 1.0}
inequalities:
  - {type: joint_position,           # limits from the robot file / URDF, hip yaws narrowed
     limits: {WAIST_L_LR_joint: [-10 deg, 10 deg], WAIST_R_LR_joint: [-10 deg, 10 deg]}}
  - {type: joint_velocity}
  - {type: joint_torque}
  - {type: zmp}                     # inside the right sole rectangle
  # The floor (every sole corner of the left foot >= 0 for all t) and the support sole's
  # contact wrench cone are added by default (`ground:`). On the floor alone the optimum
  # drags a corner along it (within 1 mm of the ground 60 % of the motion), which a physics
  # engine turns into contact forces that throw the robot: the swing keeps 1 cm of clearance
  # over [0.2, 0.8] (over [0.3, 0.7] the sole lands early in MuJoCo, 4.9 mm off its target).
  # It binds at the ball: `reserve` plans 1.27 cm, so that `inflate` has room to grow into.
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
