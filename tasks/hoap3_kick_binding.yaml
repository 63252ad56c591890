# The HOAP-3 kick with free hip yaws (tasks/hoap3_kick_free_yaw.yaml) with LIMITS THAT
# BIND at the optimum: the example of issue 11. Same robot, motion, equalities and cost; only two limits change:
#
# - Support-leg torques: hip pitch 1.6 N m, knee and ankle pitch 2.0 N m (the robot file's
#   ASSUMED 3.0 / 4.5 / 4.5 N m). Actuator assumption: the support leg's motors derated to
#   about half their rating (a current limit kept for thermal reasons while the robot stands
#   on one leg); the numbers are the issue's.
# - ZMP: a centre region of the right sole, x in [-1.5, 2.5] cm, y in [-0.8, 0.8] cm
#   (the sole is +-5.4 cm by +-3.65 cm): a stability margin for the kick's impact.
#
# Binding at the optimum (measured with motionspec plan, 50 grid points): the right hip pitch
# and knee torques (on their limits, 1.6 and 2.0 N m) and the frontal ZMP y (on its bound
# from the start of the motion). Not binding: the ankle pitch torque (0.3 N m inside) and the
# sagittal ZMP x (3 mm inside). The plain grid plan breaks them between its grid instants
# (torque by 8 mN m, ZMP by 35 um on 2,001 dense samples); the certified plan does not.
name: hoap3_kick_binding
robot: ../robots/hoap3/hoap3.yaml
support: right
joints: [legs]
basis: {degree: 5, coefficients: 5, start: [velocity, acceleration], end: [velocity, acceleration]}
duration: {initial: 1.0 s, min: 0.3 s, max: 3.0 s}
targets:
  ball.x: 1 cm
  ball.height: 3 cm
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
  - {type: joint_position}
  - {type: joint_velocity}
  - {type: joint_torque,
     limits: {R_LAA_R_LFE_joint: 1.6 N m, R_LFE_R_KN_joint: 2.0 N m, R_KN_R_AFE_joint: 2.0 N m}}
  - {type: zmp, x: [-1.5 cm, 2.5 cm], y: [-0.8 cm, 0.8 cm]}
  # The floor and the contact wrench cone are added by default (`ground:`); the swing keeps
  # 1 cm of clearance through the middle of the motion (on the floor alone the optimum drags a
  # sole corner along the ground, which a physics engine turns into a fall).
  - {name: swing_clearance, type: frame_clearance, frame: L_SOLE, min: 1 cm, max: 10 cm,
     during: [0.2, 0.8], reserve: 0.03,
     points: [[-5.4 cm, -3.65 cm, 0], [-5.4 cm, 3.65 cm, 0], [5.4 cm, -3.65 cm, 0],
              [5.4 cm, 3.65 cm, 0]]}
backend: {name: taylor, points: 50, intervals: 100}
solver: {max_iter: 500, tol: 1.0e-8, sip: restriction, sip_rounds: 5, sip_seconds: 120}
