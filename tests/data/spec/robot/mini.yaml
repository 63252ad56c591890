# A tiny robot file for the spec loader tests (format of robots/*/X.yaml).
name: mini
urdf: mini.urdf
feet:
  right: {frame: R_SOLE, x: [-0.05, 0.05], y: [-0.03, 0.03]}
  left: {frame: L_SOLE, x: [-0.05, 0.05], y: [-0.03, 0.03]}
groups:
  right_leg: [R_HIP_joint, R_KNEE_joint]
  left_leg: [L_HIP_joint, L_KNEE_joint]
  legs: [right_leg, left_leg]
  body: [WAIST_CHEST_joint]
  all: [legs, body]
posture:
  R_KNEE_joint: 0.3
  L_KNEE_joint: 0.3
limits:
  velocity: {R_HIP_joint: 5.0}
  torque: {R_KNEE_joint: 3.5}
  position: {L_KNEE_joint: [0.0, 2.0]}
