# Unitree G1, 29 DoF (unitree_mujoco g1_29dof.xml): which robot bodies stand for the human's.
# Read by physguide_physics.robot.mapping.load_mapping; the file format is described there.
name: g1
model: robots/g1/g1_29dof.xml        # relative to the data folder (../shared/data), or absolute
frames:                              # role -> robot body (offset: point in that body's frame, m)
  pelvis: {body: pelvis, position_cost: 1.0, orientation_cost: 1.0}
  torso: {body: torso_link, position_cost: 0.0, orientation_cost: 1.0}
  left_foot: {body: left_ankle_roll_link, position_cost: 10.0, orientation_cost: 1.0}
  right_foot: {body: right_ankle_roll_link, position_cost: 10.0, orientation_cost: 1.0}
  left_hand: {body: left_wrist_yaw_link, offset: [0.08, 0.0, 0.0], position_cost: 3.0, orientation_cost: 0.2}
  right_hand: {body: right_wrist_yaw_link, offset: [0.08, 0.0, 0.0], position_cost: 3.0, orientation_cost: 0.2}
  # G1 has no neck joint: no head entry (a model with one adds `head: {body: ..., orientation_cost: ...}`)
arms:                                # bodies whose origins are the shoulder and elbow (arm-length scaling)
  left: {shoulder: left_shoulder_pitch_link, elbow: left_elbow_link}
  right: {shoulder: right_shoulder_pitch_link, elbow: right_elbow_link}
rest_pose:                           # joint angles (rad) of the human rest pose: standing, arms down
  left_elbow_joint: 1.5708           # G1's elbow is bent 90 degrees at 0
  right_elbow_joint: 1.5708
posture_cost: 0.05                   # pull toward rest_pose, per joint (1 / rad)
velocity_limits:                     # rad/s, hard limits of the solver (teleoperation values,
  default: 10.0                      # below the actuators' no-load speeds)
  waist_roll_joint: 4.0
  waist_pitch_joint: 4.0
remove_bodies: []
