# Unitree G1 (29 DoF, rev 1.0) robot file for motionspec (schema: schemas/robot.schema.json).
# Units: m, rad, rad/s, N m. The URDF is Unitree's own g1_29dof_rev_1_0.urdf as shipped by the
# pip package example-robot-data (>= 5.0.0; install it with pip install 'motionspec[robots]').
# 33.3 kg, about 1.3 m tall; its pelvis is the URDF's root link.
name: g1
urdf:
  package: example-robot-data
  path: robots/g1_description/urdf/g1_29dof_rev_1_0.urdf
  extra: robots

# The URDF's legs end at the ankle roll links, whose frames sit at the ankle roll axis: there is
# no link on the sole. The sole is given by the four contact spheres of each
# <link name="*_ankle_roll_link"> (<collision> elements, radius 0.005): heel at x = -0.05,
# y = +-0.025; toe at x = 0.12, y = +-0.03; centres at z = -0.03. So the ground touches the
# spheres' bottoms at z = -0.03 - 0.005 = -0.035, and the largest rectangle inside the four
# contact points is x in [-0.05, 0.12], y in [-0.025, 0.025] (the heel is the narrower end).
# The sole frames below sit at that rectangle's centre, (0.035, 0, -0.035) in the ankle roll
# link, with its axes: at the posture below (both soles flat) that is z-up, x forward, y left
# (tests/test_g1.py checks it). The ankle (x = 0) is 0.035 behind the sole centre.
frames:
  - {name: right_sole, parent: right_ankle_roll_link, xyz: [0.035, 0.0, -0.035], rpy: [0, 0, 0]}
  - {name: left_sole, parent: left_ankle_roll_link, xyz: [0.035, 0.0, -0.035], rpy: [0, 0, 0]}

# Sole rectangle around the sole frame's origin: x in [-0.05, 0.12] - 0.035, y in +-0.025.
# Coulomb friction of the soles on the floor, for the contact wrench cone (contact_wrench).
# ASSUMED, as the HOAP-3's: a rubber sole on a hard floor. A task's `ground: {friction}`
# overrides it.
friction: 0.8

feet:
  right: {frame: right_sole, x: [-0.085, 0.085], y: [-0.025, 0.025]}
  left: {frame: left_sole, x: [-0.085, 0.085], y: [-0.025, 0.025]}

# Joint groups, each chain listed from the body outwards (the URDF's order).
groups:
  right_leg:   # hip pitch, hip roll, hip yaw, knee, ankle pitch, ankle roll
    - right_hip_pitch_joint
    - right_hip_roll_joint
    - right_hip_yaw_joint
    - right_knee_joint
    - right_ankle_pitch_joint
    - right_ankle_roll_joint
  left_leg:   # hip pitch, hip roll, hip yaw, knee, ankle pitch, ankle roll
    - left_hip_pitch_joint
    - left_hip_roll_joint
    - left_hip_yaw_joint
    - left_knee_joint
    - left_ankle_pitch_joint
    - left_ankle_roll_joint
  waist: [waist_yaw_joint, waist_roll_joint, waist_pitch_joint]
  right_arm:   # shoulder pitch, roll, yaw, elbow, wrist roll, pitch, yaw
    - right_shoulder_pitch_joint
    - right_shoulder_roll_joint
    - right_shoulder_yaw_joint
    - right_elbow_joint
    - right_wrist_roll_joint
    - right_wrist_pitch_joint
    - right_wrist_yaw_joint
  left_arm:   # shoulder pitch, roll, yaw, elbow, wrist roll, pitch, yaw
    - left_shoulder_pitch_joint
    - left_shoulder_roll_joint
    - left_shoulder_yaw_joint
    - left_elbow_joint
    - left_wrist_roll_joint
    - left_wrist_pitch_joint
    - left_wrist_yaw_joint
  legs: [right_leg, left_leg]
  arms: [right_arm, left_arm]
  upper_body: [waist, arms]
  all: [legs, upper_body]

# Single-support reference posture (rad): standing on both flat soles, 0.237 m apart (the hips'
# own spacing), with the whole CoM above the right sole centre, so the robot is statically
# balanced on its right foot alone (the ZMP of the kick starts there). Knees bent 0.4 rad,
# torso rolled 0.3 rad over the support foot (which spares the ankle rolls: -0.201 of their
# +-0.262 range), arms down with elbows bent. Solved numerically on this robot file's model:
# knees, waist and arms fixed, then hip pitch/roll/yaw and ankle pitch/roll of both legs so
# that left_sole sits flat at (0, 0.237, 0) in right_sole and the CoM at right_sole's origin
# (tests/test_g1.py checks all three). Locked joints stay here; it is also the planner's
# initial guess. Joints not listed rest at 0.
posture:
  right_hip_pitch_joint: -0.174005196
  right_hip_roll_joint: 0.192647409
  right_hip_yaw_joint: -0.069819928
  right_knee_joint: 0.4
  right_ankle_pitch_joint: -0.232509740
  right_ankle_roll_joint: -0.201176356
  left_hip_pitch_joint: -0.174095483
  left_hip_roll_joint: 0.192751339
  left_hip_yaw_joint: -0.069876381
  left_knee_joint: 0.4
  left_ankle_pitch_joint: -0.232428593
  left_ankle_roll_joint: -0.201292988
  waist_roll_joint: 0.3
  right_shoulder_roll_joint: -0.15
  right_elbow_joint: 1.2
  left_shoulder_roll_joint: 0.15
  left_elbow_joint: 1.2

# No limit overrides: position, velocity and effort limits are the URDF's own (Unitree's).
