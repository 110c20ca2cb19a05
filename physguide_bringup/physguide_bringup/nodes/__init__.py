"""ROS 2 nodes of physguide_bringup (bag player and recorder)."""
