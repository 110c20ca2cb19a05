"""Retargeting of the humanoid's motion onto humanoid robots (Unitree G1, H1, any MJCF), ROS-free."""
