# A HOAP-3 kick across the support leg: the example of the capsule_distance plugin.
#
# As tasks/hoap3_kick_free_yaw.yaml (standing on the right foot, kicking with the left), but the ball
# is ahead of the support foot's inner edge, 8 cm forward and only 3 cm to the left of the
# right sole centre. Planned without the self-collision term, the left foot swings straight
# through the right shin and foot (capsule gaps -3.9 cm and -1.6 cm); with it, the plan goes
# around them, at least 5 mm away for every t, certified by the taylor backend.
#
#   pip install -e examples/plugin                 # the plugin package (motionspec-capsules)
#   motionspec plan examples/plugin/tasks/hoap3_cross_kick.yaml -o cross.json
#   motionspec inflate cross.json -o cross_box.json
#   motionspec replan cross_box.json --set ball.x=8.05cm --closest -o cross_replanned.json
#   motionspec verify cross_replanned.json
name: hoap3_cross_kick
robot: ../../../robots/hoap3/hoap3.yaml
support: right
joints: [legs]
basis: {degree: 5, coefficients: 5, start: [velocity, acceleration], end: [velocity, acceleration]}
duration: {initial: 1.0 s, min: 0.3 s, max: 3.0 s}
targets:
  ball.x: 8 cm
  ball.y: 3 cm
  ball.height: 3 cm
cost:
  - {type: torque_squared}
equalities:
  # The kicking sole lifts off and touches down flat on the floor (height, roll, pitch 0; at
  # rest there by the basis).
  - {name: lift_off, type: foot_on_floor, foot: left, at: 0.0}
  - {name: kick_start, type: frame_position, frame: L_SOLE, at: 0.0,
     value: {x: 0.0, y: 11 cm}}
  - {name: ball_contact, type: frame_position, frame: L_SOLE, at: 0.5,
     value: {x: ball.x, y: ball.y, z: ball.height}}
  - {name: kick_speed, type: frame_velocity, frame: L_SOLE, at: 0.5,
     value: {x: 0.6 m/s, y: 0.0, z: 0.0}}
  - {name: touch_down, type: foot_on_floor, foot: left, at: 1.0}
  - {name: kick_end, type: frame_position, frame: L_SOLE, at: 1.0,
     value: {x: 0.0, y: 11 cm}}
inequalities:
  - {type: joint_position}
  - {type: joint_velocity}
  - {type: joint_torque}
  - {type: zmp}
  # Capsules (ASSUMED shapes, from the sole rectangle and the URDF's leg lengths): each foot
  # by a capsule along its inner half (the side that meets the other foot: -y on the left
  # sole, +y on the right one), 2 cm high and wide, heel to toe; the right shin from the knee
  # (R_KN's origin) to the ankle, 10.5 cm down its x axis.
  - name: self_collision
    type: capsule_distance
    capsules:
      swing_foot: {frame: L_SOLE, from: [-3.4 cm, -1.65 cm, 2 cm], to: [3.4 cm, -1.65 cm, 2 cm],
                   radius: 2 cm}
      support_foot: {frame: R_SOLE, from: [-3.4 cm, 1.65 cm, 2 cm], to: [3.4 cm, 1.65 cm, 2 cm],
                     radius: 2 cm}
      support_shin: {frame: R_KN, from: [0, 0, 0], to: [-10.5 cm, 0, 0], radius: 2 cm}
    pairs: [[swing_foot, support_shin], [swing_foot, support_foot]]
    min_distance: 5 mm
    plan_margin: 2 mm                 # planned 7 mm apart: room for the inflated box
  # The floor and the contact wrench cone are added by default (`ground:`); the swing keeps
  # 1 cm of clearance through the middle of the motion (on the floor alone the optimum drags a
  # sole corner along the ground, which a physics engine turns into a fall).
  - {name: swing_clearance, type: frame_clearance, frame: L_SOLE, min: 1 cm, max: 10 cm,
     during: [0.2, 0.8], reserve: 0.03,
     points: [[-5.4 cm, -3.65 cm, 0], [-5.4 cm, 3.65 cm, 0], [5.4 cm, -3.65 cm, 0],
              [5.4 cm, 3.65 cm, 0]]}
backend: {name: taylor, points: 50, intervals: 100}
solver: {max_iter: 500, tol: 1.0e-8, sip_seconds: 900}   # a first run solves with interpreted kernels: slower
inflate:
  parameters:
    - joints: [R_LAA_R_LFE_joint, R_LFE_R_KN_joint, R_KN_R_AFE_joint,
               L_LAA_L_LFE_joint, L_LFE_L_KN_joint, L_KN_L_AFE_joint]
      index: 2
  weights: distance
  backend: taylor
  tolerance: 0.1
  seconds: 20
