# Contact of one body of the simulated humanoid with the environment (floor).

# Name of the body (link) of the humanoid, as in the URDF and the MJCF,
# for example "left_foot", "right_hand", "pelvis".
string body_name

# True when the body touches the environment in this frame. When false the
# other fields are zero.
bool in_contact

# Total normal contact force on the body in newtons (sum over its contact
# points; >= 0).
float64 normal_force

# Force-weighted mean contact point in metres, in the header frame of the
# enclosing ContactArray.
geometry_msgs/Point point

# Unit contact normal pointing from the environment into the body, in the
# header frame of the enclosing ContactArray.
geometry_msgs/Vector3 normal
