# The bundled HOAP-3 step (tasks/hoap3_step.yaml) with LIMITS THAT BIND at the optimum. Same
# robot, step, clearances and equalities; the torque and ZMP reserves are removed (the plan
# goes to its limits) and two limits change:
#
# - Support-leg torques: hip pitch 2.0 N m, knee 3.0 N m (the robot file's ASSUMED 3.0 and
#   4.5 N m). Actuator assumption: the support leg's motors derated to two thirds of their
#   rating (a thermal current limit for a robot standing on one leg).
# - ZMP: frontal y in [-1.0, 1.0] cm of the right sole (+-3.65 cm), x the whole sole.
#
# Binding at the optimum (measured with motionspec plan, 52 grid points): the right hip pitch
# and knee torques and the frontal ZMP y; the step also ends at its minimum duration (1 s).
# The plain grid plan breaks them between its grid instants (torque by 4 mN m, ZMP by
# 0.11 mm on 2,001 dense samples); the certified plan does not.
name: hoap3_step_binding
robot: ../robots/hoap3/hoap3.yaml
support: right
joints: [legs]
basis: {degree: 5, coefficients: 5, start: [velocity, acceleration], end: [velocity, acceleration]}
duration: {initial: 1.2 s, min: 1.0 s, max: 3.0 s}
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
  # Position and velocity reserves as in the step (they are exact for all t: B-spline hulls).
  # The swing knee stays bent (>= 20 deg): a straight landing leg is a singular posture in
  # which the landing height barely moves with the joints, and the box could not re-plan it.
  - {type: joint_position, reserve: 0.03,
     limits: {WAIST_L_LR_joint: [-10 deg, 10 deg], WAIST_R_LR_joint: [-10 deg, 10 deg],
              L_LFE_L_KN_joint: [20 deg, 130 deg]}}
  - {type: joint_velocity, reserve: 0.03}
  - {type: joint_torque,
     limits: {R_LAA_R_LFE_joint: 2.0 N m, R_LFE_R_KN_joint: 3.0 N m}}
  - {type: zmp, y: [-1.0 cm, 1.0 cm]}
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
