# Contacts of the simulated humanoid's bodies in one frame.

# Stamp of the input frame; frame_id is the frame of the points and normals
# (by default "world").
std_msgs/Header header

# One entry per monitored body (feet at least; hands, knees and pelvis), in a
# fixed order, whether in contact or not.
Contact[] contacts
