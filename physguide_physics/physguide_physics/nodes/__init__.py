"""ROS 2 nodes of physguide_physics."""
