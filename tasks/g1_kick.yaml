# A Unitree G1 kick: the HOAP-3 kick (tasks/hoap3_kick.yaml) scaled to a 1.3 m, 33 kg robot.
# Needs the robot's URDF: pip install 'motionspec[robots]'.
#
# The robot stands on its right foot (the fixed reference body) and kicks with the left one.
# Positions and velocities are in the z-up right sole frame right_sole (a frame the robot file
# adds at the sole centre): x forward, y left, z up. The left sole starts and ends at its
# standing place, flat on the ground 23.7 cm to the left of the right one (the robot file's
# posture), and meets the ball half-way through the motion straight ahead of that place, 5 cm
# ahead and 8 cm high, moving forward at 1 m/s (HOAP-3: 1 cm, 3 cm, 0.6 m/s; lengths scale by
# the legs, about x3, speeds by their square root). Unlike the HOAP-3 kick, the contact's y is
# given: left free, the optimiser swings the left foot inwards, right over the support foot's
# toe (y = -1 cm at the contact), where the two feet would collide (collisions are not
# modelled). `motionspec replan --set ball.x=...` moves the ball.
name: g1_kick
robot: ../robots/g1/g1.yaml
support: right
joints: [legs]                      # 12 leg joints; waist and arms stay at the rest posture
basis:                              # 5 B-spline coefficients per joint: 61 parameters with T
  degree: 5
  coefficients: 5
  start: [velocity, acceleration]
  end: [velocity, acceleration]
duration: {initial: 1.2 s, min: 0.2 s, max: 4.0 s}
targets:
  ball.x: 5 cm                      # contact point along x
  ball.height: 8 cm                 # contact height above the ground
cost:
  - {type: torque_squared, weight: 1.0}
equalities:
  # The kicking sole lifts off and touches down flat on the floor (height, roll, pitch 0; at
  # rest there by the basis).
  - {name: lift_off, type: foot_on_floor, foot: left, at: 0.0}
  - {name: kick_start, type: frame_position, frame: left_sole, at: 0.0,
     value: {x: 0.0, y: 23.7 cm}}
  - {name: kick_start_flat, type: frame_orientation, frame: left_sole, at: 0.0,
     value: {yaw: 0}}
  - {name: ball_contact, type: frame_position, frame: left_sole, at: 0.5,
     value: {x: ball.x, y: 23.7 cm, z: ball.height}}
  - {name: kick_speed, type: frame_velocity, frame: left_sole, at: 0.5,
     value: {x: 1.0 m/s, y: 0.0, z: 0.0}}
  - {name: touch_down, type: foot_on_floor, foot: left, at: 1.0}
  - {name: kick_end, type: frame_position, frame: left_sole, at: 1.0,
     value: {x: 0.0, y: 23.7 cm}}
  - {name: kick_end_flat, type: frame_orientation, frame: left_sole, at: 1.0,
     value: {yaw: 0}}
inequalities:
  # The URDF's limits, hip yaws narrowed to +-10 deg (as in tasks/hoap3_kick.yaml):
  # left to their +-158 deg, the optimiser twists the pelvis 40 deg over both feet and kicks
  # with a straight knee and the ankle.
  - {type: joint_position,
     limits: {right_hip_yaw_joint: [-10 deg, 10 deg], left_hip_yaw_joint: [-10 deg, 10 deg]}}
  - {type: joint_velocity}
  - {type: joint_torque}
  # Inside the right sole rectangle, which is narrow (5 cm): planned 20 % of its span inside
  # each side (certified against the whole rectangle), else the optimum presses the ZMP on
  # the bound and `motionspec inflate` finds no box around it (delta 0).
  - {type: zmp, reserve: 0.2}
  # The floor and the contact wrench cone are added by default (`ground:`); the swing keeps
  # 1 cm of clearance through the middle of the motion, as the HOAP-3 kick does.
  - {name: swing_clearance, type: frame_clearance, frame: left_sole, min: 1 cm, max: 10 cm,
     during: [0.2, 0.8], reserve: 0.03,
     points: [[-8.5 cm, -2.5 cm, 0], [-8.5 cm, 2.5 cm, 0], [8.5 cm, -2.5 cm, 0],
              [8.5 cm, 2.5 cm, 0]]}
backend: {name: taylor, points: 50, intervals: 100}   # grid solve, then certified over all t
solver: {max_iter: 500, tol: 1.0e-8}
inflate:                            # `motionspec inflate plan.json -o box.json`
  parameters:                       # third coefficient of the sagittal joints, as for HOAP-3,
    - joints: [right_hip_pitch_joint, right_knee_joint, right_ankle_pitch_joint,
               left_hip_pitch_joint, left_knee_joint, left_ankle_pitch_joint,
               left_hip_roll_joint, right_hip_roll_joint]
      index: 2                      # and of the hip rolls: the contact's y and y speed are
                                    # held, which the sagittal joints alone barely move
  weights: distance                 # distance to the first violation along each axis, per sign
  backend: taylor
  tolerance: 0.02                   # delta maximal to 2 %
