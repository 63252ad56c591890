# A Unitree G1 step over a box obstacle: the left foot lifts off 15 cm behind its standing
# place, clears a 4 cm high, 6 cm deep box lying across its path and lands 15 cm ahead, flat
# and at rest. Needs the robot's URDF: pip install 'motionspec[robots]'.
#
# The robot stands on its right foot; positions are in the z-up right sole frame right_sole
# (x forward, y left, z up). The sole is 17 cm long and the box 6 cm deep, so the sole could
# straddle the box with its corners on either side: `frame_outside` keeps ten points of the
# sole's bottom edges (every 4.25 cm, closer than the box's depth) out of the box, 5 mm
# clear, for all t (planned 1 cm further: the room that keeps the grid plan clear between
# its instants). `frame_inside` keeps the whole sole from swinging behind where it
# started or past where it lands. `motionspec replan --set landing.x=...` moves the landing.
name: g1_step_over
robot: ../robots/g1/g1.yaml
support: right
joints: [legs]
basis: {degree: 5, coefficients: 6, start: [velocity, acceleration], end: [velocity, acceleration]}
duration: {initial: 1.5 s, min: 0.8 s, max: 4.0 s}
targets:
  landing.x: 15 cm
cost:
  - {type: torque_squared}
equalities:
  - {name: lift_off, type: frame_position, frame: left_sole, at: 0.0,
     value: {x: -15 cm, y: 23.7 cm, z: 0.0}}
  - {name: lift_off_flat, type: frame_orientation, frame: left_sole, at: 0.0,
     value: {roll: 0, pitch: 0, yaw: 0}}
  - {name: landing, type: frame_position, frame: left_sole, at: 1.0,
     value: {x: landing.x, y: 23.7 cm, z: 0.0}}
  - {name: landing_flat, type: frame_orientation, frame: left_sole, at: 1.0,
     value: {roll: 0, pitch: 0, yaw: 0}}
inequalities:
  - {type: joint_position,
     limits: {right_hip_yaw_joint: [-10 deg, 10 deg], left_hip_yaw_joint: [-10 deg, 10 deg]}}
  - {type: joint_velocity}
  - {type: joint_torque}
  - {type: zmp, reserve: 0.2}
  - {name: obstacle, type: frame_outside, frame: left_sole, margin: 5 mm, plan_margin: 1 cm,
     box: {x: [-3 cm, 3 cm], y: [10 cm, 40 cm], z: [-1 cm, 4 cm]},
     points: [[-8.5 cm, -2.5 cm, 0], [-4.25 cm, -2.5 cm, 0], [0, -2.5 cm, 0],
              [4.25 cm, -2.5 cm, 0], [8.5 cm, -2.5 cm, 0], [-8.5 cm, 2.5 cm, 0],
              [-4.25 cm, 2.5 cm, 0], [0, 2.5 cm, 0], [4.25 cm, 2.5 cm, 0],
              [8.5 cm, 2.5 cm, 0]]}
  - {name: workspace, type: frame_inside, frame: left_sole, box: {x: [-15.05 cm, 15.05 cm]}}
backend: {name: taylor, points: 50, intervals: 100}
solver: {max_iter: 500, tol: 1.0e-8}
