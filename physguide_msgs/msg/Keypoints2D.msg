# 2D body keypoints of one person in one camera image.
#
# Keypoints are stored as parallel arrays, one entry per keypoint of the named
# layout, in the layout's canonical order (for coco17: nose, left_eye,
# right_eye, left_ear, right_ear, left_shoulder, right_shoulder, left_elbow,
# right_elbow, left_wrist, right_wrist, left_hip, right_hip, left_knee,
# right_knee, left_ankle, right_ankle). A frame in which no person was seen is
# sent with empty x, y and confidence arrays (person_id = -1), never omitted.

# Stamp of the image the keypoints were detected in; frame_id is the camera's
# optical frame (the frame_id of the matching sensor_msgs/CameraInfo).
std_msgs/Header header

# Keypoint layout name: "coco17" on the wire; adapters accept "mediapipe33",
# "halpe26" and "body25" and convert them.
string layout

# Tracking id of the person, stable across frames while the detector keeps
# track; -1 when no person is present in this frame.
int32 person_id

# Horizontal pixel coordinate of each keypoint, origin at the left edge of the
# image, +x to the right (pixel centres at integer + 0.5 is NOT assumed:
# coordinates are as the detector reports them).
float32[] x

# Vertical pixel coordinate of each keypoint, origin at the top edge, +y down.
float32[] y

# Detector confidence of each keypoint in [0, 1]; 0 marks a keypoint that was
# not detected (its x and y are then meaningless and may be NaN).
float32[] confidence

# Size in pixels of the image the coordinates refer to.
uint32 image_width
uint32 image_height
