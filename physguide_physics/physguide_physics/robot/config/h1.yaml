# Unitree H1 (unitree_mujoco h1.xml): which robot bodies stand for the human's.
# Read by physguide_physics.robot.mapping.load_mapping; the file format is described there.
name: h1
model: robots/h1/h1.xml              # relative to the data folder (../shared/data), or absolute
frames:
  pelvis: {body: pelvis, position_cost: 1.0, orientation_cost: 1.0}
  torso: {body: torso_link, position_cost: 0.0, orientation_cost: 1.0}
  left_foot: {body: left_ankle_link, position_cost: 10.0, orientation_cost: 1.0}
  right_foot: {body: right_ankle_link, position_cost: 10.0, orientation_cost: 1.0}
  # H1 has no wrist: the hand is the ball at the end of the forearm, position only
  left_hand: {body: left_elbow_link_ball_hand, offset: [0.19, 0.0, -0.015], position_cost: 3.0, orientation_cost: 0.0}
  right_hand: {body: right_elbow_link_ball_hand, offset: [0.19, 0.0, -0.015], position_cost: 3.0, orientation_cost: 0.0}
arms:
  left: {shoulder: left_shoulder_pitch_link, elbow: left_elbow_link_ball_hand}
  right: {shoulder: right_shoulder_pitch_link, elbow: right_elbow_link_ball_hand}
rest_pose:
  left_elbow_joint: 1.5708           # H1's elbow is bent 90 degrees at 0
  right_elbow_joint: 1.5708
posture_cost: 0.05
velocity_limits:
  default: 10.0
remove_bodies: [not_use_body]        # a detached dummy body with an unused hinge
