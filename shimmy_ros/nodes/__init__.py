"""ROS 2 nodes: the only layer that imports rclpy; each node translates between topics and the core."""
