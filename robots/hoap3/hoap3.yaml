# HOAP-3 robot file for motionspec (schema: schemas/robot.schema.json).
# Units: m, rad, rad/s, N m. Numbers come from the project's HOAP-3 facts file, whose public
# sources are listed in hoap3.urdf's header; values the sources do not give are marked ASSUMED.
name: hoap3
urdf: hoap3.urdf

# Sole rectangle in the z-up sole frame R_SOLE / L_SOLE (x forward, y left, z up), which sits
# at the sole centre. SL-hoap3 (SL_user.h) gives the sole around the ankle: heel 0.040 behind,
# toe 0.068 ahead, 0.0415 outward, 0.0315 inward, i.e. 0.108 m x 0.073 m. The sole centre is
# 0.014 m ahead of and 0.005 m outward from the ankle (the URDF R_FOOT / L_FOOT offset), so
# around it: x in [-0.054, 0.054], y in [-0.0365, 0.0365] for both feet (tests check this).
# The same heel/toe bounds are the IROS 2009 paper's sagittal ZMP bounds [-0.04, 0.068].
# mc-hoap3's walking controller uses a smaller sole (half sizes 0.0455 x 0.0355): a margin,
# not the geometry.
feet:
  right: {frame: R_SOLE, x: [-0.054, 0.054], y: [-0.0365, 0.0365]}
  left: {frame: L_SOLE, x: [-0.054, 0.054], y: [-0.0365, 0.0365]}

# Coulomb friction of the soles on the floor, for the contact wrench cone (contact_wrench).
# ASSUMED: no source gives the HOAP-3's; 0.8 is a rubber sole on a hard floor (a MuJoCo run
# of the bundled plans needed at most 0.04). A task's `ground: {friction}` overrides it.
friction: 0.8

# Joint groups, each chain listed from the body outwards. An entry is a URDF joint or the name
# of another group.
groups:
  right_leg:   # hip yaw, hip roll, hip pitch, knee, ankle pitch, ankle roll
    - WAIST_R_LR_joint
    - R_LR_R_LAA_joint
    - R_LAA_R_LFE_joint
    - R_LFE_R_KN_joint
    - R_KN_R_AFE_joint
    - R_AFE_R_AAA_joint
  left_leg:   # hip yaw, hip roll, hip pitch, knee, ankle pitch, ankle roll
    - WAIST_L_LR_joint
    - L_LR_L_LAA_joint
    - L_LAA_L_LFE_joint
    - L_LFE_L_KN_joint
    - L_KN_L_AFE_joint
    - L_AFE_L_AAA_joint
  right_arm:   # shoulder pitch, shoulder roll, upper-arm yaw, elbow, wrist
    - CHEST_R_SFE_joint
    - R_SFE_R_SAA_joint
    - R_SAA_R_SHR_joint
    - R_SHR_R_EB_joint
    - R_EB_R_WR_joint
  left_arm:   # shoulder pitch, shoulder roll, upper-arm yaw, elbow, wrist
    - CHEST_L_SFE_joint
    - L_SFE_L_SAA_joint
    - L_SAA_L_SHR_joint
    - L_SHR_L_EB_joint
    - L_EB_L_WR_joint
  head: [CHEST_H_PAN_joint, H_PAN_H_TILT_joint, H_TILT_H_ROLL_joint]   # pan, tilt, roll
  waist: [WAIST_CHEST_joint]   # chest pitch
  legs: [right_leg, left_leg]
  arms: [right_arm, left_arm]
  upper_body: [waist, head, arms]
  all: [legs, upper_body]

# Rest posture (rad): the 'zero' angles of the HOAP-3 description (zeros.yaml, structure.xml).
# Locked joints stay here; it is also the planner's default initial guess.
posture:
  WAIST_CHEST_joint: 0.0   # zeros.yaml key: CHEST_WAIST_joint (name before re-rooting)
  CHEST_H_PAN_joint: 0.0
  H_PAN_H_TILT_joint: 0.0
  H_TILT_H_ROLL_joint: 0.0
  CHEST_R_SFE_joint: 0.872664625997
  R_SFE_R_SAA_joint: -0.523598775598
  R_SAA_R_SHR_joint: -0.523598775598
  R_SHR_R_EB_joint: -1.0471975512
  R_EB_R_WR_joint: -0.523598775598
  CHEST_L_SFE_joint: 0.872664625997
  L_SFE_L_SAA_joint: 0.523598775598
  L_SAA_L_SHR_joint: 0.523598775598
  L_SHR_L_EB_joint: -1.0471975512
  L_EB_L_WR_joint: -0.523598775598
  WAIST_R_LR_joint: -0.174532925199
  R_LR_R_LAA_joint: -0.0872664625997
  R_LAA_R_LFE_joint: -0.174532925199
  R_LFE_R_KN_joint: 0.349065850399
  R_KN_R_AFE_joint: -0.174532925199
  R_AFE_R_AAA_joint: 0.10471975512
  WAIST_L_LR_joint: 0.174532925199
  L_LR_L_LAA_joint: 0.0872664625997
  L_LAA_L_LFE_joint: -0.174532925199
  L_LFE_L_KN_joint: 0.349065850399
  L_KN_L_AFE_joint: -0.174532925199
  L_AFE_L_AAA_joint: -0.10471975512

# Actuator limits. The manufacturer's torque and velocity limits were not found in any source:
# every value below is ASSUMED (the URDF carries the same numbers; these override it).
# Torques are symmetric magnitudes. Position limits come from the URDF (structure.xml ranges);
# add 'position: {JOINT: [lower, upper]}' here to narrow them.
limits:
  velocity:   # rad/s
    WAIST_CHEST_joint: 6.0   # ASSUMED: taken equal to the legs', no source
    CHEST_H_PAN_joint: 6.0   # ASSUMED: taken equal to the legs', no source
    H_PAN_H_TILT_joint: 6.0   # ASSUMED: taken equal to the legs', no source
    H_TILT_H_ROLL_joint: 6.0   # ASSUMED: taken equal to the legs', no source
    CHEST_R_SFE_joint: 6.0   # ASSUMED: taken equal to the legs', no source
    R_SFE_R_SAA_joint: 6.0   # ASSUMED: taken equal to the legs', no source
    R_SAA_R_SHR_joint: 6.0   # ASSUMED: taken equal to the legs', no source
    R_SHR_R_EB_joint: 6.0   # ASSUMED: taken equal to the legs', no source
    R_EB_R_WR_joint: 6.0   # ASSUMED: taken equal to the legs', no source
    CHEST_L_SFE_joint: 6.0   # ASSUMED: taken equal to the legs', no source
    L_SFE_L_SAA_joint: 6.0   # ASSUMED: taken equal to the legs', no source
    L_SAA_L_SHR_joint: 6.0   # ASSUMED: taken equal to the legs', no source
    L_SHR_L_EB_joint: 6.0   # ASSUMED: taken equal to the legs', no source
    L_EB_L_WR_joint: 6.0   # ASSUMED: taken equal to the legs', no source
    WAIST_R_LR_joint: 6.0   # ASSUMED: project leg value (OpenRAVE's 35 rad/s is implausible)
    R_LR_R_LAA_joint: 6.0   # ASSUMED: project leg value (OpenRAVE's 35 rad/s is implausible)
    R_LAA_R_LFE_joint: 6.0   # ASSUMED: project leg value (OpenRAVE's 35 rad/s is implausible)
    R_LFE_R_KN_joint: 6.0   # ASSUMED: project leg value (OpenRAVE's 35 rad/s is implausible)
    R_KN_R_AFE_joint: 6.0   # ASSUMED: project leg value (OpenRAVE's 35 rad/s is implausible)
    R_AFE_R_AAA_joint: 6.0   # ASSUMED: project leg value (OpenRAVE's 35 rad/s is implausible)
    WAIST_L_LR_joint: 6.0   # ASSUMED: project leg value (OpenRAVE's 35 rad/s is implausible)
    L_LR_L_LAA_joint: 6.0   # ASSUMED: project leg value (OpenRAVE's 35 rad/s is implausible)
    L_LAA_L_LFE_joint: 6.0   # ASSUMED: project leg value (OpenRAVE's 35 rad/s is implausible)
    L_LFE_L_KN_joint: 6.0   # ASSUMED: project leg value (OpenRAVE's 35 rad/s is implausible)
    L_KN_L_AFE_joint: 6.0   # ASSUMED: project leg value (OpenRAVE's 35 rad/s is implausible)
    L_AFE_L_AAA_joint: 6.0   # ASSUMED: project leg value (OpenRAVE's 35 rad/s is implausible)
  torque:   # N m
    WAIST_CHEST_joint: 1.5   # ASSUMED: waist, OpenRAVE hoap3.robot.xml, provenance unstated
    CHEST_H_PAN_joint: 3.0   # ASSUMED: head, no source at all (taken equal to the arms')
    H_PAN_H_TILT_joint: 3.0   # ASSUMED: head, no source at all (taken equal to the arms')
    H_TILT_H_ROLL_joint: 3.0   # ASSUMED: head, no source at all (taken equal to the arms')
    CHEST_R_SFE_joint: 3.0   # ASSUMED: arm, OpenRAVE hoap3.robot.xml, provenance unstated
    R_SFE_R_SAA_joint: 3.0   # ASSUMED: arm, OpenRAVE hoap3.robot.xml, provenance unstated
    R_SAA_R_SHR_joint: 3.0   # ASSUMED: arm, OpenRAVE hoap3.robot.xml, provenance unstated
    R_SHR_R_EB_joint: 3.0   # ASSUMED: arm, OpenRAVE hoap3.robot.xml, provenance unstated
    R_EB_R_WR_joint: 3.0   # ASSUMED: arm, OpenRAVE hoap3.robot.xml, provenance unstated
    CHEST_L_SFE_joint: 3.0   # ASSUMED: arm, OpenRAVE hoap3.robot.xml, provenance unstated
    L_SFE_L_SAA_joint: 3.0   # ASSUMED: arm, OpenRAVE hoap3.robot.xml, provenance unstated
    L_SAA_L_SHR_joint: 3.0   # ASSUMED: arm, OpenRAVE hoap3.robot.xml, provenance unstated
    L_SHR_L_EB_joint: 3.0   # ASSUMED: arm, OpenRAVE hoap3.robot.xml, provenance unstated
    L_EB_L_WR_joint: 3.0   # ASSUMED: arm, OpenRAVE hoap3.robot.xml, provenance unstated
    WAIST_R_LR_joint: 3.0   # ASSUMED: hip_yaw, OpenRAVE hoap3.robot.xml, provenance unstated
    R_LR_R_LAA_joint: 4.5   # ASSUMED: hip_roll, OpenRAVE hoap3.robot.xml, provenance unstated
    R_LAA_R_LFE_joint: 3.0   # ASSUMED: hip_pitch, OpenRAVE hoap3.robot.xml, provenance unstated
    R_LFE_R_KN_joint: 4.5   # ASSUMED: knee, OpenRAVE hoap3.robot.xml, provenance unstated
    R_KN_R_AFE_joint: 4.5   # ASSUMED: ankle_pitch, OpenRAVE hoap3.robot.xml, provenance unstated
    R_AFE_R_AAA_joint: 3.0   # ASSUMED: ankle_roll, OpenRAVE hoap3.robot.xml, provenance unstated
    WAIST_L_LR_joint: 3.0   # ASSUMED: hip_yaw, OpenRAVE hoap3.robot.xml, provenance unstated
    L_LR_L_LAA_joint: 4.5   # ASSUMED: hip_roll, OpenRAVE hoap3.robot.xml, provenance unstated
    L_LAA_L_LFE_joint: 3.0   # ASSUMED: hip_pitch, OpenRAVE hoap3.robot.xml, provenance unstated
    L_LFE_L_KN_joint: 4.5   # ASSUMED: knee, OpenRAVE hoap3.robot.xml, provenance unstated
    L_KN_L_AFE_joint: 4.5   # ASSUMED: ankle_pitch, OpenRAVE hoap3.robot.xml, provenance unstated
    L_AFE_L_AAA_joint: 3.0   # ASSUMED: ankle_roll, OpenRAVE hoap3.robot.xml, provenance unstated
