# 3D body keypoints of one person as a detector estimates them from one image
# (for example MediaPipe Pose's world landmarks), beside the 2D keypoints of the
# same image (physguide_msgs/Keypoints2D, same header).
#
# Metric and person-centred: the origin lies midway between the hips; the axes
# are those of the camera's optical frame (x right, y down, z away from the
# camera), so the points are the person's posture seen from this camera, not a
# place in the world. Parallel arrays, one entry per keypoint of the layout in
# its canonical order (coco17 as in Keypoints2D). A frame in which no person was
# seen is sent with empty arrays (person_id = -1), never omitted.

# Stamp of the image; frame_id is the camera's optical frame.
std_msgs/Header header

# Keypoint layout name: "coco17".
string layout

# Tracking id of the person (that of the matching Keypoints2D); -1 when no person.
int32 person_id

# Coordinates in metres.
float32[] x
float32[] y
float32[] z

# Detector confidence (visibility) of each keypoint in [0, 1].
float32[] confidence

# What estimated the points, e.g. "mediapipe_pose world landmarks".
string source
