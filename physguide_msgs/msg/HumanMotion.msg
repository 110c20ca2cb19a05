# One frame of 3D human motion: joint positions and root pose of a body.
# Used for the estimator's debug output (motion/kinematic) and for ground
# truth in recorded bags (ground_truth/motion).

# Stamp of the input frame this motion belongs to; frame_id is the frame the
# positions and the root pose are expressed in (by default "world":
# gravity-aligned, z up, floor at z = 0).
std_msgs/Header header

# Names of the joints, in the order of positions (SMPL-style names such as
# "pelvis", "left_hip", "left_knee", ...).
string[] joint_names

# 3D position of each joint in metres, in header.frame_id; same length and
# order as joint_names.
geometry_msgs/Point[] positions

# Pose of the root (pelvis) body in header.frame_id: position in metres and
# orientation as a unit quaternion.
geometry_msgs/Pose root_pose

# Per-joint rotations in the continuous 6D representation (first two columns
# of each joint's local rotation matrix, column-major: r00 r10 r20 r01 r11 r21),
# 6 values per joint in joint_names order; empty when not provided.
float32[] rotations_6d

# Body scale relative to the canonical skeleton (1.0 = canonical bone lengths);
# 0 when unknown.
float32 body_scale
